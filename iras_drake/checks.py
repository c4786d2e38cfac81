"""Checks of arrays read from files (no pydrake): shape, finiteness, plausibility, probabilities,
positive-definite covariances. Each raises the given kind of :class:`~iras_drake.errors.IrasError`
naming the file, the field and the offending value, so every loader reports bad content the same way.

:func:`guard` turns what a parser raises on malformed content (a missing key, a wrong type, a
damaged zip) into that error too, for the part of a loader that interprets a file's structure.
"""

from __future__ import annotations

import contextlib
import json
import struct
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from iras_drake.errors import IrasError

#: What a parser may raise on malformed (not merely out-of-range) content.
MALFORMED = (KeyError, IndexError, TypeError, ValueError, AttributeError, EOFError, OSError,
             zipfile.BadZipFile, UnicodeDecodeError, RecursionError, zlib.error, struct.error,
             NotImplementedError)  # NotImplementedError: a zip member with an unknown compression


@contextlib.contextmanager
def guard(error: type[IrasError], file: str | Path, what: str = "content") -> Iterator[None]:
    """Inside, a malformed structure raises ``error`` naming ``file`` (the family passes through)."""
    try:
        yield
    except IrasError:
        raise
    except MALFORMED as exc:
        text = str(exc).splitlines()[0][:200] if str(exc) else ""
        raise error(f"malformed {what} ({type(exc).__name__}: {text})", file=file) from None


def read_json(path: str | Path, error: type[IrasError], max_bytes: int = 64 << 20):
    """A JSON file as Python data; missing, oversized, non-UTF-8 or invalid JSON is ``error``."""
    path = Path(path)
    if not path.is_file():
        raise error("file does not exist", file=path)
    if path.stat().st_size > max_bytes:
        raise error(f"larger than {max_bytes} bytes", file=path)
    try:
        return json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise error(f"not UTF-8 text (byte {exc.start})", file=path) from None
    except (json.JSONDecodeError, RecursionError) as exc:
        raise error(f"not valid JSON ({exc})", file=path) from None


def load_npz(path: str | Path, error: type[IrasError]) -> dict[str, np.ndarray]:
    """Arrays of an ``.npz`` file without pickles (object arrays are refused)."""
    path = Path(path)
    if not path.is_file():
        raise error("file does not exist", file=path)
    with guard(error, path, "array file"), np.load(path, allow_pickle=False) as z:
        return {k: np.asarray(z[k]) for k in z.files}


def numeric(a, name: str, error: type[IrasError], file, shape: tuple | None = None,
            limit: float = 1e12) -> np.ndarray:
    """``a`` as a finite float array with ``|a| <= limit`` and, if given, this ``shape``
    (``None`` entries match any length)."""
    try:
        x = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise error("must be numeric", file=file, field=name, value=a) from None
    if shape is not None and (x.ndim != len(shape)
                              or any(s is not None and s != d for s, d in zip(shape, x.shape, strict=True))):
        raise error(f"has shape {x.shape}, expected {shape}", file=file, field=name)
    if not np.isfinite(x).all():
        raise error("has a non-finite value (NaN or inf)", file=file, field=name)
    if x.size and np.abs(x).max() > limit:
        raise error(f"has an implausible value (|x| > {limit:g})", file=file, field=name,
                    value=float(np.abs(x).max()))
    return x


def probabilities(a, name: str, error: type[IrasError], file, axis: int = -1,
                  tol: float = 1e-6) -> np.ndarray:
    """Non-negative entries summing to 1 along ``axis``."""
    x = numeric(a, name, error, file)
    if (x < -tol).any() or (x.size and not np.allclose(x.sum(axis=axis), 1.0, atol=1e-4)):
        raise error("must be probabilities (>= 0, summing to 1)", file=file, field=name)
    return x


def covariances(a, name: str, error: type[IrasError], file, semidefinite: bool = False) -> np.ndarray:
    """A stack ``(..., d, d)`` of symmetric positive-definite matrices (``semidefinite``: positive
    semi-definite is enough, e.g. a GMM projected back from a lower-dimensional PCA space)."""
    x = numeric(a, name, error, file)
    if x.ndim < 2 or x.shape[-1] != x.shape[-2]:
        raise error(f"has shape {x.shape}, expected (..., d, d)", file=file, field=name)
    if x.size == 0:
        return x
    if not np.allclose(x, np.swapaxes(x, -1, -2), rtol=1e-6, atol=1e-9 * max(1.0, np.abs(x).max())):
        raise error("must be symmetric", file=file, field=name)
    if semidefinite:
        w = np.linalg.eigvalsh(x)
        if (w < -1e-9 * np.maximum(np.abs(w).max(axis=-1, keepdims=True), 1e-300)).any():
            raise error("is not positive semi-definite", file=file, field=name)
        return x
    try:
        np.linalg.cholesky(x)
    except np.linalg.LinAlgError:
        raise error("is not positive definite", file=file, field=name) from None
    return x


__all__ = ["MALFORMED", "guard", "read_json", "load_npz", "numeric", "probabilities", "covariances"]
