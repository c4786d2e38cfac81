"""``iras demo`` end to end, as a user runs it: a real process, real files, its figures."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def test_demo_end_to_end(tmp_path):
    out = tmp_path / "demo"
    proc = subprocess.run(
        [sys.executable, "-m", "iras_drake.cli", "demo", "--out", str(out), "--json", "--no-serve",
         "--duration", "12", "--part", "tracking"],
        capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    figs = json.loads(proc.stdout.strip().splitlines()[-1])
    for label in ("no_user", "with_user"):
        for arm in ("left", "right"):
            assert 0.0 < figs["tip_error_mm"][label][arm] < 5.0
            joints = {"pitch", "yaw", "roll", "translation", "grasp"}
            assert set(figs["joint_error_max"][label][arm]) == joints
    png = out / "guidance.png"
    html = out / "replay.html"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = html.read_text()
    # a self-contained Meshcat replay: the page, its viewer and a recorded animation
    assert "<html" in text.lower() and "animation" in text and len(text) > 200_000
    assert "Meshcat" in proc.stderr  # the URL was printed


def test_demo_table_and_bad_duration(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "iras_drake.cli", "demo", "--duration", "-3", "--no-meshcat"],
        capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL,
    )
    assert proc.returncode == 2
    assert "--duration = -3" in proc.stderr


@pytest.mark.slow
def test_whole_demo_with_the_short_session(tmp_path):
    """The whole demo: the tracking part and the short session (about 5 minutes)."""
    out = tmp_path / "demo"
    proc = subprocess.run(
        [sys.executable, "-m", "iras_drake.cli", "demo", "--out", str(out), "--json", "--no-serve"],
        capture_output=True, text=True, timeout=1800, stdin=subprocess.DEVNULL,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    figs = json.loads(proc.stdout.strip().splitlines()[-1])
    session = figs["session"]
    assert session["trials"] == 2
    assert 0.0 < session["max_cue_force_n"] <= session["cue_bound_n"] + 1e-9
    assert (out / "session" / "report" / "index.html").is_file()
    assert (out / "session" / "replay.html").stat().st_size > 100_000
