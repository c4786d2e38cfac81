"""Observation features of the recognition models (thesis 5.2.1): spatial (eq 5.4) and PSD (eq 5.5).

Per arm and frame the spatial "position" part ``p`` holds (all world frame):

* the tool-tip position relative to an organ point, m (3),
* the instrument's shaft axis ``z^`` and tip ``x^`` axis (orientation, unit vectors, 6),
* the handle (grasp) opening angle, rad (1),

and ``v``, ``a`` are its causal first and second backward differences at the data rate (per s,
per s^2). Before normalisation the features carry mixed units; :class:`Normaliser` removes them
(zero mean, unit variance per feature, learned on the training data).

The frequency features take, for every frame, the last 16 samples of each ``p`` feature, apply a
Hamming window and a 16-point FFT, and fold the spectrum into 9 bins (eq 5.5).

Everything here is causal (frame ``t`` uses frames ``<= t`` only), so the online estimator
computes exactly the same numbers one frame at a time.
"""

from __future__ import annotations

import numpy as np

from iras_drake.conventions import N_JOINTS
from iras_drake.jit import kernel
from iras_drake.trainer.kinematics import TROCARS_WORLD, quaternion_axes

#: Names of the ``p`` features of one arm, in order.
POSITION_FEATURES: tuple[str, ...] = (
    "rel_x", "rel_y", "rel_z", "shaft_x", "shaft_y", "shaft_z", "tipx_x", "tipx_y", "tipx_z", "grasp",
)
N_P = len(POSITION_FEATURES)
#: FFT length and number of PSD bins per feature (eq 5.5).
FFT_LEN = 16
N_PSD_BINS = FFT_LEN // 2 + 1


def spatial_feature_names() -> tuple[str, ...]:
    """Names of the 30 spatial features of one arm (p, v, a of eq 5.4)."""
    return (POSITION_FEATURES + tuple(f"d_{n}" for n in POSITION_FEATURES)
            + tuple(f"dd_{n}" for n in POSITION_FEATURES))


#: Rotation columns x^ and z^ of unit quaternions (w, x, y, z): the one helper of the package.
quat_to_axes = quaternion_axes


def position_features(tip: np.ndarray, x_axis: np.ndarray, z_axis: np.ndarray, grasp: np.ndarray,
                      organ_point: np.ndarray) -> np.ndarray:
    """The ``p`` part of eq 5.4 for one arm: ``[..., 10]`` from tip (m), axes and grasp (rad)."""
    tip = np.asarray(tip, dtype=float)
    rel = tip - np.asarray(organ_point, dtype=float)
    return np.concatenate([rel, z_axis, x_axis, np.asarray(grasp, float)[..., None]], axis=-1)


def position_features_from_pose(measured_cp: np.ndarray, grasp: np.ndarray,
                                organ_point: np.ndarray) -> np.ndarray:
    """``p`` for both arms from tool-tip poses ``(N, 2, 7)`` and grasp angles ``(N, 2)``: ``(N, 2, 10)``."""
    cp = np.asarray(measured_cp, dtype=float)
    if cp.ndim != 3 or cp.shape[1:] != (2, 7):
        raise ValueError(f"measured_cp has shape {cp.shape}; expected (N, 2, 7)")
    xa, za = quat_to_axes(cp[..., 3:])
    return position_features(cp[..., :3], xa, za, grasp, organ_point)


def position_features_from_joints(q10: np.ndarray, organ_point: np.ndarray) -> np.ndarray:
    """``p`` for both arms from joint positions ``(N, 10)`` (eq 3.1 kinematics): ``(N, 2, 10)``."""
    from iras_drake.trainer.kinematics import tip_pose_world

    q10 = np.atleast_2d(np.asarray(q10, dtype=float))
    t = tip_pose_world(q10)  # (N, 2, 4, 4)
    grasp = q10[:, [4, 9]]
    return position_features(t[..., :3, 3], t[..., :3, 0], t[..., :3, 2], grasp, organ_point)


#: Joint indices (project order) of the three angles each arm's orientation needs.
_ANGLES = np.array([0, 1, 2, 5, 6, 7])


def position_features_one(q10: np.ndarray, organ_point: np.ndarray, out: np.ndarray | None = None
                          ) -> np.ndarray:
    """:func:`position_features_from_joints` of one frame ``q10`` (10,): ``(2, 10)``, into ``out``
    if given. The online estimator's per-frame form: numpy's sines and cosines of the six angles
    (the batch form's own), then eq 3.1 and the world frame of every trocar in one compiled call
    with the batch form's operations in its order (equal to it, ``tests/test_recognition_core.py``)."""
    q = np.asarray(q10, dtype=float).reshape(N_JOINTS)
    a = q[_ANGLES]
    out = np.empty((2, N_P)) if out is None else out
    _position_features_kernel(q, np.sin(a), np.cos(a), TROCARS_WORLD, np.asarray(organ_point, float), out)
    return out


@kernel
def _position_features_kernel(q, s, c, trocars, organ, out) -> None:
    """Per arm: tip ``E`` and orientation ``R`` of eq 3.1 (as :func:`~iras_drake.trainer.kinematics.
    rotation` and ``tip_position`` compute them), in the world frame ``R_WT = diag(1, -1, -1)``
    (its products with 1, -1 and 0 are exact), relative to ``organ``; then ``z^``, ``x^``, grasp."""
    for arm in range(2):
        j = 5 * arm
        s1, s2, s3 = s[3 * arm], s[3 * arm + 1], s[3 * arm + 2]
        c1, c2, c3 = c[3 * arm], c[3 * arm + 1], c[3 * arm + 2]
        q4 = q[j + 3]
        e0 = q4 * c1 * s2
        e1 = -q4 * s1
        e2 = q4 * c1 * c2
        out[arm, 0] = (e0 + trocars[arm, 0]) - organ[0]
        out[arm, 1] = (-e1 + trocars[arm, 1]) - organ[1]
        out[arm, 2] = (-e2 + trocars[arm, 2]) - organ[2]
        out[arm, 3] = c1 * s2
        out[arm, 4] = s1  # -R_TE[1, 2] = -(-s1)
        out[arm, 5] = -(c1 * c2)
        out[arm, 6] = s1 * s2 * s3 + c2 * c3
        out[arm, 7] = -(c1 * s3)
        out[arm, 8] = -(s1 * c2 * s3 - s2 * c3)
        out[arm, 9] = q[j + 4]


def spatial_features(p: np.ndarray, rate_hz: float) -> np.ndarray:
    """Eq 5.4: O = {p v a} from ``p`` ``(N, ..., F)``: ``(N, ..., 3F)``.

    ``v`` and ``a`` are causal backward differences times the rate (1/s, 1/s^2); the first frame
    has v = 0 and the first two frames a = 0 (the online estimator does the same).
    """
    p = np.asarray(p, dtype=float)
    v = np.zeros_like(p)
    a = np.zeros_like(p)
    if len(p) > 1:
        v[1:] = (p[1:] - p[:-1]) * rate_hz
        a[1:] = (v[1:] - v[:-1]) * rate_hz
        a[1] = 0.0
    return np.concatenate([p, v, a], axis=-1)


def hamming(k: int = FFT_LEN) -> np.ndarray:
    """Symmetric Hamming window of width ``k``."""
    return np.hamming(k)


def psd_bins(frames: np.ndarray, k: int = FFT_LEN) -> np.ndarray:
    """Eq 5.5: PSD of the last axis (``k`` samples) folded into ``k/2 + 1`` bins.

    ``Z = FFT(H * x)``; ``P_0 = |z_0| / H_ss``, ``P_i = (|z_i| + |z_{k-i}|) / H_ss`` for
    ``i = 1..k/2-1``, ``P_{k/2} = |z_{k/2}| / H_ss`` with ``H_ss = k * sum(H^2)`` (the thesis'
    normalisation, magnitudes not squared, as printed).
    """
    frames = np.asarray(frames, dtype=float)
    if frames.shape[-1] != k:
        raise ValueError(f"PSD frame length is {frames.shape[-1]}; expected {k}")
    h = hamming(k)
    hss = k * float(np.sum(h * h))
    mag = np.abs(np.fft.fft(frames * h, axis=-1))
    out = np.empty(frames.shape[:-1] + (k // 2 + 1,))
    out[..., 0] = mag[..., 0]
    out[..., 1:k // 2] = mag[..., 1:k // 2] + mag[..., k - 1:k // 2:-1]
    out[..., k // 2] = mag[..., k // 2]
    return out / hss


def sliding_psd(x: np.ndarray, k: int = FFT_LEN) -> np.ndarray:
    """PSD features of every frame from the last ``k`` samples of each column: ``(N, F) -> (N, 9F)``.

    Frames before the ``k``-th repeat the first sample (edge padding), so the output has one row
    per input frame; the online estimator pads its history the same way.
    """
    x = np.asarray(x, dtype=float)
    n, f = x.shape
    padded = np.concatenate([np.repeat(x[:1], k - 1, axis=0), x], axis=0)
    win = np.lib.stride_tricks.sliding_window_view(padded, k, axis=0)  # (N, F, k)
    return psd_bins(win, k).reshape(n, f * (k // 2 + 1))


class Normaliser:
    """Per-feature standardisation (removes the units' weights, 5.2.1); refuses zero variance."""

    def __init__(self, mean: np.ndarray, std: np.ndarray):
        self.mean = np.asarray(mean, dtype=float)
        self.std = np.asarray(std, dtype=float)

    @classmethod
    def fit(cls, x: np.ndarray, names: tuple[str, ...] | None = None, what: str = "features",
            min_std: float = 1e-9) -> Normaliser:
        """Learn mean and std of the columns of ``x`` ``(N, F)``; a zero-variance column is an error."""
        x = np.asarray(x, dtype=float)
        if x.ndim != 2 or len(x) < 2:
            raise ValueError(f"{what}: need at least 2 frames of shape (N, F); got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"{what}: training data contain NaN or inf")
        mean, std = x.mean(axis=0), x.std(axis=0)
        bad = np.flatnonzero(std < min_std * np.maximum(1.0, np.abs(mean)))
        if bad.size:
            j = int(bad[0])
            label = names[j] if names is not None and j < len(names) else f"column {j}"
            raise ValueError(f"{what}: feature {label!r} has zero variance (std = {std[j]:.3g}); "
                             "it cannot be normalised -- remove it or vary the data")
        return cls(mean, std)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape[-1] != self.mean.shape[0]:
            raise ValueError(f"feature dimension {x.shape[-1]} does not match the model's "
                             f"{self.mean.shape[0]}")
        return (x - self.mean) / self.std
