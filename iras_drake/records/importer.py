"""Sessions recorded before the records existed (``iras records import DIR``).

Every folder under DIR with a ``session.json`` (the session runner's state file) is one session:
its trainee (``config.trainee``) is added if new, and each completed trial is recorded with its
file path, SHA-256, metrics per exercise and the scores of ``report/evaluation.json`` when the
report exists. The session is recorded with no exercise or level (the curriculum did not choose
it); a session whose folder is already in the record is skipped. Each trial is one transaction.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from iras_drake.errors import FileFormatError, RecordsError
from iras_drake.records.store import Store, check_name, file_checksum
from iras_drake.records.training import _scores, trial_figures


def import_sessions(store: Store, root: str | Path, log: Callable[[str], None] = print) -> dict[str, int]:
    """Import every session folder under ``root``; returns counts of sessions, trials, new_trainees,
    skipped."""
    from iras_drake.data.format import load_trial

    root = Path(root)
    if not root.is_dir():
        raise RecordsError("not a folder", file=root, field="DIR")
    found = sorted(root.rglob("session.json"))
    if not found:
        raise RecordsError("no session folder (session.json) under it", file=root, field="DIR")
    known = {str(Path(s["out_dir"]).resolve()) for t in store.trainees() for s in store.sessions(t["id"])}
    res = {"sessions": 0, "trials": 0, "new_trainees": 0, "skipped": 0}
    for state_path in found:
        out = state_path.parent.resolve()
        try:
            state = json.loads(state_path.read_text())
            name = check_name(str(state["config"]["trainee"]), "config.trainee")
            completed = list(state["completed"])
        except (ValueError, KeyError, TypeError) as exc:
            raise FileFormatError(f"not a session state file ({exc})", file=state_path) from None
        if str(out) in known:
            res["skipped"] += 1
            continue
        trainee, added = store.ensure_trainee(name)
        res["new_trainees"] += int(added)
        scores = _scores(out)
        sid = store.start_session(
            trainee["id"], out, {"imported_from": str(state_path), "session_config": state["config"]}
        )
        for c in completed:
            path = out / "trials" / Path(c["file"]).name  # the folder's own copy first (it may have moved)
            if not path.is_file():
                path = Path(c["file"])
            if not path.is_file():
                log(f"records: {state_path}: trial file {c['file']} is missing: skipped")
                continue
            tr = load_trial(path)
            n = int(tr.meta.trial_number)
            store.add_trial(
                sid,
                trainee["id"],
                n,
                c["phase"],
                path.resolve(),
                file_checksum(path),
                tr.duration_s,
                trial_figures(tr),
                scores.get(n, ()),
                "imported",
                "",
            )
            res["trials"] += 1
        store.finish_session(sid)
        res["sessions"] += 1
        log(f"records: imported {out} ({name}, {len(completed)} trials)")
    return res
