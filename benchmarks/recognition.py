"""Benchmark of the stacked-HMM intention recognition (thesis chapter 5), one run, one JSON line.

* ``primitive_rate`` {left, right} and ``subtask_rate``: mean over the 60 test trials of the synthetic
  twelve-subject cohort (60 train / 60 test, seed 0), spatial domain, 8 primitive HMMs per arm,
  600-frame subtask window, the best (states, components) of the subtask grid.
* ``grid_s``: wall time of that full subtask grid (states 3-17 x components 3-9), joblib on 2 cores.
* ``estimator_update_ms``: mean cost of one frame through the online estimator (8 + 8 primitive HMMs,
  4 subtask HMMs), against two baselines on the same frames and the same schedule (every primitive
  window re-scored each frame, every subtask window at each subtask update):
  ``estimator_vs_numpy_rescoring`` -- the project's own batched numpy scoring (each frame's log
  emissions computed once and kept, the window's scaled forward recursion
  :func:`iras_drake.recognition.hmm.window_loglik` rerun each frame over all HMMs of a bank), and
  ``estimator_vs_hmmlearn`` -- one hmmlearn ``score()`` per HMM and window. The old
  ``estimator_speedup_vs_rescoring`` was the hmmlearn ratio alone; it is gone.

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
    base = estimator_baselines(full, test[0], args.frames)
    print(f"estimator {base['estimator_update_ms']:.3f} ms/frame; numpy rescoring "
          f"{base['numpy_rescoring_update_ms']:.3f}; hmmlearn {base['hmmlearn_rescoring_update_ms']:.3f}",
          file=sys.stderr)

    out = {
        "primitive_rate": {"left": float(np.nanmean(pr[:, 0])), "right": float(np.nanmean(pr[:, 1]))},
        "primitive_rate_std": {"left": float(np.nanstd(pr[:, 0])), "right": float(np.nanstd(pr[:, 1]))},
        "subtask_rate": float(best["mean"]),
        "subtask_rate_std": float(best["std"]),
        "best_subtask_config": {"states": best["n_states"], "components": best["n_mix"]},
        **base,
        "grid_s": round(grid_s, 1),
        "grid_configs": len(jobs),
        "primitive_layer_s": round(prim_fit_s, 1),
        "n_train": len(train), "n_test": len(test), "quick": bool(args.quick),
        "total_s": round(time.perf_counter() - t_all, 1),
    }
    print(json.dumps(out))
    return 0


def estimator_baselines(model, tf, frames: int = 600, baseline_frames: int = 240) -> dict:
    """The online estimator's cost per frame on trial features ``tf`` of ``model`` (a fitted
    StackedHMM) against re-scoring the same windows on the same schedule, batched in numpy and
    with hmmlearn. ms per frame and the ratios (baseline / estimator); ``rescoring_max_abs_diff``:
    the largest difference between the estimator's and the batched scores of the primitive windows
    at the last timed frame (they compute the same quantity)."""
    from iras_drake.recognition.hmm import window_loglik
    from iras_drake.recognition.online import OnlineEstimator, log_emission_frame
    from iras_drake.threads import pinned

    cfg = model.config
    n = min(frames, tf.n_frames)
    est = OnlineEstimator(model, tf.rate_hz)
    x = model._normalised(tf)
    o = model.subtask_observations(tf)
    k0 = len(model.primitive_layer.labels[0])
    banks = model.primitive_layer.banks
    W, ns, stride = cfg.primitive_window, cfg.subtask_samples, cfg.subtask_stride
    nb = min(n, baseline_frames)
    t_first = max(W - 1 + (ns - 1) * stride, W - 1)
    window_frames = np.arange(t_first, min(t_first + nb, tf.n_frames))
    with pinned():
        for t in range(60):  # warm up
            est.step_pose(tf.p[t])
        est.reset()
        t0 = time.perf_counter()
        for t in range(n):
            est.step_pose(tf.p[t])
        est_ms = 1e3 * (time.perf_counter() - t0) / n

        # batched numpy rescoring: each frame's log emissions computed once (as the estimator does)
        # and kept for the window; the window's forward recursion rerun over all HMMs of a bank
        lb_all = [np.concatenate([log_emission_frame(banks[a], x[t, a]) for t in range(n)])
                  .reshape(n, banks[a].n_hmm, banks[a].n_states) for a in (0, 1)]
        sb = model.subtask_bank
        lb_sub = None if sb is None else sb.log_emission(o)

        def numpy_rescoring(t: int):
            for a in (0, 1):
                log_emission_frame(banks[a], x[t, a])  # the new frame's emissions (its cost counts)
            s = np.concatenate([window_loglik(lb_all[a][t - W + 1:t + 1], banks[a].pi, banks[a].A, W,
                                              np.array([W - 1]))[0] for a in (0, 1)])
            if (t - (W - 1)) % stride == 0 and sb is not None:
                j = (t - (W - 1)) // stride
                sb.log_emission(o[j:j + 1])
                window_loglik(lb_sub[j - ns + 1:j + 1], sb.pi, sb.A, ns, np.array([ns - 1]))
            return s

        t0 = time.perf_counter()
        for t in window_frames:
            numpy_rescoring(int(t))
        np_ms = 1e3 * (time.perf_counter() - t0) / len(window_frames)

        prim_h = [h.to_hmmlearn() for b in banks for h in b.hmms]
        sub_h = [] if model.subtask_bank is None else [h.to_hmmlearn() for h in model.subtask_bank.hmms]
        t0 = time.perf_counter()
        for t in window_frames:
            for i, h in enumerate(prim_h):
                h.score(x[t - W + 1:t + 1, 0 if i < k0 else 1])
            if (t - (W - 1)) % stride == 0:
                j = (t - (W - 1)) // stride
                for h in sub_h:
                    h.score(o[j - ns + 1:j + 1])
        hl_ms = 1e3 * (time.perf_counter() - t0) / len(window_frames)
    diff = float(np.abs(est.primitive_loglik - numpy_rescoring(n - 1)).max())
    return {
        "estimator_update_ms": round(est_ms, 4),
        "numpy_rescoring_update_ms": round(np_ms, 4),
        "hmmlearn_rescoring_update_ms": round(hl_ms, 4),
        "estimator_vs_numpy_rescoring": round(np_ms / est_ms, 2),
        "estimator_vs_hmmlearn": round(hl_ms / est_ms, 2),
        "rescoring_max_abs_diff": diff,
    }


def _raw(model, tfs):
    for tf in tfs:
        yield model.subtask_observation_raw(model.primitive_scores(tf)[model.subtask_frames(tf.n_frames)])


if __name__ == "__main__":
    sys.exit(main())
