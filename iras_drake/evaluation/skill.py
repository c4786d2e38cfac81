"""Skill evaluation on any dataset: several experts, any label layer, correct groups, honest baselines.

:func:`evaluate_skill` is the business logic of ``iras evaluate``. Given trials (declared levels,
optionally explicit groups) and the expert subjects, it

1. builds expert HMMs (thesis 6.1.1) on the chosen label layer (subtasks, gestures or whole trials;
   :func:`iras_drake.evaluation.expert_model.choose_layer`) with every scored user left out of every
   model it is scored with (:class:`~iras_drake.evaluation.louo.ModelPool`; asymmetric by default,
   symmetric on request), with all features of eq 6.1 and with orientation removed;
2. scores every trial: eq 6.1 per-frame log-likelihood, Megali's S_m (eq 2.26), trial duration and
   path length alone (baselines), and the composite of :mod:`~iras_drake.evaluation.composite`
   (leave-one-user-out, training-fold standardisation, shrinkage towards equal weights);
3. compares the named groups (:mod:`~iras_drake.evaluation.groups`) with AUCs and Spearman
   correlations (bootstrap intervals, subjects resampled within groups), Welch tests over trials and
   over subject means, effect sizes, and trainees per group for a chosen power
   (:mod:`~iras_drake.evaluation.power`);
4. states which score beats duration, by how much, and whether the difference is inside the
   bootstrap interval; checks leave-one-user-out on the record of every score.

Every score is oriented so that higher means more skilled (duration, path length and S_m negated).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from iras_drake.data.trial import Trial
from iras_drake.errors import ConfigError, DatasetError, ModelError
from iras_drake.evaluation.composite import FEATURES, PRIOR_STRENGTH, composite_louo, motion_features
from iras_drake.evaluation.expert_model import ExpertModelConfig, choose_layer, trials_without_layer
from iras_drake.evaluation.features import IDENTITY_BEARING
from iras_drake.evaluation.groups import LEVELS, Groups, assign_groups
from iras_drake.evaluation.louo import ModelPool, check_leave_user_out
from iras_drake.evaluation.metrics import METRIC_UNITS, trial_metrics
from iras_drake.evaluation.power import effect_size, trainees_per_group
from iras_drake.evaluation.stats import auc, bootstrap_by_subject, mean_sd, spearman, t_test
from iras_drake.threads import pinned

#: Scores in report order, with what they are (all oriented: higher = more skilled).
SCORES: dict[str, str] = {
    "composite": "composite of motion metrics and expert-HMM likelihood (leave-one-user-out)",
    "eq6_1": "expert-HMM log-likelihood per frame, eq 6.1 features without orientation",
    "eq6_1_orientation": "expert-HMM log-likelihood per frame, all eq 6.1 features (absolute orientation: "
    "identifies the set-up, shown as a warning)",
    "megali": "Megali's normalised score S_m (eq 2.26), negated, features without orientation",
    "duration": "baseline: trial duration alone, negated",
    "path_length": "baseline: path length of both tips alone, negated",
}
FULL, NO_ORIENTATION = "eq6.1", "no_identity"


@dataclass
class SkillConfig:
    """What :func:`evaluate_skill` does; see the module docstring."""

    expert_subjects: tuple[str, ...]
    labels: str = "auto"
    symmetric: bool = False
    model: ExpertModelConfig = field(default_factory=ExpertModelConfig)
    orientation_scores: bool = True
    n_boot: int = 2000
    prior_strength: float = PRIOR_STRENGTH
    plan_power: float | None = None
    alpha: float = 0.05
    seed: int = 0

    def __post_init__(self) -> None:
        self.expert_subjects = tuple(self.expert_subjects)
        if not self.expert_subjects:
            raise ConfigError("name at least one expert subject", field="expert_subjects", value=())
        if self.plan_power is not None and not 0 < self.plan_power < 1:
            raise ConfigError("must be in (0, 1)", field="plan_power", value=self.plan_power)
        if not 0 < self.alpha < 1:
            raise ConfigError("must be in (0, 1)", field="alpha", value=self.alpha)
        if self.n_boot < 100:
            raise ConfigError("must be >= 100", field="n_boot", value=self.n_boot)


@dataclass
class SkillEvaluation:
    """Everything the report shows (plain data; :meth:`to_json`)."""

    config: dict
    layer: str
    experts: list[str]
    groups: Groups
    trials: list[dict]  # per scored trial: subject, level, group, order, duration, truth, grs, scores
    scores: dict[str, list[float]]  # oriented, per scored trial
    model_subject_metrics: list[dict[str, float]]
    metrics: list[dict[str, float]]
    comparisons: list[dict]
    correlations: dict[str, dict]
    statement: dict
    composite: dict
    power: list[dict]
    notes: list[str]
    leave_user_out_checked: bool
    timings_s: dict[str, float]
    models: dict = field(default_factory=dict)  # feature set -> model of every expert (not in JSON)

    def group_names(self) -> list[str]:
        """Scored groups shown in the tables: levels present, then explicit groups."""
        levels = [lv for lv in LEVELS if any(t["level"] == lv for t in self.trials)]
        explicit = sorted({t["group"] for t in self.trials} - set(LEVELS) - {"unknown", "mixed"})
        return levels + explicit

    def metric_table(self) -> dict:
        """Per metric: ``{group: (mean, sd, n)}`` over the scored trials of each group, and
        ``"model subjects"`` over all trials of the expert-model subjects (a separate row)."""
        out = {}
        for m in METRIC_UNITS:
            row = {}
            for g in self.group_names():
                v = [
                    r[m]
                    for r, t in zip(self.metrics, self.trials, strict=True)
                    if g in (t["level"], t["group"])
                ]
                row[g] = (*mean_sd(v), len(v))
            v = [r[m] for r in self.model_subject_metrics]
            row["model subjects"] = (*mean_sd(v), len(v))
            out[m] = row
        return out

    def to_json(self) -> dict:
        """Plain data."""
        return {
            "config": self.config,
            "labels": self.layer,
            "expert_subjects": self.experts,
            "groups": self.groups.to_json(),
            "scored_groups": self.group_names(),
            "n_scored_trials": len(self.trials),
            "trials": self.trials,
            "metric_table": {
                m: {g: list(v) for g, v in row.items()} for m, row in self.metric_table().items()
            },
            "comparisons": self.comparisons,
            "correlations": self.correlations,
            "statement": self.statement,
            "composite": self.composite,
            "power": self.power,
            "notes": self.notes,
            "leave_user_out_checked": self.leave_user_out_checked,
            "timings_s": self.timings_s,
        }

    def comparison(self, a: str, b: str) -> dict | None:
        """The comparison ``a`` vs ``b`` (None when not listed)."""
        return next((c for c in self.comparisons if c["a"] == a and c["b"] == b), None)


def _order(trials: list[Trial]) -> list[tuple[int, str]]:
    """Session order of each trial from the data: ``test_session`` when recorded, else the rank of
    the trial number among the subject's trials."""
    out = []
    for t in trials:
        ex = t.meta.extra or {}
        if "test_session" in ex:
            out.append((int(ex["test_session"]), "recorded test session"))
        else:
            mine = sorted(int(u.meta.trial_number) for u in trials if u.meta.subject == t.meta.subject)
            out.append((mine.index(int(t.meta.trial_number)) + 1, "rank of the trial number"))
    return out


def _mean_of_known(values) -> float | None:
    """Mean of the values that are not None/NaN (None when there are none)."""
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    return float(np.mean(v)) if v else None


def _finite(x) -> float | None:
    return float(x) if x is not None and math.isfinite(float(x)) else None


def evaluate_skill(
    trials: list[Trial], config: SkillConfig, explicit_groups: dict[str, str] | None = None, progress=None
) -> SkillEvaluation:
    """The whole evaluation (module docstring). Bad input raises before any fitting."""
    t_start = time.perf_counter()
    if not trials:
        raise DatasetError("no trials to evaluate", field="trials", value=0)
    subjects = sorted({t.meta.subject for t in trials})
    missing = [s for s in config.expert_subjects if s not in subjects]
    if missing:
        raise DatasetError(
            f"not in the dataset; subjects: {subjects}", field="expert_subjects", value=",".join(missing)
        )
    layer = choose_layer(trials, config.labels)
    experts = sorted(config.expert_subjects)
    notes: list[str] = []
    lacking = trials_without_layer(trials, layer)
    if lacking:
        names = ", ".join(f"{t.meta.subject} #{t.meta.trial_number}" for t in lacking)
        notes.append(f"{len(lacking)} trial(s) without {layer} labels are left out: {names}.")
        drop = {id(t) for t in lacking}
        trials = [t for t in trials if id(t) not in drop]
        gone = [s for s in experts if not any(t.meta.subject == s for t in trials)]
        if gone:
            raise DatasetError(f"no trial of these experts has {layer} labels", field="expert_subjects",
                               value=",".join(gone))
    groups = assign_groups(trials, explicit_groups)
    mcfg = ExpertModelConfig(**{**vars(config.model), "labels": layer})
    n_e = len(experts)
    scored_idx = [i for i, t in enumerate(trials) if n_e >= 2 or t.meta.subject not in experts]
    if n_e == 1:
        notes.append(
            f"One expert subject ({experts[0]}): its trials train the expert model and are not "
            "scored (leave-one-user-out would leave no expert); the expert level has no scored trials."
        )
    elif not config.symmetric:
        notes.append(
            f"Asymmetric leave-one-user-out: a scored expert meets a model of {n_e - 1} expert(s), "
            f"every other trial a model of {n_e}; --symmetric scores every trial against models of "
            f"{n_e - 1} (one expert left out for everyone, averaged)."
        )
    else:
        notes.append(
            f"Symmetric form: every trial is scored against expert models of {n_e - 1} subject(s) "
            "(non-experts: the mean over the models that each leave one expert out)."
        )
    if groups.mixed:
        notes.append(
            "Subjects with mixed declared levels (left out of level comparisons): "
            + "; ".join(f"{s}: {', '.join(v)}" for s, v in groups.mixed.items())
        )
    if groups.unknown_trials:
        notes.append(
            f"{groups.unknown_trials} trial(s) have no declared level (unknown): counted, left out "
            "of level comparisons."
        )
    if not scored_idx:
        raise DatasetError(
            "every trial belongs to the one expert subject: nothing to score",
            field="expert_subjects",
            value=",".join(experts),
        )
    timings: dict[str, float] = {}
    sets = {NO_ORIENTATION: mcfg.features.without(IDENTITY_BEARING)}
    if config.orientation_scores:
        sets[FULL] = mcfg.features
    pools = {
        fs: ModelPool(
            trials, experts, ExpertModelConfig(**{**vars(mcfg), "features": f}), None, config.seed, fs
        )
        for fs, f in sets.items()
    }
    step = progress or (lambda stage, fraction: None)
    size = 1 if config.symmetric else None
    plain: dict[str, list] = {}
    with pinned():
        for fs, pool in list(pools.items()):
            t0 = time.perf_counter()
            try:
                plain[fs] = []
                for k, i in enumerate(scored_idx):
                    step(
                        f"expert HMMs and scores ({fs})",
                        0.4 * (k / len(scored_idx)) + (0.4 if fs == FULL else 0),
                    )
                    plain[fs].append(pool.score(i, frozenset(), size, megali=fs == NO_ORIENTATION))
            except ModelError as exc:
                if fs == NO_ORIENTATION:
                    raise
                notes.append(
                    f"The score with all eq 6.1 features (absolute orientation) was not computed: {exc}"
                )
                del pools[fs]
            timings[f"score_{fs}"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        motion = [motion_features(trials[i]) for i in scored_idx]
        metrics = [trial_metrics(trials[i]) for i in scored_idx]
        model_metrics = [trial_metrics(t) for t in trials if t.meta.subject in experts]
        timings["metrics"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        noid = pools[NO_ORIENTATION]
        sub = [trials[i].meta.subject for i in scored_idx]
        lev = [groups.level_of(s) for s in sub]
        csize = 2 if config.symmetric else None

        step("composite (leave-one-user-out)", 0.8)

        def hmm_feature(x: str, k: int) -> float:
            s = noid.score(scored_idx[k], frozenset({x}), csize, purpose=f"composite fold {x}")
            return s.loglik_per_frame if s is not None else math.nan

        def hmm_members(x: str, k: int) -> list[str]:
            s = noid.score(scored_idx[k], frozenset({x}), csize, purpose=f"composite fold {x}")
            return sorted({m for ms in (s.model_subjects if s else []) for m in ms})

        comp, contrib, cnames, folds = composite_louo(
            sub, lev, motion, hmm_feature, hmm_members, config.prior_strength
        )
        timings["composite"] = time.perf_counter() - t0
    checked = check_leave_user_out([p.log for p in pools.values()], folds)

    def nan(s):
        return math.nan if s is None else s

    scores = {
        "composite": comp.tolist(),
        "eq6_1": [nan(s).loglik_per_frame if s else math.nan for s in plain[NO_ORIENTATION]],
        "megali": [-s.megali if s else math.nan for s in plain[NO_ORIENTATION]],
        "duration": [-trials[i].duration_s for i in scored_idx],
        "path_length": [-(m["path_length_left"] + m["path_length_right"]) for m in metrics],
    }
    if FULL in plain:
        scores["eq6_1_orientation"] = [s.loglik_per_frame if s else math.nan for s in plain[FULL]]
    order = _order(trials)

    def union(ps) -> list[str]:
        return sorted({m for ms in ps.model_subjects for m in ms}) if ps else []

    fold_of = {f.held_out: f for f in folds}
    members = {"eq6_1": [union(p) for p in plain[NO_ORIENTATION]]}
    members["megali"] = members["eq6_1"]
    if FULL in plain:
        members["eq6_1_orientation"] = [union(p) for p in plain[FULL]]
    members["composite"] = [sorted(set(fold_of[s].train_subjects) | set(fold_of[s].hmm_model_subjects))
                            if s in fold_of else [] for s in sub]
    recs = []
    for k, i in enumerate(scored_idx):
        t = trials[i]
        ex = t.meta.extra or {}
        recs.append(
            {
                "subject": t.meta.subject,
                "trial_number": int(t.meta.trial_number),
                "level": groups.level_of(t.meta.subject),
                "group": groups.group_of(t.meta.subject),
                "order": order[i][0],
                "order_source": order[i][1],
                "duration_s": float(t.duration_s),
                "skill": _finite(ex.get("skill")),
                "grs_total": _finite(ex.get("grs_total")),
                "model_subjects": members["eq6_1"][k],
                "model_subjects_by_score": {n: m[k] for n, m in members.items()},
                "scores": {n: _finite(v[k]) for n, v in scores.items()},
                "contributions": {n: _finite(contrib[k, j]) for j, n in enumerate(cnames)},
            }
        )
    t0 = time.perf_counter()
    comparisons = _comparisons(recs, scores, metrics, groups, config)
    correlations = _correlations(recs, scores, config)
    statement = _statement(comparisons)
    power = _power(comparisons, config) if config.plan_power else []
    timings["statistics"] = time.perf_counter() - t0
    step("done", 1.0)
    composite = {
        "features": {
            n: {"direction": FEATURES[n][0], "unit": FEATURES[n][1], "what": FEATURES[n][2]} for n in cnames
        },
        "prior_strength": config.prior_strength,
        "folds": [vars(f) for f in folds],
        "mean_weights": {n: float(np.mean([f.weights.get(n, 0.0) for f in folds])) for n in cnames}
        if folds
        else {},
        "mean_contribution": {
            g: {
                n: _mean_of_known(
                    [r["contributions"][n] for r in recs if g in (r["level"], r["group"])]
                )
                for n in cnames
            }
            for g in sorted({r["level"] for r in recs} | {r["group"] for r in recs})
        },
    }
    timings["evaluate_s"] = time.perf_counter() - t_start
    cfg_json = {
        "expert_subjects": list(config.expert_subjects),
        "labels": config.labels,
        "layer": layer,
        "symmetric": config.symmetric,
        "n_boot": config.n_boot,
        "prior_strength": config.prior_strength,
        "plan_power": config.plan_power,
        "alpha": config.alpha,
        "seed": config.seed,
        "model": {k: v for k, v in vars(mcfg).items() if k != "features"}
        | {"features": mcfg.features.to_json(), "candidate_states": list(mcfg.candidate_states)},
    }
    return SkillEvaluation(
        cfg_json,
        layer,
        experts,
        groups,
        recs,
        scores,
        model_metrics,
        metrics,
        comparisons,
        correlations,
        statement,
        composite,
        power,
        notes,
        checked,
        timings,
        {fs: pool.model(frozenset()) for fs, pool in pools.items()},
    )


def _values(recs, scores, name, members):
    return [scores[name][k] for k, r in enumerate(recs) if r["subject"] in members]


def _comparisons(recs, scores, metrics, groups: Groups, cfg: SkillConfig) -> list[dict]:
    subjects = sorted({r["subject"] for r in recs})
    out = []
    for kind, a, b in groups.comparisons():
        ma, mb = groups.members(kind, a, subjects), groups.members(kind, b, subjects)
        c = {
            "kind": kind,
            "a": a,
            "b": b,
            "name": f"{a} vs {b}",
            "subjects_a": ma,
            "subjects_b": mb,
            "n_trials_a": sum(r["subject"] in ma for r in recs),
            "n_trials_b": sum(r["subject"] in mb for r in recs),
            "possible": True,
            "why": "",
            "scores": {},
            "metrics": {},
        }
        if not ma or not mb:
            c["possible"] = False
            empty = [g for g, m in ((a, ma), (b, mb)) if not m]
            c["why"] = f"not possible: no scored {' or '.join(empty)} trials"
            out.append(c)
            continue
        idx = np.array([k for k, r in enumerate(recs) if r["subject"] in ma + mb])
        subj = np.array([recs[k]["subject"] for k in idx])
        strata = np.array(["a" if s in ma else "b" for s in subj])
        for name, vals in scores.items():
            v = np.asarray(vals, float)[idx]
            c["scores"][name] = _two_groups(v, subj, strata, cfg, with_auc=True)
        dur = np.asarray(scores["duration"], float)[idx]
        for name, vals in scores.items():
            if name == "duration":
                continue
            v = np.asarray(vals, float)[idx]
            c["scores"][name]["minus_duration_auc"] = _paired_diff(v, dur, subj, strata, cfg)
        for m in METRIC_UNITS:
            v = np.array([metrics[k][m] for k in idx])
            c["metrics"][m] = _two_groups(v, subj, strata, cfg, with_auc=False)
        out.append(c)
    return out


def _auc_of(v, strata):
    pos, neg = v[strata == "a"], v[strata == "b"]
    ok_p, ok_n = pos[np.isfinite(pos)], neg[np.isfinite(neg)]
    if not len(ok_p) or not len(ok_n):
        raise ValueError("empty")
    return auc(ok_p, ok_n)


def _two_groups(v, subj, strata, cfg: SkillConfig, with_auc: bool) -> dict:
    a, b = v[strata == "a"], v[strata == "b"]
    out: dict = {"a": list(mean_sd(a)) + [int(len(a))], "b": list(mean_sd(b)) + [int(len(b))]}
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        out["why"] = "score not available for every trial"
        return out
    means = {g: [float(np.mean(v[(subj == s)])) for s in sorted(set(subj[strata == g]))] for g in ("a", "b")}
    out["d_subject_means"] = _finite(effect_size(means["a"], means["b"]))
    out["n_subjects"] = [len(means["a"]), len(means["b"])]
    if len(a) >= 2 and len(b) >= 2:
        out["welch_trials"] = t_test(a, b).to_json()
    else:
        out["welch_trials"] = None
        out["why_trials"] = f"too few trials for a t-test ({len(a)} and {len(b)}; 2 per group needed)"
    if len(means["a"]) >= 2 and len(means["b"]) >= 2:
        out["welch_subject_means"] = t_test(means["a"], means["b"]).to_json()
    else:
        out["welch_subject_means"] = None
        out["why_subjects"] = (
            f"too few subjects for a t-test over subject means ({len(means['a'])} and "
            f"{len(means['b'])}; 2 per group needed)"
        )
    if with_auc:
        out["auc"] = _auc_of(v, strata)
        lo, hi, _ = bootstrap_by_subject(
            lambda i: _auc_of(v[i], strata[i]), subj, strata, cfg.n_boot, cfg.seed
        )
        out["auc_ci95"] = [_finite(lo), _finite(hi)]
        if len(set(subj[strata == "a"])) < 2 or len(set(subj[strata == "b"])) < 2:
            out["why_ci"] = "one subject in a group: the interval resamples nothing between subjects there"
    out["_subject_means"] = means
    return out


def _paired_diff(v, dur, subj, strata, cfg: SkillConfig) -> dict:
    if not np.all(np.isfinite(v)):
        return {"diff": None, "ci95": [None, None]}
    d = _auc_of(v, strata) - _auc_of(dur, strata)
    lo, hi, _ = bootstrap_by_subject(
        lambda i: _auc_of(v[i], strata[i]) - _auc_of(dur[i], strata[i]), subj, strata, cfg.n_boot, cfg.seed
    )
    return {"diff": d, "ci95": [_finite(lo), _finite(hi)]}


def _correlations(recs, scores, cfg: SkillConfig) -> dict:
    out = {}
    for target in ("skill", "grs_total"):
        y = np.array([r[target] if r[target] is not None else math.nan for r in recs])
        if len(recs) < 3:
            out[target] = {"why": f"{len(recs)} scored trial(s); a correlation needs at least 3"}
            continue
        if not np.all(np.isfinite(y)) or len(set(y.tolist())) < 2:
            out[target] = {
                "why": f"the trials carry no {'ground-truth skill' if target == 'skill' else 'GRS'}"
            }
            continue
        subj = np.array([r["subject"] for r in recs])
        strata = np.array([r["level"] for r in recs])
        row = {}
        for name, vals in scores.items():
            v = np.asarray(vals, float)
            if not np.all(np.isfinite(v)) or len(v) < 3:
                row[name] = {"rho": None, "ci95": [None, None]}
                continue
            lo, hi, _ = bootstrap_by_subject(
                lambda i, v=v, y=y: spearman(v[i], y[i]), subj, strata, cfg.n_boot, cfg.seed
            )
            row[name] = {"rho": spearman(v, y), "ci95": [_finite(lo), _finite(hi)]}
        out[target] = row
    return out


def _statement(comparisons: list[dict]) -> dict:
    """Which score beats duration on this data (primary comparison: the first possible one)."""
    c = next((c for c in comparisons if c["possible"]), None)
    if c is None:
        return {
            "comparison": None,
            "text": "No comparison is possible (every named comparison lacks a group): "
            "no score can be compared with duration on this data.",
            "rows": [],
        }
    rows = []
    dur_auc = c["scores"]["duration"].get("auc")
    for name, s in c["scores"].items():
        if name == "duration" or s.get("auc") is None:
            continue
        diff = s["minus_duration_auc"]
        lo, hi = diff["ci95"]
        if diff["diff"] is None or lo is None:
            verdict = "not decidable (interval unavailable)"
        elif lo > 0:
            verdict = "beats duration (the interval of the difference excludes 0)"
        elif hi < 0:
            verdict = "is beaten by duration (the interval of the difference excludes 0)"
        else:
            verdict = (
                "higher than duration, but the difference is inside the interval"
                if diff["diff"] > 0
                else "not above duration"
                + (", and the difference is inside the interval" if diff["diff"] < 0 else "")
            )
        rows.append(
            {
                "score": name,
                "auc": s["auc"],
                "auc_ci95": s["auc_ci95"],
                "minus_duration": diff["diff"],
                "minus_duration_ci95": [lo, hi],
                "verdict": verdict,
            }
        )
    beats = [r["score"] for r in rows if r["verdict"].startswith("beats")]
    text = f"On this data ({c['name']}: duration AUC {dur_auc:.2f}), " + (
        f"{', '.join(beats)} beat(s) duration with the bootstrap interval of the difference above 0."
        if beats
        else "no score beats duration with the bootstrap interval of the difference above 0."
    )
    return {"comparison": c["name"], "duration_auc": dur_auc, "rows": rows, "text": text}


def _power(comparisons: list[dict], cfg: SkillConfig) -> list[dict]:
    out = []
    for c in comparisons:
        if not c["possible"]:
            out.append({"comparison": c["name"], "possible": False, "why": c["why"], "rows": []})
            continue
        rows = []
        for kind, table in (("score", c["scores"]), ("metric", c["metrics"])):
            for name, s in table.items():
                if "_subject_means" not in s:
                    continue
                m = s["_subject_means"]
                d = effect_size(m["a"], m["b"])
                rows.append({"kind": kind, "name": name, **trainees_per_group(d, cfg.plan_power, cfg.alpha)})
        out.append(
            {
                "comparison": c["name"],
                "possible": True,
                "power": cfg.plan_power,
                "alpha": cfg.alpha,
                "rows": rows,
            }
        )
    return out
