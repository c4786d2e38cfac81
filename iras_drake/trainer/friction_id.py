"""Friction identification experiment of thesis 3.4.2 (pure numpy/scipy; work in progress)."""

from __future__ import annotations

import json
from pathlib import Path

from iras_drake.config import ConfigError
from iras_drake.trainer.friction import StribeckParams

#: Schema version of the fitted-parameter JSON files.
FIT_SCHEMA_VERSION = 1


def load_fit_params(path: str | Path) -> dict[str, StribeckParams]:
    """Read the eq 3.17 fits written by friction-id (``{"schema_version", "axes": {"pitch": ...}}``)."""
    data = json.loads(Path(path).read_text())
    if data.get("schema_version") != FIT_SCHEMA_VERSION:
        raise ConfigError(f"{path}: schema_version = {data.get('schema_version')!r}: "
                          f"expected {FIT_SCHEMA_VERSION}")
    out = {}
    for axis, p in data.get("axes", {}).items():
        keys = ("mu_e", "a2", "a1", "a0", "v_s", "radius_m")
        out[axis] = StribeckParams(**{k: float(p[k]) for k in keys if k in p})
    return out
