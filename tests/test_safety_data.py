"""Bad input never crashes or escapes: the error family, trial-file checks, contained dataset paths."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from iras_drake.cli import main
from iras_drake.data.dataset import Dataset, safe_component
from iras_drake.data.format import load_trial, save_trial
from iras_drake.data.synthetic import generate_trial, make_profile
from iras_drake.errors import DatasetError, FileFormatError, IrasError


@pytest.fixture(scope="module")
def small_trial():
    return generate_trial("tissue_division", make_profile("S", 0.8, 0), 0, 10.0)


def _files(root: Path) -> set[Path]:
    return {p for p in root.rglob("*")}


def test_truncated_trial_fails_at_once_at_every_cut(small_trial, tmp_path):
    p = save_trial(small_trial, tmp_path / "t.h5")
    data = p.read_bytes()
    cuts = sorted({0, 8, 47, 100, 2048, len(data) // 3, len(data) // 2, len(data) - 1})
    for cut in cuts:
        q = tmp_path / f"cut{cut}.h5"
        q.write_bytes(data[:cut])
        t0 = time.monotonic()
        with pytest.raises(FileFormatError, match=f"cut{cut}.h5"):
            load_trial(q)
        assert time.monotonic() - t0 < 5.0


def test_truncated_trial_through_the_cli_is_one_line_exit_2(small_trial, tmp_path):
    p = save_trial(small_trial, tmp_path / "t.h5")
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    proc = subprocess.run([sys.executable, "-m", "iras_drake.cli", "assess", str(p)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "truncated" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("edit, field", [
    (lambda f: (f.__delitem__("status"), f.create_dataset("status", data=np.zeros(0, np.int8))), "status"),
    (lambda f: f.attrs.__setitem__("schema_version", np.array([1, 2])), "schema_version"),
    (lambda f: f.attrs.__setitem__("schema_version", -7), "schema_version"),
    (lambda f: f.attrs.__setitem__("schema_version", 1.9), "schema_version"),
    (lambda f: (f.__delitem__("events"), f.create_dataset("events", data=np.zeros(3))), "events"),
    (lambda f: f.attrs.__setitem__("columns", "[1, 2]"), "columns"),
])
def test_damaged_structure_is_named(small_trial, tmp_path, edit, field):
    p = save_trial(small_trial, tmp_path / "t.h5")
    with h5py.File(p, "r+") as f:
        edit(f)
    with pytest.raises(FileFormatError, match=field):
        load_trial(p)


@pytest.mark.parametrize("key, value", [("trial_number", "abc"), ("subject", 7), ("rate_hz", -1.0),
                                        ("landmarks", {"a": "x"})])
def test_meta_types_are_checked(small_trial, tmp_path, key, value):
    p = save_trial(small_trial, tmp_path / "t.h5")
    with h5py.File(p, "r+") as f:
        meta = json.loads(f.attrs["meta"])
        meta[key] = value
        f.attrs["meta"] = json.dumps(meta)
    with pytest.raises(FileFormatError, match=key):
        load_trial(p)


def test_implausible_joint_value_refused_but_unwrapped_roll_kept(small_trial, tmp_path):
    t = generate_trial("tissue_division", make_profile("S", 0.8, 0), 0, 10.0)
    t.measured_js[:, 2] += 40.0  # an unwrapped roll of 40 rad is real data
    t.measured_js[:, 4] = -1.3   # a JIGSAWS gripper angle
    back = load_trial(save_trial(t, tmp_path / "ok.h5"))
    assert back.measured_js[0, 2] > 39.0
    t.measured_js[3, 0] = 1e308
    with pytest.raises(FileFormatError, match="measured_js.*implausible"):
        save_trial(t, tmp_path / "bad.h5")


def test_sidecar_task_cannot_write_outside_the_dataset(small_trial, tmp_path):
    from iras_drake.data.csv_io import write_csv

    src = tmp_path / "src"
    src.mkdir()
    for i, task in enumerate(["../../../../outside", str(tmp_path / "abs"), "..", "a/../../b"]):
        t = generate_trial("tissue_division", make_profile("S", 0.8, 0), i, 10.0)
        t.meta.task = task
        write_csv(t, src / f"t{i}.csv")
    out = tmp_path / "ds"
    before = _files(tmp_path) - _files(src)
    assert main(["import", str(src), "--format", "csv", "--out", str(out)]) == 0
    new = (_files(tmp_path) - _files(src)) - before
    assert new and all(p.resolve().is_relative_to(out.resolve()) for p in new), new
    assert len(Dataset(out)) == 4


@pytest.mark.parametrize("rel", ["../outside.h5", "/etc/passwd", "a/../../x.h5", None, 7])
def test_index_entries_outside_the_root_are_refused(tmp_path, small_trial, rel):
    ds = Dataset(tmp_path / "ds", create=True)
    ds.add(small_trial)
    d = json.loads(ds.index_path.read_text())
    d["trials"][0]["file"] = rel
    ds.index_path.write_text(json.dumps(d))
    with pytest.raises(DatasetError, match="file"):
        Dataset(tmp_path / "ds")


@pytest.mark.parametrize("text", ['["a"]', '{"schema_version": 1, "trials": ["x"]}', "\xff\xfe",
                                  '{"schema_version": [1], "trials": []}'])
def test_malformed_index_is_named(tmp_path, text):
    root = tmp_path / "ds"
    root.mkdir()
    (root / "index.json").write_bytes(text.encode("latin-1"))
    with pytest.raises(DatasetError, match="index.json"):
        Dataset(root)


def test_duplicates_refused_verify_lists_them_and_reindex_repairs(tmp_path, small_trial, capsys):
    ds = Dataset(tmp_path / "ds", create=True)
    p = ds.add(small_trial)
    d = json.loads(ds.index_path.read_text())
    d["trials"].append(dict(d["trials"][0]))
    ds.index_path.write_text(json.dumps(d))
    with pytest.raises(DatasetError, match="duplicate"):
        Dataset(ds.root)
    # a killed recording: written, never closed, never indexed
    meta = generate_trial("tissue_division", make_profile("S", 0.8, 0), 5, 10.0).meta
    from iras_drake.data.format import TrialWriter

    w = TrialWriter(ds.root / "tissue_division" / "partial.h5", meta)
    w.append_many({k: getattr(small_trial, k)[:50] for k in
                   ("time", "measured_js", "measured_jv", "measured_cf", "footswitch", "tool_id")})
    w.flush()
    w.abort()
    assert main(["assess", str(ds.root / "tissue_division" / "partial.h5")]) == 0
    assert "incomplete" in capsys.readouterr().err
    report = Dataset.unchecked(ds.root).verify()
    assert report["duplicated"] == [str(p.relative_to(ds.root))]
    assert report["incomplete"] == ["tissue_division/partial.h5"]
    assert report["unindexed"] == ["tissue_division/partial.h5"]
    assert main(["dataset", "verify", str(ds.root)]) == 3
    assert main(["dataset", "reindex", str(ds.root)]) == 0
    fixed = Dataset(ds.root)
    assert sorted(e["complete"] for e in fixed.entries) == [False, True]
    rep = fixed.verify()
    assert rep["incomplete"] == ["tissue_division/partial.h5"]
    assert not rep["duplicated"] and not rep["unindexed"] and not rep["missing"]


def test_new_recording_of_an_existing_subject_takes_the_next_number(tmp_path):
    out = tmp_path / "rec"
    args = ["record", "--out", str(out), "--via", "fast", "--duration", "0.3", "--subject", "S1"]
    assert main(args) == 0
    assert main(args) == 0
    numbers = sorted(e["trial_number"] for e in Dataset(out).entries)
    assert numbers == [0, 1]


@pytest.mark.parametrize("flag, value", [("--duration", "nan"), ("--duration", "-1"), ("--duration", "0"),
                                         ("--rate", "1e7"), ("--rate", "nan")])
def test_record_refuses_absurd_flags(tmp_path, capsys, flag, value):
    assert main(["record", "--out", str(tmp_path / "r"), flag, value]) == 2
    assert flag in capsys.readouterr().err


def test_cli_reports_only_the_family(monkeypatch, capsys):
    import iras_drake.commands.dataset as cmd

    def boom(args):
        raise KeyError("a real bug")

    monkeypatch.setattr(cmd, "run", boom)
    with pytest.raises(KeyError):
        main(["dataset", "verify", "."])

    def bad(args):
        raise DatasetError("why", file="f.json", field="trials[0].file", value="../x")

    monkeypatch.setattr(cmd, "run", bad)
    assert main(["dataset", "verify", "."]) == 2
    err = capsys.readouterr().err
    assert err == "iras dataset: error: f.json: trials[0].file = '../x': why\n"
    assert issubclass(DatasetError, IrasError)


def test_safe_component():
    assert safe_component("../../etc") == "etc"
    assert safe_component("/") == "unnamed"
    assert safe_component("tissue_division") == "tissue_division"
