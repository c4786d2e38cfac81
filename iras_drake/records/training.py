"""The session's hook into the records: where a trainee stands, what the next session runs, and
recording what it produced (``iras session --trainee NAME``).

:func:`prepare` runs before any session work: it checks every recorded trial file of the trainee
against its checksum, adds a new trainee, stores the expert cohort's reference figures, and
either resumes the trainee's unfinished session or opens the next one chosen by the proficiency
rules (:mod:`iras_drake.records.rules`). :func:`session_settings` turns that into the session's
settings (phases, folder). :func:`record` writes each recorded trial with its metrics (and the
evaluation's scores when the report exists) in its own transaction, and closes the session with
the trainee's proficiency per exercise once every trial is in.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from iras_drake import __version__
from iras_drake.errors import RecordsError
from iras_drake.records.rules import Plan, ProficiencyRules, Reference, plan_next, statuses
from iras_drake.records.store import Store, file_checksum

#: The whole trial in the ``exercise`` column.
WHOLE = ""


@dataclass
class TraineeSession:
    """A session of one trainee as the records see it."""

    trainee: dict
    added: bool
    session_id: int
    plan: Plan
    out: Path
    resumed: bool
    expert_model: str
    expert_version: str


def expert_identity(trials, source: str) -> tuple[str, str]:
    """(identity, version) of the expert cohort: ``source`` and a hash of the trials' samples,
    with the iras-drake version (the expert HMMs are fitted from these trials by this code)."""
    h = hashlib.sha256()
    for t in sorted(trials, key=lambda t: (t.meta.subject, t.meta.trial_number)):
        h.update(f"{t.meta.subject}#{t.meta.trial_number}".encode())
        h.update(np.ascontiguousarray(t.time, dtype=float).tobytes())
        h.update(np.ascontiguousarray(t.measured_js, dtype=float).tobytes())
    return source, f"{__version__}:{h.hexdigest()[:16]}"


def trial_figures(trial) -> list[tuple[str, str, float, str]]:
    """Every motion metric of a trial, for the whole trial and each labelled subtask:
    ``(exercise, name, value, SI unit)``."""
    from iras_drake.evaluation.metrics import METRIC_UNITS, trial_metrics

    out = [(WHOLE, k, v, METRIC_UNITS[k]) for k, v in trial_metrics(trial).items()]
    if trial.subtask is not None:
        present = set(np.unique(np.asarray(trial.subtask)).tolist())
        for i, name in enumerate(trial.meta.subtask_names):
            if i in present:
                out += [(name, k, v, METRIC_UNITS[k]) for k, v in trial_metrics(trial, i).items()]
    return [r for r in out if math.isfinite(r[2])]


#: The default proficiency metric (a score per exercise, higher = more skilled).
COMPOSITE = "composite"
#: Reference rows of the composite's features: ``composite_feature:<name>`` (expert mean, sd).
FEATURE_PREFIX = "composite_feature:"


def _span(trial, index: int):
    """The trial cut to the frames from the first to the last labelled ``index`` (None if < 4)."""
    import dataclasses

    idx = np.flatnonzero(np.asarray(trial.subtask) == index)
    if idx.size < 4:
        return None
    a, b, n = int(idx[0]), int(idx[-1]) + 1, trial.n_frames
    cut = {}
    for f in dataclasses.fields(trial):
        v = getattr(trial, f.name)
        if isinstance(v, np.ndarray) and v.shape[:1] == (n,):
            cut[f.name] = v[a:b]
    cut["extra_arrays"] = {
        k: v[a:b] if isinstance(v, np.ndarray) and v.shape[:1] == (n,) else v
        for k, v in trial.extra_arrays.items()
    }
    t0, t1 = float(trial.time[a]), float(trial.time[b - 1])
    cut["events"] = [e for e in trial.events if t0 <= e.time <= t1]
    return dataclasses.replace(trial, **cut)


def exercise_features(trial) -> dict[str, dict[str, float]]:
    """The composite's motion features (iras_drake.evaluation.composite) for the whole trial
    (``""``) and for the span of each labelled subtask."""
    from iras_drake.evaluation.composite import motion_features

    out = {WHOLE: motion_features(trial)}
    if trial.subtask is not None:
        for i, name in enumerate(trial.meta.subtask_names):
            part = _span(trial, i)
            if part is not None:
                out[name] = motion_features(part)
    return out


def composite_value(features: dict[str, float], ref: dict[str, Reference]) -> float:
    """The composite at its equal-weight prior on the expert cohort's scale: the mean over
    features of ``dir * (x - expert mean) / expert sd`` (features with a finite value and an
    expert sd > 0; NaN if none)."""
    from iras_drake.evaluation.composite import FEATURES

    z = [
        FEATURES[f][0] * (x - ref[f].mean) / ref[f].sd
        for f, x in features.items()
        if f in ref and ref[f].sd > 0 and math.isfinite(x)
    ]
    return float(np.mean(z)) if z else math.nan


def _ref(v: list[float]) -> Reference:
    return Reference(float(np.mean(v)), float(np.std(v, ddof=1)) if len(v) > 1 else 0.0, len(v))


def expert_references(trials) -> dict[tuple[str, str], Reference]:
    """Per exercise: mean and sample sd (ddof 1) over the expert's trials of every metric, of the
    composite's features, and of the composite itself, each expert trial scored on the scale of
    the other expert trials (leave-one-trial-out: the built-in cohort is one expert subject, so
    leaving the subject out is not possible)."""
    vals: dict[tuple[str, str], list[float]] = {}
    for t in trials:
        for ex, name, v, _unit in trial_figures(t):
            vals.setdefault((ex, name), []).append(v)
    out = {k: _ref(v) for k, v in vals.items()}
    feats = [exercise_features(t) for t in trials]
    for ex in sorted({e for f in feats for e in f}):
        rows = [f[ex] for f in feats if ex in f]
        names = [n for n in rows[0] if all(math.isfinite(r.get(n, math.nan)) for r in rows)]
        for n in names:
            out[(ex, FEATURE_PREFIX + n)] = _ref([r[n] for r in rows])
        if len(rows) >= 3:
            loo = [
                composite_value(r, {n: _ref([o[n] for j, o in enumerate(rows) if j != i]) for n in names})
                for i, r in enumerate(rows)
            ]
            out[(ex, COMPOSITE)] = _ref([v for v in loo if math.isfinite(v)])
    return out


def composite_scores(trial, table: dict[tuple[str, str], Reference]) -> list[tuple[str, str, float]]:
    """``(exercise, "composite", value)`` of a trial, on the expert features stored in ``table``."""
    out = []
    for ex, feats in exercise_features(trial).items():
        ref = {
            k[len(FEATURE_PREFIX) :]: r
            for (e, k), r in table.items()
            if e == ex and k.startswith(FEATURE_PREFIX)
        }
        v = composite_value(feats, ref)
        if math.isfinite(v):
            out.append((ex, COMPOSITE, v))
    return out


def prepare(
    store: Store,
    name: str,
    rules: ProficiencyRules,
    experts,
    expert_source: str,
    out_root: str | Path,
    log: Callable[[str], None] = print,
) -> TraineeSession:
    """Everything before the session runs (see the module docstring); bad input raises here."""
    found = store.find_trainee(name)
    if found is not None:
        n = store.verify_files(found["id"])
        log(f"records: {name}: {n} recorded trial files match their checksums")
    model, version = expert_identity(experts, expert_source)
    if not store.has_references(model, version):
        store.put_references(model, version, expert_references(experts))
    refs = store.references(rules.metric, model, version)
    missing = [e for e in rules.exercises if e not in refs]
    if missing:
        raise RecordsError(
            f"the expert cohort has no reference of this metric for exercises {missing} "
            f"(exercises with one: {sorted(k for k in refs if k)})",
            field="rules.metric",
            value=rules.metric,
        )
    trainee, added = (found, False) if found is not None else store.ensure_trainee(name)
    if added:
        log(f"records: {name} is new: added to the record ({store.redacted})")
    open_s = store.open_session(trainee["id"])
    if open_s is not None and open_s["level"]:
        plan = Plan(
            open_s["exercise"],
            open_s["level"],
            rules.session_of(open_s["level"]),
            f"resuming session {open_s['id']} ({open_s['exercise']}, {open_s['level']})",
        )
        return TraineeSession(
            trainee, added, open_s["id"], plan, Path(open_s["out_dir"]), True, model, version
        )
    plan = plan_next(store.history(trainee["id"], rules.metric), refs, rules)
    k = len(store.sessions(trainee["id"])) + 1
    out = Path(out_root) / "trainees" / name / f"session_{k:03d}"
    sid = store.start_session(
        trainee["id"],
        out,
        {"rules": asdict(rules), "expert_model": model, "expert_model_version": version},
        exercise=plan.exercise,
        level=plan.level,
    )
    return TraineeSession(trainee, added, sid, plan, out, False, model, version)


def session_settings(ts: TraineeSession) -> dict:
    """The session's settings for this plan (``SessionConfig`` fields)."""
    s = ts.plan.session
    return {
        "out": str(ts.out),
        "trainee": ts.trainee["pseudonym"],
        "familiarisation": s.familiarisation,
        "cycles": s.cycles,
        "tests": s.tests,
        "evaluate_phases": ("test",) if s.tests else ("practice",),
    }


def _scores(out: Path) -> dict[int, list[tuple[str, str, float]]]:
    """The evaluation's scores per trial number from ``out/report/evaluation.json`` (if written)."""
    path = out / "report" / "evaluation.json"
    if not path.is_file():
        return {}
    doc = json.loads(path.read_text())
    scores: dict[int, list[tuple[str, str, float]]] = {}
    for t in doc.get("trials", []):
        rows = []
        for k, v in t.items():
            if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
                continue
            for suffix in ("_loglik_per_frame", "_megali"):
                if k.endswith(suffix):
                    rows.append((WHOLE, f"{k[: -len(suffix)]}:{suffix[1:]}", float(v)))
            if k.startswith("composite"):
                rows.append((WHOLE, k, float(v)))
        if rows:
            scores[int(t["trial_number"])] = rows
    return scores


def record(
    store: Store,
    ts: TraineeSession,
    rules: ProficiencyRules,
    expected_trials: int,
    log: Callable[[str], None] = print,
) -> list | None:
    """Write the session's recorded trials not yet in the record (one transaction each) and, when
    all ``expected_trials`` are in, close the session with the proficiency; returns the statuses
    then (else None)."""
    from iras_drake.data.format import load_trial

    state_path = ts.out / "session.json"
    if not state_path.is_file():
        return None
    completed = json.loads(state_path.read_text()).get("completed", [])
    have = {t["number"]: t for t in store.trials(ts.trainee["id"], ts.session_id)}
    scores = _scores(ts.out)
    table = store.reference_table(ts.expert_model, ts.expert_version)
    tid = ts.trainee["id"]
    scored = {(t, n) for t, _e, n, _v, u in store.values(tid) if u == ""}
    for c in completed:
        path = Path(c["file"])
        tr = load_trial(path)
        number = int(tr.meta.trial_number)
        if number in have:  # recorded before the report existed: add the evaluation's scores
            trial_id = have[number]["id"]
            new = [r for r in scores.get(number, ()) if (trial_id, r[1]) not in scored]
            if new:
                store.add_scores(trial_id, new, ts.expert_model, ts.expert_version)
            continue
        store.add_trial(
            ts.session_id,
            tid,
            number,
            c["phase"],
            path.resolve(),
            file_checksum(path),
            tr.duration_s,
            trial_figures(tr),
            [*composite_scores(tr, table), *scores.get(number, ())],
            ts.expert_model,
            ts.expert_version,
        )
    if len(completed) < expected_trials:
        return None
    refs = store.references(rules.metric, ts.expert_model, ts.expert_version)
    st = statuses(store.history(tid, rules.metric) + [_this(store, ts, rules)], refs, rules)
    store.finish_session(ts.session_id, st)
    log(f"records: session {ts.session_id} of {ts.trainee['pseudonym']} recorded ({len(completed)} trials)")
    return st


def _this(store: Store, ts: TraineeSession, rules: ProficiencyRules):
    """The session being closed, as the curriculum reads it (it is not ``complete`` yet)."""
    from iras_drake.records.rules import SessionRecord, TrialRecord

    vals: dict[int, dict[str, float]] = {}
    for trial_id, ex, _n, v, _u in store.values(ts.trainee["id"], [rules.metric]):
        vals.setdefault(trial_id, {})[ex] = v
    trials = [
        TrialRecord(t["phase"], vals.get(t["id"], {})) for t in store.trials(ts.trainee["id"], ts.session_id)
    ]
    return SessionRecord(ts.plan.exercise, ts.plan.level, trials)


def run_for_trainee(
    base,
    name: str,
    store: Store,
    rules: ProficiencyRules,
    run,
    experts_of,
    out_root,
    stop_after: int | None = None,
    log: Callable[[str], None] = print,
):
    """One session of trainee ``name`` as the curriculum chooses it.

    ``base``: the session settings (a ``SessionConfig``) to start from; ``run(cfg, stop_after)``
    runs the session, ``experts_of(cfg)`` returns the expert's trials (both from the session
    runner). Returns ``(TraineeSession, cfg, result, statuses or None)``; the recorded trials are
    written even when the session stops early or fails."""
    import dataclasses

    experts = experts_of(base)
    source = (
        f"dataset:{Path(base.expert_dataset).resolve()}#{base.expert_subject}"
        if base.expert_dataset
        else "synthetic:cholecystectomy_expert"
    )
    ts = prepare(store, name, rules, experts, source, out_root, log)
    log(
        f"records: next for {name}: {ts.plan.reason} -> {ts.plan.level.replace('_', ' ')} on "
        f"{ts.plan.exercise}"
    )
    cfg = dataclasses.replace(base, **session_settings(ts))
    result = None
    try:
        result = run(cfg, stop_after)
    finally:
        st = record(store, ts, rules, len(cfg.curriculum()), log)
    return ts, cfg, result, st
