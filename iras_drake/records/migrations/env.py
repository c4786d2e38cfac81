"""Alembic environment of the trainee records: always run programmatically by
:func:`iras_drake.records.store.migrate` on a connection it passes in ``config.attributes``."""

from __future__ import annotations

from alembic import context

from iras_drake.records.models import Base

connection = context.config.attributes["connection"]
context.configure(
    connection=connection, target_metadata=Base.metadata, render_as_batch=connection.dialect.name == "sqlite"
)
with context.begin_transaction():
    context.run_migrations()
