"""Strict loading of dataclasses from YAML/dicts: every unknown key and wrong type is an error.

``from_dict(Cls, data)`` walks the dataclass' type hints (nested dataclasses, ``list[...]``,
``tuple[...]``, ``dict[str, ...]``, ``X | None``, ``Literal[...]``) and raises
:class:`ConfigError` naming the dotted field path and the offending value. Range checks belong in
each dataclass' ``__post_init__``; raise :class:`ConfigError` there too (use :func:`check`).

Files are read by :func:`read_yaml` as YAML 1.2 (ruamel.yaml in safe mode: ``1e-3`` is a number,
``yes``/``no`` are strings, no Python tags), duplicate keys refused, and a binary, non-UTF-8 or
oversized file refused naming the file.
"""

from __future__ import annotations

import dataclasses
import math
import types
import warnings
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from iras_drake.errors import ConfigError, IrasError  # re-exported: the error family lives in errors

T = TypeVar("T")

#: The largest YAML file read (bytes): scenarios and sheets are a few kB.
MAX_YAML_BYTES = 4 << 20


def read_yaml(path: str | Path, error: type[IrasError] = ConfigError) -> Any:
    """Parse a YAML 1.2 file safely; refuse duplicate keys, binary and non-UTF-8 content.

    Every refusal is ``error`` naming the file (and the line for a YAML error).
    """
    path = Path(path)
    if not path.is_file():
        raise error("file does not exist", file=path)
    size = path.stat().st_size
    if size > MAX_YAML_BYTES:
        raise error(f"{size} bytes: too large for a YAML file (at most {MAX_YAML_BYTES})", file=path)
    raw = path.read_bytes()
    nul = raw.find(b"\x00")
    if nul >= 0:
        raise error(f"binary file (NUL byte at offset {nul}), not YAML text", file=path)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})",
                    file=path) from None
    yaml = YAML(typ="safe", pure=True)
    yaml.allow_duplicate_keys = False
    try:
        with warnings.catch_warnings():  # a reused anchor is legal YAML; ruamel warns on stderr
            warnings.simplefilter("ignore")
            return yaml.load(text)
    except YAMLError as exc:
        problem, mark = getattr(exc, "problem", None), getattr(exc, "problem_mark", None)
        if problem and mark is not None:
            text = f"line {mark.line + 1}, column {mark.column + 1}: {problem}"
        else:
            text = " ".join(str(exc).split())
        raise error(f"not valid YAML 1.2: {text[:300]}", file=path) from None
    except RecursionError:
        raise error("YAML nested too deeply", file=path) from None



def check(ok: bool, field: str, value: Any, why: str) -> None:
    """Raise :class:`ConfigError` ``"field = value: why"`` unless ``ok``."""
    if not ok:
        raise ConfigError(f"{field} = {value!r}: {why}")


def check_positive(field: str, value: float) -> None:
    """``value`` must be a finite number > 0."""
    check(isinstance(value, int | float) and math.isfinite(value) and value > 0, field, value,
          "must be a finite number > 0")


def check_nonneg(field: str, value: float) -> None:
    """``value`` must be a finite number >= 0."""
    check(isinstance(value, int | float) and math.isfinite(value) and value >= 0, field, value,
          "must be a finite number >= 0")


def check_range(field: str, value: float, lo: float, hi: float, unit: str = "") -> None:
    """``value`` must be a finite number in ``[lo, hi]`` (the field's physical range)."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value) \
        and lo <= value <= hi
    check(ok, field, value, f"must be a number in [{lo:g}, {hi:g}]{' ' + unit if unit else ''}")


def _convert(tp: Any, value: Any, path: str) -> Any:
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        tagged = {a.__dataclass_fields__["kind"].default: a for a in args
                  if dataclasses.is_dataclass(a) and "kind" in a.__dataclass_fields__}
        if tagged and isinstance(value, dict):  # a tagged union: the ``kind`` key picks the type
            kind = value.get("kind")
            check(kind in tagged, f"{path}.kind", kind, f"must be one of {list(tagged)}")
            return _convert(tagged[kind], value, path)
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(a, value, path)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if len(errors) == 1 else f"{path} = {value!r}: wrong type")
    if origin is Literal:
        choices = get_args(tp)
        check(value in choices, path, value, f"must be one of {list(choices)}")
        return value
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, path)
    if origin in (list, tuple):
        check(isinstance(value, list | tuple), path, value, "must be a list")
        args = get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            check(len(value) == len(args), path, value, f"must have {len(args)} items")
            pairs = enumerate(zip(args, value, strict=True))
            return tuple(_convert(a, v, f"{path}[{i}]") for i, (a, v) in pairs)
        item = args[0] if args else Any
        out = [_convert(item, v, f"{path}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if origin is dict:
        check(isinstance(value, dict), path, value, "must be a mapping")
        kt, vt = get_args(tp) or (Any, Any)
        return {_convert(kt, k, path): _convert(vt, v, f"{path}.{k}") for k, v in value.items()}
    if tp is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        check(ok, path, value, "must be a number")
        return float(value)
    if tp is int:
        check(isinstance(value, int) and not isinstance(value, bool), path, value, "must be an integer")
        return value
    if tp is bool:
        check(isinstance(value, bool), path, value, "must be true or false")
        return value
    if tp is str:
        check(isinstance(value, str), path, value, "must be a string")
        return value
    if tp is Path:
        check(isinstance(value, str | Path), path, value, "must be a path")
        return Path(value)
    return value


def from_dict(cls: type[T], data: Any, path: str = "") -> T:
    """Build dataclass ``cls`` from ``data``, refusing unknown keys and wrong types."""
    name = path or cls.__name__
    if isinstance(data, cls):
        return data
    check(isinstance(data, dict), name, data, f"must be a mapping of {cls.__name__} fields")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in data:
        if key not in fields:
            raise ConfigError(
                f"{path + '.' if path else ''}{key} = {data[key]!r}: unknown key "
                f"(known: {', '.join(sorted(fields))})"
            )
    kwargs = {k: _convert(hints[k], v, f"{path + '.' if path else ''}{k}") for k, v in data.items()}
    missing = [
        k for k, f in fields.items()
        if k not in kwargs and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise ConfigError(f"{name}: missing required key(s) {missing}")
    return cls(**kwargs)


def to_dict(obj: Any) -> Any:
    """A dataclass (tree) as plain YAML/JSON-able data."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, list | tuple):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    if isinstance(obj, Path):
        return str(obj)
    return obj


def load_yaml(cls: type[T], path: str | Path) -> T:
    """Load dataclass ``cls`` from a YAML file; a missing file or bad content is a clear error."""
    path = Path(path)
    data = read_yaml(path)
    if data is None:
        data = {}
    try:
        return from_dict(cls, data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    except RecursionError:
        raise ConfigError("nested too deeply", file=path) from None


__all__ = [
    "ConfigError", "check", "check_positive", "check_nonneg", "from_dict", "to_dict",
    "load_yaml", "read_yaml", "check_range",
]
