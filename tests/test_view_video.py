"""Trial video files: frames indexed by time, written and read back (PyAV)."""

from __future__ import annotations

import numpy as np
import pytest

from iras_drake.errors import FileFormatError
from iras_drake.view.video import VideoReader, VideoWriter, find_video, video_path_for


def _frame(k: int, h: int = 48, w: int = 64) -> np.ndarray:
    img = np.zeros((h, w, 3), np.uint8)
    img[..., 0] = 40 + 5 * k
    img[:, (k * 3) % w, 1] = 255  # a line that moves one step per frame
    return img


def test_lossless_frames_come_back_exactly_at_their_times(tmp_path):
    w = VideoWriter(tmp_path / "t.mkv", 10.0, 64, 48, codec="ffv1", threaded=True)
    for k in range(25):
        w.add(k, _frame(k))
    path = w.close()
    r = VideoReader(path)
    assert r.n_frames == 25 and r.rate_hz == pytest.approx(10.0)
    np.testing.assert_allclose(r.times, np.arange(25) / 10.0)
    for k in (0, 7, 24):
        np.testing.assert_array_equal(r.frame(k), _frame(k))
    np.testing.assert_array_equal(r.frame_at(1.25), _frame(12))
    assert r.duration_s == pytest.approx(2.5)


def test_h264_keeps_count_and_close_to_content(tmp_path):
    w = VideoWriter(tmp_path / "t.mp4", 10.0, 64, 48, codec="h264", crf=10)
    for k in range(30):
        w.add(k, _frame(k))
    r = VideoReader(w.close(last=20))  # frames from the trial's end on are dropped
    assert r.n_frames == 20
    err = np.abs(r.frame(5).astype(int) - _frame(5).astype(int)).mean()
    assert err < 6, err


def test_gap_repeats_the_previous_frame_and_a_repeat_is_dropped(tmp_path):
    w = VideoWriter(tmp_path / "g.mkv", 5.0, 64, 48, codec="ffv1")
    for k in (0, 1, 1, 4):
        w.add(k, _frame(k))
    r = VideoReader(w.close())
    assert r.n_frames == 5
    np.testing.assert_array_equal(r.frame(3), _frame(1))
    np.testing.assert_array_equal(r.frame(4), _frame(4))


def test_paths_beside_the_trial_and_bad_files(tmp_path):
    trial = tmp_path / "03_practice.h5"
    assert video_path_for(trial) == tmp_path / "03_practice.mp4"
    assert find_video(trial) is None
    bad = tmp_path / "03_practice.mp4"
    bad.write_bytes(b"not a video")
    assert find_video(trial) == bad
    with pytest.raises(FileFormatError, match="03_practice.mp4"):
        VideoReader(bad)
    with pytest.raises(ValueError, match="shape"):
        VideoWriter(tmp_path / "x.mp4", 10.0, 64, 48).add(0, np.zeros((10, 10, 3), np.uint8))
