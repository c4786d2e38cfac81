"""``iras synth``, ``iras import``, ``iras export`` end to end on small cohorts."""

from __future__ import annotations

import json

import numpy as np

from iras_drake.cli import main
from iras_drake.data import synthetic as S
from iras_drake.data.dataset import Dataset


def _json(capsys) -> dict:
    out = capsys.readouterr().out.strip().splitlines()
    return json.loads(out[-1])


def test_synth_writes_the_cohort_as_a_dataset(tmp_path, capsys):
    assert main(["synth", "--cohort", "clip_deployment", "--limit", "3", "--out", str(tmp_path / "d"),
                 "--json"]) == 0
    info = _json(capsys)["cohorts"]["clip_deployment"]
    assert info["trials"] == 3
    ds = Dataset(tmp_path / "d")
    assert [e["subject"] for e in ds.entries] == ["S2"] * 3
    want = S.cohort("clip_deployment")[2]
    got = ds.load(2)
    assert np.array_equal(got.measured_js, want.measured_js)
    assert info["frames"] == sum(e["n_frames"] for e in ds.entries)


def test_export_then_import_csv_and_jigsaws(tmp_path, capsys):
    main(["synth", "--cohort", "tissue_division", "--limit", "2", "--out", str(tmp_path / "d")])
    capsys.readouterr()
    d, c = str(tmp_path / "d"), str(tmp_path / "c")
    assert main(["export", d, "--format", "csv", "--out", c, "--json"]) == 0
    assert len(_json(capsys)["written"]) == 2
    assert main(["import", c, "--format", "csv", "--out", str(tmp_path / "d2"), "--json"]) == 0
    assert _json(capsys)["trials"] == 2
    a, b = Dataset(tmp_path / "d").load(1), Dataset(tmp_path / "d2").load(1)
    assert np.array_equal(a.measured_js, b.measured_js) and np.array_equal(a.primitive, b.primitive)
    assert main(["export", str(tmp_path / "d"), "--format", "jigsaws", "--out", str(tmp_path / "j")]) == 0
    task = tmp_path / "j" / "TissueDivision"
    assert len(list((task / "kinematics" / "AllGestures").glob("*.txt"))) == 2
    capsys.readouterr()
    assert main(["import", str(task), "--format", "jigsaws", "--out", str(tmp_path / "d3"), "--json"]) == 0
    assert _json(capsys)["subjects"] == ["S1"]
    # the release's top folder (one subfolder per task) imports every task
    assert main(["import", str(tmp_path / "j"), "--format", "jigsaws", "--out", str(tmp_path / "d4"),
                 "--json"]) == 0
    assert _json(capsys)["trials"] == 2


def test_import_reports_bad_file_and_line(tmp_path, capsys):
    task = tmp_path / "Knot_Tying"
    (task / "kinematics" / "AllGestures").mkdir(parents=True)
    (task / "kinematics" / "AllGestures" / "Knot_Tying_C002.txt").write_text(" ".join(["0.1"] * 76) + "\n"
                                                                             + " ".join(["0.1"] * 70) + "\n")
    assert main(["import", str(task), "--format", "jigsaws", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "Knot_Tying_C002.txt: line 2: 70 columns, expected 76" in err
