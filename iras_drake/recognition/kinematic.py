"""Set-up-invariant kinematic features for recognition on any dataset (recorded or trainer trials).

Absolute tool orientation and position depend on where the ports were placed and identify the
user, not the gesture (docs/architecture.md, "Real recordings and recognition"). Every feature
here is unchanged by a rigid change of the recording frame (a rotation R_s and offset t_s applied
to every pose of a trial), because it is expressed in an instrument's own frame or relative to
the trial's start or to the other instrument. Per arm ``a`` with rotation ``R_a`` (columns: tool
axes), tip ``p_a``, linear velocity ``v_a``, angular velocity ``w_a`` and gripper angle ``g_a``:

* ``R_a^T v_a`` (3, m/s) and ``R_a^T w_a`` (3, rad/s): velocities in the tool frame; speed |v_a|;
* ``R_a0^T (p_a - p_a0)`` (3, m): displacement from the trial's first frame in the first frame's
  tool axes;
* ``R_a0^T R_a`` as its rotation vector (3, rad): rotation relative to the trial's start;
* ``g_a`` (rad) and its rate (backward difference, so every feature is causal);
* between the instruments: ``R_L^T (p_R - p_L)`` (3, m), the rotation vector of ``R_L^T R_R``
  (3, rad) and the tip distance (m).

That is 16 per arm + 7 shared = 39 features per frame (:data:`FEATURE_NAMES`). Normalisation is
per trial offline (:func:`normalise_trial`: z-score over the whole trial) and by running
statistics in the causal variant (:class:`RunningNormaliser`: mean and variance of the frames
seen so far, started from a prior of ``prior_frames`` pseudo-frames at 0 / 1 so the first frames
are defined). Pure numpy.
"""

from __future__ import annotations

import numpy as np

from iras_drake.data.trial import Trial

ARM_FEATURES = ("v_tool_x", "v_tool_y", "v_tool_z", "w_tool_x", "w_tool_y", "w_tool_z", "speed",
                "disp_x", "disp_y", "disp_z", "rot0_x", "rot0_y", "rot0_z", "grip", "grip_rate",
                "ang_speed")
SHARED_FEATURES = ("rel_x", "rel_y", "rel_z", "relrot_x", "relrot_y", "relrot_z", "tip_distance")
FEATURE_NAMES: tuple[str, ...] = tuple(f"{a}_{n}" for a in ("left", "right") for n in ARM_FEATURES) + \
    SHARED_FEATURES
N_FEATURES = len(FEATURE_NAMES)


def quaternion_to_rotation(q: np.ndarray) -> np.ndarray:
    """Unit quaternions ``[..., 4]`` (w, x, y, z) -> rotation matrices ``[..., 3, 3]``."""
    q = np.asarray(q, float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - z * w)
    r[..., 0, 2] = 2 * (x * z + y * w)
    r[..., 1, 0] = 2 * (x * y + z * w)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - x * w)
    r[..., 2, 0] = 2 * (x * z - y * w)
    r[..., 2, 1] = 2 * (y * z + x * w)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def rotation_vector(r: np.ndarray) -> np.ndarray:
    """Rotation vectors (axis x angle, rad) ``[..., 3]`` of rotations ``[..., 3, 3]``."""
    tr = np.clip((np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    ang = np.arccos(tr)
    v = np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1)
    s = np.sin(ang)
    scale = np.where(s > 1e-6, ang / (2 * np.where(s > 1e-6, s, 1.0)), 0.5)
    return v * scale[..., None]


def orthonormalise(r: np.ndarray) -> np.ndarray:
    """The nearest rotation to each ``[..., 3, 3]`` matrix (recorded matrices are rounded)."""
    u, _, vt = np.linalg.svd(r)
    d = np.sign(np.linalg.det(u @ vt))
    u[..., :, -1] *= d[..., None]
    return u @ vt


def instrument_kinematics(trial: Trial) -> dict[str, np.ndarray]:
    """Per-arm ``pos (N, 2, 3)``, ``rot (N, 2, 3, 3)``, ``vel``, ``angvel (N, 2, 3)``, ``grip (N, 2)``.

    From the recorded patient-side blocks when the trial has them (imported recordings), else from
    the trainer's tool-tip poses (``measured_cp``) and grasp joints, velocities by backward
    differences (0 at the first frame).
    """
    n = trial.n_frames
    dt = 1.0 / float(trial.meta.rate_hz)
    if trial.patient_side is not None:
        b = np.asarray(trial.patient_side, float)
        return {"pos": b[:, :, 0:3], "rot": orthonormalise(b[:, :, 3:12].reshape(n, 2, 3, 3)),
                "vel": b[:, :, 12:15], "angvel": b[:, :, 15:18], "grip": b[:, :, 18]}
    cp = np.asarray(trial.measured_cp, float)
    pos, rot = cp[..., :3], quaternion_to_rotation(cp[..., 3:])
    grip = np.asarray(trial.measured_js, float)[:, [4, 9]]
    if n > 1:  # backward differences: features stay causal
        vel = _backward_diff(pos, dt)
        rd = _backward_diff(rot, dt)
        w = np.einsum("naij,nakj->naik", rd, rot)
        angvel = 0.5 * np.stack([w[..., 2, 1] - w[..., 1, 2], w[..., 0, 2] - w[..., 2, 0],
                                 w[..., 1, 0] - w[..., 0, 1]], axis=-1)
    else:
        vel = angvel = np.zeros_like(pos)
    return {"pos": pos, "rot": rot, "vel": vel, "angvel": angvel, "grip": grip}


def _backward_diff(x: np.ndarray, dt: float) -> np.ndarray:
    """``(x[t] - x[t-1]) / dt``; 0 at the first frame (nothing before it), so the online stream
    (:meth:`iras_drake.recognition.online.CausalRecognizer.step_joints`) computes the same."""
    d = np.diff(x, axis=0) / dt
    return np.concatenate([np.zeros_like(d[:1]), d], axis=0)


def trial_features(trial: Trial) -> np.ndarray:
    """The :data:`FEATURE_NAMES` features ``(N, 39)`` of a trial (not normalised)."""
    k = instrument_kinematics(trial)
    return features_from_kinematics(k, float(trial.meta.rate_hz))


def features_from_kinematics(k: dict[str, np.ndarray], rate_hz: float) -> np.ndarray:
    """Features from :func:`instrument_kinematics` arrays (module docstring)."""
    pos, rot, vel, angvel, grip = k["pos"], k["rot"], k["vel"], k["angvel"], k["grip"]
    cols = []
    for a in range(2):
        r = rot[:, a]
        vt = np.einsum("nji,nj->ni", r, vel[:, a])
        wt = np.einsum("nji,nj->ni", r, angvel[:, a])
        disp = (pos[:, a] - pos[0, a]) @ rot[0, a]  # R0^T (p - p0), row form
        rel0 = rotation_vector(np.einsum("ji,njk->nik", rot[0, a], r))
        g = grip[:, a]
        gr = np.concatenate([[0.0], np.diff(g) * rate_hz])
        cols += [vt, wt, np.linalg.norm(vel[:, a], axis=1)[:, None], disp, rel0, g[:, None], gr[:, None],
                 np.linalg.norm(angvel[:, a], axis=1)[:, None]]
    rl = rot[:, 0]
    rel = np.einsum("nji,nj->ni", rl, pos[:, 1] - pos[:, 0])
    relrot = rotation_vector(np.einsum("nji,njk->nik", rl, rot[:, 1]))
    cols += [rel, relrot, np.linalg.norm(pos[:, 1] - pos[:, 0], axis=1)[:, None]]
    return np.concatenate(cols, axis=1)


def normalise_trial(x: np.ndarray) -> np.ndarray:
    """Offline per-trial z-score of features ``(N, d)`` (a constant feature becomes 0)."""
    mu = x.mean(axis=0)
    sd = x.std(axis=0)
    return (x - mu) / np.where(sd > 1e-12, sd, 1.0)


class RunningNormaliser:
    """Causal per-trial normalisation: z-score by the mean and variance of the frames seen so far.

    Starts from ``prior_frames`` pseudo-frames of mean 0 and variance ``prior_var`` (the feature
    units' scale, e.g. the training set's per-trial variance), so the first frames are defined.
    ``step(x (d,)) -> z (d,)``; :meth:`transform` runs it over a whole sequence (the same numbers).
    """

    def __init__(self, dim: int, prior_mean: np.ndarray | None = None, prior_var: np.ndarray | None = None,
                 prior_frames: float = 30.0):
        self.dim = int(dim)
        self.prior_mean = np.zeros(dim) if prior_mean is None else np.asarray(prior_mean, float)
        self.prior_var = np.ones(dim) if prior_var is None else np.asarray(prior_var, float)
        self.prior_frames = float(prior_frames)
        self.reset()

    def reset(self) -> None:
        """Start a new trial."""
        self.n = self.prior_frames
        self.mean = self.prior_mean.copy()
        self.m2 = self.prior_var * self.prior_frames

    def step(self, x: np.ndarray) -> np.ndarray:
        """Update with one frame and return it normalised (Welford's update, then z-score)."""
        self.n += 1.0
        d = x - self.mean
        self.mean = self.mean + d / self.n
        self.m2 = self.m2 + d * (x - self.mean)
        sd = np.sqrt(np.maximum(self.m2 / self.n, 1e-12))
        return (x - self.mean) / sd

    def transform(self, x: np.ndarray) -> np.ndarray:
        """Causal normalisation of a whole sequence ``(N, d)`` (vectorised; equals stepping)."""
        x = np.asarray(x, float)
        k = self.prior_frames + np.arange(1, len(x) + 1)[:, None]
        s1 = np.cumsum(x, axis=0) + self.prior_frames * self.prior_mean
        mean = s1 / k
        # sum of squared deviations with the prior as pseudo-frames at prior_mean, var prior_var
        s2 = np.cumsum(x * x, axis=0) + self.prior_frames * (self.prior_var + self.prior_mean ** 2)
        var = np.maximum(s2 / k - mean ** 2, 1e-12)
        return (x - mean) / np.sqrt(var)


def context_stack(z: np.ndarray, offsets: tuple[int, ...]) -> np.ndarray:
    """Frame features at the given frame offsets stacked side by side ``(N, d x len(offsets))``;
    offsets outside the trial repeat the edge frame (a negative offset looks into the past)."""
    n = len(z)
    idx = np.arange(n)
    return np.concatenate([z[np.clip(idx + o, 0, n - 1)] for o in offsets], axis=1)


def window_means(z: np.ndarray, spans: tuple[tuple[int, int], ...]) -> np.ndarray:
    """Means of the features over frame spans ``[t + a, t + b]`` for each ``(a, b)`` (clipped to the
    trial), side by side ``(N, d x len(spans))``: smooth context at several scales."""
    n, d = z.shape
    c = np.vstack([np.zeros((1, d)), np.cumsum(z, axis=0)])
    out = []
    idx = np.arange(n)
    for a, b in spans:
        lo = np.clip(idx + a, 0, n - 1)
        hi = np.clip(idx + b, 0, n - 1)
        out.append((c[hi + 1] - c[lo]) / (hi - lo + 1)[:, None])
    return np.concatenate(out, axis=1)
