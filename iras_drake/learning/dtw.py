"""Multi-dimensional dynamic time warping and landmark-wise alignment (thesis 4.1.1).

The warping path comes from dtaidistance's C implementation (``use_c=True``; its default is pure
Python and about 750x slower). The local cost between two frames is the Euclidean distance of the
frames; dtaidistance accumulates squared distances and returns the square root of the total.

:func:`align_segments` aligns every demonstration to a reference subtask by subtask (between
landmarks) and joins the aligned subtasks, so every aligned demonstration has the reference's
number of frames and the reference's time axis.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def warping_path(a: np.ndarray, b: np.ndarray, window: int | None = None) -> np.ndarray:
    """Optimal multi-dimensional DTW path between ``a`` (n, d) and ``b`` (m, d).

    Returns an ``(L, 2)`` int array of index pairs ``(i, j)`` from ``(0, 0)`` to ``(n-1, m-1)``,
    monotone in both columns. ``window`` (frames) is an optional Sakoe-Chiba band.
    """
    from dtaidistance import dtw_ndim

    a = np.ascontiguousarray(a, dtype=np.double)
    b = np.ascontiguousarray(b, dtype=np.double)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(f"DTW inputs must be (n, d) and (m, d) arrays, got {a.shape} and {b.shape}")
    if len(a) < 1 or len(b) < 1:
        raise ValueError(f"DTW inputs must have at least one frame, got {len(a)} and {len(b)}")
    kw = {"use_c": True}
    if window is not None:
        kw["window"] = int(max(window, abs(len(a) - len(b)) + 1))
    path = dtw_ndim.warping_path(a, b, **kw)
    return np.asarray(path, dtype=np.int64).reshape(-1, 2)


def dtw_distance(a: np.ndarray, b: np.ndarray) -> float:
    """DTW distance: sqrt of the minimal accumulated squared frame distance (dtaidistance, C)."""
    from dtaidistance import dtw_ndim

    a = np.ascontiguousarray(a, dtype=np.double)
    b = np.ascontiguousarray(b, dtype=np.double)
    return float(dtw_ndim.distance(a, b, use_c=True))


def warp_to_reference(x: np.ndarray, path: np.ndarray, n_ref: int) -> np.ndarray:
    """Resample ``x`` (n, D) onto the reference's ``n_ref`` frames along a DTW ``path``.

    ``path[:, 0]`` indexes ``x`` and ``path[:, 1]`` the reference; every reference frame gets the
    mean of the frames of ``x`` the path maps onto it. Returns ``(n_ref, D)``.
    """
    x = np.asarray(x, dtype=float)
    i, j = path[:, 0], path[:, 1]
    counts = np.bincount(j, minlength=n_ref).astype(float)
    if np.any(counts == 0):
        raise ValueError("warping path does not cover every reference frame")
    out = np.empty((n_ref, x.shape[1]))
    for c in range(x.shape[1]):
        out[:, c] = np.bincount(j, weights=x[i, c], minlength=n_ref) / counts
    return out


def segment_bounds(boundaries: Sequence[int], n_frames: int) -> list[tuple[int, int]]:
    """Half-open frame ranges ``[(0, b1), (b1, b2), ..., (bk, n)]`` from inner boundary frames."""
    b = sorted({int(v) for v in boundaries if 0 < int(v) < n_frames})
    edges = [0, *b, n_frames]
    return [(edges[k], edges[k + 1]) for k in range(len(edges) - 1)]


def align_segments(
    demos: Sequence[np.ndarray],
    boundaries: Sequence[Sequence[int]],
    reference: int,
    scale: np.ndarray | None = None,
    window_fraction: float | None = None,
) -> np.ndarray:
    """Align every demonstration to ``demos[reference]`` subtask by subtask (thesis 4.1.1).

    ``demos``: arrays ``(n_j, D)``; ``boundaries[j]``: the frame indices where demo ``j``'s subtasks
    begin (landmarks, same count for all demos). Each subtask of demo ``j`` is warped onto the
    reference's same subtask by multi-dimensional DTW on ``x / scale`` (per-axis scale so that
    axes in different units weigh alike), and the warped subtasks are joined. Returns
    ``(M, n_ref, D)``.
    """
    ref = np.asarray(demos[reference], dtype=float)
    n_ref = len(ref)
    scale = np.ones(ref.shape[1]) if scale is None else np.asarray(scale, dtype=float)
    ref_segs = segment_bounds(boundaries[reference], n_ref)
    out = np.empty((len(demos), n_ref, ref.shape[1]))
    for m, (x, bnd) in enumerate(zip(demos, boundaries, strict=True)):
        x = np.asarray(x, dtype=float)
        segs = segment_bounds(bnd, len(x))
        if len(segs) != len(ref_segs):
            raise ValueError(
                f"demonstration {m} has {len(segs)} subtasks between its landmarks, the reference "
                f"has {len(ref_segs)}"
            )
        for (a0, a1), (r0, r1) in zip(segs, ref_segs, strict=True):
            xa, xr = x[a0:a1] / scale, ref[r0:r1] / scale
            win = None
            if window_fraction is not None:
                win = int(np.ceil(window_fraction * max(len(xa), len(xr))))
            path = warping_path(xa, xr, window=win)
            out[m, r0:r1] = warp_to_reference(x[a0:a1], path, r1 - r0)
    return out
