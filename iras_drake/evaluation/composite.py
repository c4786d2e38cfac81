"""A composite skill score built to survive few experts (directions fixed, weights shrunk to equal).

Features per trial (:data:`FEATURES`), each with a direction fixed in advance from the literature
(+1: higher is more skilled, -1: lower is), never learned from the data:

=================  ===  ===============================================================================
feature            dir  definition (SI units)
=================  ===  ===============================================================================
time               -1   task time, s (shorter is better: Datta et al. 2001; Reiley et al. 2011)
path_length        -1   tip path length of both tools, m (economy of motion: da Vinci skills simulator)
smoothness         -1   log RMS jerk of the tips, mean of both tools, log(m/s^3) (Hogan and Sternad
                        2009: smoother movements have less jerk)
economy            +1   straightness: net tip displacement over path length in 1 s windows, mean of
                        both tools, 0..1 (direct moves are economical)
bimanual           +1   correlation of the two tips' speeds (Fard et al. 2018: bimanual dexterity)
gripper            -1   gripper-angle travel of both handles per minute, rad/min (fewer needless
                        openings)
rotation           -1   roll travel about the shaft of both tools per minute, rad/min: orientation
                        enters only as change within the trial, never as an absolute angle
expert_hmm         +1   per-frame log-likelihood under the expert HMMs without orientation features,
                        nats/frame (thesis 6.1.1), from models that exclude the fold's held-out user
=================  ===  ===============================================================================

Fitting (leave-one-user-out, :func:`composite_louo`): for each held-out user, the features of the
other users' trials give a mean and standard deviation (the training fold's standardisation, so
scores from different folds share one scale); each feature's fitted weight is its standardised
expert-minus-novice difference of subject means in that fold, oriented by the fixed direction and
clipped at zero (a feature that disagrees with its literature direction gets no weight, never a
negative one), normalised to sum 1; the weight used is ``(1 - a) x equal + a x fitted`` with
``a = n / (n + prior_strength)`` and ``n`` the experts and novices of the fold (shrinkage towards
equal weights; with two experts the weights stay close to equal). The score of a trial is
``sum_j w_j dir_j z_j``; ``w_j dir_j z_j`` is feature j's contribution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from iras_drake.conventions import N_ARM_JOINTS
from iras_drake.data.trial import Trial
from iras_drake.evaluation.metrics import path_length, rms_jerk

#: name -> (direction, unit, description)
FEATURES: dict[str, tuple[int, str, str]] = {
    "time": (-1, "s", "task time"),
    "path_length": (-1, "m", "tip path length, both tools"),
    "smoothness": (-1, "log(m/s^3)", "log RMS jerk, mean of both tools"),
    "economy": (+1, "-", "straightness in 1 s windows"),
    "bimanual": (+1, "-", "correlation of the two tips' speeds"),
    "gripper": (-1, "rad/min", "gripper-angle travel per minute"),
    "rotation": (-1, "rad/min", "roll travel per minute"),
    "expert_hmm": (+1, "nats/frame", "expert-HMM log-likelihood per frame, no orientation"),
}
#: Pseudo-subjects of the equal-weight prior (fixed in advance, not tuned).
PRIOR_STRENGTH = 8.0


def _straightness(p: np.ndarray, t: np.ndarray, window_s: float = 1.0) -> float:
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    w = max(1, int(round(window_s / dt)))
    if len(p) <= w:
        w = len(p) - 1
    if w < 1:
        return math.nan
    step = np.linalg.norm(np.diff(p, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(step)])
    arc = cum[w:] - cum[:-w]
    chord = np.linalg.norm(p[w:] - p[:-w], axis=1)
    ok = arc > 1e-6
    return float(np.mean(chord[ok] / arc[ok])) if ok.any() else math.nan


def motion_features(trial: Trial) -> dict[str, float]:
    """The motion features of :data:`FEATURES` (all but ``expert_hmm``) of one trial."""
    t = np.asarray(trial.time, float)
    tips = trial.tip_positions()
    minutes = max(trial.duration_s, 1e-9) / 60.0
    js = np.asarray(trial.measured_js, float)
    grip = sum(float(np.abs(np.diff(js[:, a * N_ARM_JOINTS + 4])).sum()) for a in (0, 1))
    roll = sum(float(np.abs(np.diff(js[:, a * N_ARM_JOINTS + 2])).sum()) for a in (0, 1))
    speed = [np.linalg.norm(np.diff(tips[:, a], axis=0), axis=1) / np.diff(t) for a in (0, 1)]
    if len(t) > 2 and np.std(speed[0]) > 0 and np.std(speed[1]) > 0:
        bim = float(np.corrcoef(speed[0], speed[1])[0, 1])
    else:
        bim = math.nan
    jerk = [rms_jerk(trial, a) for a in (0, 1)]
    return {
        "time": float(trial.duration_s),
        "path_length": path_length(trial, 0) + path_length(trial, 1),
        "smoothness": float(np.mean([math.log(max(j, 1e-9)) for j in jerk])),
        "economy": float(np.nanmean([_straightness(tips[:, a], t) for a in (0, 1)])),
        "bimanual": bim,
        "gripper": grip / minutes,
        "rotation": roll / minutes,
    }


@dataclass
class Fold:
    """One leave-one-user-out fold of the composite: who it held out and who it was fitted on."""

    held_out: str
    train_subjects: list[str]
    hmm_model_subjects: list[str]  # every subject whose trials trained an HMM used in this fold
    mean: dict[str, float]
    std: dict[str, float]
    fitted: dict[str, float]
    weights: dict[str, float]
    shrinkage: float
    dropped: list[str] = field(default_factory=list)


def fold_weights(
    z: np.ndarray,
    is_expert: np.ndarray,
    is_novice: np.ndarray,
    subjects: np.ndarray,
    prior_strength: float = PRIOR_STRENGTH,
) -> tuple[np.ndarray, np.ndarray, float]:
    """``(weights, fitted, a)`` from oriented, standardised training features ``z (n, p)``.

    Fitted weight: clipped standardised difference of subject means (experts minus novices).
    """
    p = z.shape[1]
    eq = np.full(p, 1.0 / p)
    ex = sorted(set(subjects[is_expert]))
    nv = sorted(set(subjects[is_novice]))
    if not ex or not nv:
        return eq, np.full(p, np.nan), 0.0
    me = np.array([z[subjects == s].mean(axis=0) for s in ex])
    mn = np.array([z[subjects == s].mean(axis=0) for s in nv])
    diff = np.clip(me.mean(axis=0) - mn.mean(axis=0), 0.0, None)
    fitted = diff / diff.sum() if diff.sum() > 0 else eq
    a = (len(ex) + len(nv)) / (len(ex) + len(nv) + prior_strength)
    return (1 - a) * eq + a * fitted, fitted, float(a)


def composite_louo(
    subjects: list[str],
    levels: list[str],
    motion: list[dict[str, float]],
    hmm_feature,
    hmm_members,
    prior_strength: float = PRIOR_STRENGTH,
    features: tuple[str, ...] | None = None,
):
    """Leave-one-user-out composite scores.

    ``subjects``/``levels``/``motion``: per trial. ``hmm_feature(held_out, i)`` is the expert-HMM
    feature of trial ``i`` in the fold that holds out ``held_out`` (NaN when no model is possible);
    ``hmm_members(held_out, i)`` the subjects of the models behind it. Returns ``(scores (n,),
    contributions (n, p), names, folds)``.
    """
    names = list(features or FEATURES)
    subj = np.asarray(subjects)
    lv = np.asarray(levels)
    n = len(subj)
    scores = np.full(n, np.nan)
    contrib = np.full((n, len(names)), np.nan)
    folds: list[Fold] = []
    for x in sorted(set(subjects)):
        test = np.flatnonzero(subj == x)
        train = np.flatnonzero(subj != x)
        if len(train) < 2:
            continue
        raw = np.full((n, len(names)), np.nan)
        members: set[str] = set()
        for j, f in enumerate(names):
            if f == "expert_hmm":
                for i in np.concatenate([train, test]):
                    raw[i, j] = hmm_feature(x, int(i))
                    members |= set(hmm_members(x, int(i)))
            else:
                raw[:, j] = [m[f] for m in motion]
        keep = [
            j
            for j in range(len(names))
            if np.all(np.isfinite(raw[train, j]))
            and np.all(np.isfinite(raw[test, j]))
            and np.std(raw[train, j]) > 0
        ]
        dropped = [names[j] for j in range(len(names)) if j not in keep]
        mu = raw[train][:, keep].mean(axis=0)
        sd = raw[train][:, keep].std(axis=0, ddof=1)
        dirs = np.array([FEATURES[names[j]][0] for j in keep], float)
        z = (raw[:, keep] - mu) / sd * dirs
        w, fitted, a = fold_weights(
            z[train], lv[train] == "expert", lv[train] == "novice", subj[train], prior_strength
        )
        c = z[test] * w
        scores[test] = c.sum(axis=1)
        contrib[np.ix_(test, keep)] = c
        folds.append(
            Fold(
                x,
                sorted(set(subj[train].tolist())),
                sorted(members),
                {names[j]: float(m) for j, m in zip(keep, mu, strict=True)},
                {names[j]: float(s) for j, s in zip(keep, sd, strict=True)},
                {names[j]: float(f) for j, f in zip(keep, fitted, strict=True)},
                {names[j]: float(v) for j, v in zip(keep, w, strict=True)},
                a,
                dropped,
            )
        )
    return scores, contrib, names, folds
