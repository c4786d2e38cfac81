"""JIGSAWS import and export (the JHU-ISI Gesture and Skill Assessment Working Set layout).

A JIGSAWS task folder holds::

    <Task>/kinematics/AllGestures/<Task>_<S><NNN>.txt   76 numbers a line, 30 Hz
    <Task>/transcriptions/<Task>_<S><NNN>.txt           "start end G<k>" (frames, 1-based, inclusive)
    <Task>/meta_file_<Task>.txt                         name, skill (E/I/N), GRS total, 6 GRS items

Kinematics columns (1-based): 1-19 master left, 20-38 master right, 39-57 slave (PSM) left,
58-76 slave right; per manipulator: tool-tip xyz (3, m), rotation matrix R (9, row by row),
translational velocity (3, m/s), rotational velocity (3, rad/s), gripper angle (1, rad).

Mapping into a :class:`~iras_drake.data.trial.Trial` (import):

* the PSM tool-tip positions, recentred (``recentre=True``, the default for real JIGSAWS data):
  each arm's mean position moves to :data:`ANCHORS` in the trainer's workspace, because the
  da Vinci's PSM frames have no relation to the trainer's trocars; ``recentre=False`` keeps the
  coordinates (for files this module wrote);
* joints by the trocar inverse kinematics (:func:`iras_drake.trainer.kinematics.joints_from_tip_world`),
  roll q3 as the angle of the tool's x axis about the shaft (unwrapped, kept within +-pi), grasp q5
  = the gripper angle clipped to the 0-60 deg handle range; velocities by finite differences;
  ``measured_cp`` by forward kinematics (so it is consistent with ``measured_js``); the original
  PSM and MTM columns are kept in ``extra_arrays["jigsaws_psm"]`` / ``["jigsaws_mtm"]`` ``(N, 2, 19)``;
* gestures -> primitive labels (both arms carry the gesture), ``meta.primitive_names`` = G1..G15;
  unlabelled frames are -1; no forces (zeros), no footswitch, tool ``grasping_forceps``;
* meta: subject = the letter of the file name, trial number = its digits, skill level from the
  meta file (E expert, I intermediate, N novice), GRS in ``meta.extra["grs_total"]``/``["grs"]``.

Export writes the same layout from trials: the trainer's handle is both master and slave, so the
master columns repeat the slave columns; trials are resampled to 30 Hz when sampled otherwise.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from iras_drake.conventions import ARMS, JOINT_LOWER, JOINT_UPPER, N_ARM_JOINTS
from iras_drake.data.format import TrialFormatError, cp_from_js, validate_trial
from iras_drake.data.trial import Trial, TrialMeta
from iras_drake.trainer.kinematics import R_WORLD_TROCAR, joints_from_tip_world, rotation, tip_pose_world

N_COLUMNS = 76
RATE_HZ = 30.0
GESTURES: tuple[str, ...] = tuple(f"G{k}" for k in range(1, 16))
SKILL_CODES = {"E": "expert", "I": "intermediate", "N": "novice"}
#: Where a recentred arm's mean tool-tip position lands in the trainer's world frame, m.
ANCHORS = {"left": (-0.015, 0.0, -0.16), "right": (0.015, 0.0, -0.16)}
_MTM = {"left": 0, "right": 19}
_PSM = {"left": 38, "right": 57}


# --- reading ---------------------------------------------------------------------------------


def read_kinematics(path: str | Path) -> np.ndarray:
    """A JIGSAWS kinematics file as ``(N, 76)``; a wrong column count names the file and line."""
    path = Path(path)
    rows = []
    with path.open() as f:
        for ln, line in enumerate(f, start=1):
            parts = line.split()
            if not parts:
                continue
            if len(parts) != N_COLUMNS:
                raise TrialFormatError(f"{path}: line {ln}: {len(parts)} columns, expected {N_COLUMNS}")
            try:
                rows.append([float(x) for x in parts])
            except ValueError:
                bad = next(x for x in parts if not _is_number(x))
                raise TrialFormatError(f"{path}: line {ln}: {bad!r} is not a number") from None
    if not rows:
        raise TrialFormatError(f"{path}: no kinematics rows")
    a = np.asarray(rows)
    bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
    if len(bad):
        raise TrialFormatError(f"{path}: line {bad[0] + 1}: a value is NaN or infinite")
    return a


def _is_number(x: str) -> bool:
    try:
        float(x)
        return True
    except ValueError:
        return False


def read_transcription(path: str | Path) -> list[tuple[int, int, str]]:
    """Gesture segments ``(start, end, gesture)``, frames 1-based and inclusive as in the file."""
    path = Path(path)
    out = []
    for ln, line in enumerate(path.read_text().splitlines(), start=1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 3:
            raise TrialFormatError(f"{path}: line {ln}: {len(parts)} fields, expected 3 (start end gesture)")
        try:
            s, e = int(parts[0]), int(parts[1])
        except ValueError:
            raise TrialFormatError(f"{path}: line {ln}: start/end {parts[:2]} are not frame "
                                   "numbers") from None
        if s < 1 or e < s:
            raise TrialFormatError(f"{path}: line {ln}: segment {s}..{e} is empty or before frame 1")
        out.append((s, e, parts[2]))
    return out


def read_meta_file(path: str | Path) -> dict[str, dict]:
    """``name -> {"skill_level", "skill_code", "grs_total", "grs"}`` from a JIGSAWS meta file."""
    path = Path(path)
    out = {}
    for ln, line in enumerate(path.read_text().splitlines(), start=1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) < 3:
            raise TrialFormatError(f"{path}: line {ln}: {len(parts)} fields, expected name, skill, GRS...")
        code = parts[1].upper()
        if code not in SKILL_CODES:
            raise TrialFormatError(f"{path}: line {ln}: skill {parts[1]!r} is not one of E, I, N")

        def num(x):
            return None if x.upper() == "NA" else float(x)

        try:
            scores = [num(x) for x in parts[2:]]
        except ValueError:
            raise TrialFormatError(f"{path}: line {ln}: GRS scores {parts[2:]} are not numbers") from None
        out[parts[0]] = {"skill_code": code, "skill_level": SKILL_CODES[code], "grs_total": scores[0],
                         "grs": scores[1:]}
    return out


def _roll_about_shaft(q4: np.ndarray, r_world: np.ndarray) -> np.ndarray:
    """Roll q3 that turns the instrument's x axis (q3 = 0) onto the tool's x axis about the shaft."""
    q0 = q4.copy()
    q0[..., 2] = 0.0
    r0 = rotation(q0)  # trocar frame, roll 0
    x_t = np.einsum("ij,...j->...i", R_WORLD_TROCAR.T, r_world[..., :, 0])
    local = np.einsum("...ji,...j->...i", r0, x_t)
    roll = np.unwrap(np.arctan2(local[..., 1], local[..., 0]))
    roll -= 2 * np.pi * np.round(np.mean(roll) / (2 * np.pi))
    return np.clip(roll, -np.pi, np.pi)


def kinematics_to_trial(kin: np.ndarray, meta: TrialMeta, segments: list[tuple[int, int, str]] | None = None,
                        recentre: bool = True) -> Trial:
    """Map a ``(N, 76)`` JIGSAWS kinematics array (and gesture segments) into a Trial (module doc)."""
    kin = np.asarray(kin, float)
    if kin.ndim != 2 or kin.shape[1] != N_COLUMNS:
        raise TrialFormatError(f"kinematics: shape {kin.shape}, expected (N, {N_COLUMNS})")
    n = len(kin)
    rate = meta.rate_hz or RATE_HZ
    t = np.arange(n) / rate
    q = np.zeros((n, 10))
    psm = np.stack([kin[:, _PSM[a]: _PSM[a] + 19] for a in ARMS], axis=1)
    mtm = np.stack([kin[:, _MTM[a]: _MTM[a] + 19] for a in ARMS], axis=1)
    for i, arm in enumerate(ARMS):
        p = psm[:, i, 0:3]
        if recentre:
            p = p - p.mean(axis=0) + np.asarray(ANCHORS[arm])
        r = psm[:, i, 3:12].reshape(n, 3, 3)
        q5 = joints_from_tip_world(p, arm, 0.0, np.clip(psm[:, i, 18], 0.0, np.pi / 3))
        q5[:, 2] = _roll_about_shaft(q5, r)
        q[:, i * N_ARM_JOINTS:(i + 1) * N_ARM_JOINTS] = q5
    q = np.clip(q, JOINT_LOWER, JOINT_UPPER)
    prim = None
    names = list(GESTURES)
    if segments is not None:
        prim = np.full((n, 2), -1, np.int64)
        for s, e, g in segments:
            if g not in names:  # a label outside G1..G15 (e.g. from another exporter) is appended
                names.append(g)
            prim[s - 1: min(e, n), :] = names.index(g)
    meta.rate_hz = rate
    meta.primitive_names = tuple(names)
    trial = Trial(time=t, measured_js=q, measured_jv=np.gradient(q, t, axis=0) if n > 1 else np.zeros_like(q),
                  measured_cp=cp_from_js(q), measured_cf=np.zeros((n, 2, 6)), footswitch=np.zeros(n, bool),
                  tool_id=np.zeros((n, 2), np.int64), meta=meta, primitive=prim,
                  extra_arrays={"jigsaws_psm": psm, "jigsaws_mtm": mtm})
    validate_trial(trial, meta.extra.get("source", "jigsaws"))
    return trial


#: ``<Task>_<Subject><NNN>``: the trial number is the last three digits, the subject the rest.
_NAME = re.compile(r"^(?P<task>.+)_(?P<subject>[A-Za-z0-9]+?)(?P<trial>\d{3})$")


def import_jigsaws(task_dir: str | Path, recentre: bool = True) -> list[Trial]:
    """Every trial of one JIGSAWS task folder (kinematics, transcriptions when present, meta file)."""
    task_dir = Path(task_dir)
    kin_dir = task_dir / "kinematics" / "AllGestures"
    if not kin_dir.is_dir():
        raise FileNotFoundError(f"{kin_dir}: no JIGSAWS kinematics folder")
    metas: dict[str, dict] = {}
    for mf in sorted(task_dir.glob("meta_file_*.txt")):
        metas.update(read_meta_file(mf))
    trials = []
    for kf in sorted(kin_dir.glob("*.txt")):
        m = _NAME.match(kf.stem)
        if not m:
            raise TrialFormatError(f"{kf}: file name is not <Task>_<Subject><Trial>.txt")
        info = metas.get(kf.stem, {})
        tf = task_dir / "transcriptions" / kf.name
        meta = TrialMeta(
            subject=m["subject"], skill_level=info.get("skill_level", "unknown"),
            task=f"jigsaws_{m['task'].lower()}", trial_number=int(m["trial"]), rate_hz=RATE_HZ,
            extra={"source": str(kf), "jigsaws_name": kf.stem, "grs_total": info.get("grs_total"),
                   "grs": info.get("grs"), "recentred": recentre})
        segs = read_transcription(tf) if tf.is_file() else None
        trials.append(kinematics_to_trial(read_kinematics(kf), meta, segs, recentre))
    return trials


# --- writing ---------------------------------------------------------------------------------


def _resample(trial: Trial, rate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Joints and labels at ``rate`` Hz (joints linear, labels nearest)."""
    t = trial.time
    if abs(trial.meta.rate_hz - rate) < 1e-9:
        return t, trial.measured_js, trial.primitive
    tn = np.arange(t[0], t[-1] + 1e-12, 1.0 / rate)
    q = np.stack([np.interp(tn, t, trial.measured_js[:, j]) for j in range(10)], axis=1)
    prim = None
    if trial.primitive is not None:
        idx = np.clip(np.searchsorted(t, tn), 0, len(t) - 1)
        prim = trial.primitive[idx]
    return tn, q, prim


def trial_to_kinematics(trial: Trial, rate: float = RATE_HZ) -> tuple[np.ndarray, np.ndarray | None]:
    """A trial as a ``(N, 76)`` JIGSAWS kinematics array (and its labels at that rate)."""
    validate_trial(trial)
    tn, q, prim = _resample(trial, rate)
    n = len(tn)
    poses = tip_pose_world(q)
    out = np.zeros((n, N_COLUMNS))
    for i, arm in enumerate(ARMS):
        p = poses[:, i, :3, 3]
        r = poses[:, i, :3, :3]
        v = np.gradient(p, tn, axis=0) if n > 1 else np.zeros_like(p)
        rd = np.gradient(r, tn, axis=0) if n > 1 else np.zeros_like(r)
        w = np.einsum("nij,nkj->nik", rd, r)  # R' R^T = [w]x
        omega = np.stack([w[:, 2, 1], w[:, 0, 2], w[:, 1, 0]], axis=1)
        grip = q[:, i * N_ARM_JOINTS + 4: i * N_ARM_JOINTS + 5]
        block = np.concatenate([p, r.reshape(n, 9), v, omega, grip], axis=1)
        out[:, _PSM[arm]: _PSM[arm] + 19] = block
        out[:, _MTM[arm]: _MTM[arm] + 19] = block
    return out, prim


def export_jigsaws(trials: list[Trial], out_dir: str | Path, task_name: str | None = None) -> Path:
    """Write trials in the JIGSAWS layout under ``out_dir/<Task>``; returns the task folder.

    File names are ``<Task>_<Subject><NNN>.txt`` (subject made alphanumeric); the right arm's
    primitive labels become the gesture transcription (runs of one label, names from
    ``meta.primitive_names``); the meta file lists the skill code and any GRS in ``meta.extra``
    (``NA`` when unknown).
    """
    if not trials:
        raise ValueError("trials: nothing to export")
    task = task_name or "".join(w.capitalize() for w in re.split(r"[_\W]+", trials[0].meta.task) if w)
    root = Path(out_dir) / task
    (root / "kinematics" / "AllGestures").mkdir(parents=True, exist_ok=True)
    (root / "transcriptions").mkdir(parents=True, exist_ok=True)
    meta_lines = []
    for tr in trials:
        subj = re.sub(r"[^A-Za-z0-9]", "", tr.meta.subject) or "X"
        name = f"{task}_{subj}{int(tr.meta.trial_number):03d}"
        kin, prim = trial_to_kinematics(tr)
        np.savetxt(root / "kinematics" / "AllGestures" / f"{name}.txt", kin, fmt="%.9e", delimiter="     ")
        if prim is not None:
            lab = prim[:, 1]
            lines, s = [], 0
            for k in range(1, len(lab) + 1):
                if k == len(lab) or lab[k] != lab[s]:
                    if lab[s] >= 0:
                        names = tr.meta.primitive_names
                        g = names[lab[s]] if lab[s] < len(names) else f"P{lab[s]}"
                        lines.append(f"{s + 1} {k} {g}")
                    s = k
            (root / "transcriptions" / f"{name}.txt").write_text("\n".join(lines) + "\n")
        level = tr.meta.skill_level.lower()
        code = {"expert": "E", "intermediate": "I", "novice": "N"}.get(level, "N")
        grs = tr.meta.extra.get("grs") or [None] * 6
        total = tr.meta.extra.get("grs_total")
        fmt = lambda x: "NA" if x is None else f"{float(x):g}"  # noqa: E731
        meta_lines.append("\t".join([name, code, fmt(total), *(fmt(x) for x in grs)]))
    (root / f"meta_file_{task}.txt").write_text("\n".join(meta_lines) + "\n")
    return root
