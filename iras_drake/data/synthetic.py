"""Synthetic surgeons: a documented, deterministic model of a person performing the thesis' tasks.

Pure numpy (no Drake). A task is a sequence of *phases* (the subtasks of thesis 5.3.1, or one phase
for the learning tasks of 4.2.1); in each phase each arm runs a sequence of *segments*, and every
segment is one motion primitive: a minimum-jerk move of the tool tip (world frame) to a via-point
placed at an anatomical landmark (:mod:`iras_drake.data.landmarks`) plus an offset, with the
handle's grasp angle and the roll blended to the segment's targets. Joint positions follow from the
tip through the trocar (:func:`iras_drake.trainer.kinematics.joints_from_tip_world`), so the tips
reach the landmarks exactly as the trainer's kinematics (eq 3.1) would place them.

The model of the person (:class:`SurgeonProfile`), every term scaled by ``u = 1 - skill``:

* speed and time warping: phase duration x ``speed`` (``1 + 0.6 u`` times a subject factor) x a
  per-trial log-normal factor; segment shares jittered per trial (log-normal, sigma grows with u);
* via-point scatter: per-subject bias plus per-trial Gaussian scatter, ``0.8 + 3.0 u`` mm;
* physiological tremor: three sinusoids at ``tremor_hz`` (8-12 Hz) +- 1 Hz, ``0.03 + 0.25 u`` mm;
* hesitation pauses: before a segment with probability ``0.05 + 0.5 u``, lasting
  ``U(0.5, 1.5) x (0.5 + 0.6 u) x (1 + u)`` s;
* overshoot and correction: with probability ``0.1 + 0.6 u`` a move ends past its target by
  ``0.05 + 0.25 u`` of its length and a short corrective move (same primitive) returns;
* path inefficiency: a lateral detour of ``1 + 8 u`` mm (sin^2 profile) on every move.

Other channels: the handle wrench ``measured_cf`` is 0.25 kg x the tip acceleration plus the
segment's tissue load (N; e.g. the left hand's pull while it stretches the pouch) plus sensor-like
noise, with a 0.02 N*m grip torque while jaws are closed on tissue; the footswitch is pressed on
each forward stroke of the hook's ablation in the dissection zone; events (``grasp``, ``release``,
``cautery``, ``clip``, ``cut``) are emitted at the planned times with the planned tip position.
In the learning tasks every primitive of an arm ends at its own via-point (withdrawals go to a
retraction point, not back to the start), so the primitives are kinematically distinct and a
spatial clustering can recover ``n_primitives_true``.

Labels are the plan itself: every frame carries the index of its phase (``subtask``) and of each
arm's segment primitive (``primitive``); a hesitation pause is labelled with the primitive it
precedes. ``meta.landmarks`` holds ``<subtask>_start`` (first frame) and ``<subtask>_end`` (last
frame, inclusive); ``meta.extra["segments"]`` lists every planned segment with its frames, and
``meta.extra["n_primitives_true"]`` the number of distinct primitives per arm.
"""

from __future__ import annotations

import zlib
from dataclasses import asdict, dataclass

import numpy as np

from iras_drake.conventions import ARMS, JOINT_LOWER, JOINT_UPPER, N_ARM_JOINTS
from iras_drake.data.landmarks import Landmarks, default_landmarks
from iras_drake.data.trial import TOOLS, Event, Trial, TrialMeta
from iras_drake.errors import ConfigError
from iras_drake.trainer.kinematics import joints_from_tip_world, tip_pose_world

OPEN = 0.70  # rad, jaws/handle open (limit 60 deg = 1.047 rad)
CLOSED = 0.05  # rad, closed on tissue
SHUT = 0.0  # rad, fully shut (no tissue)


@dataclass(frozen=True)
class Segment:
    """One primitive of one arm: a minimum-jerk move to ``target`` + ``offset``.

    ``target``: a landmark name, ``"@home"`` / ``"@port"`` / ``"@retract"`` (the arm's rest,
    shallow tool-change and retraction positions of the task), or ``None`` to stay. ``weight``:
    share of the phase duration.
    ``grasp``/``roll``: values (rad) reached at the end, ``None`` keeps the current one.
    ``strokes`` > 0 makes the move a back-and-forth of that many strokes along ``stroke`` (m) from
    the target, with the footswitch pressed on each forward stroke when ``footswitch``.
    ``event``: the event emitted at the end (``grasp``, ``release``, ``clip``, ``cut``); cautery
    events are emitted at each pedal press. ``load``: the handle force (N, world) the hand applies
    on the tissue during the segment (and after it, until another segment sets a new one).
    """

    primitive: str
    weight: float
    target: str | None
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    grasp: float | None = None
    roll: float | None = None
    strokes: int = 0
    stroke: tuple[float, float, float] = (0.0, 0.0, 0.0)
    footswitch: bool = False
    event: str | None = None
    load: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class PhaseSpec:
    """One subtask: its nominal expert duration (s), the tool per arm and each arm's segments."""

    name: str
    duration_s: float
    tools: tuple[str, str]
    left: tuple[Segment, ...]
    right: tuple[Segment, ...]


@dataclass(frozen=True)
class TaskSpec:
    """A task: phases in order, default sampling rate (Hz), start pose per arm."""

    name: str
    phases: tuple[PhaseSpec, ...]
    rate_hz: float
    home: dict
    port: dict
    description: str = ""
    start: dict | None = None  # start tip position per arm (world, m); default ``home``
    retract: dict | None = None  # where "@retract" moves to (world, m); default ``port``

    @property
    def subtask_names(self) -> tuple[str, ...]:
        """Names of the phases (subtasks)."""
        return tuple(p.name for p in self.phases)

    def primitive_names(self) -> tuple[str, ...]:
        """Distinct primitive names, ``<arm>_<primitive>``, in order of first use."""
        out: list[str] = []
        for arm in ARMS:
            for ph in self.phases:
                for seg in getattr(ph, arm):
                    n = f"{arm}_{seg.primitive}"
                    if n not in out:
                        out.append(n)
        return tuple(out)

    def n_primitives(self) -> dict[str, int]:
        """Number of distinct primitives per arm."""
        names = self.primitive_names()
        return {arm: sum(n.startswith(arm + "_") for n in names) for arm in ARMS}


_HOME = {"left": (-0.030, 0.012, -0.100), "right": (0.030, -0.012, -0.100)}
_PORT = {"left": (-0.045, 0.004, -0.055), "right": (0.045, -0.004, -0.055)}
_RETRACT = {"left": (-0.040, 0.035, -0.080), "right": _PORT["right"]}
_STRETCH = (-0.004, 0.022, 0.016)  # pull of the pouch towards the head and up, m
_PULL = (0.0, 1.2, 0.9)  # N the left hand pulls with while holding


def _tissue_division() -> TaskSpec:
    left = (
        Segment("reach", 0.17, "grasp_point", (0.0, 0.004, 0.018), grasp=OPEN, roll=0.0),
        Segment("grasp", 0.10, "grasp_point", grasp=CLOSED, event="grasp", load=(0.0, 0.0, -0.4)),
        Segment("stretch", 0.15, "hartmann_pouch", _STRETCH, load=_PULL),
        Segment("hold", 0.40, None),
        Segment("release_withdraw", 0.18, "@retract", grasp=OPEN, event="release", load=(0.0, 0.0, 0.0)),
    )
    right = (
        Segment("wait", 0.22, None, grasp=SHUT, roll=0.0),
        Segment("approach", 0.20, "cut_site", (0.020, 0.004, 0.028), roll=0.3),
        Segment("open_position", 0.18, "cut_site", (0.006, 0.0, 0.006), grasp=0.9),
        Segment("cut", 0.16, "cut_site", (-0.005, 0.0, -0.003), grasp=SHUT, event="cut",
                load=(-0.5, 0.0, -0.3)),
        Segment("withdraw", 0.24, "@port", roll=0.0, load=(0.0, 0.0, 0.0)),
    )
    ph = PhaseSpec("tissue_division", 41.5, ("grasping_forceps", "scissors"), left, right)
    return TaskSpec("tissue_division", (ph,), 8.3, _HOME, _PORT,
                    "thesis 4.2.1: left grasper stretches the cystic duct, right scissors divide it",
                    retract=_RETRACT)


def _clip_deployment() -> TaskSpec:
    left = (
        Segment("reach", 0.15, "grasp_point", (0.0, 0.004, 0.018), grasp=OPEN, roll=0.0),
        Segment("grasp", 0.10, "grasp_point", grasp=CLOSED, event="grasp", load=(0.0, 0.0, -0.4)),
        Segment("stretch", 0.15, "hartmann_pouch", _STRETCH, load=_PULL),
        Segment("hold", 0.45, None),
        Segment("release_withdraw", 0.15, "@retract", grasp=OPEN, event="release", load=(0.0, 0.0, 0.0)),
    )
    right = (
        Segment("wait", 0.22, None, grasp=SHUT, roll=0.0),
        Segment("approach", 0.20, "clip_site_2", (0.016, 0.022, 0.026), grasp=OPEN, roll=-0.6),
        Segment("place_clip", 0.18, "clip_site_2", (0.005, 0.004, 0.005)),
        Segment("deploy_clip", 0.16, "clip_site_2", (-0.004, -0.002, -0.003), grasp=SHUT, event="clip",
                load=(-0.3, 0.0, -0.2)),
        Segment("withdraw", 0.24, "@port", roll=0.0, load=(0.0, 0.0, 0.0)),
    )
    ph = PhaseSpec("clip_deployment", 42.0, ("grasping_forceps", "clip_applicator"), left, right)
    return TaskSpec("clip_deployment", (ph,), 8.3, _HOME, _PORT,
                    "thesis 4.2.1: left grasper stretches the cystic duct, right applicator deploys a clip",
                    retract=_RETRACT)


def _cholecystectomy() -> TaskSpec:
    dissection = PhaseSpec(
        "dissection", 28.0, ("grasping_forceps", "hook_electrode"),
        left=(
            Segment("reach", 0.14, "grasp_point", (0.0, 0.004, 0.018), grasp=OPEN, roll=0.0),
            Segment("grasp", 0.07, "grasp_point", grasp=CLOSED, event="grasp", load=(0.0, 0.0, -0.4)),
            Segment("stretch", 0.12, "hartmann_pouch", _STRETCH, load=_PULL),
            Segment("hold", 0.67, None),
        ),
        right=(
            Segment("wait", 0.12, None, grasp=SHUT, roll=0.0),
            Segment("insert", 0.12, "dissection_zone", (0.014, 0.0, 0.030), roll=0.5),
            Segment("approach", 0.08, "dissection_zone", (0.006, 0.006, 0.004)),
            Segment("ablate", 0.50, "dissection_zone", (0.0, 0.006, 0.0), strokes=4,
                    stroke=(0.0, -0.012, 0.001), footswitch=True, load=(-0.2, 0.0, -0.3)),
            Segment("withdraw", 0.18, "@port", roll=0.0, load=(0.0, 0.0, 0.0)),
        ),
    )
    clearance = PhaseSpec(
        "clearance_check", 18.0, ("grasping_forceps", "curved_forceps"),
        left=(
            Segment("adjust", 0.25, "hartmann_pouch", (-0.006, 0.026, 0.020), load=(0.0, 1.5, 1.2)),
            Segment("hold", 0.75, None),
        ),
        right=(
            Segment("insert", 0.25, "duct_start", (0.012, 0.0, 0.016), grasp=SHUT, roll=np.pi / 2),
            Segment("pass_behind", 0.22, "cut_site", (-0.004, 0.0, 0.005), load=(-0.2, 0.0, 0.2)),
            Segment("spread", 0.12, "cut_site", (-0.004, -0.003, 0.006), grasp=0.6),
            Segment("close", 0.10, "cut_site", (0.0, 0.0, 0.006), grasp=SHUT),
            Segment("withdraw", 0.31, "@port", roll=0.0, load=(0.0, 0.0, 0.0)),
        ),
    )
    clip_segs: list[Segment] = [Segment("insert", 0.16, "clip_site_1", (0.014, 0.0, 0.020), grasp=SHUT,
                                        roll=-0.4)]
    for k, site in enumerate(("clip_site_1", "clip_site_2", "clip_site_3")):
        clip_segs += [
            Segment("place_clip", 0.10, site, (0.002, 0.0, 0.001 + 0.001 * k), grasp=OPEN,
                    load=(0.0, 0.0, 0.0)),
            Segment("deploy_clip", 0.07, site, (0.0, 0.0, -0.001), grasp=SHUT, event="clip",
                    load=(-0.3, 0.0, -0.2)),
            Segment("back_off", 0.07, site, (0.008, 0.0, 0.008), load=(0.0, 0.0, 0.0)),
        ]
    clip_segs.append(Segment("withdraw", 0.12, "@port", roll=0.0))
    clipping = PhaseSpec(
        "clipping", 30.0, ("grasping_forceps", "clip_applicator"),
        left=(
            Segment("adjust", 0.15, "hartmann_pouch", (-0.003, 0.024, 0.012), load=(0.0, 1.3, 0.8)),
            Segment("hold", 0.85, None),
        ),
        right=tuple(clip_segs),
    )
    division = PhaseSpec(
        "division", 17.0, ("grasping_forceps", "scissors"),
        left=(
            Segment("hold", 0.74, None),
            Segment("release", 0.10, "hartmann_pouch", (-0.003, 0.022, 0.012), grasp=OPEN, event="release",
                    load=(0.0, 0.0, 0.0)),
            Segment("retract", 0.16, "@home"),
        ),
        right=(
            Segment("insert", 0.25, "cut_site", (0.014, 0.0, 0.020), grasp=SHUT, roll=0.3),
            Segment("approach", 0.20, "cut_site", (0.002, 0.0, 0.001), grasp=0.9),
            Segment("cut", 0.12, "cut_site", (-0.002, 0.0, -0.001), grasp=SHUT, event="cut",
                    load=(-0.5, 0.0, -0.3)),
            Segment("withdraw", 0.43, "@port", roll=0.0, load=(0.0, 0.0, 0.0)),
        ),
    )
    return TaskSpec("cholecystectomy", (dissection, clearance, clipping, division), 42.0, _HOME, _PORT,
                    "thesis 5.3.1: the four subtasks with the right-port tool changes",
                    start={"left": _HOME["left"], "right": _PORT["right"]})


TASKS: dict[str, TaskSpec] = {
    "cholecystectomy": _cholecystectomy(),
    "tissue_division": _tissue_division(),
    "clip_deployment": _clip_deployment(),
}


# --- the person ------------------------------------------------------------------------------


@dataclass(frozen=True)
class SurgeonProfile:
    """A synthetic subject. ``skill`` 1.0 expert .. 0.0 novice; the style terms are drawn from
    ``seed`` and scaled by ``u = 1 - skill`` (module docstring):

    speed (duration factor, -), timing_jitter (log-normal sigma of segment shares, -),
    scatter_m (via-point scatter sigma, m), bias_m (per-subject via-point bias sigma, m),
    tremor_m (amplitude, m), tremor_hz (Hz), hesitation (pause probability per segment),
    pause_s (mean pause, s), overshoot_p (probability), overshoot (fraction of the move),
    detour_m (path inefficiency amplitude, m), roll_bias (rad), grasp_open (rad).
    """

    subject: str
    skill: float
    skill_level: str
    seed: int
    speed: float = 1.0
    timing_jitter: float = 0.05
    scatter_m: float = 0.8e-3
    bias_m: float = 1.0e-3
    tremor_m: float = 0.03e-3
    tremor_hz: float = 10.0
    hesitation: float = 0.05
    pause_s: float = 0.5
    overshoot_p: float = 0.1
    overshoot: float = 0.05
    detour_m: float = 1.0e-3
    roll_bias: float = 0.0
    grasp_open: float = OPEN


def skill_level_of(skill: float) -> str:
    """``expert`` (>= 0.7), ``intermediate`` (>= 0.35) or ``novice``."""
    return "expert" if skill >= 0.7 else "intermediate" if skill >= 0.35 else "novice"


def make_profile(subject: str, skill: float, seed: int, skill_level: str | None = None) -> SurgeonProfile:
    """A subject whose style parameters derive deterministically from ``seed`` and ``skill``."""
    if not isinstance(subject, str) or not subject:
        raise ConfigError(f"subject = {subject!r}: must be a non-empty string")
    if not (isinstance(skill, int | float) and 0.0 <= float(skill) <= 1.0):
        raise ConfigError(f"skill = {skill!r}: must be a number in [0, 1]")
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError(f"seed = {seed!r}: must be a non-negative integer")
    skill = float(skill)
    u = 1.0 - skill
    r = np.random.default_rng([int(seed), 7919])
    f = lambda lo, hi: float(r.uniform(lo, hi))  # noqa: E731
    return SurgeonProfile(
        subject=subject,
        skill=skill,
        skill_level=skill_level or skill_level_of(skill),
        seed=int(seed),
        speed=(1.0 + 0.6 * u) * f(0.92, 1.08),
        timing_jitter=(0.04 + 0.14 * u) * f(0.8, 1.2),
        scatter_m=(0.8e-3 + 3.0e-3 * u) * f(0.8, 1.2),
        bias_m=(0.8e-3 + 1.5e-3 * u) * f(0.8, 1.2),
        tremor_m=(0.03e-3 + 0.25e-3 * u) * f(0.8, 1.2),
        tremor_hz=f(8.5, 11.5),
        hesitation=min(0.95, (0.05 + 0.5 * u) * f(0.8, 1.2)),
        pause_s=(0.5 + 0.6 * u) * f(0.8, 1.2),
        overshoot_p=min(0.95, (0.1 + 0.6 * u) * f(0.8, 1.2)),
        overshoot=(0.05 + 0.25 * u) * f(0.8, 1.2),
        detour_m=(1.0e-3 + 8.0e-3 * u) * f(0.8, 1.2),
        roll_bias=f(-0.15, 0.15),
        grasp_open=OPEN * f(0.9, 1.1),
    )


# --- plan and sampling -----------------------------------------------------------------------


def _minjerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk blend 10 s^3 - 15 s^4 + 6 s^5 (zero velocity and acceleration at both ends)."""
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


class _Plan:
    """Sub-moves of one arm: start time, duration, start/end tip, detour, grasp, roll, labels."""

    def __init__(self, p: np.ndarray, grasp: float, roll: float):
        self.rows: list[tuple] = []
        self.p, self.g, self.r = p.copy(), grasp, roll
        self.t = 0.0
        self.load = np.zeros(3)

    def move(self, dur, p1, g1, r1, detour, prim, subtask, fs, seg_idx):
        self.rows.append((self.t, dur, self.p.copy(), np.asarray(p1, float).copy(), np.asarray(detour, float),
                          self.g, g1, self.r, r1, prim, subtask, fs, self.load.copy(), seg_idx))
        self.t += dur
        self.p, self.g, self.r = np.asarray(p1, float).copy(), g1, r1

    def stretch_last(self, extra: float) -> None:
        row = list(self.rows[-1])
        row[1] += extra
        self.rows[-1] = tuple(row)
        self.t += extra


def _seed_for(profile: SurgeonProfile, task: str, trial_number: int) -> np.random.Generator:
    return np.random.default_rng([profile.seed, zlib.crc32(task.encode()), int(trial_number)])


def _plan_trial(spec: TaskSpec, prof: SurgeonProfile, rng: np.random.Generator, lm: Landmarks):
    """Build both arms' sub-move lists; returns plans, phase boundaries (s), segment records, events."""
    u = 1.0 - prof.skill
    names = spec.primitive_names()
    # per-subject constant via-point bias per landmark (subject style), per-trial scatter
    bias_rng = np.random.default_rng([prof.seed, 104729])
    land_names = sorted(lm.points)
    bias = {n: bias_rng.normal(0.0, prof.bias_m, 3) for n in land_names}
    start = spec.start or spec.home
    plans = {arm: _Plan(np.asarray(start[arm], float), 0.0, prof.roll_bias) for arm in ARMS}
    phase_t: list[float] = [0.0]
    segments: list[dict] = []
    events: list[tuple] = []  # (time, kind, arm, position)
    for k_phase, ph in enumerate(spec.phases):
        dur = ph.duration_s * prof.speed * float(np.exp(rng.normal(0.0, 0.04 + 0.10 * u)))
        for arm in ARMS:
            plan = plans[arm]
            segs = getattr(ph, arm)
            w = np.array([s.weight for s in segs]) * np.exp(rng.normal(0.0, prof.timing_jitter, len(segs)))
            durs = w / w.sum() * dur
            for seg, d in zip(segs, durs, strict=True):
                prim = names.index(f"{arm}_{seg.primitive}")
                t_seg0 = plan.t
                if seg.load is not None:
                    plan.load = np.asarray(seg.load, float)
                if seg.target is not None and rng.random() < prof.hesitation:
                    pause = float(rng.uniform(0.5, 1.5)) * prof.pause_s * (1.0 + u)
                    plan.move(pause, plan.p, plan.g, plan.r, np.zeros(3), prim, k_phase, False, len(segments))
                if seg.target is None:
                    goal = plan.p.copy()
                elif seg.target.startswith("@"):
                    base = {"@home": spec.home, "@port": spec.port,
                            "@retract": spec.retract or spec.port}[seg.target][arm]
                    goal = np.asarray(base, float) + rng.normal(0.0, prof.scatter_m, 3)
                else:
                    goal = (lm.point(seg.target) + np.asarray(seg.offset) + bias[seg.target]
                            + rng.normal(0.0, prof.scatter_m, 3))
                g1 = plan.g if seg.grasp is None else (
                    prof.grasp_open if seg.grasp == OPEN else seg.grasp) + float(rng.normal(0, 0.02))
                g1 = max(0.0, g1)
                r1 = plan.r if seg.roll is None else seg.roll + prof.roll_bias + float(rng.normal(0, 0.03))
                if seg.target is None:
                    # holding: a slow drift of a fraction of a millimetre, no detour
                    drift = rng.normal(0.0, 0.2e-3 + 0.6e-3 * u, 3)
                    plan.move(d, goal + drift, g1, r1, np.zeros(3), prim, k_phase, False, len(segments))
                elif seg.strokes > 0:
                    n = seg.strokes
                    ds = d / (2 * n + 1)
                    plan.move(ds, goal, g1, r1, np.zeros(3), prim, k_phase, False, len(segments))
                    stroke = np.asarray(seg.stroke)
                    for k in range(n):
                        far = goal + stroke * (k + 1) / n + rng.normal(0.0, prof.scatter_m * 0.5, 3)
                        ev_t = plan.t
                        events.append((ev_t, "cautery", arm, plan.p.copy()))
                        plan.move(ds, far, plan.g, plan.r, _detour(rng, plan.p, far, prof.detour_m * 0.3),
                                  prim, k_phase, seg.footswitch, len(segments))
                        back = goal + stroke * (k + 0.5) / n + np.array([0.0, 0.0, 0.002])
                        plan.move(ds, back, plan.g, plan.r, np.zeros(3), prim, k_phase, False, len(segments))
                else:
                    move_d = d
                    if rng.random() < prof.overshoot_p and np.linalg.norm(goal - plan.p) > 2e-3:
                        over = goal + (goal - plan.p) * prof.overshoot * float(rng.uniform(0.5, 1.5))
                        plan.move(0.8 * move_d, over, g1, r1, _detour(rng, plan.p, over, prof.detour_m),
                                  prim, k_phase, seg.footswitch, len(segments))
                        plan.move(0.2 * move_d, goal, g1, r1, np.zeros(3), prim, k_phase, seg.footswitch,
                                  len(segments))
                    else:
                        plan.move(move_d, goal, g1, r1, _detour(rng, plan.p, goal, prof.detour_m),
                                  prim, k_phase, seg.footswitch, len(segments))
                if seg.event:
                    events.append((plan.t, seg.event, arm, plan.p.copy()))
                segments.append({"arm": arm, "primitive": names[prim], "subtask": ph.name,
                                 "t_start": t_seg0, "t_end": plan.t,
                                 "target": seg.target, "via_point": [float(x) for x in plan.p]})
        end = max(plans[a].t for a in ARMS)
        for arm in ARMS:
            plan = plans[arm]
            if plan.t < end:
                plan.stretch_last(end - plan.t)
                last = next(s for s in reversed(segments) if s["arm"] == arm)
                last["t_end"] = end
        phase_t.append(end)
    return plans, phase_t, segments, events


def _detour(rng: np.random.Generator, p0, p1, amp: float) -> np.ndarray:
    """A lateral detour vector (perpendicular to the move) of about ``amp`` m."""
    d = np.asarray(p1) - np.asarray(p0)
    n = np.linalg.norm(d)
    v = rng.normal(0.0, 1.0, 3)
    if n > 1e-9:
        v -= d / n * (v @ d / n)
    nv = np.linalg.norm(v)
    scale = min(amp * float(rng.uniform(0.5, 1.5)), 0.5 * n + 0.3 * amp)
    return v / nv * scale if nv > 0 else np.zeros(3)


def _sample(plan: _Plan, t: np.ndarray):
    """Sample one arm's plan at times ``t`` (s): tip (N,3), grasp, roll, primitive, subtask, fs, load."""
    rows = plan.rows
    t0 = np.array([r[0] for r in rows])
    idx = np.clip(np.searchsorted(t0, t, side="right") - 1, 0, len(rows) - 1)
    dur = np.array([r[1] for r in rows])[idx]
    s = np.clip((t - t0[idx]) / np.maximum(dur, 1e-9), 0.0, 1.0)
    b = _minjerk(s)[:, None]
    p0 = np.array([r[2] for r in rows])[idx]
    p1 = np.array([r[3] for r in rows])[idx]
    det = np.array([r[4] for r in rows])[idx]
    g0, g1 = np.array([r[5] for r in rows])[idx], np.array([r[6] for r in rows])[idx]
    r0, r1 = np.array([r[7] for r in rows])[idx], np.array([r[8] for r in rows])[idx]
    p = p0 + (p1 - p0) * b + det * (np.sin(np.pi * s) ** 2)[:, None]
    g = g0 + (g1 - g0) * b[:, 0]
    r = r0 + (r1 - r0) * b[:, 0]
    prim = np.array([x[9] for x in rows])[idx]
    sub = np.array([x[10] for x in rows])[idx]
    fs = np.array([x[11] for x in rows])[idx]
    load = np.array([x[12] for x in rows])[idx]
    return p, g, r, prim, sub, fs, load


def rotation_to_quaternion(r: np.ndarray) -> np.ndarray:
    """Rotation matrices ``[..., 3, 3]`` -> unit quaternions ``[..., 4]`` (w, x, y, z), w >= 0.

    Shepperd's method: the largest of the four squared components picks the stable formula.
    """
    r = np.asarray(r, float)
    m = r.reshape(-1, 3, 3)
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    d = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    k = np.argmax(d, axis=1)
    q = np.empty((len(m), 4))
    for case in range(4):
        sel = k == case
        if not sel.any():
            continue
        a = m[sel]
        if case == 0:
            s = 2.0 * np.sqrt(1.0 + a[:, 0, 0] + a[:, 1, 1] + a[:, 2, 2])
            q[sel] = np.stack([0.25 * s, (a[:, 2, 1] - a[:, 1, 2]) / s, (a[:, 0, 2] - a[:, 2, 0]) / s,
                               (a[:, 1, 0] - a[:, 0, 1]) / s], axis=1)
        elif case == 1:
            s = 2.0 * np.sqrt(1.0 + a[:, 0, 0] - a[:, 1, 1] - a[:, 2, 2])
            q[sel] = np.stack([(a[:, 2, 1] - a[:, 1, 2]) / s, 0.25 * s, (a[:, 0, 1] + a[:, 1, 0]) / s,
                               (a[:, 0, 2] + a[:, 2, 0]) / s], axis=1)
        elif case == 2:
            s = 2.0 * np.sqrt(1.0 + a[:, 1, 1] - a[:, 0, 0] - a[:, 2, 2])
            q[sel] = np.stack([(a[:, 0, 2] - a[:, 2, 0]) / s, (a[:, 0, 1] + a[:, 1, 0]) / s, 0.25 * s,
                               (a[:, 1, 2] + a[:, 2, 1]) / s], axis=1)
        else:
            s = 2.0 * np.sqrt(1.0 + a[:, 2, 2] - a[:, 0, 0] - a[:, 1, 1])
            q[sel] = np.stack([(a[:, 1, 0] - a[:, 0, 1]) / s, (a[:, 0, 2] + a[:, 2, 0]) / s,
                               (a[:, 1, 2] + a[:, 2, 1]) / s, 0.25 * s], axis=1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q.reshape(r.shape[:-2] + (4,))


def generate_trial(task: str, profile: SurgeonProfile, trial_number: int, rate_hz: float | None = None,
                   landmarks: Landmarks | None = None) -> Trial:
    """One synthetic trial of ``task`` by ``profile``; deterministic in (profile, task, trial_number).

    ``rate_hz`` defaults to the task's rate (8.3 Hz for the learning tasks of 4.2.1, 42 Hz for the
    cholecystectomy segment of 5.3.1). Tips aim at ``landmarks`` (default: the built-in patient).
    """
    if task not in TASKS:
        raise KeyError(f"task = {task!r}: unknown; known: {sorted(TASKS)}")
    if not isinstance(trial_number, int | np.integer) or trial_number < 0:
        raise ConfigError(f"trial_number = {trial_number!r}: must be a non-negative integer")
    spec = TASKS[task]
    rate = float(spec.rate_hz if rate_hz is None else rate_hz)
    if not (np.isfinite(rate) and rate > 0):
        raise ConfigError(f"rate_hz = {rate_hz!r}: must be a finite number > 0")
    lm = landmarks or default_landmarks()
    rng = _seed_for(profile, task, int(trial_number))
    plans, phase_t, segments, events = _plan_trial(spec, profile, rng, lm)
    total = phase_t[-1]
    n = int(np.floor(total * rate)) + 1
    t = np.arange(n) / rate
    u = 1.0 - profile.skill

    q = np.empty((n, 10))
    prim = np.empty((n, 2), dtype=np.int64)
    fs_any = np.zeros(n, dtype=bool)
    tips = np.empty((n, 2, 3))
    loads = np.empty((n, 2, 3))
    sub = None
    for i, arm in enumerate(ARMS):
        p, g, r, pr, sb, fs, load = _sample(plans[arm], t)
        # physiological tremor (8-12 Hz), amplitude modulated slowly
        f = profile.tremor_hz + rng.uniform(-1.0, 1.0, 3)
        ph = rng.uniform(0, 2 * np.pi, (3, 3))
        env = 0.6 + 0.4 * np.sin(2 * np.pi * 0.13 * t + rng.uniform(0, 2 * np.pi))
        trem = np.zeros((n, 3))
        for k in range(3):
            trem += np.sin(2 * np.pi * f[k] * t[:, None] + ph[k][None, :])
        p = p + profile.tremor_m / np.sqrt(3.0) * env[:, None] * trem
        g = np.clip(g + 0.2 * profile.tremor_m / 1e-3 * 0.01 * np.sin(2 * np.pi * f[0] * t), 0.0, None)
        q[:, i * N_ARM_JOINTS:(i + 1) * N_ARM_JOINTS] = joints_from_tip_world(p, arm, r, g)
        prim[:, i] = pr
        fs_any |= fs
        loads[:, i] = load
        if i == 1:
            sub = sb  # phases are shared; the right arm's clock gives the same boundaries
    q = np.clip(q, JOINT_LOWER, JOINT_UPPER)
    jv = np.gradient(q, t, axis=0) if n > 1 else np.zeros_like(q)
    poses = tip_pose_world(q)
    tips = poses[..., :3, 3]
    cp = np.concatenate([tips, rotation_to_quaternion(poses[..., :3, :3])], axis=-1)
    acc = np.gradient(np.gradient(tips, t, axis=0), t, axis=0) if n > 2 else np.zeros_like(tips)
    force = 0.25 * acc + loads + rng.normal(0.0, 0.02 + 0.03 * u, (n, 2, 3))
    torque = rng.normal(0.0, 2e-4, (n, 2, 3))
    closed_on = (q[:, [4, 9]] < 0.1) & (np.linalg.norm(loads, axis=-1) > 0)
    torque[..., 2] += 0.02 * closed_on
    cf = np.concatenate([force, torque], axis=-1)
    tool = np.empty((n, 2), dtype=np.int64)
    for k_phase, ph_spec in enumerate(spec.phases):
        m = sub == k_phase
        tool[m, 0] = TOOLS.index(ph_spec.tools[0])
        tool[m, 1] = TOOLS.index(ph_spec.tools[1])

    def frame(tt: float) -> int:
        return int(min(n - 1, max(0, np.ceil(tt * rate - 1e-9))))

    marks: dict[str, int] = {}
    for k_phase, name in enumerate(spec.subtask_names):
        idx = np.flatnonzero(sub == k_phase)
        if len(idx):
            marks[f"{name}_start"] = int(idx[0])
            marks[f"{name}_end"] = int(idx[-1])
    for s in segments:
        s["start"] = frame(s["t_start"])
        s["end"] = max(s["start"], frame(s["t_end"]) - 1)
    ev = [Event(float(tt), kind, arm, tuple(float(x) for x in pos), {"frame": frame(tt)})
          for tt, kind, arm, pos in sorted(events, key=lambda e: e[0])]
    meta = TrialMeta(
        subject=profile.subject,
        skill_level=profile.skill_level,
        task=task,
        trial_number=int(trial_number),
        rate_hz=rate,
        subtask_names=spec.subtask_names,
        primitive_names=spec.primitive_names(),
        landmarks=marks,
        extra={
            "generator": "iras_drake.data.synthetic",
            "skill": profile.skill,
            "profile": asdict(profile),
            "n_primitives_true": spec.n_primitives(),
            "segments": segments,
            "tools": {arm: [p.tools[i] for p in spec.phases] for i, arm in enumerate(ARMS)},
        },
    )
    return Trial(time=t, measured_js=q, measured_jv=jv, measured_cp=cp, measured_cf=cf, footswitch=fs_any,
                 tool_id=tool, meta=meta, subtask=sub.astype(np.int64), primitive=prim, events=ev)


# --- cohorts ---------------------------------------------------------------------------------

#: The thesis' cohorts: name -> list of (subject, skill, seed, n_trials, task).
COHORTS: dict[str, list[tuple[str, float, int, int, str]]] = {
    "tissue_division": [("S1", 0.85, 101, 22, "tissue_division")],
    "clip_deployment": [("S2", 0.85, 102, 22, "clip_deployment"), ("S3", 0.80, 103, 24, "clip_deployment")],
    "cholecystectomy_expert": [("expert", 1.0, 200, 10, "cholecystectomy")],
    "cholecystectomy_trainees": [
        (f"T{i + 1:02d}", float(s), 300 + i, 10, "cholecystectomy")
        for i, s in enumerate([0.55, 0.20, 0.40, 0.10, 0.65, 0.30, 0.45, 0.05, 0.60, 0.25, 0.35, 0.15])
    ],
}


def cohort_profiles(name: str) -> list[tuple[SurgeonProfile, int, str]]:
    """``(profile, n_trials, task)`` of each subject of a cohort."""
    if name not in COHORTS:
        raise KeyError(f"cohort = {name!r}: unknown; known: {sorted(COHORTS)}")
    return [(make_profile(s, k, seed), n, task) for s, k, seed, n, task in COHORTS[name]]


def cohort(name: str, rate_hz: float | None = None) -> list[Trial]:
    """Every trial of one of the thesis' cohorts (:data:`COHORTS`), subject by subject."""
    return [generate_trial(task, prof, i, rate_hz)
            for prof, n, task in cohort_profiles(name) for i in range(n)]
