"""Strict loading of dataclasses from YAML/dicts: every unknown key and wrong type is an error.

``from_dict(Cls, data)`` walks the dataclass' type hints (nested dataclasses, ``list[...]``,
``tuple[...]``, ``dict[str, ...]``, ``X | None``, ``Literal[...]``) and raises
:class:`ConfigError` naming the dotted field path and the offending value. Range checks belong in
each dataclass' ``__post_init__``; raise :class:`ConfigError` there too (use :func:`check`).
"""

from __future__ import annotations

import dataclasses
import math
import types
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

import yaml

from iras_drake.errors import ConfigError  # re-exported: the error family lives in errors

T = TypeVar("T")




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


def _convert(tp: Any, value: Any, path: str) -> Any:
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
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
    if not path.is_file():
        raise FileNotFoundError(f"scenario file {str(path)!r} does not exist")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    try:
        return from_dict(cls, data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def dump_yaml(obj: Any, path: str | Path) -> None:
    """Write a dataclass (tree) to a YAML file."""
    Path(path).write_text(yaml.safe_dump(to_dict(obj), sort_keys=False))


__all__ = [
    "ConfigError", "check", "check_positive", "check_nonneg", "from_dict", "to_dict",
    "load_yaml", "dump_yaml",
]
