"""A writer process for the concurrency and crash tests and the benchmark (not used by the product).

``python -m iras_drake.records.stress URL NAME K N PER`` adds trainee NAME (if new), opens a
session and writes N trials through :meth:`Store.add_trial` (one transaction each), each with
PER metrics whose values encode (K, trial number, metric index): ``K * 1e6 + i * 1e3 + j``. It
prints ``committed i`` after each commit returns, and ``done`` at the end.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

#: The folder that holds the ``iras_drake`` package (the writer's PYTHONPATH).
_ROOT = Path(__file__).resolve().parents[2]


def expected_value(k: int, i: int, j: int) -> float:
    """The value of metric ``j`` of trial ``i`` written by writer ``k``."""
    return k * 1e6 + i * 1e3 + j


def write_trials(url: str, name: str, k: int, n: int, per: int) -> None:
    """See the module docstring."""
    from iras_drake.records.store import Store

    s = Store(url, log=lambda m: None)
    t, _ = s.ensure_trainee(name)
    sid = s.start_session(t["id"], "/nowhere", {})
    print("ready", flush=True)
    for i in range(n):
        rows = [("", f"m{j}", expected_value(k, i, j), "s") for j in range(per)]
        s.add_trial(sid, t["id"], i, "test", f"/nowhere/{name}_{i}.h5", "0" * 64, 1.0, rows)
        print("committed", i, flush=True)
    s.finish_session(sid)
    s.close()
    print("done", flush=True)


def start_writer(url: str, name: str, k: int, n: int, per: int) -> subprocess.Popen:
    """Start a writer process (see the module docstring; text pipes for its output)."""
    env = dict(os.environ, PYTHONPATH=str(_ROOT))
    return subprocess.Popen(
        [sys.executable, "-m", "iras_drake.records.stress", url, name, str(k), str(n), str(per)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def kill_mid_transaction(proc: subprocess.Popen, commits: int, delay_s: float,
                         timeout_s: float = 120.0) -> list[int]:
    """Wait until writer ``proc`` reported ``commits`` trials committed (at most ``timeout_s``),
    SIGKILL it ``delay_s`` later (likely inside the next transaction) and return the numbers of
    every trial it reported committed."""
    committed = []
    deadline = time.monotonic() + timeout_s
    while len(committed) < commits and time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        if line.startswith("committed"):
            committed.append(int(line.split()[1]))
    time.sleep(delay_s)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    committed += [int(x.split()[1]) for x in proc.stdout.read().splitlines() if x.startswith("committed")]
    return committed


def check_rows(store, name: str, k: int, n: int | None, per: int) -> int:
    """Rows of writer ``k`` missing or wrong in ``store`` (0 when every trial 0..n-1 is there, with
    exactly its ``per`` values and no other trainee's); ``n=None``: as many as recorded."""
    t = store.find_trainee(name)
    if t is None:
        return (n or 0) * (per + 1)
    trials = store.trials(t["id"])
    numbers = [x["number"] for x in trials]
    n = len(numbers) if n is None else n
    lost = len(set(range(n)) - set(numbers))
    by_id = {x["id"]: x["number"] for x in trials}
    per_trial: dict[int, int] = {}
    for trial_id, _ex, metric, v, _u in store.values(t["id"]):
        ok = v == expected_value(k, by_id[trial_id], int(metric[1:]))
        per_trial[trial_id] = per_trial.get(trial_id, 0) + int(ok)
    lost += sum(per - per_trial.get(tid, 0) for tid in by_id)
    return lost


if __name__ == "__main__":
    url, name, k, n, per = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
    write_trials(url, name, k, n, per)
