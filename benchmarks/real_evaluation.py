"""Benchmark: skill evaluation that holds on real recordings (JIGSAWS layout), against duration alone.

Default data: the frozen ``skill_decoupled`` cohort (iras_drake.data.cohorts.skill_decoupled; its
version is printed), written in the JIGSAWS layout and read back through the JIGSAWS importer.
``--root DIR``: a JIGSAWS task folder (``DIR/kinematics/...``) or a folder of task folders (then
the figures are ``{"tasks": {TASK: {...}}}``).

Per task, with the subjects that declare the expert level as the experts and every scored user
left out of every model it is scored with (:func:`iras_drake.evaluation.skill.evaluate_skill`, its
default asymmetric form, label layer chosen from the data): the AUC of expert against novice
trials of five scores on the same trials in the same run -- the composite, eq 6.1 (per-frame
expert-HMM log-likelihood, orientation features removed), Megali's S_m (same features), and the
baselines duration and path length alone -- with 95 % bootstrap intervals (subjects resampled
within each group); the Spearman correlation of each score with the ground-truth skill (the
cohort) or the declared level (E 2, I 1, N 0; real data); ``composite_minus_duration_auc``;
``leave_user_out_checked`` (the check on the record of every score ran and passed); and
``evaluate_s``, the wall time of the evaluation.

Last line: one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

KEYS = ("composite", "eq6_1", "megali", "duration", "path_length")
LEVEL_RANK = {"novice": 0, "intermediate": 1, "expert": 2}


def log(msg: str) -> None:
    print(f"[bench] {msg}", file=sys.stderr, flush=True)


def evaluate_task(trials, n_boot: int, seed: int) -> dict:
    import numpy as np

    from iras_drake.evaluation.groups import trial_level
    from iras_drake.evaluation.skill import SkillConfig, evaluate_skill
    from iras_drake.evaluation.stats import spearman

    experts = sorted({t.meta.subject for t in trials if trial_level(t) == "expert"})
    cfg = SkillConfig(tuple(experts), "auto", n_boot=n_boot, orientation_scores=False, seed=seed)
    t0 = time.perf_counter()
    ev = evaluate_skill(trials, cfg, progress=lambda stage, f: None)
    elapsed = time.perf_counter() - t0
    en = ev.comparison("expert", "novice")
    if not en["possible"]:
        raise SystemExit(f"expert vs novice is not possible: {en['why']}")
    truth = [t["skill"] for t in ev.trials]
    if all(v is not None for v in truth):
        target, y = "ground-truth skill", np.array(truth, float)
    else:
        target, y = "declared level", np.array([LEVEL_RANK.get(t["level"], np.nan) for t in ev.trials])
    ok = np.isfinite(y)
    out = {"auc": {}, "spearman": {}, "auc_ci95": {}}
    for k in KEYS:
        s = en["scores"][k]
        out["auc"][k] = s.get("auc")
        out["auc_ci95"][k] = s.get("auc_ci95")
        v = np.asarray(ev.scores[k], float)
        out["spearman"][k] = spearman(v[ok], y[ok]) if np.all(np.isfinite(v[ok])) else None
    out["composite_minus_duration_auc"] = out["auc"]["composite"] - out["auc"]["duration"]
    out["leave_user_out_checked"] = bool(ev.leave_user_out_checked)
    out["evaluate_s"] = elapsed
    log(f"experts {experts}, layer {ev.layer}, {len(ev.trials)} scored trials; Spearman against {target}")
    log(ev.statement["text"])
    weights = {k: round(v, 3) for k, v in ev.composite["mean_weights"].items()}
    log(f"composite mean weights: {json.dumps(weights)}")
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--root", help="JIGSAWS task folder or folder of task folders (default: skill_decoupled)")
    p.add_argument("--bootstrap", type=int, default=2000, help="bootstrap resamples (default 2000)")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    from iras_drake.data.cohorts import skill_decoupled
    from iras_drake.data.jigsaws import import_jigsaws

    if a.root is None:
        print(f"cohort {skill_decoupled.VERSION}")
        with tempfile.TemporaryDirectory() as tmp:
            root = skill_decoupled.write(tmp)
            trials = skill_decoupled.load(root)  # through the JIGSAWS importer
        res = evaluate_task(trials, a.bootstrap, a.seed)
    else:
        root = Path(a.root)
        tasks = [root] if (root / "kinematics").is_dir() else sorted(
            d for d in root.iterdir() if (d / "kinematics").is_dir())
        if not tasks:
            raise SystemExit(f"{root}: no JIGSAWS task folder (kinematics/) here")
        out = {}
        for d in tasks:
            log(f"task {d.name}")
            out[d.name] = evaluate_task(import_jigsaws(d), a.bootstrap, a.seed)
        res = out[tasks[0].name] if len(tasks) == 1 and tasks[0] == root else {"tasks": out}
    log(f"load average {os.getloadavg()}")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
