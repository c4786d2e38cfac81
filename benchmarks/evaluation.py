"""Benchmark of the skill evaluation (thesis ch. 6): validity of the expert-HMM score and study time.

1. Expert HMMs from the built-in expert cohort (subject ``expert``, 10 trials). Held-out synthetic
   subjects (never in the model) at six skill levels 1.0 .. 0.0, two subjects per level, three
   trials each, are scored. ``skill_spearman`` is the Spearman correlation of the per-frame
   log-likelihood with the true skill; ``auc_expert_vs_novice`` the AUC of skill-1.0 trials against
   skill-0.0 trials. The headline score uses the features of eq 6.1 with the identity-bearing
   (orientation) groups removed (docs/architecture.md); the score with all features, Megali's S_m and the
   baseline -- trial duration alone, measured on the same trials in the same run -- are printed beside it.
2. ``study_s``: wall time of the whole simulated technical-evaluation study (6.1.2 defaults: 1 expert
   x 10 trials, 12 trainees in groups A/B, 5 training+practice cycles, 10 tests; expert HMMs with
   states by cross-validation, scores, metrics, statistics).

Last line: one JSON object.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np


def log(msg: str) -> None:
    print(f"[bench] {msg}", file=sys.stderr, flush=True)


def skill_validity() -> dict:
    from iras_drake.data.synthetic import cohort, generate_trial, make_profile
    from iras_drake.evaluation.expert_model import ExpertModel, ExpertModelConfig
    from iras_drake.evaluation.features import IDENTITY_BEARING, FeatureConfig
    from iras_drake.evaluation.stats import auc, spearman

    expert = cohort("cholecystectomy_expert")
    levels = [1.0, 0.8, 0.6, 0.4, 0.2, 0.0]
    trials = []
    for i, s in enumerate(levels * 2):
        prof = make_profile(f"H{i:02d}", s, 5000 + i)
        trials += [generate_trial("cholecystectomy", prof, j) for j in range(3)]
    skill = np.array([t.meta.extra["skill"] for t in trials])
    dur = np.array([t.duration_s for t in trials])
    out = {"n_scored_trials": len(trials), "skill_levels": levels}
    hi, lo = skill == 1.0, skill == 0.0
    out["baseline_duration_spearman"] = spearman(-dur, skill)
    out["baseline_duration_auc"] = auc(-dur[hi], -dur[lo])
    for name, fcfg in (
        ("no_identity", FeatureConfig().without(IDENTITY_BEARING)),
        ("eq6_1", FeatureConfig()),
    ):
        t0 = time.perf_counter()
        model = ExpertModel.fit(
            expert, ExpertModelConfig(features=fcfg), progress=lambda m, name=name: log(f"{name}: {m}")
        )
        rng = np.random.default_rng(0)
        sc = [model.score_trial(t, rng) for t in trials]
        pf = np.array([s.loglik_per_frame for s in sc])
        mg = np.array([s.megali for s in sc])
        out[f"{name}_spearman"] = spearman(pf, skill)
        out[f"{name}_auc"] = auc(pf[hi], pf[lo])
        out[f"{name}_megali_spearman"] = spearman(-mg, skill)
        out[f"{name}_megali_auc"] = auc(-mg[hi], -mg[lo])
        out[f"{name}_n_states"] = {m.name: m.n_states for m in model.models.values()}
        out[f"{name}_s"] = time.perf_counter() - t0
        log(f"{name}: spearman {out[f'{name}_spearman']:.3f}, auc {out[f'{name}_auc']:.3f}")
    return out


def study() -> dict:
    from iras_drake.evaluation.study import StudyConfig, run_study

    t0 = time.perf_counter()
    data, ev = run_study(StudyConfig(), progress=log)
    wall = time.perf_counter() - t0
    mt = ev.metric_table()
    st = ev.score_table()
    return {
        "study_s": wall,
        "study_trained_skill_mean": {
            g: float(np.mean([data.trained_skill[s] for s, gg in data.groups.items() if gg == g]))
            for g in ("A", "B")
        },
        "study_top_n_share_A_no_identity": ev.top_n("no_identity"),
        "study_path_length_right_p": mt["path_length_right"]["test"]["p"],
        "study_path_length_left_p": mt["path_length_left"]["test"]["p"],
        "study_task_time_p": mt["task_time"]["test"]["p"],
        "study_score_p_no_identity": st["no_identity:loglik_per_frame"]["test"]["p"],
        "study_duration_p": st["baseline:duration_s"]["test"]["p"],
        # validity within the trainees of the study (a narrow skill range), duration beside it
        "study_skill_spearman_no_identity": ev.skill_validity()["no_identity:loglik_per_frame"]["spearman"],
        "study_skill_spearman_eq6_1": ev.skill_validity()["eq6.1:loglik_per_frame"]["spearman"],
        "study_skill_spearman_duration": ev.skill_validity()["baseline:-duration_s"]["spearman"],
        "study_timings_s": ev.timings_s,
    }


def main() -> None:
    t0 = time.perf_counter()
    v = skill_validity()
    s = study()
    result = {
        "skill_spearman": v["no_identity_spearman"],
        "auc_expert_vs_novice": v["no_identity_auc"],
        "study_s": s["study_s"],
        "baseline_duration_spearman": v["baseline_duration_spearman"],
        "baseline_duration_auc": v["baseline_duration_auc"],
        "targets": {"skill_spearman": ">= 0.8", "auc_expert_vs_novice": ">= 0.95", "study_s": "<= 600"},
        **{k: x for k, x in v.items() if k not in ("no_identity_spearman", "no_identity_auc")},
        **{k: x for k, x in s.items() if k != "study_s"},
        "total_s": time.perf_counter() - t0,
    }
    print(json.dumps(result, default=float))


if __name__ == "__main__":
    main()
