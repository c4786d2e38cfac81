"""Writing recordings in the JIGSAWS text layout (the public da Vinci set), for synthetic cohorts.

One task folder::

    <root>/<Task>/kinematics/AllGestures/<Task>_<S><NNN>.txt   76 numbers a line, 30 Hz
    <root>/<Task>/transcriptions/<Task>_<S><NNN>.txt           "start end G<k>" (1-based, inclusive)
    <root>/<Task>/meta_file_<Task>.txt                         name, skill E/I/N, GRS total, 6 items

Columns (1-based): 1-19 master left, 20-38 master right, 39-57 patient-side left, 58-76
patient-side right; per block tip position (3, m), rotation matrix (9, row by row), linear
velocity (3, m/s), angular velocity (3, rad/s), gripper angle (1, rad) -- see
:data:`BLOCK_COLUMNS`. :func:`kinematics_columns` assembles one frame table from the four blocks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: The 19 columns of one manipulator block, in file order.
BLOCK_COLUMNS: tuple[str, ...] = (
    "pos_x", "pos_y", "pos_z",
    "rot_11", "rot_12", "rot_13", "rot_21", "rot_22", "rot_23", "rot_31", "rot_32", "rot_33",
    "vel_x", "vel_y", "vel_z", "angvel_x", "angvel_y", "angvel_z", "gripper_angle",
)
#: Block name -> first column (0-based) in a kinematics line.
BLOCK_START = {"master_left": 0, "master_right": 19, "patient_left": 38, "patient_right": 57}
N_COLUMNS = 76
RATE_HZ = 30.0


@dataclass
class LayoutTrial:
    """One trial to write. ``kinematics (N, 76)``; ``None`` or 0 rows writes an empty file.
    ``segments``: ``(start, end, gesture)`` 1-based inclusive, ``None`` writes no transcription.
    ``skill_code``: ``E``/``I``/``N``, ``None`` leaves the trial out of the meta file.
    ``grs``: GRS total then the 6 items (``None`` entries are written ``NA``)."""

    name: str
    kinematics: np.ndarray | None
    segments: list[tuple[int, int, str]] | None
    skill_code: str | None
    grs: list[float | None] = field(default_factory=lambda: [None] * 7)


def kinematics_columns(blocks: dict[str, dict[str, np.ndarray]]) -> np.ndarray:
    """One ``(N, 76)`` table from ``{block: {"pos" (N,3), "rot" (N,3,3), "vel" (N,3), "angvel" (N,3),
    "grip" (N,)}}`` for the four blocks of :data:`BLOCK_START`."""
    n = len(next(iter(blocks.values()))["pos"])
    out = np.zeros((n, N_COLUMNS))
    for name, start in BLOCK_START.items():
        b = blocks[name]
        out[:, start: start + 19] = np.concatenate(
            [b["pos"], b["rot"].reshape(n, 9), b["vel"], b["angvel"], b["grip"][:, None]], axis=1)
    return out


def angular_velocity(rot: np.ndarray, rate_hz: float) -> np.ndarray:
    """World-frame angular velocity ``(N, 3)`` rad/s of rotations ``(N, 3, 3)``: vee(R' R^T)."""
    if len(rot) < 2:
        return np.zeros((len(rot), 3))
    rd = np.gradient(rot, 1.0 / rate_hz, axis=0)
    w = np.einsum("nij,nkj->nik", rd, rot)
    w = 0.5 * (w - np.swapaxes(w, 1, 2))
    return np.stack([w[:, 2, 1], w[:, 0, 2], w[:, 1, 0]], axis=1)


def write_jigsaws_layout(root: str | Path, task: str, trials: list[LayoutTrial],
                         fmt: str = "%.6f") -> Path:
    """Write ``trials`` as the task folder ``root/<task>``; returns it. Numbers as ``fmt`` (the
    release writes 6 decimals), columns separated by spaces like the release."""
    base = Path(root) / task
    kin_dir = base / "kinematics" / "AllGestures"
    tr_dir = base / "transcriptions"
    kin_dir.mkdir(parents=True, exist_ok=True)
    tr_dir.mkdir(parents=True, exist_ok=True)
    meta_lines = []
    for t in trials:
        kf = kin_dir / f"{t.name}.txt"
        if t.kinematics is None or len(t.kinematics) == 0:
            kf.write_text("")
        else:
            k = np.asarray(t.kinematics, float)
            if k.ndim != 2 or k.shape[1] != N_COLUMNS:
                raise ValueError(f"{t.name}: kinematics shape {k.shape}, expected (N, {N_COLUMNS})")
            np.savetxt(kf, k, fmt=fmt, delimiter="     ")
        if t.segments is not None:
            (tr_dir / f"{t.name}.txt").write_text("".join(f"{s} {e} {g} \n" for s, e, g in t.segments))
        if t.skill_code is not None:
            vals = ["NA" if v is None else f"{float(v):g}" for v in t.grs]
            meta_lines.append("\t".join([t.name, t.skill_code, *vals]))
    (base / f"meta_file_{task}.txt").write_text("\n".join(meta_lines) + "\n")
    return base
