"""The safety figures on the built Diagram: how fast the supervisor stops the arms."""

from __future__ import annotations

import numpy as np

from iras_drake.conventions import N_JOINTS
from iras_drake.diagram import BuiltDiagram


def presence_stop_time(built: BuiltDiagram, context, leave_at_s: float, rest_speed=None) -> float:
    """From a simulated ``context`` of ``built``: the time (s) from the hand leaving
    (``leave_at_s``) until both arms are at rest for good (every joint below ``rest_speed``,
    default the supervisor's ``rest_speed``), or ``inf``."""
    log = built.loggers["state"].FindLog(context)
    t, v = log.sample_times(), log.data()[N_JOINTS:].T
    cfg = built.scenario.supervisor
    rest = np.tile(cfg.rest_speed, 2) if rest_speed is None else np.asarray(rest_speed)
    at_rest = np.all(np.abs(v) < rest, axis=1)
    for k in np.flatnonzero((t >= leave_at_s) & at_rest):
        if np.all(at_rest[k:]):  # at rest from then on (not a zero crossing)
            return float(t[k] - leave_at_s)
    return float("inf")
