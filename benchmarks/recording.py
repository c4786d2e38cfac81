"""Benchmark of the trial format: write and read speed of a 10-minute two-arm trial at 100 Hz, file
size per frame, and frames lost when the recording process is killed with SIGKILL.

Baseline (same run): real time, 100 frames/s. Targets: writing at least 1000x faster than real
time; lost frames after SIGKILL no more than one flush interval (1 s = 100 frames at 100 Hz).
Writing goes through the recorder's path (one ``append`` per frame, flushed every 1 s of data) and,
for comparison, one ``append_many`` block; rates are given per wall-clock second and per CPU second
of this process (on a shared, loaded machine the wall clock also counts other processes' time).
Prints one JSON object on the last line.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from iras_drake.data import synthetic as S  # noqa: E402
from iras_drake.data.format import DEFAULT_FLUSH_INTERVAL_S, TrialWriter, load_trial  # noqa: E402

RATE_HZ = 100.0
DURATION_S = 600.0

CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from iras_drake.data import synthetic as S
    from iras_drake.data.format import TrialWriter
    meta = S.generate_trial("tissue_division", S.make_profile("S1", 0.85, 101), 0).meta
    w = TrialWriter(sys.argv[1], meta)
    t0 = time.monotonic()
    for i in range(10**7):
        w.append(0.01 * i, np.full(10, 0.1), np.zeros(10))
        print(i + 1, flush=True)
        # paced at 100 Hz of real time, like a recording of a person
        time.sleep(max(0.0, t0 + 0.01 * (i + 1) - time.monotonic()))
    """
)


def ten_minute_trial():
    """Frames of a 10-minute two-arm trial at 100 Hz (synthetic cholecystectomy trials back to back)."""
    prof = S.make_profile("T03", 0.4, 302)
    blocks, t_off, n_total = [], 0.0, int(DURATION_S * RATE_HZ) + 1
    k = 0
    while sum(len(b["time"]) for b in blocks) < n_total:
        tr = S.generate_trial("cholecystectomy", prof, k, RATE_HZ)
        blocks.append({"time": tr.time + t_off, "measured_js": tr.measured_js, "measured_jv": tr.measured_jv,
                       "measured_cp": tr.measured_cp, "measured_cf": tr.measured_cf,
                       "footswitch": tr.footswitch, "tool_id": tr.tool_id, "subtask": tr.subtask,
                       "primitive": tr.primitive})
        t_off = blocks[-1]["time"][-1] + 1.0 / RATE_HZ
        k += 1
    frames = {key: np.concatenate([b[key] for b in blocks])[:n_total] for key in blocks[0]}
    return frames, tr.meta


def sigkill_loss(tmp: Path, kills: int = 3) -> list[int]:
    """Kill a recording child process mid-way ``kills`` times; frames reported minus frames read."""
    script = tmp / "child.py"
    script.write_text(CHILD)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    rng = np.random.default_rng(0)
    lost = []
    for k in range(kills):
        path = tmp / f"killed_{k}.h5"
        proc = subprocess.Popen([sys.executable, str(script), str(path)], stdout=subprocess.PIPE, text=True,
                                env=env)
        stop_at = int(rng.integers(250, 450))
        reported = 0
        for line in proc.stdout:
            reported = int(line)
            if reported >= stop_at:
                break
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        n = load_trial(path).n_frames
        lost.append(reported - n)
    return lost


def main() -> None:
    frames, meta = ten_minute_trial()
    n = len(frames["time"])
    tmp = Path(tempfile.mkdtemp(prefix="iras-bench-"))
    # streaming writes, one frame at a time as the recorder does, default flush interval
    path = tmp / "stream.h5"
    w = TrialWriter(path, meta, optional=("subtask", "primitive"))
    names = ("time", "measured_js", "measured_jv", "measured_cp", "measured_cf", "footswitch", "tool_id",
             "subtask", "primitive")
    cols = [frames[k] for k in names]
    t0, c0 = time.perf_counter(), time.process_time()
    for t, js, jv, cp, cf, fs, tool, sub, prim in zip(*cols, strict=True):
        w.append(t, js, jv, cp, cf, fs, tool, subtask=sub, primitive=prim)
    w.close()
    write_s, write_cpu_s = time.perf_counter() - t0, time.process_time() - c0
    # block writes (append_many), still flushed every second of data
    path_b = tmp / "block.h5"
    w = TrialWriter(path_b, meta, optional=("subtask", "primitive"))
    t0, c0 = time.perf_counter(), time.process_time()
    w.append_many(frames)
    w.close()
    block_s, block_cpu_s = time.perf_counter() - t0, time.process_time() - c0
    t0 = time.perf_counter()
    back = load_trial(path)
    read_s = time.perf_counter() - t0
    assert back.n_frames == n and np.array_equal(back.measured_js, frames["measured_js"])
    size = path.stat().st_size
    lost = sigkill_loss(tmp)
    flush_frames = int(DEFAULT_FLUSH_INTERVAL_S * RATE_HZ)
    write_fps = n / write_s
    out = {
        "frames": n,
        "rate_hz": RATE_HZ,
        "baseline_real_time_frames_per_s": RATE_HZ,
        "write_frames_per_s": round(write_fps),
        "write_x_real_time": round(write_fps / RATE_HZ, 1),
        "write_frames_per_cpu_s": round(n / write_cpu_s),
        "write_x_real_time_cpu": round(n / write_cpu_s / RATE_HZ, 1),
        "write_block_frames_per_s": round(n / block_s),
        "write_block_x_real_time": round(n / block_s / RATE_HZ, 1),
        "write_block_frames_per_cpu_s": round(n / block_cpu_s),
        "read_frames_per_s": round(n / read_s),
        "bytes_per_frame": round(size / n, 1),
        "lost_frames_after_sigkill": int(max(lost)),
        "lost_frames_each_kill": lost,
        "flush_interval_frames": flush_frames,
        "target_write_1000x_met": bool(write_fps / RATE_HZ >= 1000),
        "target_write_1000x_met_cpu_time": bool(n / write_cpu_s / RATE_HZ >= 1000),
        "target_lost_within_flush_met": bool(max(lost) <= flush_frames + 1),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "cpus": os.cpu_count(),
    }
    for p in tmp.iterdir():
        p.unlink()
    tmp.rmdir()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
