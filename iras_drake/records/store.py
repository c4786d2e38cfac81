"""The trainee-records store: one database (SQLAlchemy 2), one transaction per write.

``Store(url)`` opens ``url`` (any SQLAlchemy URL; by default ``$IRAS_DB`` or the SQLite file
``iras_out/records.sqlite``), checks the schema revision and migrates an older one to the newest
(Alembic, the migrations shipped in this package); a revision this code does not know (written
by a newer iras-drake) is refused by name. SQLite runs in WAL mode with a busy timeout, and
every write transaction starts with ``BEGIN IMMEDIATE`` so that concurrent writers queue
instead of failing; PostgreSQL handles concurrency natively. Every write method is one
transaction: a crash leaves the last committed write and nothing half-written. Errors are
:class:`~iras_drake.errors.RecordsError` with the URL's password redacted.
"""

from __future__ import annotations

import contextvars
import functools
import hashlib
import json
import os
import re
import sqlite3
import sys
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from datetime import datetime
from pathlib import Path
from typing import Any

from sqlalchemy import (
    Connection,
    Engine,
    bindparam,
    create_engine,
    delete,
    event,
    func,
    insert,
    select,
    update,
)
from sqlalchemy import exc as sa_exc
from sqlalchemy.engine import make_url

from iras_drake.errors import RecordsError
from iras_drake.records import models as m
from iras_drake.records.rules import Reference, SessionRecord, TrialRecord

#: The output root and the default database file in it.
OUT_ROOT = "iras_out"
DB_FILE = "records.sqlite"
ENV = "IRAS_DB"
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,119}$")


def default_url(root: str | Path = OUT_ROOT) -> str:
    """``$IRAS_DB`` if set, else the SQLite file ``<root>/records.sqlite``."""
    env = os.environ.get(ENV, "").strip()
    return env or f"sqlite:///{Path(root) / DB_FILE}"


def redact(url: str) -> str:
    """``url`` with its password replaced by ``***`` (also when it does not parse)."""
    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # noqa: BLE001 - an unparsable URL: blank anything after user:
        return re.sub(r"(//[^:/@]*:)[^@]*@", r"\1***@", url)


def _scrub(text: str, url: str) -> str:
    try:
        pw = make_url(url).password
    except Exception:  # noqa: BLE001
        pw = None
    text = text.strip().splitlines()[0] if text.strip() else text
    return text.replace(str(pw), "***") if pw else text


def file_checksum(path: str | Path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def check_name(name: str, field: str = "trainee") -> str:
    """A pseudonym: 1-120 characters of letters, digits, ``_``, ``.``, ``-`` (used in folder names)."""
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise RecordsError(
            "a trainee's pseudonym is 1-120 letters, digits, '_', '.' or '-', starting "
            "with a letter or digit",
            field=field,
            value=name,
        )
    return name


def _alembic_config(connection: Connection):
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(Path(__file__).parent / "migrations"))
    cfg.attributes["connection"] = connection
    return cfg


def head_revision() -> str:
    """The newest schema revision this code knows."""
    from alembic.script import ScriptDirectory

    cfg = _alembic_config(None)
    return ScriptDirectory.from_config(cfg).get_current_head()


def known_revisions() -> list[str]:
    """Every schema revision this code knows, oldest first."""
    from alembic.script import ScriptDirectory

    sd = ScriptDirectory.from_config(_alembic_config(None))
    return [r.revision for r in reversed(list(sd.walk_revisions()))]


def _sqlite_events(engine: Engine) -> None:
    @event.listens_for(engine, "connect")
    def _connect(dbapi_conn, _record):  # pragma: no cover - exercised by every SQLite test
        dbapi_conn.isolation_level = None  # SQLAlchemy emits BEGIN itself (below)
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA synchronous=FULL")
        cur.execute("PRAGMA foreign_keys=ON")
        cur.execute("PRAGMA busy_timeout=60000")
        cur.close()

    @event.listens_for(engine, "begin")
    def _begin(conn):
        write = conn.get_execution_options().get("iras_write", False)
        conn.exec_driver_sql("BEGIN IMMEDIATE" if write else "BEGIN")


class Store:
    """The records database; see the module docstring. ``url=None``: :func:`default_url`."""

    def __init__(
        self, url: str | None = None, *, root: str | Path = OUT_ROOT, migrate: bool = True, log=None
    ) -> None:
        self.url = url or default_url(root)
        self.redacted = redact(self.url)
        self._log = log if log is not None else (lambda msg: print(msg, file=sys.stderr, flush=True))
        try:
            parsed = make_url(self.url)
        except sa_exc.ArgumentError as exc:
            raise RecordsError(
                f"not a database URL ({_scrub(str(exc), self.url)})", field="--db", value=self.redacted
            ) from None
        self.dialect = parsed.get_backend_name()
        kwargs: dict[str, Any] = {}
        if self.dialect == "sqlite":
            db = parsed.database
            if db and db != ":memory:" and not db.startswith("file:"):
                Path(db).parent.mkdir(parents=True, exist_ok=True)
            kwargs["connect_args"] = {"timeout": 60}
        else:
            kwargs["pool_pre_ping"] = True
        try:
            self.engine = create_engine(parsed, **kwargs)
        except (sa_exc.ArgumentError, sa_exc.NoSuchModuleError, ImportError) as exc:
            raise RecordsError(
                f"cannot use this database URL ({_scrub(str(exc), self.url)})",
                field="--db",
                value=self.redacted,
            ) from None
        if self.dialect == "sqlite":
            _sqlite_events(self.engine)
        self._w = self.engine.execution_options(iras_write=True)
        self._snapshot: contextvars.ContextVar[Connection | None] = contextvars.ContextVar(
            f"iras_records_snapshot_{id(self)}", default=None
        )
        self.revision = self._check_schema(migrate)

    # --- connection and schema -----------------------------------------------------------------

    @contextmanager
    def _connection(self, write: bool) -> Iterator[Connection]:
        """A write transaction (BEGIN IMMEDIATE on SQLite) or a read connection (the open
        :meth:`snapshot`'s, if any)."""
        shared = None if write else self._snapshot.get()
        if shared is not None:
            yield shared
            return
        try:
            with self._w.begin() if write else self.engine.connect() as conn:
                yield conn
        except sa_exc.OperationalError as exc:
            raise RecordsError(
                f"database error: {_scrub(str(exc.orig), self.url)}", field="--db", value=self.redacted
            ) from None

    @contextmanager
    def snapshot(self) -> Iterator[None]:
        """Reads inside share one connection and one transaction: a consistent view of the
        record while sessions write (one page of the dashboard); writes are not affected."""
        if self._snapshot.get() is not None:
            yield
            return
        with self._connection(False) as conn:
            token = self._snapshot.set(conn)
            try:
                yield
            finally:
                self._snapshot.reset(token)
                conn.rollback()

    def _write(self):
        """One write transaction."""
        return self._connection(True)

    def _read(self):
        """One read connection."""
        return self._connection(False)

    def _check_schema(self, migrate: bool) -> str:
        from alembic import command
        from alembic.runtime.migration import MigrationContext

        head, known = head_revision(), known_revisions()
        try:
            with self._w.begin() as conn:
                if self.dialect == "postgresql":  # one migrator at a time
                    conn.exec_driver_sql("SELECT pg_advisory_xact_lock(170217)")
                current = MigrationContext.configure(conn).get_current_revision()
                if current is not None and current not in known:
                    raise RecordsError(
                        f"the records schema is at revision {current!r}, which this iras-drake does not know "
                        f"(its newest is {head!r}): the database was written by a newer version; upgrade "
                        "iras-drake or use another database",
                        field="--db",
                        value=self.redacted,
                    )
                if current == head:
                    return head
                if current is None:
                    from sqlalchemy import inspect

                    tables = set(inspect(conn).get_table_names())
                    if tables & {"trainees", "trials"}:
                        raise RecordsError(
                            "the database has trainee tables but no schema revision "
                            "(alembic_version): not an iras-drake records database",
                            field="--db",
                            value=self.redacted,
                        )
                if not migrate:
                    raise RecordsError(
                        f"the records schema is at revision {current!r}, not {head!r}",
                        field="--db",
                        value=self.redacted,
                    )
                command.upgrade(_alembic_config(conn), "head")
                if current is not None:
                    self._log(f"records: migrated the schema of {self.redacted} from {current} to {head}")
                return head
        except RecordsError:
            raise
        except (sa_exc.OperationalError, sa_exc.InterfaceError, sa_exc.DatabaseError) as exc:
            orig = getattr(exc, "orig", exc)
            raise RecordsError(
                f"cannot connect or read the schema: {_scrub(str(orig), self.url)}",
                field="--db",
                value=self.redacted,
            ) from None

    def close(self) -> None:
        """Release the connections."""
        self.engine.dispose()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- trainees --------------------------------------------------------------------------------

    def add_trainee(self, name: str, group: str | None = None, cohort: str | None = None) -> dict:
        """A new trainee (one transaction); an existing pseudonym is an error."""
        check_name(name)
        try:
            with self._write() as c:
                tid = c.execute(
                    insert(m.Trainee)
                    .values(pseudonym=name, group=group, cohort=cohort, created_at=m.utcnow())
                    .returning(m.Trainee.id)
                ).scalar_one()
        except sa_exc.IntegrityError:
            raise RecordsError("this trainee is already in the record", field="trainee", value=name) from None
        return {"id": tid, "pseudonym": name, "group": group, "cohort": cohort}

    def ensure_trainee(self, name: str) -> tuple[dict, bool]:
        """The trainee of that pseudonym, added if new; returns (trainee, added)."""
        t = self.find_trainee(name)
        if t is not None:
            return t, False
        try:
            return self.add_trainee(name), True
        except RecordsError:  # added meanwhile by another process
            t = self.find_trainee(name)
            if t is None:
                raise
            return t, False

    def update_trainee(self, name: str, group: str | None = None, cohort: str | None = None) -> dict:
        """Set the group and/or cohort of a trainee (one transaction)."""
        t = self.trainee(name)
        vals = {k: v for k, v in (("group", group), ("cohort", cohort)) if v is not None}
        if vals:
            with self._write() as c:
                c.execute(update(m.Trainee).where(m.Trainee.id == t["id"]).values(**vals))
        return self.trainee(name)

    def find_trainee(self, name: str) -> dict | None:
        """The trainee of that pseudonym, or None."""
        with self._read() as c:
            row = c.execute(_query("find_trainee"), {"name": name}).first()
        if row is None:
            return None
        return {
            "id": row.id,
            "pseudonym": row.pseudonym,
            "group": row.group,
            "cohort": row.cohort,
            "created_at": _iso(row.created_at),
        }

    def trainee(self, name: str) -> dict:
        """The trainee of that pseudonym; an unknown name is a :class:`RecordsError`."""
        t = self.find_trainee(name)
        if t is None:
            with self._read() as c:
                n = c.execute(select(func.count()).select_from(m.Trainee)).scalar_one()
            raise RecordsError(
                f"no such trainee in {self.redacted} ({n} trainees recorded; `iras trainee list` shows them)",
                field="trainee",
                value=name,
            )
        return t

    def trainees(self, offset: int = 0, limit: int | None = None, query: str = "") -> list[dict]:
        """Trainees in pseudonym order (``limit`` of them from ``offset``; ``query``: a substring of
        the pseudonym, group or cohort) with counts of sessions and trials and the proficiency per
        exercise."""
        q = select(m.Trainee.id, m.Trainee.pseudonym, m.Trainee.group.label("group"), m.Trainee.cohort)
        if query:
            like = f"%{query}%"
            q = q.where(
                m.Trainee.pseudonym.like(like) | m.Trainee.group.like(like) | m.Trainee.cohort.like(like)
            )
        q = q.order_by(m.Trainee.pseudonym).offset(offset)
        if limit is not None:
            q = q.limit(limit)
        with self._read() as c:
            rows = c.execute(q).all()
            ids = [r.id for r in rows]
            if not ids:
                return []
            ntr = dict(
                c.execute(
                    select(m.Trial.trainee_id, func.count())
                    .where(m.Trial.trainee_id.in_(ids))
                    .group_by(m.Trial.trainee_id)
                ).all()
            )
            nse = dict(
                c.execute(
                    select(m.Session.trainee_id, func.count())
                    .where(m.Session.trainee_id.in_(ids))
                    .group_by(m.Session.trainee_id)
                ).all()
            )
            prof: dict[int, dict[str, dict]] = {}
            for tid, ex, status, level, passes in c.execute(
                select(
                    m.Proficiency.trainee_id,
                    m.Proficiency.exercise,
                    m.Proficiency.status,
                    m.Proficiency.level,
                    m.Proficiency.consecutive_passes,
                ).where(m.Proficiency.trainee_id.in_(ids))
            ):
                prof.setdefault(tid, {})[ex] = {
                    "status": status,
                    "level": level,
                    "consecutive_passes": passes,
                }
        return [
            {
                "id": r.id,
                "pseudonym": r.pseudonym,
                "group": r.group,
                "cohort": r.cohort,
                "sessions": nse.get(r.id, 0),
                "trials": ntr.get(r.id, 0),
                "proficiency": prof.get(r.id, {}),
            }
            for r in rows
        ]

    def count_trainees(self, query: str = "") -> int:
        """How many trainees (matching ``query`` as in :meth:`trainees`)."""
        q = select(func.count()).select_from(m.Trainee)
        if query:
            like = f"%{query}%"
            q = q.where(
                m.Trainee.pseudonym.like(like) | m.Trainee.group.like(like) | m.Trainee.cohort.like(like)
            )
        with self._read() as c:
            return c.execute(q).scalar_one()

    def erase_trainee(self, name: str) -> dict[str, int]:
        """Delete the trainee and every record of them (one transaction); returns rows deleted per table.

        The trial files on disk are not touched (their folders are listed by :meth:`sessions`)."""
        t = self.trainee(name)
        tid = t["id"]
        out = {}
        with self._write() as c:
            trial_ids = select(m.Trial.id).where(m.Trial.trainee_id == tid).scalar_subquery()
            out["metrics"] = c.execute(delete(m.Metric).where(m.Metric.trial_id.in_(trial_ids))).rowcount
            out["scores"] = c.execute(delete(m.Score).where(m.Score.trial_id.in_(trial_ids))).rowcount
            out["trials"] = c.execute(delete(m.Trial).where(m.Trial.trainee_id == tid)).rowcount
            out["sessions"] = c.execute(delete(m.Session).where(m.Session.trainee_id == tid)).rowcount
            out["proficiency"] = c.execute(
                delete(m.Proficiency).where(m.Proficiency.trainee_id == tid)
            ).rowcount
            out["trainees"] = c.execute(delete(m.Trainee).where(m.Trainee.id == tid)).rowcount
        return out

    # --- sessions and trials ---------------------------------------------------------------------

    def start_session(
        self,
        trainee_id: int,
        out_dir: str | Path,
        config: dict,
        exercise: str | None = None,
        level: str | None = None,
    ) -> int:
        """A new session row in state ``running`` (one transaction); returns its id."""
        with self._write() as c:
            return c.execute(
                insert(m.Session)
                .values(
                    trainee_id=trainee_id,
                    exercise=exercise,
                    level=level,
                    out_dir=str(out_dir),
                    status="running",
                    config=json.dumps(config, default=str),
                    started_at=m.utcnow(),
                )
                .returning(m.Session.id)
            ).scalar_one()

    def add_trial(
        self,
        session_id: int,
        trainee_id: int,
        number: int,
        phase: str,
        file: str | Path,
        checksum: str,
        duration_s: float,
        metrics: Iterable[tuple[str, str, float, str]] = (),
        scores: Iterable[tuple[str, str, float]] = (),
        expert_model: str = "",
        expert_model_version: str = "",
    ) -> int | None:
        """A trial with its metrics ``(exercise, name, value, unit)`` and scores ``(exercise, name, value)``,
        all in one transaction. Returns the trial id, or None when that trial number of the session
        is already recorded (nothing is written then)."""
        mrows = [{"exercise": e, "name": n, "value": float(v), "unit": u} for e, n, v, u in metrics]
        srows = [
            {
                "exercise": e,
                "name": n,
                "value": float(v),
                "expert_model": expert_model,
                "expert_model_version": expert_model_version,
            }
            for e, n, v in scores
        ]
        try:
            with self._write() as c:
                tid = c.execute(
                    insert(m.Trial)
                    .values(
                        session_id=session_id,
                        trainee_id=trainee_id,
                        number=number,
                        phase=phase,
                        file=str(file),
                        checksum=checksum,
                        duration_s=float(duration_s),
                        recorded_at=m.utcnow(),
                    )
                    .returning(m.Trial.id)
                ).scalar_one()
                if mrows:
                    c.execute(insert(m.Metric), [dict(r, trial_id=tid) for r in mrows])
                if srows:
                    c.execute(insert(m.Score), [dict(r, trial_id=tid) for r in srows])
        except sa_exc.IntegrityError:
            return None
        return tid

    def add_scores(
        self,
        trial_id: int,
        scores: Iterable[tuple[str, str, float]],
        expert_model: str,
        expert_model_version: str,
    ) -> None:
        """Scores ``(exercise, name, value)`` of a recorded trial (one transaction)."""
        rows = [
            {
                "trial_id": trial_id,
                "exercise": e,
                "name": n,
                "value": float(v),
                "expert_model": expert_model,
                "expert_model_version": expert_model_version,
            }
            for e, n, v in scores
        ]
        if rows:
            with self._write() as c:
                c.execute(insert(m.Score), rows)

    def finish_session(self, session_id: int, statuses: Iterable = (), status: str = "complete") -> None:
        """Mark the session finished and store the trainee's proficiency per exercise (one transaction)."""
        now = m.utcnow()
        with self._write() as c:
            tid = c.execute(select(m.Session.trainee_id).where(m.Session.id == session_id)).scalar_one()
            c.execute(
                update(m.Session).where(m.Session.id == session_id).values(status=status, finished_at=now)
            )
            for s in statuses:
                c.execute(
                    delete(m.Proficiency).where(
                        m.Proficiency.trainee_id == tid, m.Proficiency.exercise == s.exercise
                    )
                )
                c.execute(
                    insert(m.Proficiency).values(
                        trainee_id=tid,
                        exercise=s.exercise,
                        status=s.status,
                        level=s.level,
                        consecutive_passes=s.consecutive_passes,
                        tests=s.tests,
                        updated_at=now,
                    )
                )

    def open_session(self, trainee_id: int) -> dict | None:
        """The trainee's latest session still ``running`` (stopped before its end), or None."""
        return next((s for s in reversed(self.sessions(trainee_id)) if s["status"] == "running"), None)

    def sessions(self, trainee_id: int) -> list[dict]:
        """The trainee's sessions, oldest first, with their trial counts."""
        with self._read() as c:
            n = dict(c.execute(_query("session_trials"), {"tid": trainee_id}).all())
            rows = c.execute(_query("sessions"), {"tid": trainee_id}).all()
            return [
                {
                    "id": s.id,
                    "exercise": s.exercise,
                    "level": s.level,
                    "out_dir": s.out_dir,
                    "status": s.status,
                    "config": json.loads(s.config),
                    "started_at": _iso(s.started_at),
                    "finished_at": _iso(s.finished_at),
                    "trials": n.get(s.id, 0),
                }
                for s in rows
            ]

    def session(self, session_id: int) -> dict | None:
        """One session by id (any trainee), or None."""
        with self._read() as c:
            s = c.execute(select(m.Session.__table__).where(m.Session.id == session_id)).first()
            if s is None:
                return None
            return {
                "id": s.id,
                "trainee_id": s.trainee_id,
                "exercise": s.exercise,
                "level": s.level,
                "out_dir": s.out_dir,
                "status": s.status,
                "config": json.loads(s.config),
            }

    def trials(self, trainee_id: int, session_id: int | None = None) -> list[dict]:
        """The trainee's trials in recording order (session, then number)."""
        q, p = _query("trials"), {"tid": trainee_id}
        if session_id is not None:
            q, p = _query("session_trial_rows"), {"tid": trainee_id, "sid": session_id}
        with self._read() as c:
            rows = c.execute(q, p).all()
            return [
                {
                    "id": t.id,
                    "session_id": t.session_id,
                    "number": t.number,
                    "phase": t.phase,
                    "file": t.file,
                    "checksum": t.checksum,
                    "duration_s": t.duration_s,
                    "recorded_at": _iso(t.recorded_at),
                }
                for t in rows
            ]

    def values(self, trainee_id: int, names: Iterable[str] | None = None) -> list[tuple]:
        """``(trial id, exercise, name, value, unit)`` of the trainee's metrics and scores (scores have
        unit ``""``), optionally only those ``names``."""
        p: dict[str, Any] = {"tid": trainee_id}
        kind = "all"
        if names is not None:
            p["names"], kind = list(names), "named"
        with self._read() as c:
            out = [tuple(r) for r in c.execute(_query(f"metrics_{kind}"), p)]
            out += [(*r, "") for r in c.execute(_query(f"scores_{kind}"), p)]
        return out

    def history(self, trainee_id: int, metric: str) -> list[SessionRecord]:
        """The trainee's finished sessions as the curriculum reads them (values of ``metric``)."""
        sessions = [s for s in self.sessions(trainee_id) if s["status"] == "complete"]
        by_trial: dict[int, dict[str, float]] = {}
        for tid, ex, _name, val, _unit in self.values(trainee_id, [metric]):
            by_trial.setdefault(tid, {})[ex] = val
        trials: dict[int, list[TrialRecord]] = {}
        for t in self.trials(trainee_id):
            trials.setdefault(t["session_id"], []).append(TrialRecord(t["phase"], by_trial.get(t["id"], {})))
        return [SessionRecord(s["exercise"], s["level"], trials.get(s["id"], [])) for s in sessions]

    def proficiency(self, trainee_id: int) -> dict[str, dict]:
        """The stored proficiency per exercise."""
        with self._read() as c:
            rows = c.execute(select(m.Proficiency.__table__).where(m.Proficiency.trainee_id == trainee_id))
            return {
                p.exercise: {
                    "status": p.status,
                    "level": p.level,
                    "consecutive_passes": p.consecutive_passes,
                    "tests": p.tests,
                    "updated_at": _iso(p.updated_at),
                }
                for p in rows
            }

    def curves(self, trainee_id: int, metric: str) -> list[dict]:
        """The trainee's trials in order (``seq`` from 1) with ``values``: exercise -> ``metric``."""
        return curve_rows(self.trials(trainee_id), self.values(trainee_id, [metric]), metric)

    def group_values(self, metric: str, phase: str = "test") -> list[tuple]:
        """``(pseudonym, group, cohort, session id, trial number, exercise, value)`` of every trainee's
        ``phase`` trials for ``metric`` (metrics and scores), in recording order."""
        out = []
        with self._read() as c:
            for tab in (m.Metric, m.Score):
                q = (
                    select(
                        m.Trainee.pseudonym,
                        m.Trainee.group.label("grp"),
                        m.Trainee.cohort,
                        m.Trial.session_id,
                        m.Trial.number,
                        tab.exercise,
                        tab.value,
                    )
                    .join(m.Trial, m.Trial.id == tab.trial_id)
                    .join(m.Trainee, m.Trainee.id == m.Trial.trainee_id)
                    .where(tab.name == metric, m.Trial.phase == phase)
                )
                out += [tuple(r) for r in c.execute(q)]
        out.sort(key=lambda r: (r[0], r[3], r[4]))
        return out

    # --- expert references -----------------------------------------------------------------------

    def put_references(self, expert_model: str, version: str, refs: dict[tuple[str, str], Reference]) -> None:
        """Store the expert cohort's ``(exercise, metric) -> Reference`` (one transaction; existing kept)."""
        with self._write() as c:
            have = {
                (r.exercise, r.metric)
                for r in c.execute(
                    select(m.ExpertReference.exercise, m.ExpertReference.metric).where(
                        m.ExpertReference.expert_model == expert_model,
                        m.ExpertReference.expert_model_version == version,
                    )
                )
            }
            rows = [
                {
                    "expert_model": expert_model,
                    "expert_model_version": version,
                    "exercise": e,
                    "metric": k,
                    "mean": float(r.mean),
                    "sd": float(r.sd),
                    "n": int(r.n),
                    "created_at": m.utcnow(),
                }
                for (e, k), r in refs.items()
                if (e, k) not in have
            ]
            if rows:
                c.execute(insert(m.ExpertReference), rows)

    def references(
        self, metric: str, expert_model: str | None = None, version: str | None = None
    ) -> dict[str, Reference]:
        """``exercise -> Reference`` of ``metric`` for that expert model (default: the newest stored)."""
        with self._read() as c:
            if expert_model is None:
                row = c.execute(
                    select(m.ExpertReference.expert_model, m.ExpertReference.expert_model_version)
                    .order_by(m.ExpertReference.id.desc())
                    .limit(1)
                ).first()
                if row is None:
                    return {}
                expert_model, version = row
            q = select(m.ExpertReference.__table__).where(
                m.ExpertReference.expert_model == expert_model, m.ExpertReference.metric == metric
            )
            if version is not None:
                q = q.where(m.ExpertReference.expert_model_version == version)
            return {r.exercise: Reference(r.mean, r.sd, r.n) for r in c.execute(q)}

    def reference_table(self, expert_model: str, version: str) -> dict[tuple[str, str], Reference]:
        """Every stored reference of that expert model version: ``(exercise, metric) -> Reference``."""
        with self._read() as c:
            q = select(m.ExpertReference.__table__).where(
                m.ExpertReference.expert_model == expert_model,
                m.ExpertReference.expert_model_version == version,
            )
            return {(r.exercise, r.metric): Reference(r.mean, r.sd, r.n) for r in c.execute(q)}

    def has_references(self, expert_model: str, version: str) -> bool:
        """Whether references of that expert model version are stored."""
        with self._read() as c:
            return (
                c.execute(
                    select(func.count())
                    .select_from(m.ExpertReference)
                    .where(
                        m.ExpertReference.expert_model == expert_model,
                        m.ExpertReference.expert_model_version == version,
                    )
                ).scalar_one()
                > 0
            )

    # --- integrity and backup --------------------------------------------------------------------

    def verify_files(self, trainee_id: int) -> int:
        """Check every recorded trial file of the trainee against its checksum; returns the count checked.

        A file whose bytes changed, or that is gone, is a :class:`RecordsError` naming it."""
        n = 0
        for t in self.trials(trainee_id):
            p = Path(t["file"])
            if not p.is_file():
                raise RecordsError(
                    f"the recorded trial file is gone (its record keeps checksum {t['checksum'][:12]}...)",
                    file=p,
                    field="file",
                )
            got = file_checksum(p)
            if got != t["checksum"]:
                raise RecordsError(
                    f"the trial file no longer matches its record (sha256 {got[:12]}..., "
                    f"recorded {t['checksum'][:12]}...)",
                    file=p,
                    field="checksum",
                    value=got,
                )
            n += 1
        return n

    def counts(self) -> dict[str, int]:
        """Rows per table."""
        with self._read() as c:
            return {
                t.name: c.execute(select(func.count()).select_from(t)).scalar_one()
                for t in m.Base.metadata.sorted_tables
            }

    def backup(self, dest: str | Path) -> Path:
        """A consistent copy of the whole database as a SQLite file ``dest`` (usable as ``--db``)."""
        dest = Path(dest)
        if dest.exists():
            raise RecordsError("exists already; choose a new file", file=dest, field="backup")
        dest.parent.mkdir(parents=True, exist_ok=True)
        if self.dialect == "sqlite":
            raw = self.engine.raw_connection()
            try:
                target = sqlite3.connect(dest)
                raw.driver_connection.backup(target)
                target.close()
            finally:
                raw.close()
            return dest
        copy = Store(f"sqlite:///{dest}", log=lambda _m: None)
        try:
            with (
                self.engine.connect().execution_options(isolation_level="REPEATABLE READ") as src,
                copy._write() as dst,
            ):
                for table in m.Base.metadata.sorted_tables:
                    rows = [dict(r._mapping) for r in src.execute(select(table))]
                    if rows:
                        dst.execute(insert(table), rows)
        finally:
            copy.close()
        return dest


@functools.cache
def _query(name: str):
    """The statements of the frequent reads, built once (with bound parameters)."""
    tid = bindparam("tid")
    if name == "find_trainee":
        cols = (
            m.Trainee.id,
            m.Trainee.pseudonym,
            m.Trainee.group.label("group"),
            m.Trainee.cohort,
            m.Trainee.created_at,
        )
        return select(*cols).where(m.Trainee.pseudonym == bindparam("name"))
    if name == "session_trials":
        return (
            select(m.Trial.session_id, func.count())
            .where(m.Trial.trainee_id == tid)
            .group_by(m.Trial.session_id)
        )
    if name == "sessions":
        return select(m.Session.__table__).where(m.Session.trainee_id == tid).order_by(m.Session.id)
    if name in ("trials", "session_trial_rows"):
        q = select(m.Trial.__table__).where(m.Trial.trainee_id == tid)
        if name == "session_trial_rows":
            q = q.where(m.Trial.session_id == bindparam("sid"))
        return q.order_by(m.Trial.session_id, m.Trial.number)
    kind, _, which = name.partition("_")
    tab = m.Metric if kind == "metrics" else m.Score
    cols = [tab.trial_id, tab.exercise, tab.name, tab.value] + ([tab.unit] if tab is m.Metric else [])
    q = select(*cols).join(m.Trial, m.Trial.id == tab.trial_id).where(m.Trial.trainee_id == tid)
    return q.where(tab.name.in_(bindparam("names", expanding=True))) if which == "named" else q


def curve_rows(trials: list[dict], values: list[tuple], metric: str) -> list[dict]:
    """:meth:`Store.curves` from the trainee's :meth:`Store.trials` and :meth:`Store.values`."""
    vals: dict[int, dict[str, float]] = {}
    for tid, ex, name, v, _u in values:
        if name == metric:
            vals.setdefault(tid, {})[ex] = v
    return [dict(t, seq=i + 1, values=vals.get(t["id"], {})) for i, t in enumerate(trials)]


def _iso(t: datetime | None) -> str | None:
    return None if t is None else t.isoformat()
