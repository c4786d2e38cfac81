"""Benchmark of the stacked-HMM intention recognition (thesis chapter 5), one run, one JSON line.

* ``primitive_rate`` {left, right} and ``subtask_rate``: mean over the 60 test trials of the synthetic
  twelve-subject cohort (60 train / 60 test, seed 0), spatial domain, 8 primitive HMMs per arm,
  600-frame subtask window, the best (states, components) of the subtask grid.
* ``grid_s``: wall time of that full subtask grid (states 3-17 x components 3-9), joblib on 2 cores.
* ``estimator_update_ms``: mean cost of one frame through the online estimator (8 + 8 primitive HMMs,
  4 subtask HMMs) and ``estimator_speedup_vs_rescoring``: against re-scoring the windows with hmmlearn
  every frame (16 primitive windows per frame, 4 subtask windows per subtask update), same run.

Options: ``--quick`` (fewer trials and a 2 x 2 grid, for a smoke run), ``--n-jobs``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--n-jobs", type=int, default=2)
    ap.add_argument("--frames", type=int, default=600, help="frames timed for the estimator")
    ap.add_argument("--stride", type=int, default=24, help="frames between subtask-layer samples")
    ap.add_argument("--grid-iter", type=int, default=4, help="EM iteration cap of the grid's subtask HMMs")
    args = ap.parse_args(argv)

    from iras_drake.data.synthetic import cohort
    from iras_drake.recognition.online import OnlineEstimator
    from iras_drake.recognition.stacked import RecognitionConfig, StackedHMM
    from iras_drake.recognition.study import split_trials, subtask_inputs, subtask_job, sweep

    t_all = time.perf_counter()
    trials = cohort("cholecystectomy_trainees")
    if args.quick:
        trials = trials[::6]
    train, test = split_trials(trials, len(trials) // 2, 0)
    cfg = RecognitionConfig(domain="spatial", n_primitives=8, subtask_window=600, subtask_stride=args.stride)
    prep = StackedHMM(cfg)
    train, test = prep.prepare(train), prep.prepare(test)
    t0 = time.perf_counter()
    otr, ltr, ote, lte, model = subtask_inputs(cfg, train, test)
    prim_fit_s = time.perf_counter() - t0
    pr = model.primitive_test_rates
    print(f"primitive layer fitted and scored in {prim_fit_s:.1f} s", file=sys.stderr)

    states = [3, 7] if args.quick else list(range(3, 18))
    mixes = [3, 5] if args.quick else list(range(3, 10))
    grid_cfg = replace(cfg, n_iter=args.grid_iter)
    jobs = [(otr, ltr, ote, lte, s, m, grid_cfg) for s in states for m in mixes]
    t0 = time.perf_counter()
    rows = sweep(subtask_job, jobs, n_jobs=args.n_jobs, label="subtask grid")
    grid_s = time.perf_counter() - t0
    best = max(rows, key=lambda r: (np.nan_to_num(r["mean"], nan=-1.0)))

    # the full model in the best configuration, for the online estimator
    best_cfg = replace(grid_cfg, subtask_states=best["n_states"], subtask_mix=best["n_mix"])
    full = StackedHMM(best_cfg)
    full.primitive_layer = model.primitive_layer
    full.organ_point = model.organ_point
    full.fit_subtasks([o for o in _raw(model, train)], [tf.subtask[model.subtask_frames(tf.n_frames)]
                                                        for tf in train])
    tf = test[0]
    n = min(args.frames, tf.n_frames)
    est = OnlineEstimator(full, tf.rate_hz)
    for t in range(60):  # warm up
        est.step_pose(tf.p[t])
    est.reset()
    t0 = time.perf_counter()
    for t in range(n):
        est.step_pose(tf.p[t])
    est_ms = 1e3 * (time.perf_counter() - t0) / n

    # baseline: re-score the windows with hmmlearn every frame (same frames, same schedule)
    prim_h = [h.to_hmmlearn() for b in full.primitive_layer.banks for h in b.hmms]
    sub_h = [h.to_hmmlearn() for h in full.subtask_bank.hmms]
    x = full._normalised(tf)
    k0 = len(full.primitive_layer.labels[0])
    o = full.subtask_observations(tf)
    W, ns, stride = cfg.primitive_window, best_cfg.subtask_samples, cfg.subtask_stride
    nb = min(n, 240)
    t_first = max(W - 1 + (ns - 1) * stride, W - 1)
    frames = np.arange(t_first, t_first + nb)
    t0 = time.perf_counter()
    for t in frames:
        for i, h in enumerate(prim_h):
            h.score(x[t - W + 1:t + 1, 0 if i < k0 else 1])
        if (t - (W - 1)) % stride == 0:
            j = (t - (W - 1)) // stride
            for h in sub_h:
                h.score(o[j - ns + 1:j + 1])
    base_ms = 1e3 * (time.perf_counter() - t0) / nb

    out = {
        "primitive_rate": {"left": float(np.nanmean(pr[:, 0])), "right": float(np.nanmean(pr[:, 1]))},
        "primitive_rate_std": {"left": float(np.nanstd(pr[:, 0])), "right": float(np.nanstd(pr[:, 1]))},
        "subtask_rate": float(best["mean"]),
        "subtask_rate_std": float(best["std"]),
        "best_subtask_config": {"states": best["n_states"], "components": best["n_mix"]},
        "estimator_update_ms": round(est_ms, 4),
        "rescoring_update_ms": round(base_ms, 4),
        "estimator_speedup_vs_rescoring": round(base_ms / est_ms, 2),
        "grid_s": round(grid_s, 1),
        "grid_configs": len(jobs),
        "primitive_layer_s": round(prim_fit_s, 1),
        "n_train": len(train), "n_test": len(test), "quick": bool(args.quick),
        "total_s": round(time.perf_counter() - t_all, 1),
    }
    print(json.dumps(out))
    return 0


def _raw(model, tfs):
    for tf in tfs:
        yield model.subtask_observation_raw(model.primitive_scores(tf)[model.subtask_frames(tf.n_frames)])


if __name__ == "__main__":
    sys.exit(main())
