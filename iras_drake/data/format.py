"""The durable on-disk trial format: one HDF5 file per trial, appended in chunks, validated on load.

Layout of a trial file (schema version :data:`SCHEMA_VERSION`; version 2 adds the optional
source blocks ``patient_side``/``master_side`` and the one-label-per-frame ``primitive_frame``,
:data:`V2_FIELDS`; files of version 1 load unchanged)::

    /                 attrs: format = "iras-trial", schema_version, meta (JSON of TrialMeta),
                             fields (JSON: name -> per-frame shape), flush_interval_s, created_utc
    /frames           float64 (N, W): one row per frame; attribute ``columns`` (JSON) maps every
                      per-frame field to its columns, per-frame shape and dtype: time,
                      measured_js, measured_jv, measured_cp, measured_cf, footswitch, tool_id and,
                      when present, setpoint_js, subtask, primitive, extra:<name>. Integers and
                      flags are stored exactly as float64 (one table = one write per flush).
    /events           compound dataset (M,): time, kind, arm, position (3,), info (JSON)
    /status           int8 (1,): 0 while recording, 1 once the trial was closed

Durability: the file is written in HDF5's single-writer/multiple-reader (SWMR) mode, which keeps
the file consistent on disk between flushes. :class:`TrialWriter` buffers frames in memory and
writes and flushes them whenever the buffer holds ``flush_interval_s`` of data time or that much
wall-clock time has passed (default 1 s), so a SIGKILL loses at most the last interval; the file
then loads with ``meta.extra["complete"] = False`` and every flushed frame. Disk full, a removed
folder or a write error raise :class:`RecordingError`, which names the file and how many frames
are safe on disk (and, for a removed folder, where they were rescued to).

Loading (:func:`load_trial`) refuses with :class:`TrialFormatError`, naming the file and the
field: a missing field, a wrong per-frame shape, NaN or infinite values, non-increasing time, a
label outside its name list, and a schema version newer than this code.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import resource
import shutil
import tempfile
import time as _time
from datetime import UTC, datetime
from pathlib import Path

import h5py
import numpy as np
from h5py import h5s

from iras_drake.data.trial import TOOLS, Event, Trial, TrialMeta
from iras_drake.errors import DatasetError, FileFormatError, IrasError
from iras_drake.trainer.kinematics import tip_pose_world

SCHEMA_VERSION = 2
FORMAT_NAME = "iras-trial"
SUFFIX = ".h5"
DEFAULT_FLUSH_INTERVAL_S = 1.0

#: Per-frame fields every trial has: name -> (per-frame shape, numpy dtype).
REQUIRED_FIELDS: dict[str, tuple[tuple[int, ...], str]] = {
    "time": ((), "f8"),
    "measured_js": ((10,), "f8"),
    "measured_jv": ((10,), "f8"),
    "measured_cp": ((2, 7), "f8"),
    "measured_cf": ((2, 6), "f8"),
    "footswitch": ((), "u1"),
    "tool_id": ((2,), "i2"),
}
#: Per-frame fields a trial may have.
OPTIONAL_FIELDS: dict[str, tuple[tuple[int, ...], str]] = {
    "setpoint_js": ((10,), "f8"),
    "subtask": ((), "i4"),
    "primitive": ((2,), "i4"),
}
#: Fields added by schema version 2 (all optional): the recorded source kinematics per arm
#: (``(2, 19)``: left, right; column names in ``meta.extra["source_columns"][field]``) and one
#: primitive label per frame for both arms (``meta.primitive_names``; e.g. a bimanual gesture).
V2_FIELDS: dict[str, tuple[tuple[int, ...], str]] = {
    "patient_side": ((2, 19), "f8"),
    "master_side": ((2, 19), "f8"),
    "primitive_frame": ((), "i4"),
}
OPTIONAL_FIELDS.update(V2_FIELDS)
#: Label fields and the meta attribute naming their labels.
LABEL_FIELDS: dict[str, str] = {"subtask": "subtask_names", "primitive": "primitive_names",
                                "primitive_frame": "primitive_names"}
EXTRA_PREFIX = "extra:"
#: Largest plausible magnitude per field (SI). Recorded data are not held to the trainer's travel
#: (an unwrapped roll of 40 rad or a gripper angle of -1.3 rad is valid); these bounds only refuse
#: values no instrument produces (1e308, overflowed integers).
PLAUSIBLE: dict[str, float] = {
    "time": 1e7,            # s (115 days)
    "measured_js": 1e4,     # rad (unwrapped roll), m
    "setpoint_js": 1e4,
    "measured_jv": 1e5,     # rad/s, m/s
    "measured_cp": 1e3,     # m; quaternion entries
    "measured_cf": 1e6,     # N, N*m
    "footswitch": 1.0,
    "tool_id": 1e3,
    "subtask": 1e6,
    "primitive": 1e6,
    "extra": 1e9,           # any extra array
}
_EVENT_DTYPE = np.dtype([("time", "f8"), ("kind", "S32"), ("arm", "S16"), ("position", "f8", (3,)),
                         ("info", "S1024")])


_GROWTH_ROWS = 8192  # the frames dataset grows by this many rows at a time
_BROKEN: list = []  # h5py files whose write failed (closing them can crash HDF5)


class TrialFormatError(FileFormatError):
    """A trial file (or in-memory trial) that cannot be used; the message names file and field."""


class TrialExistsError(DatasetError, FileExistsError):
    """A trial file already exists where a new one would be written (never overwritten)."""


class RecordingError(IrasError, OSError):
    """Writing a recording failed (disk full, folder removed, I/O error); names what was kept."""


# --- metadata <-> JSON -----------------------------------------------------------------------


def meta_to_dict(meta: TrialMeta) -> dict:
    """TrialMeta as a JSON-serialisable dict."""
    d = dataclasses.asdict(meta)
    d["subtask_names"] = list(meta.subtask_names)
    d["primitive_names"] = list(meta.primitive_names)
    return d


def meta_from_dict(d: dict, where: str = "meta") -> TrialMeta:
    """TrialMeta from a dict; a clear error for a missing or unknown key."""
    if not isinstance(d, dict):
        raise TrialFormatError(f"{where}: must be a JSON object, got {type(d).__name__}")
    names = {f.name for f in dataclasses.fields(TrialMeta)}
    unknown = set(d) - names
    if unknown:
        raise TrialFormatError(f"{where}: unknown keys {sorted(unknown)}")
    for req in ("subject", "skill_level", "task", "trial_number", "rate_hz"):
        if req not in d:
            raise TrialFormatError(f"{where}: missing field {req!r}")
    d = dict(d)
    _check_meta_types(d, where)
    d["subtask_names"] = tuple(d.get("subtask_names", ()))
    d["primitive_names"] = tuple(d.get("primitive_names", ()))
    try:
        return TrialMeta(**d)
    except TypeError as exc:
        raise TrialFormatError(f"{where}: {exc}") from None


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _check_meta_types(d: dict, where: str) -> None:
    """Types and ranges of the metadata fields; names the field and the value."""
    def bad(name: str, why: str) -> TrialFormatError:
        return TrialFormatError(why, file=where, field=name, value=d[name])

    for name in ("subject", "skill_level", "task"):
        if not isinstance(d[name], str) or not d[name].strip() or len(d[name]) > 200:
            raise bad(name, "must be a non-empty string of at most 200 characters")
    if not _is_int(d["trial_number"]) or not 0 <= d["trial_number"] < 10**6:
        raise bad("trial_number", "must be an integer in [0, 1e6)")
    r = d["rate_hz"]
    if not (isinstance(r, int | float) and not isinstance(r, bool) and np.isfinite(r) and 0 < r <= 1e5):
        raise bad("rate_hz", "must be a number in (0, 1e5] Hz")
    for name in ("subtask_names", "primitive_names"):
        if name in d and (not isinstance(d[name], list | tuple)
                          or not all(isinstance(x, str) for x in d[name])):
            raise bad(name, "must be a list of strings")
    if "landmarks" in d and (not isinstance(d["landmarks"], dict)
                             or not all(_is_int(v) and v >= 0 for v in d["landmarks"].values())):
        raise bad("landmarks", "must map names to frame indices (integers >= 0)")
    for name in ("units", "extra"):
        if name in d and not isinstance(d[name], dict):
            raise bad(name, "must be a JSON object")


def _json_default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def _dumps(o) -> str:
    return json.dumps(o, default=_json_default)


# --- validation ------------------------------------------------------------------------------


def _first_bad(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if len(idx) else None


def validate_arrays(arrays: dict[str, np.ndarray], meta: TrialMeta | None, where: str,
                    start_frame: int = 0, previous_time: float | None = None) -> int | None:
    """Check per-frame arrays; raise :class:`TrialFormatError` naming ``where`` and the field.

    Returns None when all is well. ``start_frame`` offsets the frame numbers in messages and
    ``previous_time`` is the time of the frame before the first (for appended chunks).
    """
    for name in REQUIRED_FIELDS:
        if name not in arrays or arrays[name] is None:
            raise TrialFormatError(f"{where}: missing field {name!r}")
    n = len(arrays["time"])
    specs = {**REQUIRED_FIELDS, **OPTIONAL_FIELDS}
    for name, a in arrays.items():
        if a is None:
            continue
        a = np.asarray(a)
        shape = specs[name][0] if name in specs else None
        if a.ndim == 0 or len(a) != n:
            raise TrialFormatError(f"{where}: field {name!r} has {a.shape[0] if a.ndim else 0} frames, "
                                   f"time has {n}")
        if shape is not None and a.shape[1:] != shape:
            raise TrialFormatError(f"{where}: field {name!r} has per-frame shape {a.shape[1:]}, "
                                   f"expected {shape}")
        if a.dtype.kind == "f":
            lim = PLAUSIBLE.get(name, PLAUSIBLE["extra"])
            if not a.size or (math.isfinite(float(a.sum())) and -lim <= a.min() and a.max() <= lim):
                continue  # all finite and plausible: three whole-array reductions, no temporaries
            # (a finite sum rules out NaN and inf; a sum that overflows is checked frame by frame)
            bad = ~np.isfinite(a.reshape(n, -1)).all(axis=1)
            i = _first_bad(bad)
            if i is not None:
                raise TrialFormatError(f"{where}: field {name!r} has a non-finite value (NaN or inf) at "
                                       f"frame {start_frame + i}")
            big = (np.abs(a.reshape(n, -1)) > lim).any(axis=1)
            i = _first_bad(big)
            if i is not None:
                raise TrialFormatError(f"{where}: field {name!r} = {a[i].ravel().tolist()[:10]} at frame "
                                       f"{start_frame + i} is implausible (|value| > {lim:g})")
    specs_dt = {k: v[1] for k, v in specs.items()}
    for name, a in arrays.items():
        a = np.asarray(a)
        if a is not None and specs_dt.get(name, "f8") != "f8" and a.dtype.kind == "f" and n:
            i = _first_bad((a.reshape(n, -1) != np.round(a.reshape(n, -1))).any(axis=1))
            if i is not None:
                raise TrialFormatError(f"{where}: field {name!r} = {a[i].tolist()} at frame "
                                       f"{start_frame + i} is not an integer")
    t = np.asarray(arrays["time"], float)
    if n:
        dt = np.diff(t, prepend=-np.inf if previous_time is None else previous_time)
        i = _first_bad(dt <= 0)
        if i is not None:
            raise TrialFormatError(f"{where}: field 'time' is not strictly increasing at frame "
                                   f"{start_frame + i} (t = {t[i]!r} s)")
    tool = np.asarray(arrays["tool_id"])
    i = _first_bad(((tool < 0) | (tool >= len(TOOLS))).any(axis=-1)) if n else None
    if i is not None:
        raise TrialFormatError(f"{where}: field 'tool_id' = {tool[i].tolist()} at frame {start_frame + i} "
                               f"is not an index into TOOLS ({len(TOOLS)} tools)")
    if meta is not None:
        for name, names in ((k, getattr(meta, attr)) for k, attr in LABEL_FIELDS.items()):
            a = arrays.get(name)
            if a is None or not n:
                continue
            a = np.asarray(a)
            bad = (a < -1) | ((a >= len(names)) & (len(names) > 0))
            i = _first_bad(bad.reshape(n, -1).any(axis=1))
            if i is not None:
                raise TrialFormatError(f"{where}: field {name!r} = {a[i].tolist()} at frame "
                                       f"{start_frame + i} is outside -1..{len(names) - 1}")
        if not (isinstance(meta.rate_hz, int | float) and np.isfinite(meta.rate_hz) and meta.rate_hz > 0):
            raise TrialFormatError(f"{where}: meta field 'rate_hz' = {meta.rate_hz!r} must be > 0")
    return None


def trial_arrays(trial: Trial) -> dict[str, np.ndarray]:
    """The per-frame arrays of a trial by stored field name."""
    out = {name: getattr(trial, name) for name in REQUIRED_FIELDS}
    for name in OPTIONAL_FIELDS:
        if getattr(trial, name) is not None:
            out[name] = getattr(trial, name)
    for k, v in trial.extra_arrays.items():
        out[EXTRA_PREFIX + k] = v
    return out


def validate_trial(trial: Trial, where: str = "trial") -> None:
    """Validate an in-memory trial like a loaded one."""
    validate_arrays(trial_arrays(trial), trial.meta, where)


# --- writing ---------------------------------------------------------------------------------


def _columns(fields: dict[str, tuple[tuple[int, ...], str]]) -> dict[str, dict]:
    """Column layout of the frame table: name -> {start, stop, shape, dtype}."""
    out, c = {}, 0
    for name, (shape, dt) in fields.items():
        w = int(np.prod(shape)) if shape else 1
        out[name] = {"start": c, "stop": c + w, "shape": list(shape), "dtype": dt}
        c += w
    return out


class TrialWriter:
    """Streams one trial to ``path`` in chunks; see the module docstring for durability.

    ``optional``: which optional fields the trial carries (``setpoint_js``, ``subtask``,
    ``primitive``); ``extra``: name -> per-frame shape of extra float arrays. Frames are appended
    with :meth:`append` (one frame) or :meth:`append_many` (a block); missing ``measured_cp`` is
    computed from ``measured_js`` by forward kinematics (eq 3.1). Use as a context manager or call
    :meth:`close`.
    """

    def __init__(self, path: str | Path, meta: TrialMeta, optional: tuple[str, ...] = (),
                 extra: dict[str, tuple[int, ...]] | None = None,
                 flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S, min_free_bytes: int = 1 << 20,
                 overwrite: bool = False):
        if not (isinstance(flush_interval_s, int | float) and 0 < flush_interval_s <= 1.0):
            raise ValueError(f"flush_interval_s = {flush_interval_s!r}: must be in (0, 1] s")
        for name in optional:
            if name not in OPTIONAL_FIELDS:
                raise ValueError(f"optional = {name!r}: not an optional field; "
                                 f"known {sorted(OPTIONAL_FIELDS)}")
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise TrialExistsError("exists; refusing to overwrite a recording", file=self.path)
        if not self.path.parent.is_dir():
            raise DatasetError("folder does not exist", file=self.path.parent)
        self.meta = meta
        self.flush_interval_s = float(flush_interval_s)
        self.min_free_bytes = int(min_free_bytes)
        fields = dict(REQUIRED_FIELDS)
        for name in optional:
            fields[name] = OPTIONAL_FIELDS[name]
        for name, shape in (extra or {}).items():
            fields[EXTRA_PREFIX + name] = (tuple(shape), "f8")
        self.fields = fields
        self.columns = _columns(fields)
        self.width = max(c["stop"] for c in self.columns.values())
        self._time_col = self.columns["time"]["start"]
        cols = lambda k: np.arange(self.columns[k]["start"], self.columns[k]["stop"])  # noqa: E731
        self._int_cols = np.concatenate([cols(k) for k, c in self.columns.items() if c["dtype"] != "f8"])
        self._int_limits = [(cols("tool_id"), 0, len(TOOLS))]
        for name, attr in LABEL_FIELDS.items():
            if name in fields:
                self._int_limits.append((cols(name), -1, len(getattr(meta, attr)) or None))
        self._cap = 0
        self._table = np.zeros((0, self.width))
        self._bufs: dict[str, np.ndarray] = {}
        self._nbuf = 0
        self._cp_rows: list[int] = []  # buffered rows appended without a tip pose (filled at flush)
        self._grow(256)
        self._events: list[Event] = []
        self.n_written = 0  # frames safe on disk (flushed)
        self._last_time: float | None = None
        self._written_last_time: float | None = None
        self._flushed_time: float | None = None
        self._wall = _time.monotonic()
        self._closed = False
        self._extent = 0
        self._failed: RecordingError | None = None
        try:
            self._f = h5py.File(self.path, "w", libver="latest")
            f = self._f
            f.attrs["format"] = FORMAT_NAME
            f.attrs["schema_version"] = SCHEMA_VERSION
            f.attrs["meta"] = _dumps(meta_to_dict(meta))
            f.attrs["columns"] = _dumps(self.columns)
            f.attrs["flush_interval_s"] = self.flush_interval_s
            f.attrs["created_utc"] = datetime.now(UTC).isoformat()
            # unwritten space reads as NaN, so rows a failed write never reached are recognisable
            self._frames = f.create_dataset("frames", shape=(0, self.width), maxshape=(None, self.width),
                                            dtype="f8", chunks=(512, self.width), fillvalue=np.nan)
            self._ev = f.create_dataset("events", shape=(0,), maxshape=(None,), dtype=_EVENT_DTYPE,
                                        chunks=(64,))
            self._status = f.create_dataset("status", data=np.zeros(1, np.int8))
            f.swmr_mode = True
            f.flush()
            st = os.stat(self.path)
            self._inode = (st.st_dev, st.st_ino)
        except OSError as exc:
            raise RecordingError(f"{self.path}: cannot create the recording: {exc}") from exc

    # -- appending --


    @property
    def n_frames(self) -> int:
        """Frames appended so far (flushed or buffered)."""
        return self.n_written + self._nbuf
    def _grow(self, need: int) -> None:
        """Enlarge the in-memory frame table; ``_bufs`` are per-field views into it."""
        if need > self._cap:
            cap = max(need, 2 * self._cap)
            table = np.zeros((cap, self.width))
            table[: self._nbuf] = self._table[: self._nbuf]
            self._table, self._cap = table, cap
            self._bufs = {k: table[:, c["start"]: c["stop"]].reshape((cap, *c["shape"]))
                          for k, c in self.columns.items()}
            self._views = [self._bufs[k] for k in REQUIRED_FIELDS]

    def append(self, time: float, measured_js, measured_jv, measured_cp=None, measured_cf=None,
               footswitch: bool = False, tool_id=(0, 0), subtask=None, primitive=None, setpoint_js=None,
               **extra) -> None:
        """Append one frame (SI units; shapes as in :mod:`iras_drake.data.trial`). ``subtask``,
        ``primitive``, ``setpoint_js`` and ``extra`` arrays only when the recording declared them."""
        if self._closed or self._failed is not None:
            self._check_open()
        i = self._nbuf
        if i >= self._cap:
            self._grow(i + 1)
        v = self._views
        v[0][i] = time
        v[1][i] = measured_js
        v[2][i] = measured_jv
        if measured_cp is None:  # eq 3.1 for the whole buffer at the flush (``_fill_cp``), not per frame
            self._cp_rows.append(i)
        else:
            v[3][i] = measured_cp
        v[4][i] = 0.0 if measured_cf is None else measured_cf
        v[5][i] = footswitch
        v[6][i] = tool_id
        try:
            if subtask is not None:
                self._bufs["subtask"][i] = subtask
            if primitive is not None:
                self._bufs["primitive"][i] = primitive
        except KeyError as exc:
            raise ValueError(f"{exc.args[0]} = ...: not a field of this recording; declare it in "
                             f"optional (fields {sorted(self.fields)})") from None
        if setpoint_js is not None or extra:
            self._append_optional(i, setpoint_js=setpoint_js, **extra)
        self._nbuf = i + 1
        self._last_time = t = float(time)
        if self._flushed_time is None:
            self._flushed_time = t
        iv = self.flush_interval_s
        if t - self._flushed_time >= iv or _time.monotonic() - self._wall >= iv:
            self.flush()

    def _fill_cp(self) -> None:
        """The tip poses (eq 3.1) of the buffered rows appended without one, in one vectorised call
        (the same values as per frame: the kinematics are elementwise over the frames)."""
        if self._cp_rows:
            rows = np.array(self._cp_rows)
            self._cp_rows = []
            self._bufs["measured_cp"][rows] = _cp_from_js(self._bufs["measured_js"][rows])

    def _append_optional(self, i: int, **values) -> None:
        b = self._bufs
        for k, v in values.items():
            if v is None:
                continue
            key = k if k in self.fields else EXTRA_PREFIX + k
            if key not in self.fields:
                raise ValueError(f"{k} = ...: not a field of this recording; fields {sorted(self.fields)}")
            b[key][i] = v

    def append_many(self, arrays: dict[str, np.ndarray]) -> None:
        """Append a block of frames given as field name -> ``(n, ...)`` array."""
        self._check_open()
        if "time" not in arrays:
            raise ValueError("arrays: missing field 'time'")
        n = len(arrays["time"])
        if n == 0:
            return
        arrays = dict(arrays)
        if arrays.get("measured_cp") is None and "measured_js" in arrays:
            arrays["measured_cp"] = _cp_from_js(np.asarray(arrays["measured_js"], float))
        for k in arrays:
            key = k if k in self.fields else EXTRA_PREFIX + k
            if key not in self.fields:
                raise ValueError(f"{k}: not a field of this recording; fields {sorted(self.fields)}")
        # write big blocks through in slices of about one flush interval of data time
        t = np.asarray(arrays["time"], float)
        start = 0
        while start < n:
            t0 = t[start]
            stop = int(np.searchsorted(t, t0 + self.flush_interval_s, side="left"))
            stop = max(stop, start + 1)
            self._grow(self._nbuf + (stop - start))
            for k, v in arrays.items():
                key = k if k in self.fields else EXTRA_PREFIX + k
                self._bufs[key][self._nbuf: self._nbuf + (stop - start)] = np.asarray(v)[start:stop]
            self._nbuf += stop - start
            self._last_time = float(t[stop - 1])
            start = stop
            self._maybe_flush()

    def add_event(self, event: Event) -> None:
        """Record a surgical event (written with the next flush); refused at once if it cannot be
        stored (non-finite time, kind over 32 or arm over 16 characters, info over 1024 bytes of JSON)."""
        self._check_open()
        _events_to_array([event])
        self._events.append(event)

    def _maybe_flush(self) -> None:
        if self._flushed_time is None:
            self._flushed_time = float(self._bufs["time"][0]) if self._nbuf else None
        data_due = (self._last_time is not None and self._flushed_time is not None
                    and self._last_time - self._flushed_time >= self.flush_interval_s)
        if data_due or _time.monotonic() - self._wall >= self.flush_interval_s:
            self.flush()

    def _check_open(self) -> None:
        if self._failed is not None:
            raise self._failed
        if self._closed:
            raise RecordingError(f"{self.path}: the recording is closed")

    def _fail(self, why: str, exc: BaseException | None = None, close: bool = True) -> None:
        msg = f"{self.path}: recording failed ({why}); {self.n_written} frames up to the last flush are kept"
        rescued = None
        if "removed" in why:
            rescued = self._rescue()
            msg += f"; rescued to {rescued}" if rescued else "; rescue failed"
        self._failed = RecordingError(msg)
        self._failed.rescued_path = rescued
        self._failed.frames_kept = self.n_written
        if close:
            try:
                self._f.close()
            except Exception:  # noqa: BLE001 -- the file is already broken; keep the first error
                pass
        else:
            # HDF5 cannot close a file whose write failed without risking a crash; keep it open
            _BROKEN.append(self._f)
        raise self._failed from exc

    def _rescue(self) -> Path | None:
        """The open handle still reads the unlinked file: copy it and the buffer elsewhere."""
        try:
            self._fill_cp()
            table = np.concatenate([self._frames[: self.n_written], self._table[: self._nbuf]])
            arrays = _split_columns(table, self.columns)
            out = Path(tempfile.gettempdir()) / f"iras-rescue-{os.getpid()}-{self.path.name}"
            trial = _trial_from_arrays(arrays, self.meta, list(self._events))
            trial.meta.extra["complete"] = False
            save_trial(trial, out, overwrite=True)
            return out
        except Exception:  # noqa: BLE001 -- the rescue is best effort; the error says it failed
            return None

    def _quick_ok(self, n: int, prev: float | None) -> bool:
        """One vectorised pass over the buffered table: finite, increasing time, labels in range."""
        blk = self._table[:n]
        if not np.isfinite(blk).all():
            return False
        t = blk[:, self._time_col]
        if (prev is not None and t[0] <= prev) or (n > 1 and not (np.diff(t) > 0).all()):
            return False
        a = blk[:, self._int_cols]
        if not (a == np.round(a)).all():
            return False
        for cols, lo, hi in self._int_limits:
            x = blk[:, cols]
            if x.min() < lo or (hi is not None and x.max() >= hi):
                return False
        return True

    def flush(self) -> None:
        """Write buffered frames and events and flush the file to disk."""
        self._check_open()
        self._fill_cp()
        n = self._nbuf
        where = str(self.path)
        arrays = {k: v[:n] for k, v in self._bufs.items()}
        if n:
            prev = None if self.n_written == 0 else self._written_last_time
            try:
                if not self._quick_ok(n, prev):
                    validate_arrays(arrays, self.meta, where, self.n_written, prev)
            except TrialFormatError:
                # keep what precedes the bad frame, then fail loudly
                good = 0
                for j in range(n):
                    try:
                        validate_arrays({k: v[j: j + 1] for k, v in arrays.items()}, self.meta, where,
                                        self.n_written + j, prev if j == 0 else float(arrays["time"][j - 1]))
                    except TrialFormatError:
                        break
                    good = j + 1
                self._nbuf = good
                if good:
                    self.flush()
                self._nbuf = 0
                raise
        try:
            st = os.stat(self.path)
            if (st.st_dev, st.st_ino) != self._inode:
                raise FileNotFoundError
        except FileNotFoundError:
            self._fail("the file or its folder was removed")
        try:
            if n:
                # never let HDF5 hit a full disk: a failed HDF5 write can corrupt the file
                need = n * self.width * 8 + 512 * self.width * 8 + (1 << 16)
                free = shutil.disk_usage(self.path.parent).free
                if free < need + self.min_free_bytes:
                    self._fail(f"disk full: {free} bytes free")
                limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
                if limit != resource.RLIM_INFINITY and os.path.getsize(self.path) + need > limit:
                    self._fail(f"disk full: the file size limit of {limit} bytes is reached")
                if self.n_written + n > self._extent:
                    # grow the dataset in big steps; rows not yet written read as NaN
                    self._extent = self.n_written + n + _GROWTH_ROWS
                    self._frames.resize(self._extent, axis=0)
                fspace = self._frames.id.get_space()
                fspace.select_hyperslab((self.n_written, 0), (n, self.width))
                self._frames.id.write(h5s.create_simple((n, self.width)), fspace,
                                      np.ascontiguousarray(self._table[:n]))
            if self._events:
                m0 = len(self._ev)
                self._ev.resize(m0 + len(self._events), axis=0)
                self._ev[m0:] = _events_to_array(self._events)
                self._events = []
            self._f.flush()
        except RecordingError:
            raise
        except (OSError, RuntimeError) as exc:  # h5py reports failed writes as either
            first = str(exc).split("\n")[0]
            self._fail(f"write error: {first}", exc, close=False)
        if n:
            self._written_last_time = float(arrays["time"][n - 1])
            self.n_written += n
        self._nbuf = 0
        self._flushed_time = self._last_time
        self._wall = _time.monotonic()

    def close(self, meta: TrialMeta | None = None) -> Path:
        """Flush, mark the trial complete and store the final metadata; returns the path."""
        if self._closed:
            return self.path
        self.flush()
        self._closed = True
        final = meta or self.meta
        try:
            self._frames.resize(self.n_written, axis=0)
            self._f.flush()
            self._f.close()
            with h5py.File(self.path, "r+", libver="latest") as f:
                f.attrs["meta"] = _dumps(meta_to_dict(final))
                f["status"][0] = 1
        except OSError as exc:
            raise RecordingError(f"{self.path}: closing failed: {exc}; {self.n_written} frames kept") from exc
        return self.path

    def abort(self) -> None:
        """Stop without marking the trial complete (what was flushed stays readable)."""
        if not self._closed:
            self._closed = True
            try:
                self._f.close()
            except Exception:  # noqa: BLE001
                pass

    def __enter__(self) -> TrialWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        elif not self._closed and self._failed is None:
            try:
                self.flush()
            finally:
                self.abort()


def _cp_from_js(q: np.ndarray) -> np.ndarray:
    from iras_drake.data.synthetic import rotation_to_quaternion

    poses = tip_pose_world(q)
    return np.concatenate([poses[..., :3, 3], rotation_to_quaternion(poses[..., :3, :3])], axis=-1)


def cp_from_js(q: np.ndarray) -> np.ndarray:
    """Tool-tip poses ``(N, 2, 7)`` (x y z m, qw qx qy qz) from joints ``(N, 10)`` by eq 3.1."""
    return _cp_from_js(np.asarray(q, float))


def _events_to_array(events: list[Event]) -> np.ndarray:
    a = np.zeros(len(events), dtype=_EVENT_DTYPE)
    for i, e in enumerate(events):
        info = _dumps(e.info).encode()
        if len(info) > 1024:
            raise ValueError(f"event {i} info: {len(info)} bytes of JSON, at most 1024")
        if len(e.kind.encode()) > 32 or len(e.arm.encode()) > 16:
            raise ValueError(f"event {i}: kind {e.kind!r} (max 32) or arm {e.arm!r} (max 16) too long")
        if not np.isfinite(e.time) or not np.all(np.isfinite(e.position)):
            raise ValueError(f"event {i}: time {e.time!r} / position {e.position!r} must be finite")
        a[i] = (e.time, e.kind.encode(), e.arm.encode(), np.asarray(e.position, float), info)
    return a


def save_trial(trial: Trial, path: str | Path, overwrite: bool = False,
               flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S) -> Path:
    """Write a complete in-memory trial to ``path`` (validated first). The file is written under a
    temporary name (``<name>.part``) and renamed when complete, so ``path`` never holds half a trial."""
    path = Path(path)
    validate_trial(trial, str(path))
    if path.exists() and not overwrite:
        raise TrialExistsError("exists; refusing to overwrite a trial", file=path)
    part = path.with_name(path.name + ".part")
    optional = tuple(n for n in OPTIONAL_FIELDS if getattr(trial, n) is not None)
    extra = {k: np.asarray(v).shape[1:] for k, v in trial.extra_arrays.items()}
    arrays = trial_arrays(trial)
    w = TrialWriter(part, trial.meta, optional, extra, flush_interval_s=flush_interval_s, overwrite=True)
    try:
        # one block: a complete trial needs no per-second flushes
        w._grow(trial.n_frames)
        for k, v in arrays.items():
            w._bufs[k][: trial.n_frames] = v
        w._nbuf = trial.n_frames
        w._last_time = float(trial.time[-1]) if trial.n_frames else None
        for e in trial.events:
            w.add_event(e)
        w.close()
    except BaseException:
        w.abort()
        part.unlink(missing_ok=True)
        raise
    os.replace(part, path)
    return path


# --- reading ---------------------------------------------------------------------------------


def _split_columns(table: np.ndarray, columns: dict[str, dict], cast: bool = True) -> dict[str, np.ndarray]:
    """Per-field arrays from a frame table (copies), cast to each field's dtype when ``cast``."""
    n = len(table)
    out = {}
    for k, c in columns.items():
        a = np.array(table[:, c["start"]: c["stop"]]).reshape((n, *c["shape"]))
        out[k] = a.astype(c["dtype"]) if cast and c["dtype"] != "f8" else a
    return out


def _trial_from_arrays(arrays: dict[str, np.ndarray], meta: TrialMeta, events: list[Event]) -> Trial:
    kw = {k: np.ascontiguousarray(arrays[k]) for k in REQUIRED_FIELDS}
    kw["footswitch"] = kw["footswitch"].astype(bool)
    kw["tool_id"] = kw["tool_id"].astype(np.int64)
    for k in OPTIONAL_FIELDS:
        if k in arrays:
            kw[k] = np.ascontiguousarray(arrays[k])
            if k in LABEL_FIELDS:
                kw[k] = kw[k].astype(np.int64)
    extra = {k[len(EXTRA_PREFIX):]: np.ascontiguousarray(v) for k, v in arrays.items()
             if k.startswith(EXTRA_PREFIX)}
    return Trial(meta=meta, events=events, extra_arrays=extra, **kw)


def _stored_eof(path: Path) -> tuple[int, int, int] | None:
    """(end-of-file address stored in the HDF5 superblock, actual size, file-consistency flags);
    None if not readable.

    Reads superblock versions 2/3 (what ``libver="latest"`` writes) and 0/1 at offset 0; the
    flags (0 for versions 0/1) have bit 2 set while a SWMR writer has the file open (or was killed).
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(128)
            size = os.fstat(fh.fileno()).st_size
    except OSError:
        return None
    if len(head) < 9 or head[:8] != b"\x89HDF\r\n\x1a\n":
        return None
    ver = head[8]
    if ver in (2, 3) and len(head) >= 12:
        so, flags = head[9], head[11]
        off = 12 + 2 * so
    elif ver in (0, 1) and len(head) >= 16:
        so, flags = head[13], 0
        off = 24 + (4 if ver == 1 else 0) + 2 * so
    else:
        return None
    if so not in (2, 4, 8) or len(head) < off + so:
        return None
    return int.from_bytes(head[off: off + so], "little"), size, flags


_SWMR_WRITE_FLAG = 0x04  # superblock file-consistency flag: opened by a SWMR writer


def _open_read(path: Path, wait_s: float = 2.0) -> h5py.File:
    """Open for reading without SWMR first (fails at once on a truncated or damaged file); SWMR
    only for a file whose superblock says a SWMR writer has it (being written, or killed while
    written), after checking that the file's end is where its superblock says. A damaged file
    never reaches the SWMR open, which retries damaged metadata for minutes."""
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        first = exc
    why = str(first).splitlines()[0] if str(first) else type(first).__name__
    if "truncated" in why:
        raise TrialFormatError(f"truncated HDF5 file ({why})", file=path)
    deadline = _time.monotonic() + wait_s
    while True:  # a file being written catches up within a flush interval; a cut file never does
        eof = _stored_eof(path)
        if eof is None or not eof[2] & _SWMR_WRITE_FLAG:
            raise TrialFormatError(f"not a readable HDF5 trial file ({why})", file=path)
        if eof[0] <= eof[1]:
            break
        if _time.monotonic() > deadline:
            raise TrialFormatError(f"truncated HDF5 file: {eof[1]} bytes, its superblock says "
                                   f"{eof[0]}", file=path)
        _time.sleep(0.05)
    _probe_swmr_open(path)
    return h5py.File(path, "r", libver="latest", swmr=True)


#: Seconds a SWMR open may take in the probe process before the file is called damaged.
SWMR_PROBE_TIMEOUT_S = 8.0


def _probe_swmr_open(path: Path) -> None:
    """Open ``path`` with SWMR in a separate process first, with a time limit: HDF5's SWMR reader
    retries damaged metadata for minutes, and a C call cannot be interrupted in this process."""
    import subprocess
    import sys

    code = "import sys, h5py; h5py.File(sys.argv[1], 'r', libver='latest', swmr=True).close()"
    try:
        r = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True,
                           timeout=SWMR_PROBE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise TrialFormatError(f"damaged HDF5 file: a SWMR open did not finish in {SWMR_PROBE_TIMEOUT_S:g} s",
                               file=path) from None
    if r.returncode != 0:
        last = (r.stderr.strip().splitlines() or ["unreadable"])[-1][:200]
        raise TrialFormatError(f"not a readable HDF5 trial file ({last})", file=path)


def _open_trial(path: Path) -> h5py.File:
    """Open a trial file for reading; a missing or unreadable file is a clear error."""
    if not path.is_file():
        raise TrialFormatError("no such trial file", file=path)
    try:
        return _open_read(path)
    except OSError as exc:
        raise TrialFormatError(f"{path}: not a readable HDF5 trial file ({exc})") from None


_H5_ERRORS = (OSError, RuntimeError, KeyError, TypeError, ValueError, IndexError)


def read_header(path: str | Path) -> dict:
    """Schema version, metadata, frame count and completeness of a trial file, without the frames."""
    path = Path(path)
    return _guarded(_read_header, path)


def _read_header(path: Path) -> dict:
    with _open_trial(path) as f:
        return _header(f, path)


def _guarded(fn, path: Path, *args):
    """``fn(path, *args)`` with HDF5's own exceptions for damaged internals turned into the family."""
    try:
        return fn(path, *args)
    except IrasError:
        raise
    except _H5_ERRORS as exc:  # HDF5 internals damaged beyond the structure checks
        raise TrialFormatError(f"damaged HDF5 content ({type(exc).__name__}: {exc})", file=path) from None


def _header(f: h5py.File, path: Path) -> dict:
    fmt = f.attrs.get("format")
    if fmt != FORMAT_NAME:
        raise TrialFormatError(f"{path}: attribute 'format' = {fmt!r}, expected {FORMAT_NAME!r}")
    ver = f.attrs.get("schema_version")
    if ver is None:
        raise TrialFormatError(f"{path}: missing attribute 'schema_version'")
    if isinstance(ver, np.ndarray) and ver.shape == ():
        ver = ver[()]
    if isinstance(ver, bool | np.bool_) or not isinstance(ver, int | np.integer) or ver < 1:
        raise TrialFormatError("must be an integer >= 1", file=path, field="schema_version",
                               value=ver.tolist() if isinstance(ver, np.ndarray) else ver)
    ver = int(ver)
    if ver > SCHEMA_VERSION:
        raise TrialFormatError(f"{path}: schema_version {ver} is newer than this code supports "
                               f"({SCHEMA_VERSION}); update iras-drake to read it")
    if "meta" not in f.attrs:
        raise TrialFormatError(f"{path}: missing attribute 'meta'")
    try:
        meta_d = json.loads(f.attrs["meta"])
    except (json.JSONDecodeError, TypeError) as exc:
        raise TrialFormatError(f"{path}: attribute 'meta' is not valid JSON ({exc})") from None
    meta = meta_from_dict(meta_d, f"{path}: meta")
    for ds in ("frames", "events", "status"):
        if ds not in f:
            raise TrialFormatError(f"{path}: missing dataset {ds!r}")
        if not isinstance(f[ds], h5py.Dataset):
            raise TrialFormatError("must be a dataset, not a group", file=path, field=ds)
    status = f["status"]
    if status.shape != (1,) or status.dtype.kind not in "iu":
        raise TrialFormatError("must be one integer (0 recording, 1 closed)", file=path, field="status",
                               value=f"shape {status.shape}, dtype {status.dtype}")
    st = int(status[0])
    if st not in (0, 1):
        raise TrialFormatError("must be 0 (recording) or 1 (closed)", file=path, field="status", value=st)
    complete = st == 1
    frames = f["frames"]
    if frames.ndim != 2 or frames.dtype.kind not in "fiu":
        raise TrialFormatError("must be a 2-D numeric table", file=path, field="frames",
                               value=f"shape {frames.shape}, dtype {frames.dtype}")
    ev = f["events"]
    missing = [k for k in _EVENT_DTYPE.names if ev.dtype.names is None or k not in ev.dtype.names]
    if ev.ndim != 1 or missing:
        raise TrialFormatError(f"must be a 1-D table with fields {list(_EVENT_DTYPE.names)}", file=path,
                               field="events", value=f"shape {ev.shape}, dtype {ev.dtype}")
    for k in ("time", "position"):
        if ev.dtype[k].base.kind != "f" or ev.dtype[k].shape != _EVENT_DTYPE[k].shape:
            raise TrialFormatError("wrong dtype", file=path, field=f"events.{k}", value=str(ev.dtype[k]))
    for k in ("kind", "arm", "info"):
        if ev.dtype[k].kind != "S" or ev.dtype[k].shape != ():
            raise TrialFormatError("must be a byte string", file=path, field=f"events.{k}",
                                   value=str(ev.dtype[k]))
    n = int(frames.shape[0])
    if not complete and n:
        n -= _unwritten_tail(f["frames"][()])
    return {"schema_version": ver, "meta": meta, "n_frames": n, "complete": complete}


def _unwritten_tail(table: np.ndarray) -> int:
    """Trailing rows never written (all NaN: the fill value of a dataset grown ahead of its data)."""
    unwritten = np.isnan(table).all(axis=1)
    return len(table) if unwritten.all() else int(np.argmin(unwritten[::-1]))


def load_trial(path: str | Path, allow_incomplete: bool = True) -> Trial:
    """Read and validate a trial file. An unfinished recording (killed or still running) loads its
    flushed frames with ``meta.extra["complete"] = False`` unless ``allow_incomplete`` is False."""
    return _guarded(_load_trial, Path(path), allow_incomplete)


def _check_columns(columns, path: Path) -> None:
    if not isinstance(columns, dict) or not columns:
        raise TrialFormatError("must be a JSON object of fields", file=path, field="columns",
                               value=columns)
    for name, c in columns.items():
        ok = (isinstance(c, dict) and _is_int(c.get("start")) and _is_int(c.get("stop"))
              and 0 <= c["start"] < c["stop"] <= 10**5 and isinstance(c.get("shape", []), list)
              and all(_is_int(x) and 0 < x <= 10**4 for x in c.get("shape", []))
              and c.get("dtype", "f8") in ("f8", "u1", "i2", "i4"))
        if not ok:
            raise TrialFormatError("must be {start, stop, shape, dtype} with 0 <= start < stop",
                                   file=path, field=f"columns.{name}", value=c)


def _load_trial(path: Path, allow_incomplete: bool) -> Trial:
    f = _open_trial(path)
    with f:
        h = _header(f, path)
        meta: TrialMeta = h["meta"]
        if not h["complete"] and not allow_incomplete:
            raise TrialFormatError(f"{path}: the recording was not closed (incomplete)")
        if "columns" not in f.attrs:
            raise TrialFormatError(f"{path}: missing attribute 'columns'")
        try:
            columns = json.loads(f.attrs["columns"])
        except (json.JSONDecodeError, TypeError) as exc:
            raise TrialFormatError(f"{path}: attribute 'columns' is not valid JSON ({exc})") from None
        _check_columns(columns, path)
        for name in REQUIRED_FIELDS:
            if name not in columns:
                raise TrialFormatError(f"{path}: missing field {name!r}")
        for name, c in columns.items():
            spec = REQUIRED_FIELDS.get(name) or OPTIONAL_FIELDS.get(name)
            if spec is None and not name.startswith(EXTRA_PREFIX):
                raise TrialFormatError(f"{path}: unknown field {name!r}")
            got = tuple(c.get("shape", ()))
            if spec is not None and got != spec[0]:
                raise TrialFormatError(f"{path}: field {name!r} has per-frame shape {got}, "
                                       f"expected {spec[0]}")
            if c["stop"] - c["start"] != (int(np.prod(got)) if got else 1):
                raise TrialFormatError(f"{path}: field {name!r} spans columns {c['start']}..{c['stop']}, "
                                       f"which does not fit its shape {got}")
        frames_ds = f["frames"]
        width = max(c["stop"] for c in columns.values())
        if frames_ds.ndim != 2 or frames_ds.shape[1] != width:
            raise TrialFormatError(f"{path}: dataset 'frames' has shape {frames_ds.shape}, "
                                   f"expected (N, {width})")
        table = frames_ds[()]
        ev = f["events"][()]
    trimmed = 0
    if not h["complete"] and len(table):
        # a write cut short leaves rows that were never written; they read as the NaN fill value
        trimmed = _unwritten_tail(table)
        table = table[: len(table) - trimmed]
    arrays = _split_columns(table, columns, cast=False)
    validate_arrays(arrays, meta, str(path))
    arrays = {k: v if columns[k]["dtype"] == "f8" else v.astype(columns[k]["dtype"])
              for k, v in arrays.items()}
    events = []
    for e in ev:
        try:
            info = json.loads(e["info"].decode() or "{}")
            kind, arm = e["kind"].decode(), e["arm"].decode()
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise TrialFormatError(f"{path}: field 'events' holds text that is not UTF-8 JSON") from None
        if not isinstance(info, dict):
            raise TrialFormatError("must be a JSON object", file=path, field="events.info", value=info)
        events.append(Event(float(e["time"]), kind, arm,
                            tuple(float(x) for x in e["position"]), info))
    if not np.all(np.isfinite([e.time for e in events])) or not np.all(
            np.isfinite([e.position for e in events])):
        raise TrialFormatError(f"{path}: field 'events' has a non-finite time or position")
    meta.extra = dict(meta.extra)
    meta.extra["complete"] = h["complete"]
    del trimmed
    return _trial_from_arrays(arrays, meta, events)


def trial_filename(meta: TrialMeta) -> str:
    """A file name for a trial: ``<task>_<subject>_<trial:03d>.h5`` (unsafe characters replaced)."""
    safe = lambda s: "".join(c if c.isalnum() or c in "-." else "-" for c in str(s).replace("_", "-"))  # noqa: E731
    return f"{safe(meta.task)}_{safe(meta.subject)}_{int(meta.trial_number):03d}{SUFFIX}"
