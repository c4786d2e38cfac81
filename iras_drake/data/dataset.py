"""A dataset: a folder of trial files (:mod:`iras_drake.data.format`) with an index.

``index.json`` (schema version :data:`INDEX_SCHEMA_VERSION`) lists every trial file relative to
the folder with its subject, skill level, task, trial number, rate (Hz), frame count, duration (s)
and completeness, so a study can pick trials without opening them. The index is rewritten
atomically (temporary file + rename) after every added trial; :meth:`Dataset.rebuild_index`
rescans the folder (for instance after a recording was killed before it was indexed) and
:meth:`Dataset.verify` lists incomplete, missing, duplicated, unreadable and unindexed trials
(``iras dataset verify|reindex DIR``).

Containment: every member is resolved inside the dataset root, always. Index entries that point
outside it (``..``, absolute paths, symbolic links leading out) or that name the same file twice
are refused with :class:`~iras_drake.errors.DatasetError`; names taken from data files (task,
subject) are sanitised into one path component before they become a folder or a file name
(:func:`safe_component`). A new trial of a subject who already has trials takes the next trial
number (:meth:`Dataset.next_trial_number`).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterator
from pathlib import Path

from iras_drake.data.format import (
    SUFFIX,
    TrialWriter,
    load_trial,
    read_header,
    save_trial,
    trial_filename,
)
from iras_drake.data.trial import Trial, TrialMeta
from iras_drake.errors import DatasetError, IrasError

INDEX_NAME = "index.json"
INDEX_SCHEMA_VERSION = 1
_ENTRY_TYPES = {"file": str, "subject": str, "skill_level": str, "task": str, "trial_number": int,
                "rate_hz": (int, float), "n_frames": int, "duration_s": (int, float), "complete": bool}


def safe_component(name: object, fallback: str = "unnamed") -> str:
    """``name`` as one safe path component: letters, digits, ``-``, ``_`` and ``.`` only, no
    leading dot, at most 80 characters (so ``../x`` or ``/etc`` can never leave a folder)."""
    text = re.sub(r"[^A-Za-z0-9_.-]+", "-", str(name)).strip("-.")
    return text[:80] or fallback


def contained(root: Path, rel: object, where: str | Path = "index.json") -> Path:
    """``root / rel`` resolved, refusing anything that is not a relative path inside ``root``."""
    if not isinstance(rel, str) or not rel or "\x00" in rel:
        raise DatasetError("must be a relative path inside the dataset", file=where, field="file",
                           value=rel)
    p = Path(rel)
    if p.is_absolute() or ".." in p.parts:
        raise DatasetError("points outside the dataset (absolute or '..')", file=where, field="file",
                           value=rel)
    full = (root / p).resolve()
    if not full.is_relative_to(root.resolve()):
        raise DatasetError("resolves outside the dataset (a symbolic link leads out)", file=where,
                           field="file", value=rel)
    return full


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
            raise DatasetError("dataset folder does not exist", file=self.root)
        self.index_path = self.root / INDEX_NAME
        if self.index_path.exists():
            self.entries = self._read_index()
        else:
            self.entries = []
            if create:
                self._write_index()

    @classmethod
    def unchecked(cls, root: str | Path) -> Dataset:
        """The dataset at ``root`` without reading its index (for :meth:`verify` and
        :meth:`rebuild_index` of a folder whose index is damaged)."""
        ds = cls.__new__(cls)
        ds.root = Path(root)
        if not ds.root.is_dir():
            raise DatasetError("dataset folder does not exist", file=ds.root)
        ds.index_path = ds.root / INDEX_NAME
        ds.entries = []
        return ds

    def _read_index(self) -> list[dict]:
        where = self.index_path
        try:
            d = json.loads(self.index_path.read_bytes().decode("utf-8"))
        except UnicodeDecodeError as exc:
            raise DatasetError(f"not UTF-8 text ({exc.reason} at byte {exc.start})", file=where) from None
        except (json.JSONDecodeError, RecursionError) as exc:
            raise DatasetError(f"not valid JSON ({exc})", file=where) from None
        if not isinstance(d, dict):
            raise DatasetError("must be a JSON object {schema_version, trials}", file=where,
                               value=type(d).__name__)
        ver = d.get("schema_version")
        if not isinstance(ver, int) or isinstance(ver, bool) or ver < 1:
            raise DatasetError("missing or not an integer >= 1", file=where, field="schema_version",
                               value=ver)
        if ver > INDEX_SCHEMA_VERSION:
            raise DatasetError(f"newer than this code supports ({INDEX_SCHEMA_VERSION})", file=where,
                               field="schema_version", value=ver)
        trials = d.get("trials")
        if not isinstance(trials, list):
            raise DatasetError("missing or not a list", file=where, field="trials", value=trials)
        seen: dict[Path, int] = {}
        for i, e in enumerate(trials):
            if not isinstance(e, dict):
                raise DatasetError("must be a JSON object", file=where, field=f"trials[{i}]", value=e)
            for k, tp in _ENTRY_TYPES.items():
                v = e.get(k)
                if k not in e or not isinstance(v, tp) or (tp is int and isinstance(v, bool)):
                    raise DatasetError("missing or of the wrong type", file=where,
                                       field=f"trials[{i}].{k}", value=v)
            full = contained(self.root, e["file"], where)
            if full in seen:
                raise DatasetError(f"the same file as trials[{seen[full]}] (duplicate entry)", file=where,
                                   field=f"trials[{i}].file", value=e["file"])
            seen[full] = i
        return trials

    def _write_index(self) -> None:
        tmp = self.index_path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps({"schema_version": INDEX_SCHEMA_VERSION, "trials": self.entries}, indent=1))
        os.replace(tmp, self.index_path)

    # -- adding --

    def path_for(self, meta: TrialMeta) -> Path:
        """Where a trial with this metadata is stored: ``<root>/<task>/<file>`` (the task sanitised
        into one folder name, so a name from a data file cannot leave the dataset)."""
        path = self.root / safe_component(meta.task) / trial_filename(meta)
        contained(self.root, os.path.relpath(path, self.root), "trial metadata")
        return path

    def next_trial_number(self, subject: str, task: str) -> int:
        """One more than the largest trial number of ``subject`` in ``task`` (index and files on
        disk, so an unindexed partial trial is not overwritten); 0 for a new subject."""
        numbers = [int(e["trial_number"]) for e in self.entries
                   if e.get("subject") == subject and e.get("task") == task]
        folder = self.root / safe_component(task)
        probe = TrialMeta(subject=subject, skill_level="", task=task, trial_number=0, rate_hz=1.0)
        stem = trial_filename(probe)[: -len("000" + SUFFIX)]
        if folder.is_dir():
            for p in folder.glob(f"{stem}*{SUFFIX}*"):
                m = re.fullmatch(re.escape(stem) + r"(\d+)" + re.escape(SUFFIX) + r"(\.part)?", p.name)
                if m:
                    numbers.append(int(m.group(1)))
        return max(numbers) + 1 if numbers else 0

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
        contained(self.root, rel, path)
        entry = _entry(rel, read_header(path))
        self.entries = [e for e in self.entries if e["file"] != rel] + [entry]
        self._write_index()
        return entry

    def _scan(self) -> tuple[dict[str, dict], dict[str, str]]:
        """Every trial file under the root (symbolic links leading out skipped): rel -> entry,
        and rel -> why for the files that cannot be read."""
        ok, bad = {}, {}
        root = self.root.resolve()
        for p in sorted(self.root.rglob(f"*{SUFFIX}")):
            rel = os.path.relpath(p, self.root)
            if not p.resolve().is_relative_to(root):
                bad[rel] = "a symbolic link leading outside the dataset"
                continue
            try:
                ok[rel] = _entry(rel, read_header(p))
            except IrasError as exc:
                bad[rel] = str(exc)
        return ok, bad

    def rebuild_index(self) -> list[str]:
        """Rescan the folder and rewrite the index (partial trials listed with ``complete`` false);
        returns the files that could not be read."""
        ok, bad = self._scan()
        self.entries = list(ok.values())
        self._write_index()
        return [str(self.root / r) for r in bad]

    def verify(self) -> dict[str, list]:
        """What is wrong with the dataset, without changing it: ``incomplete`` (recordings never
        closed), ``missing`` (indexed, no file), ``duplicated`` (indexed twice), ``unindexed`` (on
        disk, not indexed), ``unreadable`` (``[file, why]``) and ``stale`` (the index disagrees with
        the file's header). Raises :class:`DatasetError` for an index that cannot be read at all."""
        ok, bad = self._scan()
        out: dict[str, list] = {"incomplete": [], "missing": [], "duplicated": [], "unindexed": [],
                                "unreadable": [[r, why] for r, why in bad.items()], "stale": []}
        raw = self._raw_entries()
        seen: set[str] = set()
        for e in raw:
            rel = os.path.normpath(e["file"])
            if rel in seen:
                out["duplicated"].append(e["file"])
                continue
            seen.add(rel)
            if rel not in ok and rel not in bad:
                out["missing"].append(e["file"])
            elif rel in ok and any(ok[rel][k] != e.get(k) for k in ("n_frames", "complete", "subject")):
                out["stale"].append(e["file"])
        for rel, e in ok.items():
            if not e["complete"]:
                out["incomplete"].append(rel)
            if rel not in seen:
                out["unindexed"].append(rel)
        return out

    def _raw_entries(self) -> list[dict]:
        """Index entries as stored, duplicates kept (verification); outside paths still refused."""
        if not self.index_path.exists():
            return []
        try:
            d = json.loads(self.index_path.read_bytes().decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise DatasetError(f"not valid UTF-8 JSON ({exc})", file=self.index_path) from None
        trials = d.get("trials") if isinstance(d, dict) else None
        if not isinstance(trials, list) or not all(isinstance(e, dict) for e in trials):
            raise DatasetError("not an index (trials must be a list of objects)", file=self.index_path)
        for e in trials:
            contained(self.root, e.get("file"), self.index_path)
        return trials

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
        return load_trial(contained(self.root, e.get("file"), self.index_path))

    def trials(self, **where) -> Iterator[Trial]:
        """Load the selected trials one by one."""
        for e in self.select(**where):
            yield self.load(e)

    def __iter__(self) -> Iterator[Trial]:
        return self.trials()
