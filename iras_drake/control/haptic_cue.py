"""Haptic cue guidance (thesis 3.2.5, eq 3.13), numpy and one compiled kernel (the matching).

When the trainee's instrument tip ``t_n`` strays from the expert's reference path by more than a
threshold, a force ``f_d = phi (t_m - t_n)`` (eq 3.13) pulls it back. The force is applied at the
tip (world frame, N, per arm), bounded in norm by ``max_force_n`` (default 3 N: the thesis asks for
a force "in a range which is comfortable to the user"; 3.4.1 measured interaction forces up to
3.6 N) and rate-limited to ``rate_limit_n_per_s`` so it never jerks, including the step that eq
3.13 has at the threshold.

How the reference point ``t_m`` is chosen (``reference_point``):

* ``progress`` (default): the nearest point of the path within a look-ahead window of
  ``window_s`` (path time) beyond the last matched point, never moving backwards. The cue then
  measures *where* the trainee is relative to the path, not *when*: a trainee slower than the
  expert is not dragged ahead, and where the path doubles back or crosses itself (loops of knot
  tying, back-and-forth of dissection) the match cannot jump to the other branch.
* ``nearest``: the nearest point of the whole path (pure spatial error; can jump branches).
* ``time``: the reference sample at the current time (classic trajectory tracking; punishes speed
  differences as deviation).

Matching projects onto the path's segments, so the distance does not depend on the sampling.
"""

from __future__ import annotations

import math

import numpy as np

from iras_drake.config import ConfigError
from iras_drake.control.config import HapticCueConfig
from iras_drake.fastcheck import all_finite
from iras_drake.jit import kernel


class ReferencePath:
    """A reference tip path for both arms: ``times`` (N,) s and ``points`` (N, 2, 3) m, world frame."""

    def __init__(self, times, points) -> None:
        self.times = np.asarray(times, dtype=float)
        self.points = np.asarray(points, dtype=float)
        if self.points.ndim != 3 or self.points.shape[1:] != (2, 3):
            raise ConfigError(f"reference points shape = {self.points.shape}: need (N, 2, 3)")
        if self.times.shape != (self.points.shape[0],) or self.times.size < 2:
            raise ConfigError(f"reference times shape = {self.times.shape}: need (N,) with N >= 2")
        if not np.all(np.diff(self.times) > 0):
            raise ConfigError("reference times: must increase strictly")
        if not np.all(np.isfinite(self.points)):
            raise ConfigError("reference points: must be finite")
        #: per arm, the path as one contiguous (N, 3) array (what the matching reads every step)
        self.arm_points = tuple(np.ascontiguousarray(self.points[:, a]) for a in range(2))

    def at_time(self, t: float) -> np.ndarray:
        """Linear interpolation at time ``t`` (clamped), (2, 3)."""
        t = float(np.clip(t, self.times[0], self.times[-1]))
        j = int(np.clip(np.searchsorted(self.times, t) - 1, 0, self.times.size - 2))
        a = (t - self.times[j]) / (self.times[j + 1] - self.times[j])
        return (1 - a) * self.points[j] + a * self.points[j + 1]


def nearest_on_segments(points: np.ndarray, p: np.ndarray, lo: int, hi: int) -> tuple[np.ndarray, float]:
    """Nearest point to ``p`` (3,) on the polyline ``points[lo:hi+1]`` (M, 3); returns (point, index).

    The index is fractional (segment j plus the projection parameter). The readable form of
    :func:`nearest_on_segments_fast` (what the cue law calls; the same bits): the dot products
    summed x, y, z in that order.
    """
    a = points[lo:hi]
    b = points[lo + 1:hi + 1]
    if a.shape[0] == 0:
        return points[lo].copy(), float(lo)
    ab = b - a
    ap = p - a
    den = ab[:, 0] * ab[:, 0] + ab[:, 1] * ab[:, 1] + ab[:, 2] * ab[:, 2]
    num = ap[:, 0] * ab[:, 0] + ap[:, 1] * ab[:, 1] + ap[:, 2] * ab[:, 2]
    s = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
    s = np.where(s < 0.0, 0.0, np.where(s > 1.0, 1.0, s))  # clamped to [0, 1]; NaN and -0.0 kept
    c = a + s[:, None] * ab
    cp = c - p
    d = cp[:, 0] * cp[:, 0] + cp[:, 1] * cp[:, 1] + cp[:, 2] * cp[:, 2]
    k = int(np.argmin(d))
    return c[k], lo + k + float(s[k])


def nearest_on_segments_fast(points: np.ndarray, p: np.ndarray, lo: int, hi: int) -> tuple[np.ndarray, float]:
    """:func:`nearest_on_segments` in one compiled pass over the segments (bit for bit;
    ``tests/test_speed_laws.py``): the cue matches its reference this way at every sample."""
    if hi <= lo:
        return points[lo].copy(), float(lo)
    c = np.empty(3)
    k, s = _nearest_into(points, p, lo, hi, c)
    return c, lo + k + s


@kernel
def _nearest_into(points, p, lo, hi, c) -> tuple[int, float]:
    """The segment ``k`` (from ``lo``) and parameter ``s`` of the nearest point of
    ``points[lo:hi+1]`` to ``p``, the point into ``c``: :func:`nearest_on_segments`'s operations
    per segment, and ``np.argmin``'s rule (the first NaN, else the first of equals)."""
    best, kb, sb = 0.0, -1, 0.0
    for k in range(hi - lo):
        j = lo + k
        a0, a1, a2 = points[j, 0], points[j, 1], points[j, 2]
        ab0, ab1, ab2 = points[j + 1, 0] - a0, points[j + 1, 1] - a1, points[j + 1, 2] - a2
        ap0, ap1, ap2 = p[0] - a0, p[1] - a1, p[2] - a2
        den = ab0 * ab0 + ab1 * ab1 + ab2 * ab2
        s = (ap0 * ab0 + ap1 * ab1 + ap2 * ab2) / den if den > 0 else 0.0
        s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)  # NaN and -0.0 kept
        c0, c1, c2 = a0 + s * ab0, a1 + s * ab1, a2 + s * ab2
        e0, e1, e2 = c0 - p[0], c1 - p[1], c2 - p[2]
        d = e0 * e0 + e1 * e1 + e2 * e2
        if kb < 0 or (best == best and (d < best or d != d)):
            best, kb, sb = d, k, s
            c[0], c[1], c[2] = c0, c1, c2
    return kb, sb


def cue_force(d, phi: float, threshold: float, profile: str = "thesis") -> np.ndarray:
    """Eq 3.13 on one deviation vector ``d = t_m - t_n`` (3,, m): N.

    ``thesis``: ``phi d`` when ``|d| > threshold``, else 0. ``deadband``: ``phi (|d| - threshold)
    d / |d|`` outside the threshold (continuous at the threshold).
    """
    d = np.asarray(d, dtype=float)
    n = _norm(d)
    if not np.isfinite(n) or n <= threshold:
        return np.zeros(3)
    if profile == "deadband":
        return phi * (n - threshold) * d / n
    return phi * d


def bound_norm(f, max_norm: float) -> np.ndarray:
    """``f`` scaled down to norm ``max_norm`` if longer."""
    f = np.asarray(f, dtype=float)
    n = _norm(f)
    return f * (max_norm / n) if n > max_norm else f


def _norm(x: np.ndarray) -> float:
    """``np.linalg.norm`` of a vector (the same ``sqrt(x . x)``), without its per-call overhead."""
    return math.sqrt(float(x.dot(x))) if x.ndim == 1 else float(np.linalg.norm(x))


class HapticCueLaw:
    """Eq 3.13 with reference matching, a norm bound and a rate limit, both arms.

    ``step(t, tips)`` with the current time (s) and the tips (2, 3) in the world frame (m)
    returns the cue forces (2, 3), N. ``last_reference`` and ``last_deviation`` hold t_m and
    ``|t_m - t_n|`` of the last step.
    """

    def __init__(self, config: HapticCueConfig, path: ReferencePath, dt: float | None = None):
        self.config = config
        self.path = path
        self.dt = float(dt if dt is not None else config.period_s)
        self.reset()

    def reset(self) -> None:
        """Back to the path's start, zero force."""
        self._idx = np.zeros(2)
        self._force = np.zeros((2, 3))
        self.last_reference = self.path.points[0].copy()
        self.last_deviation = np.zeros(2)

    STATE_SIZE = 8

    def get_state(self) -> np.ndarray:
        """``[progress index (2), force (6)]`` for a Drake discrete state."""
        return np.concatenate([self._idx, self._force.ravel()])

    def set_state(self, x) -> None:
        """Restore :meth:`get_state`'s vector."""
        x = np.asarray(x, dtype=float)
        self._idx = x[:2].copy()
        self._force = x[2:8].reshape(2, 3).copy()

    def reference_point(self, t: float, tips: np.ndarray) -> np.ndarray:
        """``t_m`` per arm (2, 3) by the configured rule (advances the progress index)."""
        cfg, path = self.config, self.path
        if cfg.reference_point == "time":
            return path.at_time(t)
        out = np.zeros((2, 3))
        n = path.times.size
        for a in range(2):
            if cfg.reference_point == "nearest":
                lo, hi = 0, n - 1
            else:
                lo = int(np.floor(self._idx[a]))
                t_hi = path.times[min(lo, n - 1)] + cfg.window_s
                hi = min(max(int(np.searchsorted(path.times, t_hi, side="right")), lo + 1), n - 1)
            out[a], idx = nearest_on_segments_fast(path.arm_points[a], tips[a], lo, hi)
            if cfg.reference_point == "progress" and idx < self._idx[a]:
                idx = self._idx[a]  # never backwards: stay at the last matched point
                j = min(int(np.floor(idx)), n - 2)
                s = idx - j
                out[a] = (1 - s) * path.points[j, a] + s * path.points[j + 1, a]
            self._idx[a] = idx
        return out

    def step(self, t: float, tips) -> np.ndarray:
        """Cue forces (2, 3) at the tips, N (world frame), bounded and rate-limited."""
        cfg = self.config
        tips = np.asarray(tips, dtype=float).reshape(2, 3)
        target = np.zeros((2, 3))
        if all_finite(tips):
            ref = self.reference_point(t, tips)
            self.last_reference = ref
            for a in range(2):
                d = ref[a] - tips[a]
                self.last_deviation[a] = _norm(d)
                target[a] = bound_norm(cue_force(d, cfg.phi_n_per_m, cfg.threshold_m, cfg.profile),
                                       cfg.max_force_n)
        max_step = cfg.rate_limit_n_per_s * self.dt
        for a in range(2):
            self._force[a] = bound_norm(self._force[a] + bound_norm(target[a] - self._force[a], max_step),
                                        cfg.max_force_n)
        return self._force.copy()


def load_reference(path) -> ReferencePath:
    """Reference tip path from JSON (``{"t": [...], "points": [[[x,y,z],[x,y,z]], ...]}``) or CSV
    (columns ``t, lx, ly, lz, rx, ry, rz``, one header line), m and s."""
    from pathlib import Path

    from iras_drake.checks import guard, numeric, read_json

    p = Path(path)
    if not p.is_file():
        raise ConfigError("file does not exist", file=p, field="reference_file")
    with guard(ConfigError, p, "reference path"):
        if p.suffix.lower() == ".json":
            d = read_json(p, ConfigError)
            t = numeric(d["t"], "t", ConfigError, p, shape=(None,))
            pts = numeric(d["points"], "points", ConfigError, p, shape=(len(t), 2, 3), limit=10.0)
            return ReferencePath(t, pts)
        a = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
        if a.shape[1] != 7:
            raise ConfigError(f"reference_file = {str(p)!r}: {a.shape[1]} columns, need 7 (t, lx..rz)")
        a = numeric(a, "rows", ConfigError, p, limit=1e6)
        return ReferencePath(a[:, 0], a[:, 1:].reshape(-1, 2, 3))


__all__ = ["ReferencePath", "nearest_on_segments", "nearest_on_segments_fast", "cue_force", "bound_norm",
           "HapticCueLaw", "load_reference"]
