"""JIGSAWS import and export (the JHU-ISI Gesture and Skill Assessment Working Set layout).

A JIGSAWS task folder holds::

    <Task>/kinematics/AllGestures/<Task>_<S><NNN>.txt   76 numbers a line, 30 Hz
    <Task>/transcriptions/<Task>_<S><NNN>.txt           "start end G<k>" (frames, 1-based, inclusive)
    <Task>/meta_file_<Task>.txt                         name, skill (E/I/N), GRS total, 6 GRS items

Kinematics columns (1-based): 1-19 master left, 20-38 master right, 39-57 slave (PSM) left,
58-76 slave right; per manipulator: tool-tip xyz (3, m), rotation matrix R (9, row by row),
translational velocity (3, m/s), rotational velocity (3, rad/s), gripper angle (1, rad).

Mapping into a :class:`~iras_drake.data.trial.Trial` (import) stores what was recorded:

* ``patient_side`` / ``master_side`` ``(N, 2, 19)``: the four source blocks unchanged, their column
  names in ``meta.extra["source_columns"]`` (trial format version 2);
* joints (``measured_js``, the trainer's convention, eq 3.1): pitch q1 and yaw q2 from the recorded
  shaft direction (the z column of the patient-side rotation), roll q3 as the angle of the tool's
  x axis about the shaft from the same rotation -- unwrapped, never clipped --, translation q4 as
  the distance of the tip from the arm's trocar, grasp q5 = the recorded gripper angle in its own
  range (negative values kept). Nothing is limited to the trainer's travel here:
  :func:`limit_to_travel` does that where a recording drives the robot, and counts the frames.
  Velocities by finite differences;
* ``measured_cp``: the recorded tip positions -- recentred (``recentre=True``, the default for
  real data: each arm's mean moves to :data:`ANCHORS`, since the da Vinci's frames have no
  relation to the trainer's trocars; ``recentre=False`` keeps them, for files this module wrote)
  -- with the recorded rotation as a quaternion;
* gestures -> ``primitive_frame`` (one label per frame, both hands at once), ``meta.primitive_names``
  = G1..G15; unlabelled frames are -1; no forces (zeros), no footswitch, tool ``grasping_forceps``;
* meta: subject = the letter of the file name, trial number = its digits, skill level from the
  meta file (E expert, I intermediate, N novice; ``unknown`` when the trial is missing from it,
  and reported), GRS in ``meta.extra["grs_total"]``/``["grs"]``.

:func:`import_jigsaws_report` reads a task folder and reports instead of aborting: a file that
cannot be read is skipped and named with the reason, and the report lists the trials without
skill level or labels; ``strict=True`` raises on the first problem instead.

Export writes the same layout from trials: an imported trial writes its recorded blocks back; for
a trainer recording the handle is both master and slave, so the master columns repeat the slave
columns; trials are resampled to 30 Hz when sampled otherwise.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iras_drake.conventions import ARMS, JOINT_LOWER, JOINT_UPPER, N_ARM_JOINTS
from iras_drake.data.cohorts.layout import BLOCK_COLUMNS as SOURCE_COLUMNS
from iras_drake.data.format import TrialFormatError, validate_trial
from iras_drake.data.synthetic import rotation_to_quaternion
from iras_drake.data.trial import Trial, TrialMeta
from iras_drake.errors import DatasetError
from iras_drake.trainer.kinematics import R_WORLD_TROCAR, rotation, tip_pose_world, trocar_position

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
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numpy warns on an empty file; handled below
            a = np.loadtxt(path, ndmin=2, dtype=float)
        if a.shape[1] != N_COLUMNS and a.size:
            raise ValueError
    except ValueError:
        a = _read_kinematics_slow(path)
    if not a.size:
        raise TrialFormatError(f"{path}: no kinematics rows")
    bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
    if len(bad):
        raise TrialFormatError(f"{path}: line {bad[0] + 1}: a value is NaN or infinite")
    return a


def _text(path: Path) -> str:
    """A text file's content; bytes that are not UTF-8 are a :class:`TrialFormatError` naming it."""
    raw = path.read_bytes()
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TrialFormatError(f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})",
                               file=path) from None


def _read_kinematics_slow(path: Path) -> np.ndarray:
    """Line by line, to name the first bad line."""
    rows = []
    for ln, line in enumerate(_text(path).splitlines(), start=1):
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
    return np.asarray(rows, float).reshape(-1, N_COLUMNS)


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
    for ln, line in enumerate(_text(path).splitlines(), start=1):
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
    for ln, line in enumerate(_text(path).splitlines(), start=1):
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


def joints_from_recording(p_world: np.ndarray, r_world: np.ndarray, grip: np.ndarray, arm: str) -> np.ndarray:
    """Trainer joints ``(N, 5)`` of one arm from recorded tip positions ``(N, 3)`` (world, m),
    rotations ``(N, 3, 3)`` (columns: tool axes in the world frame) and gripper angles ``(N,)`` rad.

    q1, q2 from the shaft direction z = R[:, 2] (eq 3.1: z = (c1 s2, -s1, c1 c2) in the trocar
    frame), q3 from the tool's x axis about the shaft, unwrapped and shifted by a multiple of 2 pi
    so that its mean lies in [-pi, pi) (never clipped), q4 = distance of the tip from the trocar,
    q5 = the gripper angle as recorded.
    """
    r_te = np.einsum("ji,njk->nik", R_WORLD_TROCAR, r_world)
    z = r_te[:, :, 2] / np.linalg.norm(r_te[:, :, 2], axis=1, keepdims=True)
    q1 = np.arcsin(np.clip(-z[:, 1], -1.0, 1.0))
    q2 = np.arctan2(z[:, 0], z[:, 2])
    q0 = np.zeros((len(z), 5))
    q0[:, 0], q0[:, 1] = q1, q2
    r0 = rotation(q0[:, :4])
    x = r_te[:, :, 0]
    roll = np.unwrap(np.arctan2(np.einsum("ni,ni->n", x, r0[:, :, 1]), np.einsum("ni,ni->n", x, r0[:, :, 0])))
    if len(roll):
        roll -= 2 * np.pi * np.floor((np.mean(roll) + np.pi) / (2 * np.pi))
    e = (np.asarray(p_world, float) - trocar_position(arm)) @ R_WORLD_TROCAR
    q = np.stack([q1, q2, roll, np.linalg.norm(e, axis=1), np.asarray(grip, float)], axis=1)
    return q


def limit_to_travel(q: np.ndarray) -> tuple[np.ndarray, int]:
    """Joints ``(N, 10)`` limited to the trainer's travel (conventions.JOINT_LOWER/UPPER) and the
    number of frames that had to be limited. Only where a recording drives the robot (replay,
    guidance); stored trials keep what was recorded."""
    q = np.asarray(q, float)
    lim = np.clip(q, JOINT_LOWER, JOINT_UPPER)
    return lim, int(np.any(lim != q, axis=1).sum())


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
    cp = np.zeros((n, 2, 7))
    for i, arm in enumerate(ARMS):
        p = psm[:, i, 0:3]
        if recentre:
            p = p - p.mean(axis=0) + np.asarray(ANCHORS[arm])
        r = psm[:, i, 3:12].reshape(n, 3, 3)
        q[:, i * N_ARM_JOINTS:(i + 1) * N_ARM_JOINTS] = joints_from_recording(p, r, psm[:, i, 18], arm)
        cp[:, i, :3] = p
        cp[:, i, 3:] = rotation_to_quaternion(r)
    prim = None
    names = list(GESTURES)
    if segments is not None:
        prim = np.full(n, -1, np.int64)
        for s, e, g in segments:
            if g not in names:  # a label outside G1..G15 (e.g. from another exporter) is appended
                names.append(g)
            prim[s - 1: min(e, n)] = names.index(g)
    meta.rate_hz = rate
    meta.primitive_names = tuple(names)
    meta.extra = dict(meta.extra)
    meta.extra["source_columns"] = {"patient_side": list(SOURCE_COLUMNS), "master_side": list(SOURCE_COLUMNS),
                                    "arms": list(ARMS)}
    trial = Trial(time=t, measured_js=q, measured_jv=np.gradient(q, t, axis=0) if n > 1 else np.zeros_like(q),
                  measured_cp=cp, measured_cf=np.zeros((n, 2, 6)), footswitch=np.zeros(n, bool),
                  tool_id=np.zeros((n, 2), np.int64), meta=meta, primitive_frame=prim,
                  patient_side=psm, master_side=mtm)
    validate_trial(trial, meta.extra.get("source", "jigsaws"))
    return trial


#: ``<Task>_<Subject><NNN>``: the trial number is the last three digits, the subject the rest.
_NAME = re.compile(r"^(?P<task>.+)_(?P<subject>[A-Za-z0-9]+?)(?P<trial>\d{3})$")


@dataclass
class ImportReport:
    """What an import read: the trials, the files skipped (and why), trials without skill or labels."""

    trials: list[Trial] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    no_skill: list[str] = field(default_factory=list)
    no_labels: list[str] = field(default_factory=list)

    def extend(self, other: ImportReport) -> None:
        """Add another task's report."""
        self.trials += other.trials
        self.skipped += other.skipped
        self.no_skill += other.no_skill
        self.no_labels += other.no_labels

    def to_dict(self) -> dict:
        """JSON-able summary (without the trials themselves)."""
        return {"trials": len(self.trials), "frames": int(sum(t.n_frames for t in self.trials)),
                "skipped": [{"file": f, "why": w} for f, w in self.skipped],
                "no_skill_level": list(self.no_skill), "no_labels": list(self.no_labels)}

    def summary(self) -> list[str]:
        """Printable lines: trials written, files skipped and why, trials without skill or labels."""
        lines = [f"{len(self.trials)} trials read ({sum(t.n_frames for t in self.trials)} frames)"]
        lines.append(f"skipped {len(self.skipped)} file(s)" + (":" if self.skipped else ""))
        lines += [f"  {f}: {w}" for f, w in self.skipped]
        lines.append(f"without skill level (not in the meta file): {len(self.no_skill)}"
                     + (f": {', '.join(self.no_skill)}" if self.no_skill else ""))
        lines.append(f"without labels (no transcription): {len(self.no_labels)}"
                     + (f": {', '.join(self.no_labels)}" if self.no_labels else ""))
        return lines


def import_jigsaws_report(task_dir: str | Path, recentre: bool = True, strict: bool = False) -> ImportReport:
    """Every readable trial of one JIGSAWS task folder, with a report of what was skipped.

    A kinematics, transcription or meta file that cannot be read (empty, wrong column count, not
    numbers, a transcription beyond the kinematics) is skipped and named in the report with the
    reason; a trial without a meta row gets skill ``unknown`` and is listed. ``strict=True``
    raises :class:`TrialFormatError` (or :class:`DatasetError`) on the first problem instead.
    """
    task_dir = Path(task_dir)
    kin_dir = task_dir / "kinematics" / "AllGestures"
    if not kin_dir.is_dir():
        raise DatasetError("no JIGSAWS kinematics folder (kinematics/AllGestures)", file=kin_dir)
    rep = ImportReport()

    def problem(file, exc: Exception) -> None:
        if strict:
            raise exc
        why = str(exc)
        prefix = f"{file}: "
        rep.skipped.append((str(file), why[len(prefix):] if why.startswith(prefix) else why))

    metas: dict[str, dict] = {}
    for mf in sorted(task_dir.glob("meta_file_*.txt")):
        try:
            metas.update(read_meta_file(mf))
        except TrialFormatError as exc:
            problem(mf, exc)
    for kf in sorted(kin_dir.glob("*.txt")):
        m = _NAME.match(kf.stem)
        if not m:
            problem(kf, TrialFormatError(f"{kf}: file name is not <Task>_<Subject><Trial>.txt"))
            continue
        try:
            kin = read_kinematics(kf)
        except TrialFormatError as exc:
            problem(kf, exc)
            continue
        info = metas.get(kf.stem)
        if info is None:
            if strict:
                raise DatasetError("trial is missing from the meta file (no skill level)", file=kf,
                                   field="meta_file", value=kf.stem)
            rep.no_skill.append(kf.stem)
            info = {}
        tf = task_dir / "transcriptions" / kf.name
        segs = None
        if tf.is_file():
            try:
                segs = read_transcription(tf)
                over = [(s, e) for s, e, _ in segs if e > len(kin)]
                if over:
                    raise TrialFormatError(f"{tf}: segment {over[0][0]}..{over[0][1]} ends after the "
                                           f"last kinematics frame ({len(kin)})")
            except TrialFormatError as exc:
                problem(tf, exc)
                segs = None
        elif strict:
            raise DatasetError("trial has no transcription (labels)", file=tf)
        if segs is None:
            rep.no_labels.append(kf.stem)
        meta = TrialMeta(
            subject=m["subject"], skill_level=info.get("skill_level", "unknown"),
            task=f"jigsaws_{m['task'].lower()}", trial_number=int(m["trial"]), rate_hz=RATE_HZ,
            extra={"source": str(kf), "jigsaws_name": kf.stem, "grs_total": info.get("grs_total"),
                   "grs": info.get("grs"), "recentred": recentre})
        rep.trials.append(kinematics_to_trial(kin, meta, segs, recentre))
    return rep


def import_jigsaws(task_dir: str | Path, recentre: bool = True, strict: bool = False) -> list[Trial]:
    """The readable trials of one JIGSAWS task folder (:func:`import_jigsaws_report` without the report)."""
    return import_jigsaws_report(task_dir, recentre, strict).trials


# --- writing ---------------------------------------------------------------------------------


def _resample(trial: Trial, rate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Joints and labels at ``rate`` Hz (joints linear, labels nearest)."""
    t = trial.time
    lab = trial.primitive_frame if trial.primitive_frame is not None else (
        None if trial.primitive is None else trial.primitive[:, 1])
    if abs(trial.meta.rate_hz - rate) < 1e-9:
        return t, trial.measured_js, lab
    tn = np.arange(t[0], t[-1] + 1e-12, 1.0 / rate)
    q = np.stack([np.interp(tn, t, trial.measured_js[:, j]) for j in range(10)], axis=1)
    prim = None
    if lab is not None:
        idx = np.clip(np.searchsorted(t, tn), 0, len(t) - 1)
        prim = lab[idx]
    return tn, q, prim


def trial_to_kinematics(trial: Trial, rate: float = RATE_HZ) -> tuple[np.ndarray, np.ndarray | None]:
    """A trial as a ``(N, 76)`` JIGSAWS kinematics array (and its per-frame labels at that rate).

    An imported trial at the file's rate writes its recorded source blocks back unchanged."""
    validate_trial(trial)
    tn, q, prim = _resample(trial, rate)
    if trial.patient_side is not None and len(tn) == trial.n_frames:
        out = np.zeros((len(tn), N_COLUMNS))
        for i, arm in enumerate(ARMS):
            out[:, _PSM[arm]: _PSM[arm] + 19] = trial.patient_side[:, i]
            src = trial.master_side if trial.master_side is not None else trial.patient_side
            out[:, _MTM[arm]: _MTM[arm] + 19] = src[:, i]
        return out, prim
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

    File names are ``<Task>_<Subject><NNN>.txt`` (subject made alphanumeric); the per-frame
    labels (``primitive_frame``, else the right arm's primitives) become the gesture transcription
    (runs of one label, names from ``meta.primitive_names``); the meta file lists the skill code
    and any GRS in ``meta.extra`` (``NA`` when unknown).
    """
    if not trials:
        raise DatasetError("nothing to export", field="trials")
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
            lab = prim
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
