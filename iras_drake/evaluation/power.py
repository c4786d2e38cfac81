"""Study planning: trainees per group for a chosen power (two-sided two-sample t-test).

From a pilot study's per-subject means of a quantity in two groups, the standardised effect size is
Cohen's d with the average of the two variances, d = (m_a - m_b) / sqrt((s_a^2 + s_b^2) / 2) (the
unpooled form that Welch's test allows); the trainees per group that reach ``power`` at two-sided
significance ``alpha`` come from statsmodels' :class:`~statsmodels.stats.power.TTestIndPower` with
equal group sizes (for equal sizes Welch's and Student's tests have nearly the same power;
statsmodels' is Student's): the smallest n from 2 to 100 whose power reaches the target (a direct
search: the root finder fails for very large effects), else its solver. Subjects, not trials, are
the unit: the trials of one trainee are not independent.
"""

from __future__ import annotations

import math
import warnings

import numpy as np


def effect_size(a, b) -> float:
    """Cohen's d with the average variance of the two samples (NaN with fewer than 2 per group)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.size < 2 or b.size < 2:
        return math.nan
    s = math.sqrt((a.var(ddof=1) + b.var(ddof=1)) / 2.0)
    diff = float(a.mean() - b.mean())
    if s == 0:
        return math.inf if diff else 0.0
    return diff / s


def _power(d: float, n: int, alpha: float) -> float:
    """Power of the two-sided two-sample t-test with ``n`` per group: statsmodels, and the noncentral
    t directly where statsmodels returns NaN (very large effects)."""
    from scipy import stats
    from statsmodels.stats.power import TTestIndPower

    p = float(TTestIndPower().power(d, nobs1=n, alpha=alpha, ratio=1.0, alternative="two-sided"))
    if math.isfinite(p):
        return p
    df, nc = 2.0 * n - 2.0, d * math.sqrt(n / 2.0)
    crit = stats.t.ppf(1 - alpha / 2, df)
    return float(stats.nct.sf(crit, df, nc) + stats.nct.cdf(-crit, df, nc))


def trainees_per_group(d: float, power: float = 0.8, alpha: float = 0.05) -> dict:
    """``{"d", "n_per_group", "why"}``: trainees per group for ``power`` at ``alpha`` (two-sided).

    ``n_per_group`` is None (with ``why``) when the effect is zero, infinite or unknown.
    """
    from statsmodels.stats.power import TTestIndPower

    if not (0 < power < 1 and 0 < alpha < 1):
        raise ValueError(f"power = {power!r}, alpha = {alpha!r}: both must be in (0, 1)")
    if not math.isfinite(d):
        why = (
            "effect size unknown (fewer than 2 subjects in a group)"
            if math.isnan(d)
            else "no spread within the groups: any sample separates them"
        )
        return {"d": d, "n_per_group": None, "why": why}
    if abs(d) < 1e-6:
        return {"d": d, "n_per_group": None, "why": "no difference between the groups"}
    for n in range(2, 101):  # small groups by direct search (the solver can fail there)
        if _power(abs(d), n, alpha) >= power:
            return {"d": d, "n_per_group": n, "why": ""}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        n = TTestIndPower().solve_power(effect_size=abs(d), alpha=alpha, power=power, ratio=1.0,
                                        alternative="two-sided")
    if not math.isfinite(float(n)):
        return {"d": d, "n_per_group": None, "why": "the power solver did not converge"}
    return {"d": d, "n_per_group": int(math.ceil(float(n))), "why": ""}
