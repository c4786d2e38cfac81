"""Trial file format: round trips, validation errors, SIGKILL durability, disk full, removed folder."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from iras_drake.data import synthetic as S
from iras_drake.data.csv_io import read_csv, write_csv
from iras_drake.data.dataset import Dataset
from iras_drake.data.format import (
    SCHEMA_VERSION,
    RecordingError,
    TrialFormatError,
    TrialWriter,
    load_trial,
    save_trial,
)
from iras_drake.data.trial import Event, Trial, TrialMeta
from iras_drake.trainer.kinematics import tip_position_world

FIELDS = ("time", "measured_js", "measured_jv", "measured_cp", "measured_cf", "footswitch", "tool_id",
          "subtask", "primitive")


@pytest.fixture(scope="module")
def trial():
    return S.generate_trial("tissue_division", S.make_profile("S1", 0.85, 101), 0)


def assert_same(a, b):
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape and np.array_equal(x, y), f
    assert a.events == b.events
    ma = {k: v for k, v in vars(a.meta).items() if k != "extra"}
    mb = {k: v for k, v in vars(b.meta).items() if k != "extra"}
    assert ma == mb


def test_round_trip_equal(trial, tmp_path):
    p = save_trial(trial, tmp_path / "t.h5")
    back = load_trial(p)
    assert_same(trial, back)
    assert back.meta.extra["complete"] is True
    assert back.meta.extra["n_primitives_true"] == trial.meta.extra["n_primitives_true"]
    assert back.footswitch.dtype == bool and back.tool_id.dtype.kind == "i"


def test_streaming_frames_equal_block_save(trial, tmp_path):
    w = TrialWriter(tmp_path / "s.h5", trial.meta, optional=("subtask", "primitive"), extra={"x": (3,)})
    for i in range(trial.n_frames):
        w.append(trial.time[i], trial.measured_js[i], trial.measured_jv[i], None, trial.measured_cf[i],
                 trial.footswitch[i], trial.tool_id[i], subtask=trial.subtask[i],
                 primitive=trial.primitive[i], x=np.full(3, float(i)))
    for e in trial.events:
        w.add_event(e)
    w.close()
    back = load_trial(tmp_path / "s.h5")
    # measured_cp was left out: the writer computes it by forward kinematics (eq 3.1)
    assert np.allclose(back.measured_cp[..., :3], tip_position_world(trial.measured_js), atol=1e-12)
    assert np.allclose(back.measured_cp, trial.measured_cp, atol=1e-12)
    for f in ("time", "measured_js", "measured_jv", "measured_cf", "footswitch", "tool_id", "primitive"):
        assert np.array_equal(getattr(back, f), getattr(trial, f)), f
    assert np.array_equal(back.extra_arrays["x"][:, 0], np.arange(trial.n_frames))
    assert back.events == trial.events


def test_setpoint_and_extra_arrays_round_trip(trial, tmp_path):
    t = S.generate_trial("clip_deployment", S.make_profile("S2", 0.85, 102), 1)
    t.setpoint_js = t.measured_js + 0.001
    t.extra_arrays = {"raw": np.arange(t.n_frames * 4, dtype=float).reshape(t.n_frames, 2, 2)}
    back = load_trial(save_trial(t, tmp_path / "x.h5"))
    assert np.array_equal(back.setpoint_js, t.setpoint_js)
    assert np.array_equal(back.extra_arrays["raw"], t.extra_arrays["raw"])


# --- validation on load ------------------------------------------------------------------------


def _columns(path):
    with h5py.File(path, "r") as f:
        return json.loads(f.attrs["columns"])


@pytest.fixture
def good_file(trial, tmp_path):
    return save_trial(trial, tmp_path / "good.h5")


def _poke(path, col, row, value):
    with h5py.File(path, "r+") as f:
        f["frames"][row, col] = value


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_load_refuses_non_finite_naming_field(good_file, bad):
    c = _columns(good_file)["measured_jv"]["start"] + 3
    _poke(good_file, c, 17, bad)
    with pytest.raises(TrialFormatError, match=r"measured_jv.*non-finite.*frame 17"):
        load_trial(good_file)


def test_load_refuses_non_increasing_time(good_file):
    c = _columns(good_file)["time"]["start"]
    with h5py.File(good_file, "r") as f:
        t5 = f["frames"][5, c]
    _poke(good_file, c, 6, t5)
    with pytest.raises(TrialFormatError, match=r"'time' is not strictly increasing at frame 6"):
        load_trial(good_file)


def test_load_refuses_wrong_shape(good_file):
    with h5py.File(good_file, "r+") as f:
        cols = json.loads(f.attrs["columns"])
        cols["measured_js"]["shape"] = [2, 5]
        f.attrs["columns"] = json.dumps(cols)
    with pytest.raises(TrialFormatError, match=r"measured_js.*shape \(2, 5\).*expected \(10,\)"):
        load_trial(good_file)
    with h5py.File(good_file, "r+") as f:
        cols["measured_js"]["shape"] = [10]
        f.attrs["columns"] = json.dumps(cols)
        del f["frames"]
        f.create_dataset("frames", data=np.zeros((3, 5)))
    with pytest.raises(TrialFormatError, match=r"'frames' has shape \(3, 5\)"):
        load_trial(good_file)


def test_load_refuses_missing_field(good_file):
    with h5py.File(good_file, "r+") as f:
        cols = json.loads(f.attrs["columns"])
        del cols["measured_cf"]
        f.attrs["columns"] = json.dumps(cols)
    with pytest.raises(TrialFormatError, match=r"missing field 'measured_cf'"):
        load_trial(good_file)


def test_load_refuses_missing_meta_field(good_file):
    with h5py.File(good_file, "r+") as f:
        meta = json.loads(f.attrs["meta"])
        del meta["rate_hz"]
        f.attrs["meta"] = json.dumps(meta)
    with pytest.raises(TrialFormatError, match=r"missing field 'rate_hz'"):
        load_trial(good_file)


def test_load_refuses_newer_schema(good_file):
    with h5py.File(good_file, "r+") as f:
        f.attrs["schema_version"] = SCHEMA_VERSION + 1
    with pytest.raises(TrialFormatError, match=rf"schema_version {SCHEMA_VERSION + 1} is newer"):
        load_trial(good_file)


def test_load_refuses_label_out_of_range_and_non_hdf5(good_file, tmp_path):
    c = _columns(good_file)["tool_id"]["start"]
    _poke(good_file, c, 2, 9)
    with pytest.raises(TrialFormatError, match=r"tool_id.*frame 2"):
        load_trial(good_file)
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    with pytest.raises(TrialFormatError, match="junk.h5"):
        load_trial(junk)


def test_writer_refuses_nan_and_keeps_earlier_frames(trial, tmp_path):
    w = TrialWriter(tmp_path / "n.h5", trial.meta)
    for i in range(5):
        w.append(0.1 * i, trial.measured_js[i], trial.measured_jv[i])
    q = trial.measured_js[5].copy()
    q[2] = np.nan
    w.append(0.5, q, trial.measured_jv[5])
    with pytest.raises(TrialFormatError, match=r"measured_js.*frame 5"):
        w.flush()
    w.close()
    back = load_trial(tmp_path / "n.h5")
    assert back.n_frames == 5 and np.array_equal(back.measured_js, trial.measured_js[:5])


# --- durability ---------------------------------------------------------------------------------

CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from iras_drake.data import synthetic as S
    from iras_drake.data.dataset import Dataset
    root = sys.argv[1]
    ds = Dataset(root, create=True)
    t = S.generate_trial("tissue_division", S.make_profile("S1", 0.85, 101), 0)
    ds.add(t)
    print("COMPLETE", flush=True)
    meta = S.generate_trial("tissue_division", S.make_profile("S1", 0.85, 101), 1).meta
    w = ds.writer(meta, optional=("subtask",))
    for i in range(10**6):
        q = np.full(10, 0.001 * i)
        q[3] = 0.1
        w.append(0.01 * i, q, np.zeros(10), subtask=0)   # 100 Hz of data
        print("APPENDED", i + 1, flush=True)
        time.sleep(0.002)
    """
)


def test_sigkill_keeps_complete_trials_and_flushed_part(tmp_path):
    root = tmp_path / "ds"
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    proc = subprocess.Popen([sys.executable, str(script), str(root)], stdout=subprocess.PIPE, text=True,
                            env=env)
    reported = 0
    deadline = time.monotonic() + 60
    try:
        for line in proc.stdout:
            if line.startswith("APPENDED"):
                reported = int(line.split()[1])
                if reported >= 437:  # 4.37 s of data: mid-way between two flushes
                    break
            assert time.monotonic() < deadline, "child too slow"
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    ds = Dataset(root)
    assert len(ds) == 1  # the killed trial was never indexed
    full = ds.load(0)
    assert_same(full, S.generate_trial("tissue_division", S.make_profile("S1", 0.85, 101), 0))
    assert ds.rebuild_index() == []
    assert len(ds) == 2
    part_entry = [e for e in ds.entries if not e["complete"]][0]
    part = ds.load(part_entry)
    assert part.meta.extra["complete"] is False
    n = part.n_frames
    # at most one flush interval (1 s = 100 frames at 100 Hz) lost
    assert reported - 100 <= n
    assert np.allclose(part.time, 0.01 * np.arange(n))
    assert np.allclose(part.measured_js[:, 0], 0.001 * np.arange(n))


DISK_FULL_CHILD = textwrap.dedent(
    """
    import resource, signal, sys
    import numpy as np
    from iras_drake.data import synthetic as S
    from iras_drake.data.format import TrialWriter, RecordingError
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    limit = int(sys.argv[2])
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))   # the disk is full at `limit` bytes
    meta = S.generate_trial("tissue_division", S.make_profile("S1", 0.85, 101), 1).meta
    w = TrialWriter(sys.argv[1], meta)
    try:
        for i in range(10**6):
            w.append(0.01 * i, np.full(10, 0.1), np.zeros(10))
    except RecordingError as exc:
        print("KEPT", exc.frames_kept)
        print(exc)
        sys.exit(3)
    """
)


def test_disk_full_fails_loudly_and_keeps_what_was_written(tmp_path):
    script = tmp_path / "child.py"
    script.write_text(DISK_FULL_CHILD)
    path = tmp_path / "full.h5"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    r = subprocess.run([sys.executable, str(script), str(path), "900000"], capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 3, r.stderr
    kept = int(r.stdout.split()[1])
    assert "full.h5" in r.stdout and "recording failed" in r.stdout
    assert kept > 300
    back = load_trial(path)
    assert back.n_frames == kept and back.meta.extra["complete"] is False
    assert np.allclose(back.time, 0.01 * np.arange(kept))


def test_low_free_space_stops_before_writing(trial, tmp_path):
    w = TrialWriter(tmp_path / "low.h5", trial.meta)
    for i in range(150):
        w.append(0.01 * i, trial.measured_js[0], trial.measured_jv[0])
    assert w.n_written == 101  # frames 0..100 span the first 1 s flush interval
    w.min_free_bytes = shutil.disk_usage(tmp_path).free * 10  # pretend the disk is nearly full
    with pytest.raises(RecordingError, match=r"disk full.*101 frames"):
        for i in range(150, 300):
            w.append(0.01 * i, trial.measured_js[0], trial.measured_jv[0])
    back = load_trial(tmp_path / "low.h5")
    assert back.n_frames == 101


def test_removed_folder_fails_loudly_and_rescues_frames(trial, tmp_path):
    sub = tmp_path / "gone"
    sub.mkdir()
    w = TrialWriter(sub / "r.h5", trial.meta)
    for i in range(120):
        w.append(0.01 * i, trial.measured_js[i], trial.measured_jv[i])
    shutil.rmtree(sub)
    appended = 120
    with pytest.raises(RecordingError, match="removed") as exc:
        for i in range(120, 250):
            w.append(0.01 * i, trial.measured_js[i], trial.measured_jv[i])
            appended += 1
    appended += 1  # the append whose flush found the folder gone stored its frame first
    rescued = exc.value.rescued_path
    assert rescued is not None and rescued.exists()
    back = load_trial(rescued)
    assert back.n_frames == appended  # flushed and buffered frames alike
    assert np.array_equal(back.measured_js, trial.measured_js[:appended])
    rescued.unlink()


def test_dataset_index_select_and_reopen(tmp_path):
    ds = Dataset(tmp_path / "d", create=True)
    trials = S.cohort("clip_deployment")[:3] + S.cohort("clip_deployment")[22:24]
    for t in trials:
        ds.add(t)
    assert len(ds) == 5
    again = Dataset(tmp_path / "d")
    assert [e["subject"] for e in again.entries] == ["S2"] * 3 + ["S3"] * 2
    sel = again.select(subject="S3")
    assert [e["trial_number"] for e in sel] == [0, 1]
    assert sel[0]["n_frames"] == trials[3].n_frames
    assert_same(again.load(sel[1]), trials[4])
    with pytest.raises(KeyError, match="colour"):
        again.select(colour="red")
    with pytest.raises(FileExistsError):
        ds.add(trials[0])


def test_events_and_meta_survive(tmp_path):
    meta = TrialMeta("u", "novice", "free", 3, 100.0, subtask_names=("a",), primitive_names=("p", "q"),
                     landmarks={"a_start": 0}, extra={"note": "x"})
    w = TrialWriter(tmp_path / "e.h5", meta, optional=("primitive",))
    for i in range(10):
        w.append(0.01 * i, np.full(10, 0.1), np.zeros(10), primitive=(0, 1))
    w.add_event(Event(0.05, "clip", "right", (0.0, -0.02, -0.178), {"n": 1}))
    w.close()
    back = load_trial(tmp_path / "e.h5")
    assert back.events == [Event(0.05, "clip", "right", (0.0, -0.02, -0.178), {"n": 1})]
    assert back.meta.landmarks == {"a_start": 0} and back.meta.extra["note"] == "x"
    assert back.meta.primitive_names == ("p", "q")


def test_a_running_recording_is_readable_up_to_its_last_flush(trial, tmp_path):
    w = TrialWriter(tmp_path / "live.h5", trial.meta)
    for i in range(150):
        w.append(0.01 * i, trial.measured_js[i], trial.measured_jv[i])
    live = load_trial(tmp_path / "live.h5")  # while the writer still holds the file
    assert live.meta.extra["complete"] is False and live.n_frames == 101
    assert np.array_equal(live.measured_js, trial.measured_js[:101])
    w.close()
    assert load_trial(tmp_path / "live.h5").n_frames == 150


def test_save_is_atomic(trial, tmp_path):
    p = save_trial(trial, tmp_path / "a.h5")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.h5"]
    bad = S.generate_trial("tissue_division", S.make_profile("S1", 0.85, 101), 1)
    bad.measured_js[3, 0] = np.nan
    with pytest.raises(TrialFormatError, match="measured_js"):
        save_trial(bad, p, overwrite=True)
    assert_same(load_trial(p), trial)  # the old file is untouched



@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n=st.integers(1, 40), seed=st.integers(0, 2**31 - 1), labels=st.booleans())
def test_random_trials_round_trip_through_hdf5_and_csv(tmp_path, n, seed, labels):
    rng = np.random.default_rng(seed)
    meta = TrialMeta("r", "novice", "free", 1, 50.0, subtask_names=("a", "b"),
                     primitive_names=("p", "q", "r"))
    t = Trial(time=np.cumsum(rng.uniform(1e-3, 0.1, n)), measured_js=rng.normal(0, 1e3, (n, 10)),
              measured_jv=rng.normal(0, 1, (n, 10)), measured_cp=rng.normal(0, 1, (n, 2, 7)),
              measured_cf=rng.normal(0, 1e-6, (n, 2, 6)), footswitch=rng.random(n) < 0.5,
              tool_id=rng.integers(0, 5, (n, 2)), meta=meta,
              subtask=rng.integers(-1, 2, n) if labels else None,
              primitive=rng.integers(-1, 3, (n, 2)) if labels else None)
    h = load_trial(save_trial(t, tmp_path / f"h{seed}_{n}.h5", overwrite=True))
    c = read_csv(write_csv(t, tmp_path / f"c{seed}_{n}.csv"))
    for back in (h, c):
        for f in FIELDS[:7]:
            assert np.array_equal(getattr(back, f), getattr(t, f)), f
        if labels:
            assert np.array_equal(back.subtask, t.subtask) and np.array_equal(back.primitive, t.primitive)
        else:
            assert back.subtask is None and back.primitive is None
