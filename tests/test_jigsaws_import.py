"""The faithful JIGSAWS importer on the ``jigsaws_like`` folder: values, summary, --strict, --overwrite."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from iras_drake.cli import main
from iras_drake.data.cohorts import jigsaws_like as J
from iras_drake.data.dataset import Dataset
from iras_drake.data.format import load_trial, save_trial
from iras_drake.data.jigsaws import limit_to_travel
from iras_drake.trainer.kinematics import R_WORLD_TROCAR, rotation


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    root = tmp_path_factory.mktemp("jl")
    J.write(root, scale=0.15, trials_per_subject=2)
    return root / "Suturing"


@pytest.fixture(scope="module")
def imported(source, tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "ds"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["import", str(source), "--format", "jigsaws", "--out", str(out), "--json"]) == 0
    return out, json.loads(buf.getvalue().strip().splitlines()[-1])


def test_summary_names_the_empty_file_and_the_missing_meta_row(imported):
    _, s = imported
    assert s["trials"] == 15
    assert [(d["file"].rsplit("/", 1)[-1], d["why"]) for d in s["skipped"]] == [
        ("Suturing_H002.txt", "no kinematics rows")]
    assert s["no_skill_level"] == ["Suturing_I002"]
    assert s["no_labels"] == ["Suturing_B002"]


def test_values_equal_the_source_columns(imported, source):
    out, _ = imported
    ds = Dataset(out)
    t = next(ds.trials(subject="D", trial_number=1))
    raw = np.loadtxt(source / "kinematics" / "AllGestures" / "Suturing_D001.txt")
    assert t.meta.extra["source_columns"]["patient_side"][18] == "gripper_angle"
    assert np.array_equal(t.patient_side[:, 0], raw[:, 38:57])
    assert np.array_equal(t.patient_side[:, 1], raw[:, 57:76])
    assert np.array_equal(t.master_side[:, 0], raw[:, 0:19])
    assert np.array_equal(t.master_side[:, 1], raw[:, 19:38])
    # the gripper angle in its own range (no clipping to the trainer's 0-60 deg)
    assert np.array_equal(t.measured_js[:, 4], raw[:, 56]) and np.array_equal(t.measured_js[:, 9], raw[:, 75])
    assert t.measured_js[:, [4, 9]].min() < -0.9
    # shaft direction from the recorded rotation, to 1e-12
    for i, c in ((0, 38), (1, 57)):
        r_rec = raw[:, c + 3: c + 12].reshape(-1, 3, 3)
        z = np.einsum("ji,nj->ni", R_WORLD_TROCAR, r_rec[:, :, 2])
        z /= np.linalg.norm(z, axis=1, keepdims=True)
        z_q = rotation(t.measured_js[:, 5 * i: 5 * i + 4])[:, :, 2]
        assert np.max(np.abs(z_q - z)) < 1e-12
    # labels: one per frame, as the transcription says (1-based inclusive), -1 outside
    segs = [ln.split() for ln in (source / "transcriptions" / "Suturing_D001.txt").read_text().splitlines()]
    s0, e0, g0 = int(segs[0][0]), int(segs[0][1]), segs[0][2]
    assert t.primitive is None and t.primitive_frame.shape == (t.n_frames,)
    assert np.all(t.primitive_frame[: s0 - 1] == -1)
    assert np.all(t.primitive_frame[s0 - 1: e0] == t.meta.primitive_names.index(g0))
    assert t.meta.skill_level == "expert"


def test_roll_is_continuous_and_not_pinned(imported):
    out, _ = imported
    rolls = [t.measured_js[:, 7] for t in Dataset(out)]
    assert all(np.max(np.abs(np.diff(r))) < 1.0 for r in rolls), "unwrapped: no 2 pi jumps"
    at_limit = np.mean(np.concatenate([np.isclose(np.abs(r), np.pi, atol=1e-6) for r in rolls]))
    assert at_limit < 0.005, "roll is never clipped to +-pi"
    assert any(np.max(np.abs(r)) > np.pi for r in rolls), "roll of a wrapping subject goes past pi"
    q = np.concatenate([t.measured_js for t in Dataset(out)])
    lim, n = limit_to_travel(q)
    assert n > 0 and n == int(np.any(lim != q, axis=1).sum())


def test_reimport_needs_overwrite_and_strict_stops_at_the_first_problem(imported, source, capsys):
    out, _ = imported
    assert main(["import", str(source), "--format", "jigsaws", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--overwrite" in err[0] and "exist already" in err[0]
    assert main(["import", str(source), "--format", "jigsaws", "--out", str(out), "--overwrite"]) == 0
    text = capsys.readouterr().out
    assert "Suturing_H002.txt: no kinematics rows" in text and "Suturing_I002" in text
    assert main(["import", str(source), "--format", "jigsaws", "--out", str(out) + "x", "--strict"]) == 2
    err = capsys.readouterr().err
    assert "Suturing_B002" in err or "Suturing_H002" in err


def test_version_1_files_still_load(imported, tmp_path):
    out, _ = imported
    t = Dataset(out).load(0)
    t.patient_side = t.master_side = t.primitive_frame = None
    t.meta.extra.pop("source_columns")
    p = save_trial(t, tmp_path / "v1.h5")
    with h5py.File(p, "r+") as f:
        f.attrs["schema_version"] = 1
    back = load_trial(p)
    assert np.array_equal(back.measured_js, t.measured_js) and back.patient_side is None
