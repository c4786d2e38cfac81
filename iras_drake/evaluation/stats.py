"""Group statistics for the evaluation tables (thesis Tables 6-2, 6-3): mean +- sd, t-tests, AUC.

The two-sample tests are written out here (Student's pooled-variance t and Welch's unequal-variance
t with the Welch-Satterthwaite degrees of freedom); the p-value is two-sided from the t law.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats as _st


@dataclass
class TTest:
    """Result of a two-sample t-test: statistic, degrees of freedom, two-sided p, which test."""

    t: float
    dof: float
    p: float
    welch: bool

    def to_json(self) -> dict:
        """Plain data."""
        return {"t": self.t, "dof": self.dof, "p": self.p, "test": "welch" if self.welch else "student"}


def _sample(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float).ravel()
    if a.size < 2:
        raise ValueError(f"{name}: {a.size} value(s); a t-test needs at least 2 per group")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains non-finite values")
    return a


def t_test(a, b, welch: bool = True) -> TTest:
    """Two-sided two-sample t-test of mean(a) = mean(b): Welch's (default) or Student's pooled."""
    a, b = _sample(a, "a"), _sample(b, "b")
    na, nb = a.size, b.size
    va, vb = a.var(ddof=1), b.var(ddof=1)
    diff = a.mean() - b.mean()
    if welch:
        se2 = va / na + vb / nb
        dof = se2**2 / ((va / na) ** 2 / (na - 1) + (vb / nb) ** 2 / (nb - 1)) if se2 > 0 else na + nb - 2
    else:
        dof = na + nb - 2
        sp2 = ((na - 1) * va + (nb - 1) * vb) / dof
        se2 = sp2 * (1 / na + 1 / nb)
    if se2 <= 0:
        t = 0.0 if diff == 0 else float(np.sign(diff) * np.inf)
        p = 1.0 if diff == 0 else 0.0
        return TTest(t, float(dof), p, welch)
    t = diff / np.sqrt(se2)
    p = 2.0 * _st.t.sf(abs(t), dof)
    return TTest(float(t), float(dof), float(p), welch)


def mean_sd(x) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof = 1; 0 for a single value)."""
    a = np.asarray(x, dtype=float).ravel()
    if a.size == 0:
        return float("nan"), float("nan")
    return float(a.mean()), float(a.std(ddof=1)) if a.size > 1 else 0.0


def auc(positive, negative) -> float:
    """Area under the ROC curve: P(score of a positive > score of a negative), ties count half."""
    p = np.asarray(positive, dtype=float).ravel()
    n = np.asarray(negative, dtype=float).ravel()
    if p.size == 0 or n.size == 0:
        raise ValueError(f"auc: {p.size} positive and {n.size} negative scores; need both")
    diff = p[:, None] - n[None, :]
    return float(np.mean((diff > 0) + 0.5 * (diff == 0)))


def spearman(x, y) -> float:
    """Spearman rank correlation (Pearson correlation of average ranks)."""
    rx, ry = _st.rankdata(x), _st.rankdata(y)
    if np.std(rx) == 0 or np.std(ry) == 0:
        return float("nan")
    return float(np.corrcoef(rx, ry)[0, 1])


def group_table(values: dict[str, dict[str, list[float]]], a: str, b: str, welch: bool = True) -> dict:
    """Per metric: mean/sd of groups ``a`` and ``b`` and the t-test between them.

    ``values[metric][group]`` are the per-trial values. Returns ``{metric: {a: (m, sd), b: (m, sd),
    "test": TTest-json}}``.
    """
    out = {}
    for metric, by_group in values.items():
        row = {g: mean_sd(by_group.get(g, [])) for g in by_group}
        if len(by_group.get(a, [])) >= 2 and len(by_group.get(b, [])) >= 2:
            row["test"] = t_test(by_group[a], by_group[b], welch).to_json()
        out[metric] = row
    return out


def bootstrap_by_subject(stat, subjects, strata, n_boot: int = 2000, seed: int = 0, level: float = 0.95):
    """Percentile bootstrap interval of ``stat(idx)`` with subjects resampled within each stratum.

    ``subjects[i]`` and ``strata[i]`` are the subject and the group of trial ``i``; a resample draws,
    in every stratum, as many subjects as it has (with replacement) and takes all their trials, so
    the trials of one subject stay together. ``stat`` maps trial indices (with repeats) to a number.
    Returns ``(low, high, samples)``; the interval is NaN when fewer than half the resamples give a
    finite value.
    """
    subjects, strata = np.asarray(subjects), np.asarray(strata)
    rng = np.random.default_rng(seed)
    by_stratum: dict = {}
    for i, (s, g) in enumerate(zip(subjects, strata, strict=True)):
        by_stratum.setdefault(g, {}).setdefault(s, []).append(i)
    pools = [[np.array(v) for v in d.values()] for d in by_stratum.values()]
    out = np.empty(n_boot)
    for b in range(n_boot):
        parts = []
        for pool in pools:
            pick = rng.integers(0, len(pool), len(pool))
            parts += [pool[k] for k in pick]
        try:
            out[b] = stat(np.concatenate(parts))
        except ValueError:
            out[b] = np.nan
    ok = out[np.isfinite(out)]
    if ok.size < n_boot / 2:
        return float("nan"), float("nan"), out
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(ok, [a, 1.0 - a])
    return float(lo), float(hi), out
