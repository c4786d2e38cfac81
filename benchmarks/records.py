"""Benchmark of the trainee records: SQLite and PostgreSQL in one run.

Data: ``--trainees`` (1,000) synthetic trainees x ``--trials`` (50) trials of records, metrics
only (no trial files): per trial the task time and economy of motion of the four exercises and
of the whole trial (10 figures); five sessions of ten trials each (cued practice, then tests)
with task times that improve with the session; the proficiency per exercise computed by the
rules from that record. PostgreSQL is a throwaway server started here (initdb + pg_ctl).

- ``insert_trials_per_s``: trials written per second through ``Store.add_trial`` (one
  transaction per trial, as sessions write), timed over ``--timed-trials`` (2,000) trials written
  last into the filled database; the other trials are loaded in bulk (one transaction per
  trainee) to keep the run short (``--timed-trials 0``: every trial through ``add_trial``).
- ``dashboard_list_ms`` / ``learning_curve_ms``: median time of ``--requests`` (25) requests by an
  HTTP client (httpx) on loopback to the dashboard served by uvicorn: the trainee list (``/``,
  its first page: 100 of the trainees, with the total) and one trainee's page with their
  learning curves (``/trainee/NAME``).
- ``concurrent_writers``: writer processes (8) writing 100 trials of 20 metrics each to one
  database at the same time (each its own trainee) while the dashboard reads.
- ``rows_lost``: rows missing or wrong after the concurrent run plus after a writer SIGKILLed
  mid-run (its committed trials counted from what it printed), summed over both databases.
- ``migration_ok``: a database at the first schema revision, with rows, opened by the store:
  migrated to the newest revision with the rows kept, on both.

Targets: dashboard_list_ms <= 200 and learning_curve_ms <= 100 on both, rows_lost = 0.
Last line: one JSON object.  Usage: python benchmarks/records.py [--trainees N] [--trials N]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXERCISES = ("dissection", "clearance_check", "clipping", "division")
EXPERT = {"dissection": 27.0, "clearance_check": 18.0, "clipping": 30.0, "division": 17.0}  # s


def synthetic_trials(k: int, n_trials: int, rng: np.random.Generator) -> list[tuple[int, str, list]]:
    """(session index, phase, metric rows) of trainee ``k``: 10 trials a session, the first two of
    each session cued practice and the rest tests; times fall with the session."""
    skill = rng.uniform(0.0, 1.0)
    out = []
    for i in range(n_trials):
        s = i // 10
        phase = "practice" if i % 10 < 2 else "test"
        rows, total_t, total_e = [], 0.0, 0.0
        for e in EXERCISES:
            slow = 1.0 + (1.5 - skill) * np.exp(-0.5 * s) + rng.normal(0, 0.08)
            t = EXPERT[e] * slow
            eco = 0.1 * slow + rng.normal(0, 0.01)
            rows += [(e, "task_time", t, "s"), (e, "economy_of_motion", eco, "m")]
            total_t, total_e = total_t + t, total_e + eco
        rows += [("", "task_time", total_t, "s"), ("", "economy_of_motion", total_e, "m")]
        out.append((s, phase, rows))
    return out


def fill(store, n_trainees: int, n_trials: int, timed: int, seed: int = 0) -> float:
    """Fill the database; returns trials per second of the timed per-trial writes.

    Trainees, sessions and the untimed trials go in bulk (one transaction per trainee, SQLAlchemy
    Core on the store's engine); the last ``timed`` trials through ``Store.add_trial``."""
    from sqlalchemy import insert, update

    from iras_drake.records import models as m
    from iras_drake.records.rules import ProficiencyRules, Reference, SessionRecord, TrialRecord, statuses

    rules = ProficiencyRules(metric="task_time")
    refs = {e: Reference(v, 0.1 * v, 10) for e, v in EXPERT.items()}
    store.put_references("synthetic", "bench", {(e, "task_time"): r for e, r in refs.items()})
    rng = np.random.default_rng(seed)
    total = n_trainees * n_trials
    timed = total if timed <= 0 else min(timed, total)
    first_timed = total - timed
    cfg = json.dumps({"expert_model": "synthetic", "expert_model_version": "bench"})
    t_timed, done = 0.0, 0
    for k in range(n_trainees):
        trials = synthetic_trials(k, n_trials, rng)
        n_sessions = (n_trials + 9) // 10
        history = [
            SessionRecord(
                "dissection",
                "cued_practice" if s == 0 else "unguided_test",
                [
                    TrialRecord(ph, {e: v for e, nm, v, _ in rows if nm == "task_time"})
                    for s2, ph, rows in trials
                    if s2 == s
                ],
            )
            for s in range(n_sessions)
        ]
        now = m.utcnow()
        with store._write() as c:
            tid = c.execute(
                insert(m.Trainee)
                .values(pseudonym=f"t{k:04d}", group="AB"[k % 2], cohort=f"c{k % 5}", created_at=now)
                .returning(m.Trainee.id)
            ).scalar_one()
            sids = [
                c.execute(
                    insert(m.Session)
                    .values(
                        trainee_id=tid,
                        exercise=h.exercise,
                        level=h.level,
                        out_dir=f"/bench/t{k:04d}/s{s}",
                        status="complete",
                        config=cfg,
                        started_at=now,
                        finished_at=now,
                    )
                    .returning(m.Session.id)
                ).scalar_one()
                for s, h in enumerate(history)
            ]
            for i, (s, phase, rows) in enumerate(trials):
                if done + i >= first_timed:
                    continue
                trial_id = c.execute(
                    insert(m.Trial)
                    .values(
                        session_id=sids[s],
                        trainee_id=tid,
                        number=i,
                        phase=phase,
                        file=f"/bench/{k}/{i}.h5",
                        checksum="0" * 64,
                        duration_s=rows[-2][2],
                        recorded_at=now,
                    )
                    .returning(m.Trial.id)
                ).scalar_one()
                c.execute(
                    insert(m.Metric),
                    [
                        {"trial_id": trial_id, "exercise": e, "name": nm, "value": v, "unit": u}
                        for e, nm, v, u in rows
                    ],
                )
            if done + n_trials > first_timed:  # sessions that get timed trials are still open
                c.execute(update(m.Session).where(m.Session.trainee_id == tid).values(status="running"))
        t0 = time.perf_counter()
        for i, (s, phase, rows) in enumerate(trials):
            if done + i >= first_timed:
                store.add_trial(sids[s], tid, i, phase, f"/bench/{k}/{i}.h5", "0" * 64, rows[-2][2], rows)
        t_timed += time.perf_counter() - t0
        done += len(trials)
        with store._write() as c:
            c.execute(
                insert(m.Proficiency),
                [
                    {
                        "trainee_id": tid,
                        "exercise": x.exercise,
                        "status": x.status,
                        "level": x.level,
                        "consecutive_passes": x.consecutive_passes,
                        "tests": x.tests,
                        "updated_at": now,
                    }
                    for x in statuses(history, {e: refs[e] for e in EXERCISES}, rules)
                ],
            )
        if (k + 1) % 100 == 0:
            print(f"  {k + 1}/{n_trainees} trainees", file=sys.stderr, flush=True)
    return timed / t_timed if t_timed > 0 else float("nan")


def median_ms(client, path: str, n: int) -> float:
    """Median wall time of ``n`` GET requests (after two warm-up requests), ms."""
    for _ in range(2):
        assert client.get(path).status_code == 200, path
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        r = client.get(path)
        times.append((time.perf_counter() - t0) * 1e3)
        assert r.status_code == 200
    return statistics.median(times)


def concurrent(store, url: str, n_writers: int, n: int = 100, per: int = 20) -> int:
    """Rows lost when ``n_writers`` processes write at once while the list is read."""
    from iras_drake.records.stress import check_rows, start_writer

    procs = [start_writer(url, f"w{k}", 100 + k, n, per) for k in range(n_writers)]
    while any(p.poll() is None for p in procs):
        store.trainees()
        time.sleep(0.05)
    bad = 0
    for p in procs:
        out, err = p.communicate()
        if p.returncode != 0:
            print(err[-1500:], file=sys.stderr)
            bad += 1
    lost = sum(check_rows(store, f"w{k}", 100 + k, n, per) for k in range(n_writers))
    return lost + bad * n * (per + 1)


def sigkill(store, url: str, per: int = 400) -> int:
    """Committed trials (or their rows) lost after SIGKILL of a writer in the middle of its writes."""
    from iras_drake.records.stress import check_rows, kill_mid_transaction, start_writer

    committed = kill_mid_transaction(start_writer(url, "victim", 7, 100_000, per), 15, 0.011)
    t = store.find_trainee("victim")
    have = {x["number"] for x in store.trials(t["id"])} if t else set()
    return len(set(committed) - have) * (per + 1) + check_rows(store, "victim", 7, None, per)


def migration(url: str) -> bool:
    """First revision + rows, then opened by the store: migrated, rows kept."""
    from alembic import command
    from sqlalchemy import create_engine, text

    from iras_drake.records.store import Store, _alembic_config, head_revision

    eng = create_engine(url)
    with eng.begin() as c:
        command.upgrade(_alembic_config(c), "0001_first_schema")
        c.execute(
            text(
                "INSERT INTO trainees (pseudonym, group_label, created_at) VALUES ('m1', 'A', "
                "CURRENT_TIMESTAMP)"
            )
        )
    eng.dispose()
    s = Store(url, log=lambda msg: None)
    ok = (
        s.revision == head_revision()
        and s.trainee("m1")["group"] == "A"
        and s.trainee("m1")["cohort"] is None
    )
    s.close()
    return bool(ok)


def run_backend(name: str, url: str, make_url, args) -> dict:
    import httpx

    from iras_drake.records.store import Store
    from iras_drake.web.dashboard import DashboardServer

    print(f"[{name}] filling {args.trainees} x {args.trials} trials ...", file=sys.stderr, flush=True)
    store = Store(url, log=lambda msg: None)
    t0 = time.perf_counter()
    rate = fill(store, args.trainees, args.trials, args.timed_trials)
    print(
        f"[{name}] filled in {time.perf_counter() - t0:.0f} s; {store.counts()}", file=sys.stderr, flush=True
    )
    from iras_drake.records.rules import ProficiencyRules

    rules = ProficiencyRules(metric="task_time")
    with DashboardServer(store, rules=rules) as srv, httpx.Client(base_url=srv.url, timeout=60) as client:
        list_ms = median_ms(client, "/", args.requests)
        curve_ms = median_ms(client, f"/trainee/t{args.trainees // 2:04d}", args.requests)
    print(
        f"[{name}] list {list_ms:.1f} ms, curves {curve_ms:.1f} ms, insert {rate:.0f} trials/s",
        file=sys.stderr,
        flush=True,
    )
    lost = concurrent(store, url, args.writers)
    lost += sigkill(store, url)
    store.close()
    mig = migration(make_url("migration"))
    return {"insert": rate, "list": list_ms, "curve": curve_ms, "lost": lost, "migration": mig}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trainees", type=int, default=1000)
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--timed-trials", type=int, default=2000)
    ap.add_argument("--requests", type=int, default=25)
    ap.add_argument("--writers", type=int, default=8)
    args = ap.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # stop the PostgreSQL server on kill
    sys.path.insert(0, str(ROOT))
    from iras_drake.records.pgtemp import TemporaryPostgres, create_database

    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        res["sqlite"] = run_backend(
            "sqlite", f"sqlite:///{tmp}/records.sqlite", lambda n: f"sqlite:///{tmp}/{n}.sqlite", args
        )
    with TemporaryPostgres() as pg:
        res["postgresql"] = run_backend("postgresql", pg.url, lambda n: create_database(pg, n), args)
    print(f"load average {os.getloadavg()}", flush=True)
    out = {
        "insert_trials_per_s": {k: round(v["insert"], 1) for k, v in res.items()},
        "dashboard_list_ms": {k: round(v["list"], 1) for k, v in res.items()},
        "learning_curve_ms": {k: round(v["curve"], 1) for k, v in res.items()},
        "concurrent_writers": args.writers,
        "rows_lost": int(sum(v["lost"] for v in res.values())),
        "migration_ok": all(v["migration"] for v in res.values()),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
