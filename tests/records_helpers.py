"""Fixtures of the trainee-records tests: a real PostgreSQL server the tests start themselves
(``initdb`` + ``pg_ctl`` as an unprivileged user, Unix socket in a temporary folder; one per test
session) and a fresh database per test on SQLite or on that server.

Import the fixtures into a test module: ``from records_helpers import db_url, pg_server  # noqa``.
"""

from __future__ import annotations

import itertools

import pytest

_count = itertools.count()


@pytest.fixture(scope="session")
def pg_server():
    """The PostgreSQL server of this test session (stopped at the end)."""
    from iras_drake.records.pgtemp import TemporaryPostgres

    server = TemporaryPostgres()
    yield server
    server.stop()


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request, tmp_path):
    """A fresh, empty database URL: a SQLite file, or a new database on the test PostgreSQL server."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'records.sqlite'}"
    from iras_drake.records.pgtemp import create_database

    server = request.getfixturevalue("pg_server")
    return create_database(server, f"t{next(_count)}_{abs(hash(request.node.nodeid)) % 10**8}")
