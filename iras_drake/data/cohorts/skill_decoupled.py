"""The ``skill_decoupled`` cohort: skill is not one dial (frozen; see :data:`VERSION`).

In the built-in surgeon (:func:`iras_drake.data.synthetic.make_profile`) every style term grows with
``u = 1 - skill``, so duration and path length rank the subjects as well as any skill score can.
Here each subject has a personal *style* drawn independently of skill, and *skill* keeps only the
terms of the built-in surgeon that describe precision and control:

* style (independent of skill, drawn from the subject's seed): speed factor (the four speeds of
  :data:`SPEEDS` are permuted within every level, so each level has a fast and a slow subject: fast
  but sloppy novices, slow but precise experts), hesitation probability per segment U(0.05, 0.45),
  mean pause U(0.4, 1.2) s, path shape (lateral detour amplitude) U(1, 6) mm, and a port-placement
  roll offset U(-0.8, 0.8) rad (absolute orientation identifies the set-up, not the skill);
* skill (the built-in surgeon's formulas, u = 1 - skill): timing jitter, via-point scatter and bias,
  tremor amplitude, overshoot probability and size, handle opening; and, inside the generator,
  pause length x (1 + u), per-trial phase-duration jitter and hold drift.

Ground truth: a skill per subject in [0, 1] (:data:`SUBJECTS`: expert >= 0.7, novice <= 0.3,
intermediate between), declared in the JIGSAWS meta file as E / I / N, with a GRS per trial drawn
as a noisy rating of the true skill (six items 1-5, rater noise sd 0.5 per item). The task is the
generator's tissue division (thesis 4.2.1) sampled at 30 Hz; 12 subjects x 5 trials.

Written in the JIGSAWS layout (``<root>/TissueDivision/kinematics/AllGestures/*.txt``,
``transcriptions/``, ``meta_file_TissueDivision.txt``) plus ``skill_truth.json`` (the ground truth,
which real recordings do not have), and read back through the JIGSAWS importer, so an evaluation of
this cohort uses the same path as real data. The cohort is frozen: its parameters are not tuned to
make any score win; a change makes a new :data:`VERSION`.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from iras_drake.data.synthetic import SurgeonProfile, generate_trial, make_profile
from iras_drake.data.trial import Trial
from iras_drake.errors import DatasetError

#: Cohort identifier written beside the data; bump on any change of the generator below.
VERSION = "skill_decoupled/1"
#: JIGSAWS task folder name.
TASK_NAME = "TissueDivision"
#: Generator task (thesis 4.2.1) and rate, Hz (the JIGSAWS rate).
TASK = "tissue_division"
RATE_HZ = 30.0
TRIALS_PER_SUBJECT = 5
SEED = 1301
#: subject -> (ground-truth skill, declared level code).
SUBJECTS: dict[str, tuple[float, str]] = {
    "B": (0.95, "E"), "C": (0.85, "E"), "D": (0.78, "E"), "E": (0.72, "E"),
    "F": (0.62, "I"), "G": (0.52, "I"), "H": (0.44, "I"), "I": (0.36, "I"),
    "J": (0.28, "N"), "K": (0.20, "N"), "L": (0.12, "N"), "M": (0.05, "N"),
}
LEVELS = {"E": "expert", "I": "intermediate", "N": "novice"}
#: Speed factors (phase duration multipliers), permuted within each level.
SPEEDS: tuple[float, ...] = (0.78, 0.92, 1.08, 1.28)
TRUTH_FILE = "skill_truth.json"


def profiles(seed: int = SEED) -> list[SurgeonProfile]:
    """The twelve subjects' profiles, deterministic in ``seed``."""
    rng = np.random.default_rng([seed, 17])
    speed: dict[str, float] = {}
    for code in ("E", "I", "N"):
        names = [s for s, (_, c) in SUBJECTS.items() if c == code]
        for name, k in zip(names, rng.permutation(len(SPEEDS)), strict=True):
            speed[name] = SPEEDS[k] * float(rng.uniform(0.97, 1.03))
    out = []
    for i, (name, (skill, code)) in enumerate(SUBJECTS.items()):
        base = make_profile(name, skill, seed * 100 + i, LEVELS[code])  # skill terms
        r = np.random.default_rng([seed, 31, i])  # style terms: independent of skill
        out.append(replace(
            base,
            speed=speed[name],
            hesitation=float(r.uniform(0.05, 0.45)),
            pause_s=float(r.uniform(0.4, 1.2)),
            detour_m=float(r.uniform(1.0e-3, 6.0e-3)),
            roll_bias=float(r.uniform(-0.8, 0.8)),
        ))
    return out


def _grs(skill: float, rng: np.random.Generator) -> list[float]:
    """Six GRS items 1..5 as a noisy rating of ``skill``."""
    return [float(np.clip(np.round(1.0 + 4.0 * skill + rng.normal(0.0, 0.5)), 1, 5)) for _ in range(6)]


def generate(seed: int = SEED) -> list[Trial]:
    """Every trial of the cohort (the generator's own trials, before the JIGSAWS round trip).

    ``meta.trial_number`` runs 1..5 as in JIGSAWS; ``meta.extra`` holds ``skill`` (ground truth),
    ``grs`` / ``grs_total`` and ``cohort`` (:data:`VERSION`).
    """
    trials = []
    for prof in profiles(seed):
        rng = np.random.default_rng([seed, 47, ord(prof.subject[0])])
        for k in range(1, TRIALS_PER_SUBJECT + 1):
            t = generate_trial(TASK, prof, k, RATE_HZ)
            grs = _grs(prof.skill, rng)
            t.meta.extra.update({"grs": grs, "grs_total": float(sum(grs)), "cohort": VERSION})
            trials.append(t)
    return trials


def truth(seed: int = SEED) -> dict[str, float]:
    """Ground-truth skill per subject."""
    return {p.subject: p.skill for p in profiles(seed)}


def _segments(labels: np.ndarray, names: tuple[str, ...]) -> list[tuple[int, int, str]]:
    """Runs of one label as JIGSAWS transcription segments (1-based, inclusive); -1 is left out."""
    lab = np.asarray(labels)
    starts = np.concatenate([[0], np.flatnonzero(np.diff(lab)) + 1])
    ends = np.concatenate([starts[1:], [len(lab)]])
    return [(int(a) + 1, int(b), names[lab[a]]) for a, b in zip(starts, ends, strict=True) if lab[a] >= 0]


def layout_trials(trials: list[Trial]):
    """The trials as :class:`~iras_drake.data.cohorts.layout.LayoutTrial` (30 Hz, 76 columns).

    The trainer's tip is both master and patient side; the gesture transcription is the right
    arm's primitive labels; the meta file declares E / I / N and the GRS.
    """
    from iras_drake.data.cohorts.layout import LayoutTrial
    from iras_drake.data.jigsaws import trial_to_kinematics

    out = []
    for t in trials:
        kin, prim = trial_to_kinematics(t, RATE_HZ)
        code = next(c for c, lv in LEVELS.items() if lv == t.meta.skill_level)
        ex = t.meta.extra
        out.append(LayoutTrial(f"{TASK_NAME}_{t.meta.subject}{int(t.meta.trial_number):03d}", kin,
                               _segments(prim, t.meta.primitive_names), code, [ex["grs_total"], *ex["grs"]]))
    return out


def write(out_dir: str | Path, seed: int = SEED, trials: list[Trial] | None = None) -> Path:
    """Write the cohort in the JIGSAWS layout under ``out_dir``; returns the task folder.

    ``trials``: the cohort's trials when already generated with ``seed`` (default: generate them).
    Uses the project's layout writer (:func:`iras_drake.data.cohorts.layout.write_jigsaws_layout`).
    """
    from iras_drake.data.cohorts.layout import write_jigsaws_layout

    trials = trials if trials is not None else generate(seed)
    root = write_jigsaws_layout(out_dir, TASK_NAME, layout_trials(trials))
    (root / TRUTH_FILE).write_text(json.dumps(
        {"cohort": VERSION, "seed": seed, "skill": truth(seed)}, indent=1))
    return root


def write_layout(out_dir: str | Path, scale: float = 1.0, seed: int = 0,
                 trials_per_subject: int = TRIALS_PER_SUBJECT) -> dict:
    """``iras synth --cohort skill_decoupled``: write and summarise (``seed`` 0 = the frozen cohort).

    The cohort is frozen, so ``scale`` must be 1; ``trials_per_subject`` keeps the first N trials.
    """
    if scale != 1.0:
        raise ValueError(f"scale = {scale!r}: skill_decoupled is frozen at full duration (scale 1)")
    if not 1 <= trials_per_subject <= TRIALS_PER_SUBJECT:
        raise ValueError(f"trials_per_subject = {trials_per_subject!r}: must be 1..{TRIALS_PER_SUBJECT}")
    trials = [t for t in generate(SEED + seed) if t.meta.trial_number <= trials_per_subject]
    root = write(out_dir, SEED + seed, trials)
    frames = sum(int(np.floor(t.duration_s * RATE_HZ)) + 1 for t in trials)
    return {"version": VERSION, "folder": str(root), "trials": len(trials), "frames": frames,
            "duration_s": float(sum(t.duration_s for t in trials))}


def load(task_dir: str | Path) -> list[Trial]:
    """Import a written cohort through the JIGSAWS importer and attach the ground-truth skill."""
    from iras_drake.data.jigsaws import import_jigsaws

    task_dir = Path(task_dir)
    trials = import_jigsaws(task_dir)
    tf = task_dir / TRUTH_FILE
    if tf.is_file():
        d = json.loads(tf.read_text())
        sk = d.get("skill", {})
        for t in trials:
            if t.meta.subject not in sk:
                raise DatasetError("subject has no ground-truth skill", file=tf, field="skill",
                                   value=t.meta.subject)
            t.meta.extra["skill"] = float(sk[t.meta.subject])
            t.meta.extra["cohort"] = d.get("cohort")
    return trials
