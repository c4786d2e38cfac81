"""CSV both ways, JIGSAWS import (small hand-written files) and export."""

from __future__ import annotations

import numpy as np
import pytest

from iras_drake.conventions import JOINT_NAMES
from iras_drake.data import jigsaws as J
from iras_drake.data import synthetic as S
from iras_drake.data.csv_io import read_csv, write_csv
from iras_drake.data.format import TrialFormatError
from iras_drake.data.trial import TOOLS
from iras_drake.trainer.kinematics import tip_pose_world, tip_position_world

FIELDS = ("time", "measured_js", "measured_jv", "measured_cp", "measured_cf", "footswitch", "tool_id",
          "subtask", "primitive")


@pytest.fixture(scope="module")
def trial():
    return S.generate_trial("cholecystectomy", S.make_profile("T05", 0.4, 7), 2, rate_hz=14.0)


# --- CSV ---------------------------------------------------------------------------------------


def test_csv_round_trip_equal(trial, tmp_path):
    p = write_csv(trial, tmp_path / "t.csv")
    back = read_csv(p)
    for f in FIELDS:
        assert np.array_equal(getattr(back, f), getattr(trial, f)), f
    assert back.events == trial.events
    assert back.meta.landmarks == trial.meta.landmarks and back.meta.subject == "T05"


def test_csv_minimal_columns_get_defaults(tmp_path):
    q = np.tile(np.array([0.1, 0.2, 0.0, 0.15, 0.3, -0.1, -0.2, 0.5, 0.16, 0.0]), (4, 1))
    q[:, 3] += 0.01 * np.arange(4)
    lines = ["time," + ",".join(JOINT_NAMES) + ",right_tool"]
    for i in range(4):
        lines.append(f"{0.5 * i}," + ",".join(str(float(x)) for x in q[i]) + ",scissors")
    p = tmp_path / "min.csv"
    p.write_text("\n".join(lines) + "\n")
    t = read_csv(p)
    assert t.meta.rate_hz == pytest.approx(2.0)
    assert np.allclose(t.measured_cp[..., :3], tip_position_world(q))
    assert np.allclose(t.measured_jv[:, 3], 0.02)  # 0.01 m per 0.5 s
    assert np.all(t.tool_id[:, 1] == TOOLS.index("scissors"))
    assert not t.footswitch.any() and np.all(t.measured_cf == 0)


def test_csv_wrong_column_count_names_file_and_line(trial, tmp_path):
    p = write_csv(trial, tmp_path / "bad.csv")
    lines = p.read_text().splitlines()
    lines[4] = lines[4].rsplit(",", 1)[0]
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(TrialFormatError, match=r"bad\.csv: line 5: \d+ columns, expected \d+"):
        read_csv(p)


def test_csv_non_number_names_column(trial, tmp_path):
    p = write_csv(trial, tmp_path / "nn.csv")
    lines = p.read_text().splitlines()
    cells = lines[3].split(",")
    cells[1] = "abc"
    lines[3] = ",".join(cells)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(TrialFormatError, match=r"line 4, column 'left_pitch': 'abc' is not a number"):
        read_csv(p)


def test_csv_missing_joint_column(tmp_path):
    p = tmp_path / "m.csv"
    p.write_text("time,left_pitch\n0,0\n")
    with pytest.raises(TrialFormatError, match="missing column 'left_yaw'"):
        read_csv(p)


# --- JIGSAWS import ------------------------------------------------------------------------------


def _psm_block(q10, arm_index, gripper):
    """The 19 JIGSAWS numbers of one slave arm for joint configurations q10 (N, 10)."""
    pose = tip_pose_world(q10)[:, arm_index]
    n = len(q10)
    return np.concatenate([pose[:, :3, 3], pose[:, :3, :3].reshape(n, 9), np.zeros((n, 6)),
                           np.full((n, 1), gripper)], axis=1)


def _write_task(tmp_path, kin, name="Suturing_B001"):
    task = tmp_path / "Suturing"
    (task / "kinematics" / "AllGestures").mkdir(parents=True)
    (task / "transcriptions").mkdir()
    lines = ["     ".join(f"{x:.9e}" for x in row) for row in kin]
    (task / "kinematics" / "AllGestures" / f"{name}.txt").write_text("\n".join(lines) + "\n")
    (task / "transcriptions" / f"{name}.txt").write_text("1 2 G1 \n3 5 G3 \n")
    (task / "meta_file_Suturing.txt").write_text(f"{name}\t\tE\t\t20\t3\t3\t4\t3\t4\t3\n")
    return task


@pytest.fixture
def jig_q():
    n = 6
    q = np.zeros((n, 10))
    q[:, 0] = 0.1 + 0.01 * np.arange(n)
    q[:, 1] = 0.2
    q[:, 2] = 0.3 - 0.05 * np.arange(n)  # roll
    q[:, 3] = 0.16
    q[:, 5], q[:, 6], q[:, 7], q[:, 8] = -0.05, -0.25, -0.4, 0.17
    return q


def test_jigsaws_import_maps_positions_rotation_gripper_and_gestures(tmp_path, jig_q):
    n = len(jig_q)
    kin = np.zeros((n, 76))
    kin[:, 38:57] = _psm_block(jig_q, 0, 0.4)
    kin[:, 57:76] = _psm_block(jig_q, 1, 1.5)  # beyond the 60 deg handle range: kept as recorded
    kin[:, 0:38] = 7.0  # master columns: kept raw, not used for the joints
    task = _write_task(tmp_path, kin)
    (t,) = J.import_jigsaws(task, recentre=False)
    assert t.n_frames == n and np.allclose(t.time, np.arange(n) / 30.0)
    assert np.allclose(t.measured_js[:, [0, 1, 2, 3]], jig_q[:, [0, 1, 2, 3]], atol=1e-8)
    assert np.allclose(t.measured_js[:, [5, 6, 7, 8]], jig_q[:, [5, 6, 7, 8]], atol=1e-8)
    assert np.allclose(t.measured_js[:, 4], 0.4) and np.allclose(t.measured_js[:, 9], 1.5)
    assert t.primitive is None and t.primitive_frame.tolist() == [0, 0, 2, 2, 2, -1]
    assert t.meta.primitive_names[2] == "G3"
    assert t.meta.subject == "B" and t.meta.trial_number == 1 and t.meta.skill_level == "expert"
    assert t.meta.extra["grs_total"] == 20 and t.meta.extra["grs"] == [3, 3, 4, 3, 4, 3]
    assert t.meta.rate_hz == 30.0 and t.meta.task == "jigsaws_suturing"
    assert np.all(t.master_side == 7.0)
    assert np.allclose(t.patient_side[:, 0], kin[:, 38:57], rtol=1e-8, atol=0)


def test_jigsaws_recentring_keeps_the_motion(tmp_path, jig_q):
    kin = np.zeros((len(jig_q), 76))
    kin[:, 38:57] = _psm_block(jig_q, 0, 0.2)
    kin[:, 57:76] = _psm_block(jig_q, 1, 0.2)
    kin[:, 38:41] += [0.3, -0.2, 0.5]  # a PSM frame far from the trainer's trocars
    task = _write_task(tmp_path, kin)
    (t,) = J.import_jigsaws(task)
    tips = t.measured_cp[:, 0, :3]
    assert np.allclose(tips.mean(axis=0), J.ANCHORS["left"], atol=1e-9)
    assert np.allclose(np.diff(tips, axis=0), np.diff(kin[:, 38:41], axis=0), atol=1e-9)


def test_jigsaws_wrong_column_count_names_file_and_line(tmp_path, jig_q):
    kin = np.zeros((len(jig_q), 76))
    kin[:, 38:57] = _psm_block(jig_q, 0, 0.2)
    kin[:, 57:76] = _psm_block(jig_q, 1, 0.2)
    task = _write_task(tmp_path, kin)
    f = task / "kinematics" / "AllGestures" / "Suturing_B001.txt"
    lines = f.read_text().splitlines()
    lines[2] = lines[2].rsplit(maxsplit=1)[0]
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(TrialFormatError, match=r"Suturing_B001\.txt: line 3: 75 columns, expected 76"):
        J.import_jigsaws(task, strict=True)
    rep = J.import_jigsaws_report(task)  # without --strict: reported and skipped
    assert rep.trials == [] and rep.skipped == [(str(f), "line 3: 75 columns, expected 76")]


def test_jigsaws_bad_transcription_and_meta_name_the_line(tmp_path):
    tf = tmp_path / "t.txt"
    tf.write_text("1 5 G1\n6 G2\n")
    with pytest.raises(TrialFormatError, match=r"t\.txt: line 2: 2 fields"):
        J.read_transcription(tf)
    mf = tmp_path / "meta.txt"
    mf.write_text("Suturing_B001 X 10 1 1 1 1 1 1\n")
    with pytest.raises(TrialFormatError, match=r"meta\.txt: line 1: skill 'X'"):
        J.read_meta_file(mf)


# --- JIGSAWS export ------------------------------------------------------------------------------


def test_jigsaws_export_then_import_round_trip(trial, tmp_path):
    root = J.export_jigsaws([trial], tmp_path)
    kf = next((root / "kinematics" / "AllGestures").glob("*.txt"))
    rows = [ln.split() for ln in kf.read_text().splitlines()]
    assert all(len(r) == 76 for r in rows)
    assert len(rows) == int(np.floor(trial.duration_s * 30.0 + 1e-9)) + 1  # resampled to 30 Hz
    (back,) = J.import_jigsaws(root, recentre=False)
    assert back.meta.subject == "T05" and back.meta.trial_number == 2
    tn = np.arange(len(rows)) / 30.0
    for j in range(10):
        want = np.interp(tn, trial.time, trial.measured_js[:, j])
        assert np.allclose(back.measured_js[:, j], want, atol=1e-7)
    # the transcription carries the right arm's primitive labels by name, one label per frame
    names_back = [back.meta.primitive_names[i] for i in back.primitive_frame]
    idx = np.clip(np.searchsorted(trial.time, tn), 0, trial.n_frames - 1)
    assert names_back == [trial.meta.primitive_names[i] for i in trial.primitive[idx, 1]]
    assert "\tI\tNA" in (root / "meta_file_Cholecystectomy.txt").read_text()
