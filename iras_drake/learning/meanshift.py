"""Mean shift clustering with fixed or adaptive (sample-point) bandwidths (thesis 4.1.2).

Gaussian kernel ``K(x) = k(||x||^2)``, profile ``k(u) = exp(-u / 2)``; then ``g = -k'`` is again
a Gaussian profile. Every data point is a seed and every step uses every point (no truncation:
on the learning data 85 % of the point pairs carry more than 1e-16 of a seed's kernel mass, so a
KD-tree radius query would not cut the work). The kernel of point ``j`` at ``y`` is one product:
``lw_j - ||y - x_j||^2 / (2 h_j^2) = [1, ||y||^2, y] . A_j``, so a block of seeds against all
points is one BLAS product (``d + 2`` deep), one ``exp`` and one product back, in float64 in
cache-sized blocks; seeds that have stopped leave the active set. The arithmetic is float64 end
to end: the modes are reproducible to about 1e-12, whatever the block size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Exponents are clamped here before ``exp``: results stay normal floats (a subnormal result
#: costs about 100 times a normal one in numpy's vectorised ``exp``).
_FLOOR = -700.0
#: A row whose kernel sum falls below this is recomputed relative to its own largest exponent,
#: so the clamp never biases it (clamped terms are then < n^2 e^-100 of the sum).
_TINY = float(np.exp(-600.0))
#: ``max ||x||^2 / min h`` (x centred; units of x) above which the expanded square
#: ``||y||^2 - 2 y.x + ||x||^2`` could move the modes by more than ~1e-10 through rounding: then
#: the distances are formed from differences instead (about twice the work).
_EXPANDED_LIMIT = 2e5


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


def _blas_one_thread():
    """Single-threaded BLAS for the small matrix products here (threads only add overhead)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(1, user_api="blas")


class _KernelSums:
    """``sum_j exp(lw_j - ||y - x_j||^2 / (2 h_j^2)) rhs_j`` for blocks of rows ``y``.

    ``x`` (n, d) centred points, ``h`` (n,) their bandwidths, ``lw`` (n,) log weights (<= 0 by
    the caller's shift), ``rhs`` (n, r). :meth:`__call__` fills ``out`` (m, r) and returns the
    log scale of each row (0 except rows recomputed relative to their largest exponent).
    """

    def __init__(self, x: np.ndarray, h: np.ndarray, lw: np.ndarray, rhs: np.ndarray, block: int) -> None:
        n, d = x.shape
        self.a = -0.5 / h**2
        self.x, self.lw, self.rhs, self.block = x, lw, rhs, int(block)
        # rounding of the expanded square: about 4 eps max|x|^2 / min h in the modes (units of x)
        self.expanded = float((x * x).sum(1).max() / h.min()) <= _EXPANDED_LIMIT
        if not self.expanded:
            self.xt = np.ascontiguousarray(x.T)
            self.tmp = np.empty((self.block, n))
        self.A = np.empty((d + 2, n))  # exponent = [1, |y|^2, y] @ A (seeds stay in the hull of x)
        self.A[0] = lw + self.a * (x * x).sum(1)
        self.A[1] = self.a
        self.A[2:] = -2.0 * (self.a[:, None] * x).T
        self.e = np.empty((self.block, n))
        self.lift = np.empty((self.block, d + 2))
        self.lift[:, 0] = 1.0

    def _exponents(self, y: np.ndarray, e: np.ndarray) -> None:
        m = len(y)
        if self.expanded:
            lift = self.lift[:m]
            lift[:, 1] = (y * y).sum(1)
            lift[:, 2:] = y
            np.matmul(lift, self.A, out=e)
        else:  # data far-spread for their bandwidths: squares of differences, dimension by dimension
            tmp = self.tmp[:m]
            e[:] = 0.0
            for k, xk in enumerate(self.xt):
                np.subtract(y[:, k, None], xk[None, :], out=tmp)
                tmp *= tmp
                e += tmp
            e *= self.a
            e += self.lw

    def __call__(self, y: np.ndarray, out: np.ndarray) -> np.ndarray:
        scale = np.zeros(len(y))
        for s in range(0, len(y), self.block):
            t = min(len(y), s + self.block)
            e = self.e[:t - s]
            self._exponents(y[s:t], e)
            if e.min() < _FLOOR:
                np.maximum(e, _FLOOR, out=e)
            np.exp(e, out=e)
            np.matmul(e, self.rhs, out=out[s:t])
            low = np.flatnonzero(~(out[s:t, -1] > _TINY))
            if len(low):  # no mass near these rows: redo them relative to their largest exponent
                el = np.empty((len(low), self.x.shape[0]))
                self._exponents(y[s + low], el)
                mx = el.max(1)
                el -= mx[:, None]
                np.exp(el, out=el)
                out[s + low] = el @ self.rhs
                scale[s + low] = mx
        return scale


def kde(x_eval: np.ndarray, x: np.ndarray, h: float | np.ndarray, weights: np.ndarray | None = None,
        block: int = 64) -> np.ndarray:
    """Gaussian kernel density estimate at ``x_eval`` (eq 4.4, or eq 4.6 for per-point ``h``).

    ``weights`` (N,) are point multiplicities (binned data); the density is normalised by their
    sum. Float64, ``block`` rows of ``x_eval`` at a time.
    """
    x = np.asarray(x, dtype=float)
    x_eval = np.asarray(x_eval, dtype=float)
    n, d = x.shape
    wt = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    h = np.broadcast_to(np.asarray(h, dtype=float), (n,))
    lc = np.log(wt / wt.sum()) - d * np.log(np.sqrt(2 * np.pi) * h)  # log of each point's coefficient
    top = float(lc.max())
    shift = x.mean(0)
    ks = _KernelSums(x - shift, h, lc - top, np.ones((n, 1)), block)
    out = np.empty((len(x_eval), 1))
    with _blas_one_thread():
        scale = ks(x_eval - shift, out)
    return out[:, 0] * np.exp(scale + top)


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
    cell of every point ``(N,)``. Cells are in lexicographic order of their grid index."""
    keys = np.floor((x - x.min(0)) / cell).astype(np.int64)
    span = keys.max(0) + 1
    if float(np.prod(span.astype(float))) < 2.0**62:  # one integer per cell: same (lexicographic) order
        flat = np.ravel_multi_index(keys.T, tuple(int(s) for s in span))
        _, inv, counts = np.unique(flat, return_inverse=True, return_counts=True)
    else:
        _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    centres = np.stack([np.bincount(inv, weights=col, minlength=len(counts)) for col in x.T], 1)
    return centres / counts[:, None], counts.astype(float), inv


def mean_shift(
    x: np.ndarray,
    bandwidths: float | np.ndarray,
    weights: np.ndarray | None = None,
    tol: float = 1e-3,
    max_iter: int = 300,
    mode_merge: float = 0.5,
    block: int = 64,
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
    shift = x.mean(0)
    xc = x - shift
    lw = np.log(wt) - (d + 2.0) * np.log(h)  # eq 4.7 weights w_j / h_j^(d+2), as logs
    rhs = np.empty((n, d + 1))
    rhs[:, :d] = xc
    rhs[:, d] = 1.0  # the last column sums the weights (the denominator of eq 4.7)
    ks = _KernelSums(xc, h, lw - lw.max(), rhs, block)
    step_tol = tol * float(h.min())
    conv = xc.copy()
    ids = np.arange(n)  # the seeds still moving
    y = xc.copy()  # their positions
    sums = np.empty((n, d + 1))
    it = 0
    with _blas_one_thread():
        for it in range(1, max_iter + 1):  # noqa: B007 (it is read after the loop)
            m = len(ids)
            if m == 0:
                break
            ks(y, sums[:m])
            new = sums[:m, :d] / sums[:m, d:]
            moving = np.sqrt(((new - y) ** 2).sum(1)) >= step_tol
            conv[ids] = new
            ids, y = ids[moving], new[moving]
    conv += shift
    labels, first = _group(conv, h, wt, mode_merge)
    sizes = np.bincount(labels, weights=wt, minlength=len(first))
    return MeanShiftResult(conv[first], labels, sizes, h, it, len(first))


def _group(conv: np.ndarray, h: np.ndarray, wt: np.ndarray,
           mode_merge: float) -> tuple[np.ndarray, np.ndarray]:
    """Converged seeds into modes, largest multiplicity first: a seed joins the earlier mode with
    the smallest ``distance / (mode_merge * max(h_mode, h_seed))`` if that is below 1, else starts
    a mode. Returns the labels and each mode's first seed. One pass per mode, not per seed."""
    order = np.argsort(-wt, kind="stable")
    c, hh = conv[order], h[order]
    n = len(c)
    covered = np.zeros(n, dtype=bool)
    modes: list[int] = []
    k = 0
    while k < n:
        modes.append(k)
        dist = np.sqrt(((c[k] - c[k + 1:]) ** 2).sum(1))
        covered[k + 1:] |= dist < mode_merge * np.maximum(hh[k], hh[k + 1:])
        rest = np.flatnonzero(~covered[k + 1:])
        k = k + 1 + int(rest[0]) if len(rest) else n
    mi = np.asarray(modes)
    dist = np.sqrt(((c[mi][None, :, :] - c[:, None, :]) ** 2).sum(-1))  # (n, K)
    ratio = dist / (mode_merge * np.maximum(hh[mi][None, :], hh[:, None]))
    ratio[mi[None, :] >= np.arange(n)[:, None]] = np.inf  # only modes started before the seed
    lab = np.argmin(ratio, axis=1)
    lab[mi] = np.arange(len(mi))
    labels = np.empty(n, dtype=int)
    labels[order] = lab
    return labels, order[mi]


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
