"""``jigsaws_like``: synthetic da Vinci Suturing recordings in the JIGSAWS layout (frozen generator).

The closest stand-in for real recordings a developer has. It is frozen at :data:`VERSION`: it is
never changed to make a recogniser or a score win (a change is a new version, announced by the
benchmarks that print it). Properties real recordings have, reproduced here:

* 30 Hz, 76 columns: master left/right and patient-side left/right blocks of tip position (m),
  rotation matrix (row by row), linear velocity (m/s), angular velocity (rad/s), gripper angle (rad)
  (:mod:`iras_drake.data.cohorts.layout`);
* patient-side gripper angles from about -1.3 to 0.54 rad, most frames negative (closed on the
  needle); the master grippers in their own range;
* roll about the shaft near +-pi for the right instrument of half of the subjects, so the angle
  read from the rotation wraps;
* a per-subject set-up (port placement): a rotation of 10-25 deg about a random axis and an offset
  of a few cm applied to every recorded pose of that subject, plus per-subject port positions, so
  absolute orientation identifies the subject, not the gesture;
* bimanual gestures G1-G11 of Suturing drawn from a grammar (:data:`GRAMMAR`), both hands labelled
  at once; durations log-normal with skill-dependent means (novices about 1.7x an expert) and
  spread; kinematics that overlap between gestures (per-occurrence target scatter of 6-10 mm, a
  per-subject technique bias, an idle hand drifting, transcription boundaries jittered by a few
  frames as a human annotator would place them, hesitation pauses in novice trials);
* rare gestures (G9, G10: a few short segments in the task); unlabelled frames before the first
  and after the last gesture;
* gaps of the release: one empty kinematics file, one trial missing from the meta file, one trial
  without a transcription;
* 8 subjects (B-I, JIGSAWS' skill levels for Suturing) x 5 trials of 1-3 minutes, about 120k frames.

``scale`` < 1 shortens every trial's target duration (gestures keep their durations) and
``trials_per_subject`` takes the first trials of every subject: the same generator, smaller, for
tests. The gaps sit on trial 2 of subjects B, H and I so that every size keeps them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from iras_drake.data.cohorts.layout import (
    RATE_HZ,
    LayoutTrial,
    angular_velocity,
    kinematics_columns,
    write_jigsaws_layout,
)

VERSION = "jigsaws_like/1"
TASK = "Suturing"
#: Subject letter -> self-proclaimed skill (JIGSAWS Suturing).
SUBJECTS: dict[str, str] = {"B": "N", "C": "I", "D": "E", "E": "E", "F": "I", "G": "N", "H": "N", "I": "N"}
TRIALS_PER_SUBJECT = 5
EMPTY_FILE = ("H", 2)  # kinematics file written empty
NO_META = ("I", 2)  # trial left out of the meta file
NO_TRANSCRIPTION = ("B", 2)  # no transcription file
#: Target trial duration (s) by skill code, before a per-trial log-normal factor (clipped 55-160 s).
TRIAL_S = {"E": 55.0, "I": 80.0, "N": 105.0}
#: Gesture duration factor and per-segment log-normal sigma by skill code.
SKILL_SLOWDOWN = {"E": 1.0, "I": 1.35, "N": 1.7}
SKILL_SPREAD = {"E": 0.25, "I": 0.32, "N": 0.4}
SKILL_SCATTER_M = {"E": 0.006, "I": 0.008, "N": 0.010}
SKILL_JITTER_M = {"E": 0.0003, "I": 0.0006, "N": 0.001}
PAUSE_PROB = {"E": 0.02, "I": 0.08, "N": 0.18}

#: Expert mean duration per gesture, s.
DURATION_S = {"G1": 2.0, "G5": 2.5, "G8": 3.0, "G2": 3.0, "G3": 4.0, "G6": 4.0, "G4": 2.5,
              "G9": 2.5, "G10": 2.0, "G11": 4.0}
#: Gesture grammar: start distribution and transitions (G11 ends the trial when time is up).
START = {"G1": 0.85, "G5": 0.15}
GRAMMAR: dict[str, dict[str, float]] = {
    "G1": {"G5": 0.7, "G8": 0.2, "G2": 0.1},
    "G5": {"G8": 0.5, "G2": 0.5},
    "G8": {"G2": 0.85, "G3": 0.15},
    "G2": {"G3": 0.9, "G8": 0.1},
    "G3": {"G6": 0.86, "G2": 0.1, "G9": 0.04},
    "G6": {"G4": 0.76, "G2": 0.12, "G9": 0.06, "G10": 0.06},
    "G4": {"G2": 0.6, "G8": 0.4},
    "G9": {"G4": 0.6, "G6": 0.4},
    "G10": {"G4": 0.5, "G6": 0.5},
}

# Prototype of each gesture per arm (task frame, m, around the arm's anchor): end-point offset,
# roll change (rad, relative to the arm's set-up roll), gripper knots (fraction of the segment,
# angle rad), lateral bump (m) and whether the arm is active (an idle arm only drifts).
_L, _R = 0, 1
_PROTO: dict[str, tuple[dict, dict]] = {
    "G1": ({"off": (-0.005, 0.0, 0.005), "roll": 0.0, "grip": ((0, -0.35), (1, -0.35)), "active": False},
           {"off": (0.022, 0.018, 0.010), "roll": 0.2, "grip": ((0, -0.9), (0.3, 0.40), (0.85, 0.45),
                                                                (1, -0.95)), "bump": 0.006, "active": True}),
    "G5": ({"off": (-0.014, 0.0, 0.010), "roll": 0.0, "grip": ((0, -0.35), (1, -0.4)), "active": True},
           {"off": (0.004, 0.002, 0.016), "roll": 0.3, "grip": ((0, -0.95), (1, -1.05)), "bump": 0.004,
            "active": True}),
    "G8": ({"off": (-0.008, 0.006, 0.006), "roll": 0.2, "grip": ((0, -0.4), (0.3, 0.35), (0.7, -0.9),
                                                                 (1, -0.9)), "active": True},
           {"off": (0.006, 0.003, 0.006), "roll": 0.8, "grip": ((0, -1.0), (1, -0.9)), "active": True}),
    "G2": ({"off": (-0.010, 0.002, 0.004), "roll": 0.0, "grip": ((0, -0.5), (1, -0.45)), "active": False},
           {"off": (0.006, -0.010, 0.001), "roll": 0.35, "grip": ((0, -1.0), (1, -1.1)), "bump": 0.003,
            "active": True}),
    "G3": ({"off": (-0.008, 0.0, 0.002), "roll": 0.0, "grip": ((0, -0.45), (1, -0.5)), "active": False},
           {"off": (-0.004, 0.001, -0.006), "roll": 1.5, "grip": ((0, -1.1), (1, -1.15)), "bump": 0.007,
            "active": True}),
    "G6": ({"off": (-0.040, 0.018, 0.030), "roll": -0.3, "grip": ((0, 0.3), (0.2, -0.85), (1, -0.8)),
            "bump": 0.008, "active": True},
           {"off": (0.002, 0.002, 0.008), "roll": 1.2, "grip": ((0, -1.1), (0.25, 0.3), (1, 0.25)),
            "active": False}),
    "G4": ({"off": (-0.006, 0.0, 0.014), "roll": 0.1, "grip": ((0, -0.8), (0.7, -0.85), (1, 0.35)),
            "active": True},
           {"off": (0.006, 0.0, 0.014), "roll": 0.4, "grip": ((0, 0.3), (0.6, 0.45), (0.85, -0.95),
                                                             (1, -1.0)), "active": True}),
    "G9": ({"off": (-0.012, 0.004, 0.010), "roll": 0.0, "grip": ((0, -0.8), (1, -0.8)), "active": False},
           {"off": (0.030, 0.020, 0.022), "roll": 0.2, "grip": ((0, -0.4), (0.3, -0.65), (1, -0.6)),
            "bump": 0.006, "active": True}),
    "G10": ({"off": (-0.022, 0.030, 0.040), "roll": -0.2, "grip": ((0, -0.8), (1, -0.85)), "bump": 0.006,
             "active": True},
            {"off": (0.006, 0.004, 0.010), "roll": 0.2, "grip": ((0, 0.25), (1, 0.3)), "active": False}),
    "G11": ({"off": (-0.050, 0.0, 0.040), "roll": 0.0, "grip": ((0, -0.8), (0.3, 0.3), (1, 0.3)),
             "bump": 0.005, "active": True},
            {"off": (0.050, 0.0, 0.040), "roll": 0.0, "grip": ((0, -0.6), (0.3, 0.35), (1, 0.3)),
             "bump": 0.005, "active": True}),
}
_ANCHOR = (np.array([-0.03, 0.0, 0.0]), np.array([0.03, 0.0, 0.0]))  # task frame, m
_PORT = (np.array([-0.09, -0.05, 0.13]), np.array([0.09, -0.05, 0.13]))
_BASE = (np.array([0.06, 0.02, -0.10]), np.array([-0.05, 0.03, -0.11]))  # each PSM's own base offset
_MASTER_SCALE = 3.0  # master motion / patient-side motion (da Vinci 3:1 scaling)
_MASTER_BASE = (np.array([-0.25, -0.04, -0.35]), np.array([0.25, -0.04, -0.36]))


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _minjerk(s: np.ndarray) -> np.ndarray:
    return 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5


class _Subject:
    """A subject's set-up (port placement) and technique: fixed over their trials."""

    def __init__(self, letter: str, index: int, seed: int):
        rng = np.random.default_rng([seed, 1000 + index])
        self.letter, self.code = letter, SUBJECTS[letter]
        self.r_setup = _axis_angle(rng.normal(size=3), np.deg2rad(rng.uniform(10, 25)))
        self.t_setup = rng.normal(0, 0.02, size=3)
        self.ports = [p + rng.normal(0, 0.015, size=3) for p in _PORT]
        wraps = index % 2 == 0  # half the subjects hold the right instrument rolled near +-pi
        self.roll0 = [rng.uniform(-0.8, 0.8), (np.pi - 0.3 + rng.normal(0, 0.1)) if wraps
                      else rng.uniform(-1.0, 1.0)]
        self.bias = {g: [rng.normal(0, 0.004, size=3) for _ in range(2)] for g in _PROTO}
        self.speed = float(np.exp(rng.normal(0, 0.1)))
        self.r_master = _axis_angle(rng.normal(size=3), np.deg2rad(rng.uniform(5, 15)))


def _sequence(subj: _Subject, rng: np.random.Generator, target_s: float) -> list[tuple[str, int]]:
    """Gestures and their lengths (frames) until about ``target_s`` seconds, ending with G11."""
    code = subj.code

    def dur(g: str) -> int:
        mean = DURATION_S[g] * SKILL_SLOWDOWN[code] * subj.speed
        s = SKILL_SPREAD[code]
        return max(int(round(RATE_HZ * mean * np.exp(rng.normal(-0.5 * s * s, s)))), 8)

    names = list(START)
    g = str(rng.choice(names, p=[START[k] for k in names]))
    out, total = [], 0
    end_len = dur("G11")
    while True:
        n = dur(g)
        out.append((g, n))
        total += n
        if total + end_len >= target_s * RATE_HZ and g in ("G6", "G4"):
            break
        nxt = GRAMMAR[g]
        keys = list(nxt)
        g = str(rng.choice(keys, p=np.array([nxt[k] for k in keys]) / sum(nxt.values())))
    out.append(("G11", end_len))
    return out


def _knots(knots, n: int) -> np.ndarray:
    f = np.array([k[0] for k in knots], float)
    v = np.array([k[1] for k in knots], float)
    s = np.linspace(0.0, 1.0, n)
    # smooth steps between knots
    idx = np.clip(np.searchsorted(f, s, side="right") - 1, 0, len(f) - 2)
    w = np.clip((s - f[idx]) / np.maximum(f[idx + 1] - f[idx], 1e-9), 0, 1)
    return v[idx] + (v[idx + 1] - v[idx]) * _minjerk(w)


def _trial(subj: _Subject, number: int, seed: int, scale: float) -> tuple[np.ndarray, list]:
    """Kinematics ``(N, 76)`` and transcription of one trial."""
    rng = np.random.default_rng([seed, ord(subj.letter), number])
    code = subj.code
    target = float(np.clip(TRIAL_S[code] * np.exp(rng.normal(0, 0.12)), 55.0, 160.0)) * scale
    seq = _sequence(subj, rng, target)
    lead = int(RATE_HZ * rng.uniform(1.0, 3.0))
    trail = int(RATE_HZ * rng.uniform(1.0, 2.5))
    # hesitation pauses inside segments (labelled with their gesture)
    plan = []
    for g, n in seq:
        pause = int(RATE_HZ * rng.uniform(0.5, 1.5)) if rng.random() < PAUSE_PROB[code] else 0
        plan.append((g, n + pause, pause))
    n_total = lead + sum(n for _, n, _ in plan) + trail
    pos = np.zeros((2, n_total, 3))
    roll = np.zeros((2, n_total))
    grip = np.zeros((2, n_total))
    scatter = SKILL_SCATTER_M[code]
    cur_p = [a + rng.normal(0, 0.003, 3) for a in _ANCHOR]
    cur_r = [0.0, 0.0]
    cur_g = [-0.35, -0.9]
    for a in range(2):
        pos[a, :lead] = cur_p[a]
        roll[a, :lead] = cur_r[a]
        grip[a, :lead] = cur_g[a]
    t0 = lead
    segments = []
    for g, n, pause in plan:
        segments.append((t0, t0 + n - 1, g))
        for a in range(2):
            proto = _PROTO[g][a]
            sl = slice(t0, t0 + n)
            if pause:  # still before moving
                pos[a, t0:t0 + pause] = cur_p[a]
                roll[a, t0:t0 + pause] = cur_r[a]
                grip[a, t0:t0 + pause] = cur_g[a]
                sl = slice(t0 + pause, t0 + n)
            m = sl.stop - sl.start
            if proto["active"]:
                end = _ANCHOR[a] + np.asarray(proto["off"]) + subj.bias[g][a] + rng.normal(0, scatter, 3)
            else:
                end = cur_p[a] + rng.normal(0, 0.002, 3)
            s = _minjerk(np.linspace(0, 1, m))
            path = cur_p[a][None] + (end - cur_p[a])[None] * s[:, None]
            bump = proto.get("bump", 0.0) * rng.uniform(0.5, 1.5)
            if bump:
                d = end - cur_p[a]
                perp = np.cross(d, rng.normal(size=3))
                perp /= max(np.linalg.norm(perp), 1e-12)
                path += bump * np.sin(np.pi * np.linspace(0, 1, m))[:, None] ** 2 * perp[None]
            pos[a, sl] = path
            r_end = proto["roll"] + rng.normal(0, 0.2) if proto["active"] else cur_r[a] + rng.normal(0, 0.05)
            roll[a, sl] = cur_r[a] + (r_end - cur_r[a]) * s
            knots = list(proto["grip"])
            knots[0] = (0.0, cur_g[a])
            gk = _knots(knots, m) + rng.normal(0, 0.05)
            grip[a, sl] = gk
            cur_p[a], cur_r[a], cur_g[a] = end, r_end, float(gk[-1])
        t0 += n
    for a in range(2):
        pos[a, t0:] = cur_p[a]
        roll[a, t0:] = cur_r[a]
        grip[a, t0:] = cur_g[a]
    # jitter (AR(1), tremor-like) and sensor noise
    jit = SKILL_JITTER_M[code]
    noise = rng.normal(0, 1, size=(2, n_total, 3))
    from scipy.signal import lfilter

    noise = lfilter([np.sqrt(1 - 0.9 ** 2)], [1, -0.9], noise, axis=1) * jit
    pos = pos + noise
    roll = roll + lfilter([0.1], [1, -0.9], rng.normal(0, 0.05, size=(2, n_total)), axis=1)
    grip = np.clip(grip + rng.normal(0, 0.01, size=grip.shape), -1.3, 0.54)
    blocks = {}
    for a, side in enumerate(("left", "right")):
        p_task = pos[a]
        z = p_task - subj.ports[a][None]
        z /= np.linalg.norm(z, axis=1, keepdims=True)
        up = np.array([0.0, 1.0, 0.0])
        x0 = up[None] - (z @ up)[:, None] * z
        x0 /= np.linalg.norm(x0, axis=1, keepdims=True)
        y0 = np.cross(z, x0)
        th = subj.roll0[a] + roll[a]
        x = np.cos(th)[:, None] * x0 + np.sin(th)[:, None] * y0
        y = np.cross(z, x)
        r_task = np.stack([x, y, z], axis=2)  # columns: tool axes in the task frame
        r_rec = np.einsum("ij,njk->nik", subj.r_setup, r_task)
        p_rec = p_task @ subj.r_setup.T + subj.t_setup + _BASE[a]
        vel = np.gradient(p_rec, 1.0 / RATE_HZ, axis=0) + rng.normal(0, 0.002, size=p_rec.shape)
        om = angular_velocity(r_rec, RATE_HZ) + rng.normal(0, 0.02, size=p_rec.shape)
        blocks[f"patient_{side}"] = {"pos": p_rec, "rot": r_rec, "vel": vel, "angvel": om, "grip": grip[a]}
        pm = (p_task - _ANCHOR[a]) * _MASTER_SCALE @ subj.r_master.T + _MASTER_BASE[a]
        rm = np.einsum("ij,njk->nik", subj.r_master, r_task)
        gm = 0.35 + 0.45 * grip[a] + rng.normal(0, 0.01, size=n_total)
        blocks[f"master_{side}"] = {
            "pos": pm, "rot": rm,
            "vel": np.gradient(pm, 1.0 / RATE_HZ, axis=0) + rng.normal(0, 0.005, pm.shape),
            "angvel": angular_velocity(rm, RATE_HZ) + rng.normal(0, 0.02, size=pm.shape), "grip": gm}
    kin = kinematics_columns(blocks)
    # an annotator's boundaries: jittered by a few frames, order kept; 1-based inclusive
    trans = []
    starts = [s for s, _, _ in segments] + [segments[-1][1] + 1]
    jit_b = [starts[0]] + [int(b + np.round(rng.normal(0, 4))) for b in starts[1:-1]] + [starts[-1]]
    for k in range(1, len(jit_b)):
        jit_b[k] = max(jit_b[k], jit_b[k - 1] + 2)
    jit_b[-1] = min(jit_b[-1], n_total)
    for k, (_, _, g) in enumerate(segments):
        s, e = jit_b[k], jit_b[k + 1] - 1
        if e >= s:
            trans.append((s + 1, e + 1, g))
    return kin, trans


def _grs(code: str, rng: np.random.Generator) -> list[float]:
    lo, hi = {"E": (3.5, 5.0), "I": (2.5, 4.0), "N": (1.5, 3.0)}[code]
    items = [float(np.clip(np.round(rng.uniform(lo, hi)), 1, 5)) for _ in range(6)]
    return [float(sum(items)), *items]


def trials(scale: float = 1.0, trials_per_subject: int = TRIALS_PER_SUBJECT, seed: int = 0
           ) -> list[LayoutTrial]:
    """Every trial of the cohort (gaps included) as :class:`LayoutTrial` objects."""
    if not 0 < scale <= 1.0:
        raise ValueError(f"scale = {scale!r}: must be in (0, 1]")
    if not 1 <= trials_per_subject <= TRIALS_PER_SUBJECT:
        raise ValueError(f"trials_per_subject = {trials_per_subject!r}: must be 1..{TRIALS_PER_SUBJECT}")
    out = []
    for i, letter in enumerate(SUBJECTS):
        subj = _Subject(letter, i, seed)
        for k in range(1, trials_per_subject + 1):
            name = f"{TASK}_{letter}{k:03d}"
            kin, trans = _trial(subj, k, seed, scale)
            grs = _grs(subj.code, np.random.default_rng([seed, ord(letter), k, 7]))
            out.append(LayoutTrial(
                name=name, kinematics=None if (letter, k) == EMPTY_FILE else kin,
                segments=None if (letter, k) == NO_TRANSCRIPTION else trans,
                skill_code=None if (letter, k) == NO_META else subj.code, grs=grs))
    return out


def write(out_dir: str | Path, scale: float = 1.0, trials_per_subject: int = TRIALS_PER_SUBJECT,
          seed: int = 0) -> dict:
    """Write the cohort as ``out_dir/Suturing``; returns a summary (folder, trials, frames, gaps)."""
    ts = trials(scale, trials_per_subject, seed)
    folder = write_jigsaws_layout(out_dir, TASK, ts)
    frames = sum(0 if t.kinematics is None else len(t.kinematics) for t in ts)
    return {"version": VERSION, "folder": str(folder), "trials": len(ts), "frames": int(frames),
            "duration_s": frames / RATE_HZ, "empty_file": f"{TASK}_{EMPTY_FILE[0]}{EMPTY_FILE[1]:03d}",
            "not_in_meta": f"{TASK}_{NO_META[0]}{NO_META[1]:03d}",
            "no_transcription": f"{TASK}_{NO_TRANSCRIPTION[0]}{NO_TRANSCRIPTION[1]:03d}"}
