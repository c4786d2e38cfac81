"""Trial video: writing and reading the laparoscope's frames, indexed by time (PyAV; pure, no Drake).

A trial's video sits beside its HDF5 with the same stem (``03_practice.h5`` ->
``03_practice.mp4``; :func:`video_path_for`). Frame k shows the scene at simulated time
``k / rate`` s from the trial's start (the container's time base is ``1 / rate``, each frame's
presentation timestamp is its index), so a frame is found by time
(:meth:`VideoReader.frame_at`) and lines up with the kinematics sampled at the same time.
Codecs: H.264 (``h264``, yuv420p, quality ``crf``), MPEG-4 part 2 (``mpeg4``) or FFV1
(``ffv1``, lossless, in Matroska: ``.mkv``).

:class:`VideoWriter` with ``threaded=True`` encodes on a worker thread (PyAV releases the GIL
while encoding), so the loop hands a frame over and goes on.
"""

from __future__ import annotations

import queue
import threading
from fractions import Fraction
from pathlib import Path

import numpy as np

from iras_drake.errors import FileFormatError

_CODECS = {"h264": ("libx264", "yuv420p", ".mp4"), "mpeg4": ("mpeg4", "yuv420p", ".mp4"),
           "ffv1": ("ffv1", "bgr0", ".mkv")}


def video_path_for(trial_path: str | Path, codec: str = "h264") -> Path:
    """The video file beside a trial file (same folder and stem)."""
    return Path(trial_path).with_suffix(_CODECS[codec][2])


def find_video(trial_path: str | Path) -> Path | None:
    """The video beside a trial file, if one was recorded."""
    for ext in (".mp4", ".mkv"):
        p = Path(trial_path).with_suffix(ext)
        if p.is_file():
            return p
    return None


class VideoWriter:
    """Write RGB frames (H, W, 3 uint8) at ``rate_hz``; frame ``k`` is at time ``k / rate_hz``.

    ``add(k, frame)`` takes frames in increasing ``k`` (a repeated or earlier index is dropped;
    a gap repeats the previous frame, so the file has one frame per 1 / rate s); ``close(last)``
    keeps frames with index < ``last`` (None: all) and returns the path.
    """

    def __init__(self, path: str | Path, rate_hz: float, width: int, height: int, codec: str = "h264",
                 crf: int = 20, threaded: bool = False) -> None:
        import av

        if codec not in _CODECS:
            raise ValueError(f"codec = {codec!r}: must be one of {list(_CODECS)}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rate_hz = float(rate_hz)
        self.width, self.height = int(width), int(height)
        name, pix, _ = _CODECS[codec]
        self._container = av.open(str(self.path), mode="w")
        rate = Fraction(self.rate_hz).limit_denominator(1000)
        self._stream = self._container.add_stream(name, rate=rate)
        self._stream.width, self._stream.height = self.width, self.height
        self._stream.pix_fmt = pix
        self._stream.time_base = 1 / rate
        if codec == "h264":
            self._stream.options = {"crf": str(crf), "preset": "veryfast"}
        self._next = 0
        self._last_frame: np.ndarray | None = None
        self._error: BaseException | None = None
        self._queue: queue.Queue | None = None
        self._thread = None
        if threaded:
            self._queue = queue.Queue(maxsize=64)
            self._thread = threading.Thread(target=self._work, name="video-writer", daemon=True)
            self._thread.start()

    @property
    def frames_written(self) -> int:
        """Frames encoded so far (with ``threaded``, those the worker has taken)."""
        return self._next

    def add(self, k: int, frame: np.ndarray) -> None:
        """Queue (or encode) frame ``k``."""
        if self._error is not None:
            raise self._error
        frame = np.ascontiguousarray(frame[..., :3], dtype=np.uint8)
        if frame.shape != (self.height, self.width, 3):
            raise ValueError(f"frame shape {frame.shape}: the video is {self.height} x {self.width} x 3")
        if self._queue is not None:
            self._queue.put((int(k), frame))
        else:
            self._encode(int(k), frame)

    def _work(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            if self._error is None:
                try:
                    self._encode(*item)
                except BaseException as exc:  # reported on the next add() or close()
                    self._error = exc

    def _encode(self, k: int, frame: np.ndarray) -> None:
        import av

        if k < self._next:
            return
        while self._next < k and self._last_frame is not None:  # a gap: hold the previous frame
            self._put(av, self._last_frame)
        if self._next < k:  # no frame before the first one: start at it
            self._next = k
        self._put(av, frame)
        self._last_frame = frame

    def _put(self, av, frame: np.ndarray) -> None:
        vf = av.VideoFrame.from_ndarray(frame, format="rgb24")
        vf.pts = self._next
        for packet in self._stream.encode(vf):
            self._container.mux(packet)
        self._next += 1

    def close(self, last: int | None = None) -> Path:
        """Finish the file, keeping frames with index < ``last``; returns its path."""
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
            self._thread = None
        if self._error is not None:
            self._container.close()
            raise self._error
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()
        if last is not None and self._next > last:
            _truncate(self.path, last)
        return self.path

    def abort(self) -> None:
        """Stop and delete the file."""
        try:
            if self._thread is not None:
                self._queue.put(None)
                self._thread.join()
            self._container.close()
        finally:
            self.path.unlink(missing_ok=True)


def _truncate(path: Path, n: int) -> None:
    """Rewrite ``path`` keeping its first ``n`` frames (rare: frames after a trial's end)."""
    r = VideoReader(path)
    frames = [r.frame(k) for k in range(min(n, r.n_frames))]
    rate, (h, w) = r.rate_hz, frames[0].shape[:2] if frames else (r.height, r.width)
    codec = r.codec
    r.close()
    tmp = path.with_name(path.stem + ".tmp" + path.suffix)
    wr = VideoWriter(tmp, rate, w, h, codec)
    for k, f in enumerate(frames):
        wr.add(k, f)
    wr.close()
    tmp.replace(path)


class VideoReader:
    """Read a trial video: ``n_frames``, ``rate_hz``, ``times`` (s), ``frame(k)``, ``frame_at(t)``.

    Decodes the whole file once on open (trial videos are small: a minute at 10 Hz is 600
    frames); a file that is not a video is a :class:`FileFormatError` naming it.
    """

    def __init__(self, path: str | Path) -> None:
        import av

        self.path = Path(path)
        if not self.path.is_file():
            raise FileFormatError(f"video {str(self.path)!r}: file does not exist", file=str(self.path))
        try:
            with av.open(str(self.path)) as c:
                s = c.streams.video[0]
                self.rate_hz = float(s.average_rate or s.guessed_rate or 0.0)
                self.codec = {"libx264": "h264", "h264": "h264", "mpeg4": "mpeg4", "ffv1": "ffv1"}.get(
                    s.codec_context.name, "h264")
                tb = s.time_base
                frames, pts = [], []
                for f in c.decode(s):
                    frames.append(f.to_ndarray(format="rgb24"))
                    pts.append(f.pts)
        except (av.error.FFmpegError, IndexError) as exc:
            raise FileFormatError(f"video {str(self.path)!r}: cannot be read: {exc}",
                                  file=str(self.path)) from None
        order = np.argsort(pts, kind="stable")
        self._frames = [frames[i] for i in order]
        self.times = np.array([float(pts[i] * tb) for i in order])
        self.height, self.width = (self._frames[0].shape[:2] if self._frames else (0, 0))

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return len(self._frames)

    @property
    def duration_s(self) -> float:
        """Frames / rate, s."""
        return self.n_frames / self.rate_hz if self.rate_hz else 0.0

    def frame(self, k: int) -> np.ndarray:
        """Frame ``k`` (H, W, 3 uint8)."""
        return self._frames[k]

    def frame_at(self, t: float) -> np.ndarray:
        """The frame showing time ``t`` (s from the trial's start): the last frame at or before it."""
        k = int(np.searchsorted(self.times, t + 1e-9, side="right")) - 1
        return self._frames[min(max(k, 0), self.n_frames - 1)]

    def close(self) -> None:
        """Release the decoded frames."""
        self._frames = []


def resample_video(src: str | Path, dst: str | Path, rate_hz: float, codec: str = "h264") -> Path:
    """Rewrite a video at another frame rate (frame at time t = the source's frame showing t)."""
    r = VideoReader(src)
    n = int(round(r.duration_s * rate_hz))
    w = VideoWriter(dst, rate_hz, r.width, r.height, codec)
    for k in range(n):
        w.add(k, r.frame_at(k / rate_hz))
    return w.close()


def export_trial_videos(trials_and_paths, task_root: str | Path, rate_hz: float = 30.0) -> list[Path]:
    """Beside a JIGSAWS-layout export in ``task_root`` (``<out>/<Task>``), write each trial's
    video (found beside its trial file) as ``video/<Task>_<Subject><NNN>_capture1.mp4`` at
    ``rate_hz`` (JIGSAWS' 30 Hz), named like the kinematics files; trials without video are
    skipped. ``trials_and_paths``: (trial, trial file path) pairs."""
    import re

    root = Path(task_root)
    out = []
    for trial, path in trials_and_paths:
        video = find_video(path)
        if video is None:
            continue
        subj = re.sub(r"[^A-Za-z0-9]", "", trial.meta.subject) or "X"
        name = f"{root.name}_{subj}{int(trial.meta.trial_number):03d}_capture1.mp4"
        out.append(resample_video(video, root / "video" / name, rate_hz))
    return out
