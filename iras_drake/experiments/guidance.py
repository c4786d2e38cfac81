"""Run complete guidance (the active mode of 3.2.5) and collect what the 3.4.1 experiment measures."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from iras_drake.conventions import N_JOINTS
from iras_drake.diagram import BuiltDiagram, build_diagram
from iras_drake.scenario import Scenario
from iras_drake.trainer.tracking import TrackingErrors, tracking_errors


@dataclass
class GuidanceRun:
    """Logged signals of one run (sampled at ``logging.rate_hz``) and its figures.

    ``t`` (s), ``q``/``q_ref`` (N, 10; rad, m), ``wrench`` (N, 12; N, N*m), ``errors``,
    ``wall_s`` (wall time of the simulation alone) and ``rtf`` (simulated s per wall s).
    """

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    wrench: np.ndarray
    errors: TrackingErrors
    wall_s: float
    rtf: float


def run_guidance(built: BuiltDiagram, duration_s: float | None = None) -> GuidanceRun:
    """Simulate ``built`` (a complete-guidance diagram) from rest at the reference's start."""
    ctx = built.create_context()
    if built.visualizer is not None:
        built.visualizer.StartRecording()
    t0 = time.perf_counter()
    built.simulate(duration_s, context=ctx)
    wall = time.perf_counter() - t0
    if built.visualizer is not None:
        built.visualizer.StopRecording()
        built.visualizer.PublishRecording()
    state = built.loggers["state"].FindLog(ctx)
    ref = built.loggers["desired_state"].FindLog(ctx)
    wrench = built.loggers["handle_wrench"].FindLog(ctx)
    n = min(state.num_samples(), ref.num_samples())
    t = state.sample_times()[:n]
    q = state.data()[:N_JOINTS, :n].T
    q_ref = ref.data()[:N_JOINTS, :n].T
    sim_t = float(ctx.get_time())
    return GuidanceRun(t, q, q_ref, wrench.data()[:, :n].T, tracking_errors(q, q_ref), wall,
                       sim_t / wall if wall > 0 else float("inf"))


def guidance_experiment(base: Scenario | None = None, meshcat=None) -> dict[str, GuidanceRun]:
    """The 3.4.1 experiment: the same reference replayed without and with the user's hand."""
    import copy

    base = base or Scenario()
    runs = {}
    for label, mode in (("no_user", "none"), ("with_user", "lagging")):
        sc = copy.deepcopy(base)
        sc.hand.mode = mode
        sc.name = f"{base.name}_{label}"
        runs[label] = run_guidance(build_diagram(sc, meshcat=meshcat if label == "with_user" else None))
    return runs
