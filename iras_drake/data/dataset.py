"""A dataset: a folder of trial files (:mod:`iras_drake.data.format`) with an index.

``index.json`` (schema version :data:`INDEX_SCHEMA_VERSION`) lists every trial file relative to
the folder with its subject, skill level, task, trial number, rate (Hz), frame count, duration (s)
and completeness, so a study can pick trials without opening them. The index is rewritten
atomically (temporary file + rename) after every added trial; :meth:`Dataset.rebuild_index`
rescans the folder (for instance after a recording was killed before it was indexed).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path

from iras_drake.data.format import (
    SUFFIX,
    TrialFormatError,
    TrialWriter,
    load_trial,
    read_header,
    save_trial,
    trial_filename,
)
from iras_drake.data.trial import Trial, TrialMeta

INDEX_NAME = "index.json"
INDEX_SCHEMA_VERSION = 1


def _entry(rel: str, header: dict) -> dict:
    m: TrialMeta = header["meta"]
    n = header["n_frames"]
    return {
        "file": rel,
        "subject": m.subject,
        "skill_level": m.skill_level,
        "task": m.task,
        "trial_number": int(m.trial_number),
        "rate_hz": float(m.rate_hz),
        "n_frames": int(n),
        "duration_s": float(max(n - 1, 0) / m.rate_hz),
        "complete": bool(header["complete"]),
    }


class Dataset:
    """A folder of trials with ``index.json``. ``create=True`` makes the folder if needed."""

    def __init__(self, root: str | Path, create: bool = False):
        self.root = Path(root)
        if create:
            self.root.mkdir(parents=True, exist_ok=True)
        if not self.root.is_dir():
            raise FileNotFoundError(f"{self.root}: dataset folder does not exist")
        self.index_path = self.root / INDEX_NAME
        if self.index_path.exists():
            self.entries = self._read_index()
        else:
            self.entries = []
            if create:
                self._write_index()

    def _read_index(self) -> list[dict]:
        try:
            d = json.loads(self.index_path.read_text())
        except json.JSONDecodeError as exc:
            raise TrialFormatError(f"{self.index_path}: not valid JSON ({exc})") from None
        ver = d.get("schema_version")
        if not isinstance(ver, int):
            raise TrialFormatError(f"{self.index_path}: missing field 'schema_version'")
        if ver > INDEX_SCHEMA_VERSION:
            raise TrialFormatError(f"{self.index_path}: schema_version {ver} is newer than this code "
                                   f"supports ({INDEX_SCHEMA_VERSION})")
        if not isinstance(d.get("trials"), list):
            raise TrialFormatError(f"{self.index_path}: missing field 'trials'")
        return d["trials"]

    def _write_index(self) -> None:
        tmp = self.index_path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps({"schema_version": INDEX_SCHEMA_VERSION, "trials": self.entries}, indent=1))
        os.replace(tmp, self.index_path)

    # -- adding --

    def path_for(self, meta: TrialMeta) -> Path:
        """Where a trial with this metadata is stored: ``<root>/<task>/<file>``."""
        return self.root / meta.task / trial_filename(meta)

    def add(self, trial: Trial, overwrite: bool = False) -> Path:
        """Save a complete trial into the dataset and index it."""
        path = self.path_for(trial.meta)
        path.parent.mkdir(parents=True, exist_ok=True)
        save_trial(trial, path, overwrite=overwrite)
        self.register(path)
        return path

    def writer(self, meta: TrialMeta, **kw) -> TrialWriter:
        """A streaming writer for a new trial in this dataset; call :meth:`register` after closing."""
        path = self.path_for(meta)
        path.parent.mkdir(parents=True, exist_ok=True)
        return TrialWriter(path, meta, **kw)

    def register(self, path: str | Path) -> dict:
        """Add (or refresh) the index entry of a trial file inside the dataset folder."""
        path = Path(path)
        rel = os.path.relpath(path, self.root)
        entry = _entry(rel, read_header(path))
        self.entries = [e for e in self.entries if e["file"] != rel] + [entry]
        self._write_index()
        return entry

    def rebuild_index(self) -> list[str]:
        """Rescan the folder and rewrite the index; returns the files that could not be read."""
        entries, bad = [], []
        for p in sorted(self.root.rglob(f"*{SUFFIX}")):
            try:
                entries.append(_entry(os.path.relpath(p, self.root), read_header(p)))
            except (TrialFormatError, OSError):
                bad.append(str(p))
        self.entries = entries
        self._write_index()
        return bad

    # -- reading --

    def __len__(self) -> int:
        return len(self.entries)

    def select(self, **where) -> list[dict]:
        """Index entries whose fields equal the given values, e.g. ``select(task="tissue_division")``."""
        for k in where:
            if self.entries and k not in self.entries[0]:
                raise KeyError(f"{k!r}: not an index field; fields {sorted(self.entries[0])}")
        return [e for e in self.entries if all(e.get(k) == v for k, v in where.items())]

    def load(self, entry: dict | int) -> Trial:
        """Load one trial by index entry or position."""
        e = self.entries[entry] if isinstance(entry, int) else entry
        return load_trial(self.root / e["file"])

    def trials(self, **where) -> Iterator[Trial]:
        """Load the selected trials one by one."""
        for e in self.select(**where):
            yield self.load(e)

    def __iter__(self) -> Iterator[Trial]:
        return self.trials()
