"""Trainee records (docs/architecture.md, "Trainee records"): store, curriculum, migrations,
concurrency and crash safety, bad input -- against SQLite and a real PostgreSQL server that the
tests start themselves (records_helpers)."""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path

import pytest
from records_helpers import db_url, pg_server  # noqa: F401 - fixtures

from iras_drake.errors import RecordsError
from iras_drake.records.rules import ProficiencyRules, Reference, plan_next, statuses
from iras_drake.records.store import Store
from iras_drake.records.stress import kill_mid_transaction, start_writer

pytestmark = pytest.mark.timeout(300)
EXERCISES = ("dissection", "clearance_check", "clipping", "division")
PASS, FAIL = 31.0, 40.0  # task time, s; the criterion is at most 30 + 1 * 3 = 33 s


def _quiet(_msg):
    pass


def _run_session(store, tid, plan, tests, number0=0):
    """Record one session of ``plan`` with test values ``tests`` (one dict per test trial)."""
    sid = store.start_session(tid, "/nowhere", {}, exercise=plan.exercise, level=plan.level)
    phases = (
        ["familiarisation"] * plan.session.familiarisation
        + ["guided", "practice"] * plan.session.cycles
        + ["test"] * plan.session.tests
    )
    assert phases.count("test") == len(tests), (plan, tests)
    it = iter(tests)
    for n, ph in enumerate(phases):
        vals = next(it) if ph == "test" else {e: FAIL for e in EXERCISES}
        store.add_trial(
            sid,
            tid,
            n,
            ph,
            f"/nowhere/{sid}_{n}.h5",
            "0" * 64,
            100.0,
            [(e, "task_time", v, "s") for e, v in vals.items()],
        )
    return sid


def _close(store, sid, tid, refs, rules):
    history = store.history(tid, rules.metric)
    # the session being closed is still running: read it as the hook does
    from iras_drake.records.rules import SessionRecord, TrialRecord

    s = store.session(sid)
    vals = {}
    for trial_id, ex, _n, v, _u in store.values(tid, [rules.metric]):
        vals.setdefault(trial_id, {})[ex] = v
    this = SessionRecord(
        s["exercise"],
        s["level"],
        [TrialRecord(t["phase"], vals.get(t["id"], {})) for t in store.trials(tid, sid)],
    )
    st = statuses(history + [this], refs, rules)
    store.finish_session(sid, st)
    return {x.exercise: x for x in st}


def test_curriculum_moves_a_synthetic_trainee_through_the_exercises(db_url):  # noqa: F811
    rules = ProficiencyRules(metric="task_time")
    store = Store(db_url, log=_quiet)
    store.put_references("expert", "v1", {(e, "task_time"): Reference(30.0, 3.0, 10) for e in EXERCISES})
    refs = store.references("task_time", "expert", "v1")
    tid = store.add_trainee("synthetic01")["id"]
    ok = {e: PASS for e in EXERCISES}
    bad = {e: FAIL for e in EXERCISES}

    def step(expect_ex, expect_level, tests):
        plan = plan_next(store.history(tid, "task_time"), refs, rules)
        assert (plan.exercise, plan.level) == (expect_ex, expect_level), plan.reason
        sid = _run_session(store, tid, plan, tests)
        return _close(store, sid, tid, refs, rules)

    st = step("dissection", "complete_guidance", [])  # guided replay + cued practice, no test
    assert st["dissection"].level == "cued_practice" and st["dissection"].status == "in_training"
    st = step("dissection", "cued_practice", [bad])  # the practice session's test fails: stay
    assert st["dissection"].level == "cued_practice"
    st = step("dissection", "cued_practice", [dict(bad, dissection=PASS)])  # passes: on to tests
    assert st["dissection"].level == "unguided_test" and st["dissection"].consecutive_passes == 1
    # one more pass after a failure is not two consecutive passes
    st = step("dissection", "unguided_test", [bad, dict(bad, dissection=PASS)])
    assert st["dissection"].status == "in_training" and st["dissection"].consecutive_passes == 1
    # clearance check passes both tests here: proficient on the way, without having been trained on
    st = step(
        "dissection",
        "unguided_test",
        [dict(bad, dissection=PASS, clearance_check=PASS), dict(bad, dissection=PASS, clearance_check=PASS)],
    )
    assert st["dissection"].status == "proficient" and st["clearance_check"].status == "proficient"
    assert st["clipping"].status == "in_training"  # tested, never passed
    # so the next exercise is clipping (clearance check is skipped), from complete guidance
    st = step("clipping", "complete_guidance", [])
    st = step("clipping", "cued_practice", [dict(bad, clipping=33.0)])  # at the criterion passes
    assert st["clipping"].level == "unguided_test"
    st = step("clipping", "unguided_test", [bad, bad])  # two failed tests: back to cued practice
    assert st["clipping"].level == "cued_practice" and st["clipping"].status == "in_training"
    st = step("clipping", "cued_practice", [ok])
    st = step("clipping", "unguided_test", [ok, ok])
    assert all(st[e].status == "proficient" for e in ("dissection", "clearance_check", "clipping"))
    # division was passed in the last three tests: proficient too, so the curriculum is complete
    assert st["division"].status == "proficient"
    plan = plan_next(store.history(tid, "task_time"), refs, rules)
    assert plan.complete and plan.level == "unguided_test"
    stored = store.proficiency(tid)
    assert {e: p["status"] for e, p in stored.items()} == {e: "proficient" for e in EXERCISES}
    assert [s["level"] for s in store.sessions(tid)] == [
        "complete_guidance",
        "cued_practice",
        "cued_practice",
        "unguided_test",
        "unguided_test",
        "complete_guidance",
        "cued_practice",
        "unguided_test",
        "cued_practice",
        "unguided_test",
    ]
    store.close()


def test_rules_are_configurable_and_checked(tmp_path):
    from iras_drake.config import ConfigError
    from iras_drake.records import load_rules

    p = tmp_path / "rules.yaml"
    p.write_text(
        "metric: eq6.1:loglik_per_frame\nconsecutive_tests: 3\nband_sd: 0.5\n"
        "unguided_test: {tests: 3, cycles: 0}\n"
    )
    r = load_rules(str(p))
    assert r.consecutive_tests == 3 and not r.lower_is_better()
    ref = Reference(-3.0, 1.0)
    from iras_drake.records.rules import passes

    assert passes(-3.5, ref, r) and not passes(-3.6, ref, r)  # at least mean - 0.5 sd
    times = ProficiencyRules(metric="task_time")  # time-like: at most mean + 1 sd
    assert passes(33.0, Reference(30, 3), times) and not passes(33.01, Reference(30, 3), times)
    default = ProficiencyRules()  # the composite: at least mean - 1 sd
    assert default.metric == "composite" and not default.lower_is_better()
    assert passes(-0.5, Reference(0.5, 1.0), default) and not passes(-0.51, Reference(0.5, 1.0), default)
    p.write_text("metric: mean_speed_left\n")
    with pytest.raises(ConfigError, match="mean_speed_left"):
        load_rules(str(p))
    p.write_text("consecutive_test: 2\n")
    with pytest.raises(ConfigError, match="consecutive_test"):
        load_rules(str(p))


def _check_rows(store, name, k, n, per):
    from iras_drake.records.stress import check_rows

    t = store.trainee(name)
    assert [x["number"] for x in store.trials(t["id"])] == list(range(n))
    assert len(store.values(t["id"])) == n * per
    assert check_rows(store, name, k, n, per) == 0  # every value is this trainee's, of this trial


def test_two_concurrent_sessions_leave_every_row(db_url):  # noqa: F811
    store = Store(db_url, log=_quiet)  # the schema exists before the writers start
    n, per = 40, 20
    procs = [start_writer(db_url, f"trainee{k}", k, n, per) for k in (1, 2)]
    reads, errors = [0], []

    def reader():  # the dashboard reads while they write
        while any(p.poll() is None for p in procs):
            try:
                store.trainees()
                reads[0] += 1
            except Exception as exc:  # noqa: BLE001
                errors.append(exc)
            time.sleep(0.01)

    th = threading.Thread(target=reader)
    th.start()
    outs = [p.communicate(timeout=240) for p in procs]
    th.join()
    for p, (out, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err[-2000:]
        assert out.strip().endswith("done")
    assert not errors and reads[0] > 0
    for k in (1, 2):
        _check_rows(store, f"trainee{k}", k, n, per)
    assert store.counts()["trials"] == 2 * n
    store.close()


def test_sigkill_during_writes_loses_no_committed_trial(db_url):  # noqa: F811
    Store(db_url, log=_quiet).close()
    per = 400  # a long transaction per trial, so that the kill is likely to land inside one
    p = start_writer(db_url, "victim", 3, 10_000, per)
    committed = kill_mid_transaction(p, 12, 0.013)  # 13 ms: somewhere inside the next transaction
    assert p.returncode == -signal.SIGKILL and len(committed) >= 12
    store = Store(db_url, log=_quiet)
    t = store.trainee("victim")
    numbers = [x["number"] for x in store.trials(t["id"])]
    assert set(committed) <= set(numbers)  # every committed trial survived
    assert (
        numbers == list(range(len(numbers))) and len(numbers) <= len(committed) + 1
    )  # + one not yet printed
    per_trial = {}
    for trial_id, *_ in store.values(t["id"]):
        per_trial[trial_id] = per_trial.get(trial_id, 0) + 1
    assert set(per_trial.values()) == {per} and len(per_trial) == len(numbers)  # nothing half-written
    store.close()


def test_migration_from_the_first_schema_keeps_the_rows(db_url):  # noqa: F811
    from alembic import command
    from alembic.autogenerate import compare_metadata
    from alembic.runtime.migration import MigrationContext
    from sqlalchemy import create_engine, text

    from iras_drake.records.models import Base
    from iras_drake.records.store import _alembic_config, known_revisions

    assert known_revisions()[0] == "0001_first_schema"
    eng = create_engine(db_url)
    with eng.begin() as c:
        command.upgrade(_alembic_config(c), "0001_first_schema")
        c.execute(
            text(
                "INSERT INTO trainees (id, pseudonym, group_label, created_at) "
                "VALUES (1, 'old01', 'A', CURRENT_TIMESTAMP)"
            )
        )
        c.execute(
            text(
                "INSERT INTO sessions (id, trainee_id, out_dir, status, config, started_at) "
                "VALUES (1, 1, '/old', 'complete', '{}', CURRENT_TIMESTAMP)"
            )
        )
        c.execute(
            text(
                "INSERT INTO trials (id, session_id, trainee_id, number, phase, file, checksum, "
                "duration_s, recorded_at) VALUES (1, 1, 1, 0, 'test', '/old/t.h5', 'ab', 90.5, "
                "CURRENT_TIMESTAMP)"
            )
        )
        c.execute(
            text(
                "INSERT INTO metrics (trial_id, exercise, name, value, unit) "
                "VALUES (1, 'dissection', 'task_time', 27.5, 's')"
            )
        )
    eng.dispose()
    said = []
    store = Store(db_url, log=said.append)
    assert store.revision == "0002_curriculum"
    assert any("from 0001_first_schema to 0002_curriculum" in s for s in said)
    t = store.trainee("old01")
    assert t["group"] == "A" and t["cohort"] is None
    assert store.sessions(t["id"])[0]["level"] is None
    assert store.values(t["id"]) == [(1, "dissection", "task_time", 27.5, "s")]
    store.update_trainee("old01", cohort="2026")
    assert store.trainee("old01")["cohort"] == "2026"
    with store.engine.connect() as c:  # the migrated schema is the models' schema
        diff = compare_metadata(MigrationContext.configure(c), Base.metadata)
    assert diff == [], diff
    store.close()


def test_a_newer_schema_is_refused_by_name(db_url):  # noqa: F811
    from sqlalchemy import text

    store = Store(db_url, log=_quiet)
    with store.engine.begin() as c:
        c.execute(text("UPDATE alembic_version SET version_num = '0099_from_the_future'"))
    store.close()
    with pytest.raises(RecordsError, match="0099_from_the_future.*newer"):
        Store(db_url, log=_quiet)


def test_erase_and_backup(db_url, tmp_path):  # noqa: F811
    store = Store(db_url, log=_quiet)
    for name in ("keep", "gone"):
        tid = store.add_trainee(name)["id"]
        sid = store.start_session(tid, "/x", {})
        store.add_trial(
            sid,
            tid,
            0,
            "test",
            "/x/0.h5",
            "0" * 64,
            1.0,
            [("", "task_time", 1.0, "s")],
            [("", "eq6.1:loglik_per_frame", -2.0)],
            "expert",
            "v",
        )
        store.finish_session(sid)
    backup = store.backup(tmp_path / "backup.sqlite")
    deleted = store.erase_trainee("gone")
    assert deleted["trials"] == 1 and deleted["metrics"] == 1 and deleted["scores"] == 1
    assert store.find_trainee("gone") is None and store.find_trainee("keep") is not None
    assert store.counts()["trials"] == 1
    with pytest.raises(RecordsError, match="gone"):
        store.trainee("gone")
    copy = Store(f"sqlite:///{backup}", log=_quiet)  # the backup is a database of its own
    assert copy.counts()["trials"] == 2 and copy.find_trainee("gone") is not None
    assert copy.values(copy.trainee("gone")["id"])[1][3] == -2.0
    copy.close()
    store.close()


# --- bad input through the command line ----------------------------------------------------------


class _Result:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.fixture
def iras(capsys, monkeypatch, tmp_path):
    """``iras ARGS`` in this process, in ``tmp_path``; returns (exit code, stdout, stderr)."""
    from iras_drake.cli import main

    monkeypatch.chdir(tmp_path)

    def run(*argv, env=None):
        for k, v in (env or {}).items():
            monkeypatch.setenv(k, v)
        capsys.readouterr()
        rc = main(list(argv))
        out, err = capsys.readouterr()
        for k in env or {}:
            monkeypatch.delenv(k)
        return _Result(rc, out, err)

    return run


def test_cli_unknown_trainee_and_unreachable_db_are_named(iras, tmp_path):
    r = iras("trainee", "--db", f"sqlite:///{tmp_path / 'r.sqlite'}", "show", "nobody")
    assert r.returncode == 2 and "'nobody'" in r.stderr and "no such trainee" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = iras("trainee", "--db", "postgresql+psycopg://coach:hunter2@127.0.0.1:1/records", "list")
    assert r.returncode == 2 and "cannot connect" in r.stderr
    assert "hunter2" not in r.stderr and "coach:***@127.0.0.1:1/records" in r.stderr
    r = iras("trainee", "list", env={"IRAS_DB": "nosuchdriver://x"})
    assert r.returncode == 2 and "nosuchdriver" in r.stderr
    r = iras("trainee", "add", "bob", "--group", "A")  # the default: iras_out/records.sqlite
    assert r.returncode == 0 and (tmp_path / "iras_out" / "records.sqlite").is_file()
    r = iras("trainee", "add", "bob")
    assert r.returncode == 2 and "already" in r.stderr
    r = iras("trainee", "add", "../evil")
    assert r.returncode == 2 and "'../evil'" in r.stderr


def _recorded_trainee(root: Path, name: str) -> Path:
    """A trainee with one recorded trial file (a real trial file) in ``root/records.sqlite``."""
    from iras_drake.data.format import save_trial
    from iras_drake.data.synthetic import generate_trial, make_profile
    from iras_drake.records.store import file_checksum
    from iras_drake.records.training import trial_figures

    trial = generate_trial("cholecystectomy", make_profile(name, 0.4, 3), 0)
    (root / "old").mkdir(parents=True)
    path = save_trial(trial, root / "old" / "00_test.h5")
    store = Store(f"sqlite:///{root / 'records.sqlite'}", log=_quiet)
    tid = store.add_trainee(name)["id"]
    sid = store.start_session(tid, root / "old", {}, exercise="dissection", level="unguided_test")
    store.add_trial(sid, tid, 0, "test", path, file_checksum(path), trial.duration_s, trial_figures(trial))
    store.finish_session(sid)
    store.close()
    return Path(path)


def test_cli_session_names_a_changed_trial_file_and_a_newer_schema_before_any_work(iras, tmp_path):
    root = tmp_path / "root"
    path = _recorded_trainee(root, "carol")
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    t0 = time.perf_counter()
    r = iras("session", "--trainee", "carol", "--out", str(root))
    assert r.returncode == 2, r.stderr[-2000:]
    assert "checksum" in r.stderr and str(path) in r.stderr
    assert "[session]" not in r.stderr and not (root / "trainees").exists()  # nothing of the session ran
    assert time.perf_counter() - t0 < 60
    store = Store(f"sqlite:///{root / 'records.sqlite'}", log=_quiet)
    assert len(store.sessions(store.trainee("carol")["id"])) == 1
    with store.engine.begin() as c:
        c.exec_driver_sql("UPDATE alembic_version SET version_num = '0042_newer'")
    store.close()
    r = iras("session", "--trainee", "carol", "--out", str(root))
    assert r.returncode == 2 and "'0042_newer'" in r.stderr and "[session]" not in r.stderr
    r = iras("session", "--trainee", "dave", "--out", str(root), "--tests", "3")
    assert r.returncode == 2 and "--tests" in r.stderr


def test_cli_export_backup_and_info(iras, tmp_path):
    import csv
    import json

    root = tmp_path / "root"
    path = _recorded_trainee(root, "frank")
    db = f"sqlite:///{root / 'records.sqlite'}"
    r = iras("trainee", "--db", db, "export", "frank", "--format", "csv")
    rows = list(csv.DictReader(r.stdout.splitlines()))
    assert r.returncode == 0 and rows and {x["trainee"] for x in rows} == {"frank"}
    assert {x["file"] for x in rows} == {str(path)}
    assert any(x["exercise"] == "dissection" and x["name"] == "task_time" and x["unit"] == "s" for x in rows)
    r = iras("trainee", "--db", db, "export", "frank", "--format", "json", "--out", str(tmp_path / "f.json"))
    doc = json.loads((tmp_path / "f.json").read_text())
    assert r.returncode == 0 and doc["trainee"]["pseudonym"] == "frank" and len(doc["rows"]) == len(rows)
    r = iras("trainee", "--db", db, "show", "frank", "--json")
    assert json.loads(r.stdout)["sessions"][0]["trials"] == 1
    r = iras("records", "--db", db, "backup", "--to", str(tmp_path / "b.sqlite"))
    assert r.returncode == 0 and (tmp_path / "b.sqlite").is_file()
    r = iras("records", "--db", f"sqlite:///{tmp_path / 'b.sqlite'}", "info")
    assert r.returncode == 0 and "0002_curriculum" in r.stdout and "trials             1" in r.stdout
    r = iras("records", "--db", db, "backup", "--to", str(tmp_path / "b.sqlite"))
    assert r.returncode == 2 and "exists" in r.stderr
    r = iras("records", "--db", db, "import", str(tmp_path / "nothing_here"))
    assert r.returncode == 2 and "nothing_here" in r.stderr
