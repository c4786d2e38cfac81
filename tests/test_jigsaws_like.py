"""``iras synth --cohort jigsaws_like``: recordings in the JIGSAWS layout with real data's properties."""

from __future__ import annotations

import json

import numpy as np
import pytest

from iras_drake.cli import main
from iras_drake.data.cohorts import jigsaws_like as J


def _run(tmp_path, capsys, *extra):
    code = main(["synth", "--cohort", "jigsaws_like", "--out", str(tmp_path), "--scale", "0.15",
                 "--trials-per-subject", "2", "--json", *extra])
    return code, capsys.readouterr()


@pytest.fixture(scope="module")
def full():
    """The full-size cohort in memory (about 3 s), not written."""
    return J.trials()


def _patient(kin):
    return {a: kin[:, s: s + 19] for a, s in (("left", 38), ("right", 57))}


def test_small_cohort_files_and_gaps(tmp_path, capsys):
    code, cap = _run(tmp_path, capsys)
    assert code == 0, cap.err
    info = json.loads(cap.out.strip().splitlines()[-1])["cohorts"]["jigsaws_like"]
    assert info["version"] == J.VERSION and info["trials"] == 16
    task = tmp_path / "Suturing"
    kin = sorted((task / "kinematics" / "AllGestures").glob("*.txt"))
    assert len(kin) == 16
    empty = task / "kinematics" / "AllGestures" / "Suturing_H002.txt"
    assert empty.stat().st_size == 0
    assert not (task / "transcriptions" / "Suturing_B002.txt").exists()
    meta = (task / "meta_file_Suturing.txt").read_text().split("\n")
    names = {ln.split()[0] for ln in meta if ln.strip()}
    assert "Suturing_I002" not in names and len(names) == 15
    row = next(ln.split() for ln in meta if ln.startswith("Suturing_D001"))
    assert row[1] == "E" and len(row) == 9
    a = np.loadtxt(task / "kinematics" / "AllGestures" / "Suturing_C001.txt")
    assert a.shape[1] == 76
    segs = [ln.split() for ln in (task / "transcriptions" / "Suturing_C001.txt").read_text().splitlines()]
    assert int(segs[0][0]) > 1 and int(segs[-1][1]) < len(a), "unlabelled frames at both ends"
    assert all(s[2].startswith("G") for s in segs)
    # re-writing without --overwrite is one named error; with it the folder is replaced
    code, cap = _run(tmp_path, capsys)
    assert code == 2 and "--overwrite" in cap.err and len(cap.err.strip().splitlines()) == 1
    code, cap = _run(tmp_path, capsys, "--overwrite")
    assert code == 0
    b = np.loadtxt(task / "kinematics" / "AllGestures" / "Suturing_C001.txt")
    assert np.array_equal(a, b), "the same seed writes the same file"


def test_full_cohort_size_and_durations(full):
    assert len(full) == 40 and len({t.name[9] for t in full}) == 8
    n = [len(t.kinematics) for t in full if t.kinematics is not None]
    assert 100_000 <= sum(n) <= 140_000
    assert 55 * 30 <= min(n) and max(n) <= 190 * 30, "trials of 1-3 minutes at 30 Hz"
    by_skill = {c: np.mean([len(t.kinematics) for t in full if t.kinematics is not None
                            and J.SUBJECTS[t.name[9]] == c]) for c in "EIN"}
    assert by_skill["E"] < by_skill["I"] < by_skill["N"]


def test_gripper_angles_rotations_and_rare_gestures(full):
    kin = np.concatenate([t.kinematics for t in full if t.kinematics is not None])
    p = _patient(kin)
    grip = np.concatenate([p["left"][:, 18], p["right"][:, 18]])
    assert grip.min() < -1.2 and 0.45 < grip.max() <= 0.54 and np.mean(grip < 0) > 0.6
    for blk in p.values():
        r = blk[:, 3:12].reshape(-1, 3, 3)
        assert np.allclose(np.einsum("nij,nkj->nik", r, r), np.eye(3), atol=1e-9)
        assert np.allclose(np.linalg.det(r), 1.0, atol=1e-9)
    counts: dict[str, int] = {}
    for t in full:
        for _, _, g in t.segments or []:
            counts[g] = counts.get(g, 0) + 1
    assert set(counts) >= {"G1", "G2", "G3", "G4", "G5", "G6", "G8", "G11"}
    for rare in ("G9", "G10"):
        assert 1 <= counts.get(rare, 0) <= 0.05 * sum(counts.values())


def test_roll_wraps_and_setup_identifies_the_subject(full):
    wrapped = 0
    shaft = {}
    for t in full:
        if t.kinematics is None:
            continue
        r = _patient(t.kinematics)["right"][:, 3:12].reshape(-1, 3, 3)
        z = r[:, :, 2]
        ref = np.cross(z, [0.0, 0.0, 1.0])
        ref /= np.linalg.norm(ref, axis=1, keepdims=True)
        roll = np.arctan2(np.einsum("ni,ni->n", np.cross(ref, r[:, :, 0]), z),
                          np.einsum("ni,ni->n", ref, r[:, :, 0]))
        wrapped += int(np.any(np.abs(np.diff(roll)) > np.pi))
        shaft.setdefault(t.name[9], []).append(z.mean(0))
    assert wrapped >= 5, "roll about the shaft crosses +-pi in several trials"
    dirs = {s: np.mean(v, 0) / np.linalg.norm(np.mean(v, 0)) for s, v in shaft.items()}
    within = max(np.degrees(np.arccos(np.clip(v @ dirs[s] / np.linalg.norm(v), -1, 1)))
                 for s, vs in shaft.items() for v in vs)
    between = min(np.degrees(np.arccos(np.clip(dirs[a] @ dirs[b], -1, 1)))
                  for a in dirs for b in dirs if a < b)
    assert between > within, "the set-up (port placement) separates subjects' shaft directions"
