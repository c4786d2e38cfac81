"""Mean shift clustering with fixed or adaptive (sample-point) bandwidths (thesis 4.1.2).

Gaussian kernel ``K(x) = k(||x||^2)``, profile ``k(u) = exp(-u / 2)``; then ``g = -k'`` is again
a Gaussian profile. Every data point is a seed; seeds that come within ``merge_tol`` of each
other move as one from then on (mean shift is a continuous map, so they would stay together),
which collapses the work after the first few iterations. All distances are evaluated blockwise
with BLAS, so no Python loop runs over points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class MeanShiftResult:
    """Modes ``(K, d)``, per-point labels ``(N,)``, cluster sizes ``(K,)``, the bandwidths used
    ``(N,)`` and the number of iterations."""

    modes: np.ndarray
    labels: np.ndarray
    sizes: np.ndarray
    bandwidths: np.ndarray
    n_iter: int
    n_modes_raw: int

    @property
    def n_clusters(self) -> int:
        """Number of clusters (modes) found."""
        return int(len(self.modes))


def _sqdist(a: np.ndarray, b: np.ndarray, b2: np.ndarray) -> np.ndarray:
    d2 = a @ b.T
    d2 *= -2.0
    d2 += (a * a).sum(1)[:, None]
    d2 += b2[None, :]
    np.maximum(d2, 0.0, out=d2)
    return d2


def _blas_one_thread():
    """Single-threaded BLAS for the small matrix products here (threads only add overhead)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(1, user_api="blas")


def kde(x_eval: np.ndarray, x: np.ndarray, h: float | np.ndarray, weights: np.ndarray | None = None,
        block: int = 256) -> np.ndarray:
    """Gaussian kernel density estimate at ``x_eval`` (eq 4.4, or eq 4.6 for per-point ``h``).

    ``weights`` (N,) are point multiplicities (binned data); the density is normalised by their
    sum. Kernel sums run in float32, cache-sized blocks; the result is float64.
    """
    x = np.asarray(x, dtype=float)
    x_eval = np.asarray(x_eval, dtype=float)
    n, d = x.shape
    wt = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    h = np.broadcast_to(np.asarray(h, dtype=float), (n,))
    coef = (wt / (wt.sum() * (np.sqrt(2 * np.pi) * h) ** d)).astype(np.float32)
    inv2 = (-0.5 / h**2).astype(np.float32)
    shift = x.mean(0)
    xf = (x - shift).astype(np.float32)
    ef = (x_eval - shift).astype(np.float32)
    x2 = (xf * xf).sum(1)
    out = np.empty(len(x_eval))
    with _blas_one_thread():
        for s in range(0, len(x_eval), block):
            d2 = _sqdist(ef[s:s + block], xf, x2)
            d2 *= inv2
            np.exp(d2, out=d2)
            out[s:s + block] = d2 @ coef
    return out


def adaptive_bandwidths(x: np.ndarray, h0: float, weights: np.ndarray | None = None) -> np.ndarray:
    """Sample-point bandwidths ``h(x_i) = h_o [psi / f(x_i)]^(1/2)`` of eq 4.5.

    ``f`` is the fixed-bandwidth pilot estimate of eq 4.4 with ``h_o``, and
    ``log psi = mean_i log f(x_i)`` (weighted by ``weights`` for binned data).
    """
    f = kde(x, x, h0, weights)
    wt = np.ones(len(f)) if weights is None else np.asarray(weights, dtype=float)
    log_psi = float(np.sum(wt * np.log(f)) / wt.sum())
    return h0 * np.sqrt(np.exp(log_psi) / f)


def bin_points(x: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Group points by grid cell of side ``cell``: cell means ``(B, d)``, counts ``(B,)`` and the
    cell of every point ``(N,)``."""
    keys = np.floor((x - x.min(0)) / cell).astype(np.int64)
    _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    centres = np.zeros((len(counts), x.shape[1]))
    np.add.at(centres, inv, x)
    return centres / counts[:, None], counts.astype(float), inv


def mean_shift(
    x: np.ndarray,
    bandwidths: float | np.ndarray,
    weights: np.ndarray | None = None,
    tol: float = 1e-3,
    max_iter: int = 300,
    mode_merge: float = 0.5,
    block: int = 256,
) -> MeanShiftResult:
    """Mean shift with the vector of eq 4.7 from every data point; returns modes and labels.

    ``bandwidths``: a scalar (fixed bandwidth) or the per-point ``h(x_i)`` of eq 4.5; ``weights``:
    point multiplicities (binned data). Every point is a seed and every step uses all points. A
    seed stops when its shift is below ``tol * min(h)``; converged seeds closer than
    ``mode_merge * h`` (``h`` at the seed's start point, the larger of the two) are one mode,
    largest basins first.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or len(x) < 2:
        raise ValueError(f"mean shift needs (N, d) data with N >= 2, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("mean shift: the data contain NaN or infinite values")
    n, d = x.shape
    h = np.broadcast_to(np.asarray(bandwidths, dtype=float), (n,)).copy()
    if np.any(~np.isfinite(h)) or np.any(h <= 0):
        raise ValueError("mean shift: bandwidths must be finite and > 0")
    wt = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    h_min = float(h.min())
    shift = x.mean(0)
    xf = (x - shift).astype(np.float32)
    x2 = (xf * xf).sum(1)
    w = (wt * h ** (-(d + 2.0))).astype(np.float32)  # eq 4.7 weights 1 / h^(d+2)
    inv2 = (-0.5 / h**2).astype(np.float32)
    y = xf.copy()
    step_tol = tol * h_min
    active = np.ones(n, dtype=bool)
    it = 0
    with _blas_one_thread():
        for it in range(1, max_iter + 1):  # noqa: B007 (it is read after the loop)
            idx = np.flatnonzero(active)
            if len(idx) == 0:
                break
            for s in range(0, len(idx), block):
                sel = idx[s:s + block]
                g = _sqdist(y[sel], xf, x2)
                g *= inv2
                np.exp(g, out=g)
                g *= w
                den = g.sum(1)
                new = (g @ xf) / den[:, None]
                step = np.sqrt(((new - y[sel]) ** 2).sum(1))
                y[sel] = new
                active[sel[step < step_tol]] = False
    conv = y.astype(float) + shift

    # Group converged seeds: largest multiplicity first, join the nearest mode within mode_merge*h.
    order = np.argsort(-wt, kind="stable")
    labels = -np.ones(n, dtype=int)
    cm: list[np.ndarray] = []
    ch: list[float] = []
    for k in order:
        if cm:
            dist = np.sqrt(((np.asarray(cm) - conv[k]) ** 2).sum(1))
            thr = mode_merge * np.maximum(np.asarray(ch), h[k])
            j = int(np.argmin(dist / thr))
            if dist[j] < thr[j]:
                labels[k] = j
                continue
        labels[k] = len(cm)
        cm.append(conv[k])
        ch.append(h[k])
    sizes = np.bincount(labels, weights=wt, minlength=len(cm))
    return MeanShiftResult(np.asarray(cm), labels, sizes, h, it, len(cm))


def adaptive_mean_shift(z: np.ndarray, h0: float, adaptive: bool = True, bin_fraction: float = 0.1,
                        **kw) -> MeanShiftResult:
    """Adaptive (eq 4.5-4.7) or fixed-bandwidth mean shift of ``z`` (N, d) with pilot ``h0``.

    The points are first grouped in grid cells of side ``bin_fraction * h0`` (cell mean, count):
    the densities and shifts of the binned points differ from the raw ones by O((cell / h)^2),
    and the work drops with the number of occupied cells. ``bin_fraction=0`` uses the raw points.
    Labels and bandwidths are returned per original point.
    """
    z = np.asarray(z, dtype=float)
    if bin_fraction > 0:
        xb, cnt, inv = bin_points(z, bin_fraction * h0)
    else:
        xb, cnt, inv = z, np.ones(len(z)), np.arange(len(z))
    if len(xb) == 1:  # every point in one cell: one mode
        return MeanShiftResult(xb.copy(), np.zeros(len(z), dtype=int), np.array([float(len(z))]),
                               np.full(len(z), float(h0)), 0, 1)
    hb = adaptive_bandwidths(xb, h0, cnt) if adaptive else np.full(len(xb), float(h0))
    res = mean_shift(xb, hb, cnt, **kw)
    sizes = np.bincount(res.labels[inv], minlength=res.n_clusters)
    return MeanShiftResult(res.modes, res.labels[inv], sizes, hb[inv], res.n_iter, res.n_modes_raw)


def merge_small_clusters(x: np.ndarray, result: MeanShiftResult, min_size: int) -> MeanShiftResult:
    """Reassign the points of clusters smaller than ``min_size`` to the nearest remaining mode."""
    keep = np.flatnonzero(result.sizes >= min_size)
    if len(keep) == len(result.sizes) or len(keep) == 0:
        return result
    modes = result.modes[keep]
    new_index = -np.ones(len(result.sizes), dtype=int)
    new_index[keep] = np.arange(len(keep))
    labels = new_index[result.labels]
    lost = labels < 0
    if lost.any():
        d2 = ((x[lost][:, None, :] - modes[None]) ** 2).sum(-1)
        labels[lost] = np.argmin(d2, axis=1)
    sizes = np.bincount(labels, minlength=len(keep))
    return MeanShiftResult(modes, labels, sizes, result.bandwidths, result.n_iter, result.n_modes_raw)
