"""Benchmark: friction identification (3.4.2) and both compensation methods, plus the presence stop.

Runs in one process on the simulated trainer (the Drake diagram of
``diagrams/friction_identification.yaml``): the identification run without compensation, the eq 3.17
fit, the thesis' motion-based cancellation with the fitted parameters (the baseline) and the
model-aided disturbance observer ("dob"); then complete guidance with the safety supervisor where the
hand leaves the handle at the fastest point of the reference, timing the stop.

Targets: dob >= 80 % volume reduction on both axes with max residual <= 0.5 N; R^2 >= 0.95;
fit within 0.1 N RMS of the plant's true friction; presence_stop_ms <= 50. Thesis: 49.46 % / 62.08 %
reduction (pitch / yaw), max residual about 1 N, R^2 96.75 % / 93.92 %.

A wear study repeats the experiment (fewer repetitions) on a plant whose friction has grown by
``--wear-scale`` while both compensators keep the parameters identified before: the real robot's
friction drifts with wear (3.3), which a fixed model cannot follow and an observer can.

The last line printed is one JSON object. ``--reps`` / ``--levels`` shrink the run for a quick look.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import numpy as np


def presence_stop_ms() -> dict:
    """Complete guidance with the supervisor; the hand leaves at the reference's fastest moment."""
    from iras_drake.diagram import build_diagram, reference_trajectory
    from iras_drake.experiments.safety import presence_stop_time
    from iras_drake.scenario import load_scenario, scenarios_dir
    from iras_drake.trainer.kinematics import tip_position_world

    sc = load_scenario(scenarios_dir() / "complete_guidance.yaml")
    sc.trajectory = dataclasses.replace(sc.trajectory, duration_s=8.0)
    traj = reference_trajectory(sc.trajectory)
    tips = tip_position_world(traj.q)
    speed = np.linalg.norm(np.gradient(tips, traj.t, axis=0), axis=-1).max(axis=1)
    k = int(np.argmax(speed))
    leave = float(np.round(traj.t[k], 3))
    sc.hand = dataclasses.replace(sc.hand, leave_at_s=leave)
    sc.logging = dataclasses.replace(sc.logging, rate_hz=1000.0)
    built = build_diagram(sc)
    ctx = built.create_context()
    built.simulate(leave + 0.3, ctx)
    stop = presence_stop_time(built, ctx, leave)
    return {"presence_stop_ms": 1e3 * stop, "leave_at_s": leave, "tip_speed_at_leave_mps": float(speed[k])}


def worn_plant(sc, fits: dict, scale: float, reps: int) -> dict:
    """The same experiment after the friction changed (wear: every eq 3.17 force coefficient of the
    plant times ``scale``) while both compensators keep the parameters identified before."""
    from iras_drake.experiments.friction import run_friction_experiment
    from iras_drake.trainer.config import FrictionAxis

    axes = dict(sc.plant.friction.axes)
    for name in ("pitch", "yaw"):
        a = axes[name]
        axes[name] = FrictionAxis(a.mu_e * scale, a.a2 * scale, a.a1 * scale, a.a0 * scale, a.v_s, a.radius_m)
    plant = dataclasses.replace(sc.plant, friction=dataclasses.replace(sc.plant.friction, axes=axes))
    fid = dataclasses.replace(sc.mode.experiment, repetitions=reps)
    worn = dataclasses.replace(sc, plant=plant, mode=dataclasses.replace(sc.mode, experiment=fid))
    res = run_friction_experiment(worn, progress=True, compensation_params=fits)
    return {ax: {m: res.metrics[ax][m] for m in ("motion_based", "dob")} for ax in res.metrics}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=None, help="repetitions per level (default: scenario, 50)")
    ap.add_argument("--levels", type=float, nargs="+", default=None, help="output levels, N (default 1-7)")
    ap.add_argument("--wear-scale", type=float, default=1.3,
                    help="friction of the worn plant relative to the identified one (0: skip)")
    ap.add_argument("--wear-reps", type=int, default=10, help="repetitions per level of the wear study")
    args = ap.parse_args(argv)

    from iras_drake.experiments.friction import run_friction_experiment
    from iras_drake.scenario import load_scenario, scenarios_dir

    t0 = time.time()
    sc = load_scenario(scenarios_dir() / "friction_identification.yaml")
    cfg = sc.mode.experiment
    kw = {"methods": ("none", "motion_based", "dob")}
    if args.reps:
        kw["repetitions"] = args.reps
    if args.levels:
        kw["levels_n"] = tuple(args.levels)
    sc = dataclasses.replace(sc, mode=dataclasses.replace(sc.mode, experiment=dataclasses.replace(cfg, **kw)))
    res = run_friction_experiment(sc, progress=True)
    out = {}
    for ax, m in res.metrics.items():
        out[ax] = {
            "fit": {k: m["fit"][k] for k in ("params", "r2", "adj_r2", "rmse")},
            "fit_rms_error_vs_truth_N": m["fit_rms_error_vs_truth_N"],
            "truth": m["truth"],
            "motion_based": m["motion_based"],
            "dob": m["dob"],
        }
    if args.wear_scale > 0:
        print(f"wear study: plant friction x {args.wear_scale}, models identified before", file=sys.stderr)
        out["worn_plant"] = {"friction_scale": args.wear_scale, "repetitions": args.wear_reps,
                             **worn_plant(sc, {ax: f.params for ax, f in res.fits.items()},
                                          args.wear_scale, args.wear_reps)}
    print("friction experiment done; timing the presence stop", file=sys.stderr)
    stop = presence_stop_ms()
    out.update(stop)
    axes = [a for a in ("pitch", "yaw") if a in out]
    out["targets_met"] = {
        "dob_reduction_ge_80": all(out[a]["dob"]["volume_reduction_pct"] >= 80 for a in axes),
        "dob_max_residual_le_0_5": all(out[a]["dob"]["max_residual_N"] <= 0.5 for a in axes),
        "r2_ge_0_95": all(out[a]["fit"]["r2"] >= 0.95 for a in axes),
        "fit_within_0_1_N": all(out[a]["fit_rms_error_vs_truth_N"] <= 0.1 for a in axes),
        "presence_stop_le_50_ms": out["presence_stop_ms"] <= 50.0,
    }
    out["thesis"] = {"motion_based_reduction_pct": {"pitch": 49.46, "yaw": 62.08}, "max_residual_N": 1.0,
                     "r2": {"pitch": 0.9675, "yaw": 0.9392}}
    exp = sc.mode.experiment
    out["config"] = {"levels_n": list(exp.levels_n), "repetitions": exp.repetitions}
    out["elapsed_s"] = time.time() - t0
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
