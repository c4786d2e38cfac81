"""Plain CSV, both ways: one ``.csv`` per trial (one row a frame) plus a ``.json`` sidecar.

Columns (SI units; the header row names them; only ``time`` and the ten joints are required when
reading, the rest defaults as noted)::

    time                                  s
    left_pitch ... right_grasp            measured_js, project order (rad; translation m)
    <joint>_vel                           measured_jv (default: finite differences of the joints)
    <arm>_x <arm>_y <arm>_z               measured_cp tip position, m (default: forward kinematics)
    <arm>_qw <arm>_qx <arm>_qy <arm>_qz   measured_cp orientation (default: forward kinematics)
    <arm>_fx .. <arm>_tz                  measured_cf, N and N*m (default 0)
    footswitch                            0/1 (default 0)
    <arm>_tool                            index into TOOLS or its name (default grasping_forceps)
    subtask, <arm>_primitive              int labels, -1 unknown (optional)
    <joint>_setpoint                      setpoint_js (optional)

The sidecar (``<name>.json``: ``{"schema_version", "meta", "events"}``) carries the metadata and
events; without one, metadata comes from the caller. A row with the wrong number of columns or a
value that is not a number is refused, naming the file, the line and the column.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from iras_drake.conventions import ARMS, JOINT_NAMES
from iras_drake.data.format import (
    TrialFormatError,
    cp_from_js,
    meta_from_dict,
    meta_to_dict,
    validate_trial,
)
from iras_drake.data.trial import TOOLS, Event, Trial, TrialMeta

CSV_SCHEMA_VERSION = 1
_CP = ("x", "y", "z", "qw", "qx", "qy", "qz")
_CF = ("fx", "fy", "fz", "tx", "ty", "tz")


def csv_columns(trial: Trial) -> list[str]:
    """Header of a trial's CSV file."""
    cols = ["time", *JOINT_NAMES, *(f"{j}_vel" for j in JOINT_NAMES)]
    cols += [f"{a}_{c}" for a in ARMS for c in _CP]
    cols += [f"{a}_{c}" for a in ARMS for c in _CF]
    cols += ["footswitch", *(f"{a}_tool" for a in ARMS)]
    if trial.subtask is not None:
        cols.append("subtask")
    if trial.primitive is not None:
        cols += [f"{a}_primitive" for a in ARMS]
    if trial.setpoint_js is not None:
        cols += [f"{j}_setpoint" for j in JOINT_NAMES]
    return cols


def write_csv(trial: Trial, path: str | Path) -> Path:
    """Write ``trial`` to ``path`` (``.csv``) and its sidecar ``.json``; returns the CSV path."""
    path = Path(path)
    validate_trial(trial, str(path))
    n = trial.n_frames
    blocks = [trial.time[:, None], trial.measured_js, trial.measured_jv, trial.measured_cp.reshape(n, 14),
              trial.measured_cf.reshape(n, 12), trial.footswitch[:, None].astype(float),
              trial.tool_id.astype(float)]
    if trial.subtask is not None:
        blocks.append(trial.subtask[:, None].astype(float))
    if trial.primitive is not None:
        blocks.append(trial.primitive.astype(float))
    if trial.setpoint_js is not None:
        blocks.append(trial.setpoint_js)
    table = np.hstack(blocks)
    cols = csv_columns(trial)
    with path.open("w", newline="") as f:
        f.write(",".join(cols) + "\n")
        np.savetxt(f, table, delimiter=",", fmt="%.17g")  # 17 digits: doubles round-trip exactly
    side = {"schema_version": CSV_SCHEMA_VERSION, "meta": meta_to_dict(trial.meta),
            "events": [vars(e) | {"position": list(e.position)} for e in trial.events]}
    path.with_suffix(".json").write_text(json.dumps(side, indent=1, default=float))
    return path


def _parse_tool(v: str, where: str) -> int:
    if v in TOOLS:
        return TOOLS.index(v)
    try:
        x = float(v)
    except ValueError:
        raise TrialFormatError(f"{where}: tool {v!r} is neither an index nor one of {list(TOOLS)}") from None
    if x != round(x):
        raise TrialFormatError(f"{where}: tool {v!r} is not an integer index")
    return int(x)


def _parse_rows(path: Path, header: list[str], tool_cols: set[int]) -> np.ndarray:
    with path.open(newline="", encoding="utf-8-sig") as f:
        rows = list(csv.reader(f))[1:]
    data = np.empty((len(rows), len(header)))
    for ln, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise TrialFormatError(f"{path}: line {ln}: {len(row)} columns, expected {len(header)}")
        for j, v in enumerate(row):
            if j in tool_cols:
                data[ln - 2, j] = _parse_tool(v.strip(), f"{path}: line {ln}, column {header[j]!r}")
                continue
            try:
                data[ln - 2, j] = float(v)
            except ValueError:
                raise TrialFormatError(f"{path}: line {ln}, column {header[j]!r}: {v!r} is not a "
                                       "number") from None
    return data


def read_csv(path: str | Path, meta: TrialMeta | None = None) -> Trial:
    """Read a trial CSV (and its sidecar if present); missing optional columns get defaults.

    Bad content is a :class:`TrialFormatError` naming the file, line and column: a sidecar that is
    not a JSON object (or whose ``events`` is not a list of objects), non-UTF-8 text, a ``;`` or
    tab delimiter, a non-integer tool, label or footswitch value. A UTF-8 byte-order mark is
    accepted."""
    from iras_drake.checks import guard, read_json

    path = Path(path)
    if not path.is_file():
        raise TrialFormatError("no such CSV file", file=path)
    with guard(TrialFormatError, path, "CSV trial"):
        return _read_csv(path, meta, read_json)


def _read_csv(path: Path, meta: TrialMeta | None, read_json) -> Trial:
    side = path.with_suffix(".json")
    events: list[Event] = []
    if side.is_file():
        d = read_json(side, TrialFormatError)
        if not isinstance(d, dict):
            raise TrialFormatError("must be a JSON object {schema_version, meta, events}", file=side,
                                   value=type(d).__name__)
        ver = d.get("schema_version")
        if not isinstance(ver, int) or isinstance(ver, bool) or not 1 <= ver <= CSV_SCHEMA_VERSION:
            raise TrialFormatError(f"missing, or not an integer in [1, {CSV_SCHEMA_VERSION}]", file=side,
                                   field="schema_version", value=ver)
        meta = meta or meta_from_dict(d.get("meta"), f"{side}: meta")
        evs = d.get("events", [])
        if not isinstance(evs, list):
            raise TrialFormatError("must be a list of event objects", file=side, field="events", value=evs)
        for i, e in enumerate(evs):
            try:
                if not isinstance(e, dict) or not isinstance(e.get("info", {}), dict):
                    raise TypeError("an event must be an object whose info is an object")
                pos = tuple(float(x) for x in e.get("position", (0, 0, 0)))
                if len(pos) != 3:
                    raise ValueError(f"position has {len(pos)} values, expected 3")
                events.append(Event(float(e["time"]), str(e["kind"]), str(e.get("arm", "")), pos,
                                    dict(e.get("info", {}))))
            except (KeyError, TypeError, ValueError) as exc:
                raise TrialFormatError(f"{side}: events[{i}]: {exc}") from None
    if meta is None:
        meta = TrialMeta(subject=path.stem, skill_level="unknown", task="unknown", trial_number=0,
                         rate_hz=0.0)
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise TrialFormatError(f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})",
                               file=path) from None
    if "\x00" in text:
        raise TrialFormatError("binary file (NUL byte), not CSV text", file=path)
    first = text.splitlines()[0] if text.strip() else ""
    if not first.strip():
        raise TrialFormatError(f"{path}: empty file (no header row)")
    for delim, name in ((";", "';'"), ("\t", "tab")):
        if delim in first and "," not in first:
            raise TrialFormatError(f"line 1: the delimiter is {name}; this reader expects ','", file=path)
    header = [h.strip() for h in next(csv.reader([first]))]
    col = {h: i for i, h in enumerate(header)}
    for req in ("time", *JOINT_NAMES):
        if req not in col:
            raise TrialFormatError(f"{path}: line 1: missing column {req!r}")
    data = None
    try:
        data = np.loadtxt(text.splitlines()[1:], delimiter=",", ndmin=2)
        if data.size == 0:
            data = np.zeros((0, len(header)))
        if data.shape[1] != len(header):
            data = None
    except ValueError:
        data = None
    if data is None:  # tool names, or a bad line: parse row by row to name it
        data = _parse_rows(path, header, {col[f"{a}_tool"] for a in ARMS if f"{a}_tool" in col})
    n = len(data)
    names = ("footswitch", "subtask", *(f"{a}_{k}" for a in ARMS for k in ("tool", "primitive")))
    int_cols = [c for c in names if c in col]
    for c in int_cols:
        x = data[:, col[c]]
        bad = np.flatnonzero(~np.isfinite(x) | (x != np.round(x)) | (np.abs(x) > 1e6))
        if len(bad):
            raise TrialFormatError(f"line {bad[0] + 2}, column {c!r}: {x[bad[0]]!r} is not an integer",
                                   file=path)

    def cols(names):
        return data[:, [col[c] for c in names]] if all(c in col for c in names) else None

    t = data[:, col["time"]]
    js = cols(JOINT_NAMES)
    jv = cols([f"{j}_vel" for j in JOINT_NAMES])
    if jv is None:
        jv = np.gradient(js, t, axis=0) if n > 1 else np.zeros_like(js)
    cp = cols([f"{a}_{c}" for a in ARMS for c in _CP])
    cp = cp_from_js(js) if cp is None else cp.reshape(n, 2, 7)
    cf = cols([f"{a}_{c}" for a in ARMS for c in _CF])
    cf = np.zeros((n, 2, 6)) if cf is None else cf.reshape(n, 2, 6)
    fs = data[:, col["footswitch"]] != 0 if "footswitch" in col else np.zeros(n, bool)
    tool = np.zeros((n, 2), np.int64)
    for i, a in enumerate(ARMS):
        if f"{a}_tool" in col:
            tool[:, i] = data[:, col[f"{a}_tool"]].astype(np.int64)
    sub = data[:, col["subtask"]].astype(np.int64) if "subtask" in col else None
    prim = cols([f"{a}_primitive" for a in ARMS])
    prim = None if prim is None else prim.astype(np.int64)
    sp = cols([f"{j}_setpoint" for j in JOINT_NAMES])
    if meta.rate_hz <= 0 and n > 1:
        meta.rate_hz = float(1.0 / np.median(np.diff(t)))
    trial = Trial(time=t, measured_js=js, measured_jv=jv, measured_cp=cp, measured_cf=cf, footswitch=fs,
                  tool_id=tool, meta=meta, setpoint_js=sp, subtask=sub, primitive=prim, events=events)
    validate_trial(trial, str(path))
    return trial
