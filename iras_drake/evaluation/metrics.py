"""Motion metrics of one trial (thesis 6.1.3, Tables 6-2/6-3; the basic criteria of 2.5): pure functions.

All take a :class:`~iras_drake.data.trial.Trial` and, optionally, a subtask index: then only the
frames labelled with it count, and only the steps between two consecutive frames of it (a subtask
visited twice does not count the jump between its visits). Tools are the arms ``"left"`` /
``"right"`` (or 0 / 1). SI units: s, m, m/s, m/s^3.

Definitions (choices where the literature varies):

* task time: time of the last frame minus the first (per subtask: summed over its visits).
* path length: sum of the tip's step lengths.
* mean / peak tip speed: path length / moving time of the steps, and the largest step speed.
* economy of motion: path length of both tools together, m (the da Vinci skills simulator's
  definition; lower is better).
* idle time: time of the steps in which the tip moves slower than ``idle_speed`` (default
  5 mm/s); ``tool=None`` counts the steps in which both tips do.
* smoothness: RMS jerk (third derivative of the tip position by finite differences on the sample
  times, m/s^3) and the dimensionless jerk sqrt(T^5 / L^2 * integral |jerk|^2 dt) of Hogan and
  Sternad (lower = smoother).
* events: the count of ``trial.events`` per kind (e.g. ``bleeding``), within the subtask's time
  span when a subtask is given.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from iras_drake.conventions import ARMS
from iras_drake.data.trial import Trial

#: Default speed below which a tip counts as idle, m/s.
IDLE_SPEED = 0.005


def _arm(tool: str | int) -> int:
    if isinstance(tool, str):
        if tool not in ARMS:
            raise ValueError(f"tool = {tool!r}: must be one of {list(ARMS)} or 0/1")
        return ARMS.index(tool)
    if tool not in (0, 1):
        raise ValueError(f"tool = {tool!r}: must be one of {list(ARMS)} or 0/1")
    return int(tool)


def frame_mask(trial: Trial, subtask: int | None = None) -> np.ndarray:
    """Boolean mask of the frames that count: all, or those labelled ``subtask``."""
    n = trial.n_frames
    if subtask is None:
        return np.ones(n, dtype=bool)
    if trial.subtask is None:
        raise ValueError(
            f"subtask = {subtask}: trial {trial.meta.subject!r} #{trial.meta.trial_number} "
            "has no per-frame subtask labels"
        )
    return np.asarray(trial.subtask) == subtask


def _step_mask(trial: Trial, subtask: int | None) -> np.ndarray:
    m = frame_mask(trial, subtask)
    return m[1:] & m[:-1]


def _steps(trial: Trial, tool: str | int, subtask: int | None):
    p = trial.tip_positions()[:, _arm(tool)]
    dt = np.diff(np.asarray(trial.time, dtype=float))
    dl = np.linalg.norm(np.diff(p, axis=0), axis=1)
    keep = _step_mask(trial, subtask)
    return dl[keep], dt[keep]


def task_time(trial: Trial, subtask: int | None = None) -> float:
    """Task time, s (per subtask: the summed time of the steps within it)."""
    if subtask is None:
        return float(trial.duration_s)
    dt = np.diff(np.asarray(trial.time, dtype=float))
    return float(dt[_step_mask(trial, subtask)].sum())


def path_length(trial: Trial, tool: str | int, subtask: int | None = None) -> float:
    """Path length travelled by the tip of ``tool``, m."""
    dl, _ = _steps(trial, tool, subtask)
    return float(dl.sum())


def mean_tip_speed(trial: Trial, tool: str | int, subtask: int | None = None) -> float:
    """Mean tip speed of ``tool`` (path length / time), m/s."""
    dl, dt = _steps(trial, tool, subtask)
    t = dt.sum()
    return float(dl.sum() / t) if t > 0 else 0.0


def peak_tip_speed(trial: Trial, tool: str | int, subtask: int | None = None) -> float:
    """Largest step speed of the tip of ``tool``, m/s."""
    dl, dt = _steps(trial, tool, subtask)
    return float(np.max(dl / dt)) if len(dl) else 0.0


def economy_of_motion(trial: Trial, subtask: int | None = None) -> float:
    """Economy of motion: path length of both tools together, m (lower is better)."""
    return path_length(trial, 0, subtask) + path_length(trial, 1, subtask)


def idle_time(
    trial: Trial, tool: str | int | None = None, subtask: int | None = None, idle_speed: float = IDLE_SPEED
) -> float:
    """Time in which the tip of ``tool`` (``None``: both tips) moves slower than ``idle_speed``, s."""
    if not idle_speed > 0:
        raise ValueError(f"idle_speed = {idle_speed!r}: must be > 0 m/s")
    tools = (0, 1) if tool is None else (_arm(tool),)
    idle = None
    dt = None
    for a in tools:
        dl, dt = _steps(trial, a, subtask)
        slow = dl < idle_speed * dt
        idle = slow if idle is None else idle & slow
    return float(dt[idle].sum())


def _jerk(trial: Trial, tool: str | int, subtask: int | None):
    """Jerk of the tip at the steps whose four frames all lie in the subtask, m/s^3, and their dt."""
    p = trial.tip_positions()[:, _arm(tool)]
    t = np.asarray(trial.time, dtype=float)
    m = frame_mask(trial, subtask)
    if len(t) < 4:
        return np.zeros((0, 3)), np.zeros(0)
    v = np.diff(p, axis=0) / np.diff(t)[:, None]
    tv = 0.5 * (t[1:] + t[:-1])
    a = np.diff(v, axis=0) / np.diff(tv)[:, None]
    ta = 0.5 * (tv[1:] + tv[:-1])
    j = np.diff(a, axis=0) / np.diff(ta)[:, None]
    keep = m[:-3] & m[1:-2] & m[2:-1] & m[3:]
    dt = np.diff(ta)
    return j[keep], dt[keep]


def rms_jerk(trial: Trial, tool: str | int, subtask: int | None = None) -> float:
    """Root-mean-square jerk magnitude of the tip of ``tool``, m/s^3 (time-weighted)."""
    j, dt = _jerk(trial, tool, subtask)
    if dt.sum() <= 0:
        return 0.0
    return float(np.sqrt(np.sum(np.sum(j * j, axis=1) * dt) / dt.sum()))


def dimensionless_jerk(trial: Trial, tool: str | int, subtask: int | None = None) -> float:
    """Dimensionless jerk sqrt(T^5 / L^2 * integral |jerk|^2 dt) of ``tool`` (Hogan and Sternad)."""
    j, dt = _jerk(trial, tool, subtask)
    length = path_length(trial, tool, subtask)
    total = task_time(trial, subtask)
    if length <= 0 or total <= 0:
        return 0.0
    return float(np.sqrt(total**5 / length**2 * np.sum(np.sum(j * j, axis=1) * dt)))


def event_counts(trial: Trial, subtask: int | None = None) -> dict[str, int]:
    """Number of events per kind (``bleeding``, ``cautery``, ...), within the subtask's time span."""
    if subtask is None:
        return dict(Counter(e.kind for e in trial.events))
    m = frame_mask(trial, subtask)
    t = np.asarray(trial.time, dtype=float)
    idx = np.flatnonzero(m)
    if idx.size == 0:
        return {}
    # an event belongs to the subtask of the frame at (or just before) its time
    out: Counter = Counter()
    for e in trial.events:
        k = int(np.clip(np.searchsorted(t, e.time, side="right") - 1, 0, len(t) - 1))
        if m[k]:
            out[e.kind] += 1
    return dict(out)


def bleeding_events(trial: Trial, subtask: int | None = None) -> int:
    """Number of ``bleeding`` events."""
    return int(event_counts(trial, subtask).get("bleeding", 0))


#: Metrics of :func:`trial_metrics`, with their units, in report order.
METRIC_UNITS: dict[str, str] = {
    "task_time": "s",
    "path_length_left": "m",
    "path_length_right": "m",
    "mean_speed_left": "m/s",
    "mean_speed_right": "m/s",
    "peak_speed_left": "m/s",
    "peak_speed_right": "m/s",
    "economy_of_motion": "m",
    "idle_time": "s",
    "rms_jerk_left": "m/s^3",
    "rms_jerk_right": "m/s^3",
    "dimensionless_jerk_left": "1",
    "dimensionless_jerk_right": "1",
    "bleeding_events": "count",
}


def trial_metrics(
    trial: Trial, subtask: int | None = None, idle_speed: float = IDLE_SPEED
) -> dict[str, float]:
    """All metrics of :data:`METRIC_UNITS` for the whole trial or one subtask."""
    out: dict[str, float] = {"task_time": task_time(trial, subtask)}
    for a in ARMS:
        out[f"path_length_{a}"] = path_length(trial, a, subtask)
    for a in ARMS:
        out[f"mean_speed_{a}"] = mean_tip_speed(trial, a, subtask)
    for a in ARMS:
        out[f"peak_speed_{a}"] = peak_tip_speed(trial, a, subtask)
    out["economy_of_motion"] = out["path_length_left"] + out["path_length_right"]
    out["idle_time"] = idle_time(trial, None, subtask, idle_speed)
    for a in ARMS:
        out[f"rms_jerk_{a}"] = rms_jerk(trial, a, subtask)
    for a in ARMS:
        out[f"dimensionless_jerk_{a}"] = dimensionless_jerk(trial, a, subtask)
    out["bleeding_events"] = float(bleeding_events(trial, subtask))
    return out
