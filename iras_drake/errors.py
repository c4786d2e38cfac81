"""The one error family of iras-drake.

Every loader, config check and command raises a subclass of :class:`IrasError` for input it cannot
use. The message names the file, the field and the value (``file: field = value: why``), and the
same three are kept as attributes. The ``iras`` command reports exactly this family as one line
with exit status 2; any other exception is a bug and shows its traceback (exit 1).

Kinds:

- :class:`ConfigError`: a scenario, option or configuration value (YAML, command-line flags).
- :class:`FileFormatError`: a data file that cannot be read as what it claims to be (trial, CSV,
  JIGSAWS text, video).
- :class:`DatasetError`: a dataset as a whole (index, members, labels, subjects, splits).
- :class:`ModelError`: a saved model (skill model, recogniser, expert model).
- :class:`RecordsError`: the trainee-records database.
- :class:`DeviceError`: a device endpoint or its messages.

``IrasError`` derives from :class:`ValueError` so that callers that caught ``ValueError`` before
the family existed keep working.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = [
    "IrasError",
    "ConfigError",
    "FileFormatError",
    "DatasetError",
    "ModelError",
    "RecordsError",
    "DeviceError",
    "describe",
]

_MISSING = object()


def describe(why: str, *, file: str | Path | None = None, field: str | None = None,
             value: Any = _MISSING) -> str:
    """The family's message: ``"file: field = value: why"`` with absent parts left out."""
    head = ""
    if field is not None:
        head = field if value is _MISSING else f"{field} = {_short(value)}"
    elif value is not _MISSING:
        head = _short(value)
    text = f"{head}: {why}" if head else why
    return f"{file}: {text}" if file is not None else text


def _short(value: Any, limit: int = 120) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class IrasError(ValueError):
    """Input iras-drake cannot use; the message names the file, the field and the value.

    ``IrasError(why, file=..., field=..., value=...)`` formats the message with :func:`describe`;
    ``IrasError("already formatted message")`` is accepted too.
    """

    def __init__(self, why: str = "", *, file: str | Path | None = None, field: str | None = None,
                 value: Any = _MISSING) -> None:
        self.why = why
        self.file = None if file is None else str(file)
        self.field = field
        self.value = None if value is _MISSING else value
        super().__init__(describe(why, file=file, field=field, value=value))


class ConfigError(IrasError):
    """A scenario, option or configuration value that cannot be used."""


class FileFormatError(IrasError):
    """A data file that cannot be read as what it claims to be."""


class DatasetError(IrasError):
    """A dataset (index, members, labels, subjects, splits) that cannot be used."""


class ModelError(IrasError):
    """A saved model (skill model, recogniser, expert model) that cannot be used."""


class RecordsError(IrasError):
    """The trainee-records database cannot be used (connection, schema version, checksum)."""


class DeviceError(IrasError):
    """A device endpoint or message that cannot be used (version, key, values, sequence)."""
