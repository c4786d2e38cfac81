"""Trainee records and proficiency-based training (docs/architecture.md, "Trainee records").

* :mod:`~iras_drake.records.models` -- the schema (SQLAlchemy 2), migrated by the Alembic
  revisions in ``migrations/versions``.
* :mod:`~iras_drake.records.store` -- :class:`Store`: open/migrate a database (SQLite in WAL mode
  by default, any SQLAlchemy URL), one transaction per write, backup.
* :mod:`~iras_drake.records.rules` -- the curriculum's proficiency rules (pure).
* :mod:`~iras_drake.records.training` -- the hook of ``iras session --trainee NAME``.
* :mod:`~iras_drake.records.importer` -- sessions recorded before the records existed.
* :mod:`~iras_drake.records.pgtemp` -- a throwaway PostgreSQL server for tests and benchmarks.

Command line: ``iras trainee``, ``iras records``, ``iras dashboard``, ``iras session --trainee``.
"""

from iras_drake.records.rules import ProficiencyRules
from iras_drake.records.store import Store, default_url, redact

__all__ = ["ProficiencyRules", "Store", "default_url", "redact", "open_store", "load_rules"]


def open_store(url: str | None = None, root: str = "iras_out", log=None) -> Store:
    """The records database at ``url`` (``--db``), else ``$IRAS_DB``, else ``<root>/records.sqlite``."""
    return Store(url, root=root, log=log)


def load_rules(path: str | None) -> ProficiencyRules:
    """Proficiency rules from a YAML file of :class:`ProficiencyRules` fields (strict), or the defaults."""
    if not path:
        return ProficiencyRules()
    from iras_drake.config import load_yaml

    return load_yaml(ProficiencyRules, path)
