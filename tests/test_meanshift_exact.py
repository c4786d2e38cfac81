"""The fast mean shift (one BLAS product per block of seeds, float64) computes eq 4.7 exactly:
the modes equal a plain per-seed implementation of eq 4.7 to 1e-9, do not depend on the block
size, and the far-spread and low-mass paths give the same numbers as the direct formulas."""

from __future__ import annotations

import numpy as np
import pytest

from iras_drake.learning.bandwidth import normal_reference_bandwidth
from iras_drake.learning.meanshift import adaptive_bandwidths, bin_points, kde, mean_shift


def _reference(x, h, wt, tol=1e-3, max_iter=300, mode_merge=0.5):
    """Eq 4.7 written out: every seed moves by the weighted mean of every point (squared
    differences, no expansion, no blocks) until its shift is below tol * min(h); then converged
    seeds join the nearest earlier mode within mode_merge * max(h), largest multiplicity first."""
    n, d = x.shape
    w = wt / h ** (d + 2)
    y = x.copy()
    active = np.ones(n, dtype=bool)
    for _ in range(max_iter):
        if not active.any():
            break
        ya = y[active]
        d2 = ((ya[:, None, :] - x[None, :, :]) ** 2).sum(-1)
        g = w[None, :] * np.exp(-0.5 * d2 / h[None, :] ** 2)
        new = (g @ x) / g.sum(1, keepdims=True)
        step = np.sqrt(((new - ya) ** 2).sum(1))
        y[active] = new
        idx = np.flatnonzero(active)
        active[idx[step < tol * h.min()]] = False
    modes, mh, labels = [], [], np.empty(n, dtype=int)
    for k in np.argsort(-wt, kind="stable"):
        if modes:
            dist = np.sqrt(((np.asarray(modes) - y[k]) ** 2).sum(1))
            thr = mode_merge * np.maximum(np.asarray(mh), h[k])
            j = int(np.argmin(dist / thr))
            if dist[j] < thr[j]:
                labels[k] = j
                continue
        labels[k] = len(modes)
        modes.append(y[k].copy())
        mh.append(h[k])
    return np.asarray(modes), labels


def _mixture(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centres, sds, sizes = [[0, 0], [6, 0], [0, 6], [6, 7]], [0.5, 1.0, 0.7, 0.4], [300, 500, 250, 150]
    return np.concatenate([np.asarray(c) + rng.normal(0, s, (m, 2)) for c, s, m in zip(centres, sds, sizes,
                                                                                          strict=True)])


@pytest.fixture(scope="module")
def latent():
    """Binned latent rows of the learning pipeline (three synthetic tissue-division demos, PCA
    95 %, left arm): the data mean shift runs on in the pipeline."""
    from iras_drake.data.synthetic import cohort
    from iras_drake.learning.pca import fit_pca
    from iras_drake.learning.pipeline import DISPLAY, SkillLearner

    learner = SkillLearner().fit(cohort("tissue_division")[:3])
    al = learner.aligned_["left"].reshape(-1, 5)
    z = fit_pca(al, 0.95, 1.0 / DISPLAY).transform(al)
    h0 = normal_reference_bandwidth(z)
    xb, cnt, _ = bin_points(z, 0.1 * h0)
    return xb, adaptive_bandwidths(xb, h0, cnt), cnt


@pytest.mark.parametrize("data", ["mixture_fixed", "mixture_adaptive", "latent_adaptive"])
def test_modes_and_labels_equal_eq_4_7_written_out(data, latent):
    if data == "latent_adaptive":
        x, h, wt = latent
    else:
        x = _mixture(8)
        h0 = normal_reference_bandwidth(x)
        h = adaptive_bandwidths(x, h0) if data == "mixture_adaptive" else np.full(len(x), h0)
        wt = np.ones(len(x))
    ref_modes, ref_labels = _reference(x, h, wt)
    res = mean_shift(x, h, wt)
    assert res.n_clusters == len(ref_modes) >= 3
    np.testing.assert_allclose(res.modes, ref_modes, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(res.labels, ref_labels)


def test_modes_do_not_depend_on_the_block_size(latent):
    x, h, wt = latent
    a, b = mean_shift(x, h, wt), mean_shift(x, h, wt, block=7)
    np.testing.assert_allclose(a.modes, b.modes, rtol=0, atol=1e-11)
    np.testing.assert_array_equal(a.labels, b.labels)
    assert a.n_iter == b.n_iter


def test_far_spread_data_take_the_difference_path_with_the_same_modes():
    # Scaling data and bandwidths by s scales the modes by s; at s = 1e4 the coordinates are far
    # larger than the bandwidths, and the squared distances are formed from differences.
    x = _mixture(9)[::4]
    h = adaptive_bandwidths(x, normal_reference_bandwidth(x))
    s = 1e4
    assert ((x - x.mean(0)) ** 2).sum(1).max() * s / h.min() > 2e5  # beyond the expanded path's limit
    small, big = mean_shift(x, h), mean_shift(x * s, h * s)
    np.testing.assert_array_equal(small.labels, big.labels)
    np.testing.assert_allclose(big.modes / s, small.modes, rtol=0, atol=1e-9)


def test_kde_far_from_the_data_is_exact_not_clamped():
    # 38 bandwidths from 50 points in 10-D: every kernel term is below e^-700, where exp is
    # clamped, yet the density (its normalising constant is e^33) is a normal float. Such a row is
    # recomputed relative to its largest term.
    rng = np.random.default_rng(3)
    d, h = 10, 0.01
    x = rng.normal(0, 0.001, (50, d))
    e = np.zeros((2, d))
    e[0, 0] = 0.38
    logs = -0.5 * ((e[:, None] - x[None]) ** 2).sum(-1) / h**2
    mx = logs.max(1)
    log_coef = -np.log(len(x)) - d * np.log(np.sqrt(2 * np.pi) * h)
    ref = np.exp(mx + log_coef + np.log(np.exp(logs - mx[:, None]).sum(1)))
    assert logs[0].max() < -700 and ref[0] > 1e-305  # a normal float
    np.testing.assert_allclose(kde(e, x, h), ref, rtol=1e-9)


def test_bin_points_one_integer_key_equals_row_unique():
    rng = np.random.default_rng(4)
    x = rng.normal(0, 3, (2000, 3))
    cell = 0.7
    centres, counts, inv = bin_points(x, cell)
    keys = np.floor((x - x.min(0)) / cell).astype(np.int64)
    _, inv_ref, counts_ref = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    np.testing.assert_array_equal(inv, inv_ref.ravel())
    np.testing.assert_array_equal(counts, counts_ref)
    ref = np.zeros((len(counts_ref), 3))
    np.add.at(ref, inv_ref.ravel(), x)
    np.testing.assert_allclose(centres, ref / counts_ref[:, None], rtol=1e-12)
