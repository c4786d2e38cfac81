"""The configuration studies of thesis 5.3.2 and the sweep engine that runs them.

Studies (each returns a table: a list of row dicts with the rates as mean +- std over test trials):

* ``n_hmms``      -- primitive rate vs number of primitive HMMs (Fig 5-6), 3 states, 3 components
* ``components``  -- primitive rate vs Gaussian components 3-6, 3 HMMs, 3 states (Tables 5-1, 5-2);
  GMMHMM with diagonal components
* ``states``      -- primitive rate vs states 3-6, 8 HMMs, 3 components (Tables 5-3, 5-4)
* ``subtask_grid`` -- subtask rate over states 3-17 x components 3-9 (Figs 5-9, 5-10, 5-13, 5-14)
* ``window``      -- subtask rate vs window width 100-600 frames (Figs 5-11, 5-15)

:func:`sweep` runs the configurations in parallel with joblib on this machine or, given a Dask
scheduler address (or a ``distributed.Client``), on a Dask cluster; results come back in
configuration order either way, with a progress counter on stderr.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from iras_drake.recognition.stacked import (
    RecognitionConfig,
    StackedHMM,
    TrialFeatures,
    fit_subtask_bank,
    pure_window_mask,
    subtask_rate,
    subtask_window_scores,
)


class Progress:
    """A tiny progress counter on stderr: ``label  k/n  elapsed s``."""

    def __init__(self, total: int, label: str = "", stream=None, enabled: bool = True):
        self.total, self.label, self.k = int(total), label, 0
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.t0 = time.perf_counter()

    def __call__(self, n: int = 1) -> None:
        self.k += n
        if self.enabled:
            el = time.perf_counter() - self.t0
            end = "\n" if self.k >= self.total else ""
            print(f"\r{self.label} {self.k}/{self.total}  {el:.1f} s", end=end, file=self.stream, flush=True)


def sweep(fn: Callable, jobs: Sequence, n_jobs: int = 2, scheduler=None, label: str = "sweep",
          progress: bool = True) -> list:
    """``[fn(*job) for job in jobs]`` in parallel: joblib (``n_jobs`` processes) or Dask.

    ``scheduler`` is a Dask scheduler address (``"tcp://host:8786"``) or a ``distributed.Client``;
    ``None`` runs locally with joblib (``n_jobs = 1``: in this process).
    """
    jobs = list(jobs)
    bar = Progress(len(jobs), label, enabled=progress)
    if scheduler is not None:
        from distributed import Client, as_completed

        client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
        try:
            futures = [client.submit(fn, *job, pure=False) for job in jobs]
            for _ in as_completed(futures):
                bar()
            return client.gather(futures)
        finally:
            if client is not scheduler:
                client.close()
    if n_jobs == 1:
        out = []
        for job in jobs:
            out.append(fn(*job))
            bar()
        return out
    from joblib import Parallel, delayed

    out = []
    for r in Parallel(n_jobs=n_jobs, return_as="generator")(delayed(fn)(*job) for job in jobs):
        out.append(r)
        bar()
    return out


# --------------------------------------------------------------------------- data


def split_trials(trials: list, n_train: int, seed: int) -> tuple[list, list]:
    """Random train/test split (thesis: 60 / 60 of 120), reproducible from ``seed``."""
    if not 0 < n_train < len(trials):
        raise ValueError(f"n_train = {n_train}: must be between 1 and {len(trials) - 1}")
    idx = np.random.default_rng(seed).permutation(len(trials))
    return [trials[i] for i in idx[:n_train]], [trials[i] for i in idx[n_train:]]


def primitive_rates(model: StackedHMM, tfs: list[TrialFeatures]) -> np.ndarray:
    """Primitive recognition rate per test trial and arm ``(n, 2)`` (pure windows, eq 5.3)."""
    out = np.full((len(tfs), 2), np.nan)
    w = model.config.primitive_window
    for i, tf in enumerate(tfs):
        pred = model.primitive_decision(model.primitive_scores(tf))
        truth = model.primitive_truth(tf)
        for a in range(2):
            m = pure_window_mask(truth[:, a], w)
            if m.any():
                out[i, a] = np.mean(pred[m, a] == truth[m, a])
    return out


def _ms(x) -> tuple[float, float]:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return (float(x.mean()), float(x.std())) if x.size else (float("nan"), float("nan"))


def primitive_job(cfg: RecognitionConfig, train: list[TrialFeatures], test: list[TrialFeatures]) -> dict:
    """Fit one primitive layer and score it on the test trials."""
    model = StackedHMM(cfg)
    model.fit_primitives(train)
    r = primitive_rates(model, test)
    (ml, sl), (mr, sr) = _ms(r[:, 0]), _ms(r[:, 1])
    return {"left_mean": ml, "left_std": sl, "right_mean": mr, "right_std": sr,
            "problems": len(model.fit_problems())}


def subtask_job(obs_train: list[np.ndarray], lab_train: list[np.ndarray], obs_test: list[np.ndarray],
                lab_test: list[np.ndarray], n_states: int, n_mix: int, cfg: RecognitionConfig,
                windows: Sequence[int] = ()) -> dict:
    """Fit the subtask layer (one HMM per subtask) and score it at the config's window (and ``windows``)."""
    bank, labels, reps = fit_subtask_bank(obs_train, lab_train, n_states, n_mix, cfg.subtask_covariance,
                                          cfg.n_iter, cfg.tol_per_frame, cfg.min_covar, cfg.seed)
    out = {"n_states": n_states, "n_mix": n_mix,
           "not_converged": sum(not r.converged for r in reps)}
    for w in [cfg.subtask_window, *windows]:
        ns = max(2, w // cfg.subtask_stride)
        rates = []
        for o, lab in zip(obs_test, lab_test, strict=True):
            ll = subtask_window_scores(bank, o, ns)
            pred = np.full(len(o), -1)
            ok = np.isfinite(ll[:, 0])
            pred[ok] = labels[np.argmax(ll[ok], axis=1)]
            rates.append(subtask_rate(pred, lab, ns))
        m, s = _ms(rates)
        out[f"w{w}_mean"], out[f"w{w}_std"] = m, s
    out["mean"], out["std"] = out[f"w{cfg.subtask_window}_mean"], out[f"w{cfg.subtask_window}_std"]
    return out


def subtask_inputs(cfg: RecognitionConfig, train: list[TrialFeatures], test: list[TrialFeatures]):
    """Fit the primitive layer once and return normalised O_sub sequences and labels of both sets.

    The returned model carries ``primitive_test_rates`` ``(n_test, 2)`` from the same scores.
    """
    model = StackedHMM(cfg)
    model.fit_primitives(train)

    w = cfg.primitive_window
    prim = np.full((len(test), 2), np.nan)

    def raw(tfs, rates=None):
        obs, labs = [], []
        for i, tf in enumerate(tfs):
            frames = model.subtask_frames(tf.n_frames)
            sc = model.primitive_scores(tf)
            obs.append(model.subtask_observation_raw(sc[frames]))
            labs.append(tf.subtask[frames])
            if rates is not None:
                pred, truth = model.primitive_decision(sc), model.primitive_truth(tf)
                for a in range(2):
                    m = pure_window_mask(truth[:, a], w)
                    rates[i, a] = np.mean(pred[m, a] == truth[m, a]) if m.any() else np.nan
        return obs, labs

    otr, ltr = raw(train)
    ote, lte = raw(test, prim)
    allo = np.concatenate(otr)
    mean, std = allo.mean(0), np.where(allo.std(0) > 0, allo.std(0), 1.0)
    model.sub_mean, model.sub_std = mean, std
    model.primitive_test_rates = prim
    return [(o - mean) / std for o in otr], ltr, [(o - mean) / std for o in ote], lte, model


# --------------------------------------------------------------------------- studies

STUDIES = ("n_hmms", "components", "states", "subtask_grid", "window")


def run_study(name: str, train: list[TrialFeatures], test: list[TrialFeatures], base: RecognitionConfig,
              n_jobs: int = 2, scheduler=None, progress: bool = True, grid_states: Sequence[int] = (),
              grid_mix: Sequence[int] = (), values: Sequence[int] = ()) -> list[dict]:
    """Run one study; rows are dicts with the swept value(s) and the rates (fractions)."""
    if name not in STUDIES:
        raise ValueError(f"study = {name!r}: unknown; known: {list(STUDIES)}")
    if name in ("n_hmms", "components", "states"):
        if name == "n_hmms":
            vals = list(values) or [2, 3, 4, 5, 6, 7, 8]
            cfgs = [replace(base, n_primitives=v) for v in vals]
        elif name == "components":
            vals = list(values) or [3, 4, 5, 6]
            # GMMHMM with full covariances is slow and fragile (DESIGN pitfalls): diagonal components
            cfgs = [replace(base, n_primitives=3, primitive_states=3, primitive_mix=v,
                            primitive_covariance="diag") for v in vals]
        else:
            vals = list(values) or [3, 4, 5, 6]
            cfgs = [replace(base, n_primitives=8, primitive_mix=base.primitive_mix, primitive_states=v)
                    for v in vals]
        res = sweep(primitive_job, [(c, train, test) for c in cfgs], n_jobs, scheduler, name, progress)
        return [{name: v, **r} for v, r in zip(vals, res, strict=True)]
    otr, ltr, ote, lte, _ = subtask_inputs(base, train, test)
    if name == "subtask_grid":
        states = list(grid_states) or list(range(3, 18))
        mixes = list(grid_mix) or list(range(3, 10))
        jobs = [(otr, ltr, ote, lte, s, m, base) for s in states for m in mixes]
        return sweep(subtask_job, jobs, n_jobs, scheduler, name, progress)
    wins = list(values) or [100, 200, 300, 400, 500, 600]
    r = sweep(subtask_job, [(otr, ltr, ote, lte, base.subtask_states, base.subtask_mix, base, wins)],
              1, scheduler, name, progress)[0]
    return [{"window": w, "mean": r[f"w{w}_mean"], "std": r[f"w{w}_std"]} for w in wins]


def plot_study(name: str, rows: list[dict], path, title: str = "") -> None:
    """Write the study's figure (PNG, rates in %)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    if name == "subtask_grid":
        states = sorted({r["n_states"] for r in rows})
        mixes = sorted({r["n_mix"] for r in rows})
        z = np.full((len(mixes), len(states)), np.nan)
        for r in rows:
            z[mixes.index(r["n_mix"]), states.index(r["n_states"])] = 100 * r["mean"]
        im = ax.imshow(z, origin="lower", aspect="auto", extent=(states[0] - .5, states[-1] + .5,
                                                                 mixes[0] - .5, mixes[-1] + .5))
        fig.colorbar(im, ax=ax, label="subtask recognition rate (%)")
        ax.set_xlabel("states of each subtask HMM")
        ax.set_ylabel("Gaussian components")
    elif name == "window":
        x = [r["window"] for r in rows]
        ax.errorbar(x, [100 * r["mean"] for r in rows], [100 * r["std"] for r in rows], marker="o", capsize=3)
        ax.set_xlabel("observation window (frames)")
        ax.set_ylabel("subtask recognition rate (%)")
    else:
        x = [r[name] for r in rows]
        for arm in ("left", "right"):
            ax.errorbar(x, [100 * r[f"{arm}_mean"] for r in rows], [100 * r[f"{arm}_std"] for r in rows],
                        marker="o", capsize=3, label=arm)
        ax.set_xlabel({"n_hmms": "number of primitive HMMs", "components": "Gaussian components",
                       "states": "states per HMM"}[name])
        ax.set_ylabel("primitive recognition rate (%)")
        ax.legend()
    ax.set_title(title or name)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
