"""Small file helpers shared by the runners (no Drake import, so the cohort's driver stays light)."""

from __future__ import annotations

import json
import os
from pathlib import Path


def write_json_atomic(path: str | Path, doc: dict) -> None:
    """Write ``doc`` as JSON to ``path`` through a temporary file and a rename, so a reader (or a
    resumed run after a crash) sees the old file or the new one, never half of one."""
    path = Path(path)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(doc, indent=1))
    os.replace(tmp, path)
