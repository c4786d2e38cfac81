"""Skill learning numerics (thesis chapter 4) against independent references."""

from __future__ import annotations

import numpy as np
import pytest

from iras_drake.learning.bandwidth import normal_reference_bandwidth, sheather_jones_bandwidth
from iras_drake.learning.dtw import align_segments, dtw_distance, warp_to_reference, warping_path
from iras_drake.learning.gmm import GaussianMixture, em_gmm, fit_gmm, project_back
from iras_drake.learning.gmr import gmr
from iras_drake.learning.meanshift import adaptive_bandwidths, adaptive_mean_shift, kde, mean_shift
from iras_drake.learning.pca import fit_pca

# ---------------------------------------------------------------------------------------------
# DTW


def _brute_dtw(a: np.ndarray, b: np.ndarray) -> float:
    """Textbook O(nm) DTW on squared Euclidean frame costs; returns sqrt of the optimum."""
    n, m = len(a), len(b)
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            c = float(((a[i - 1] - b[j - 1]) ** 2).sum())
            acc[i, j] = c + min(acc[i - 1, j], acc[i, j - 1], acc[i - 1, j - 1])
    return float(np.sqrt(acc[n, m]))


@pytest.mark.parametrize("n,m,d,seed", [(5, 7, 2, 0), (12, 9, 3, 1), (20, 20, 5, 2), (1, 6, 2, 3)])
def test_dtw_matches_brute_force_distance_and_path_cost(n, m, d, seed):
    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=(n, d)), rng.normal(size=(m, d))
    ref = _brute_dtw(a, b)
    assert dtw_distance(a, b) == pytest.approx(ref, rel=1e-9)
    path = warping_path(a, b)
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (n - 1, m - 1)
    steps = np.diff(path, axis=0)
    assert np.all((steps >= 0) & (steps <= 1)) and np.all(steps.sum(1) >= 1)
    cost = np.sqrt(sum(((a[i] - b[j]) ** 2).sum() for i, j in path))
    assert cost == pytest.approx(ref, rel=1e-9)


def test_alignment_undoes_a_known_time_warp_per_subtask():
    # Reference: two subtasks with distinct shapes; the demo runs them at different speeds.
    t1, t2 = np.linspace(0, 1, 40), np.linspace(0, 1, 60)
    ref = np.concatenate([np.column_stack([np.sin(np.pi * t1), t1]),
                          np.column_stack([1 + t2**2, 1 - t2])])
    s1, s2 = np.linspace(0, 1, 25) ** 1.3, np.linspace(0, 1, 35) ** 0.8
    demo = np.concatenate([np.column_stack([np.sin(np.pi * s1), s1]),
                           np.column_stack([1 + s2**2, 1 - s2])])
    out = align_segments([ref, demo], [[40], [25]], reference=0)
    assert out.shape == (2, 100, 2)
    np.testing.assert_allclose(out[0], ref)
    # Every reference frame gets demo frames of the same subtask close to it in value.
    assert np.abs(out[1] - ref).max() < 0.12
    with pytest.raises(ValueError, match="subtasks"):
        align_segments([ref, demo], [[40], []], reference=0)


def test_warp_to_reference_averages_frames_mapped_to_one_reference_frame():
    x = np.array([[0.0], [2.0], [4.0], [10.0]])
    path = np.array([[0, 0], [1, 0], [2, 1], [3, 1]])
    np.testing.assert_allclose(warp_to_reference(x, path, 2), [[1.0], [7.0]])


# ---------------------------------------------------------------------------------------------
# PCA, bandwidths, KDE


def test_pca_keeps_95_percent_like_sklearn():
    from sklearn.decomposition import PCA as SkPCA

    rng = np.random.default_rng(4)
    x = rng.normal(size=(500, 5)) @ np.diag([10, 5, 2, 0.5, 0.1]) @ np.linalg.qr(rng.normal(size=(5, 5)))[0]
    p = fit_pca(x, 0.95)
    sk = SkPCA(n_components=0.95, svd_solver="full").fit(x)
    assert p.n_components == sk.n_components_
    np.testing.assert_allclose(np.abs(p.components @ sk.components_.T), np.eye(p.n_components), atol=1e-8)
    np.testing.assert_allclose(p.explained_variance, sk.explained_variance_, rtol=1e-9)
    z = p.transform(x)
    np.testing.assert_allclose(np.abs(z), np.abs(sk.transform(x)), atol=1e-8)


def test_normal_reference_bandwidth_is_scotts_factor_times_sigma():
    from scipy.stats import gaussian_kde

    rng = np.random.default_rng(5)
    x = rng.normal(size=(800, 3)) * [1.0, 2.0, 3.0]
    sigma = np.sqrt(np.mean(x.var(0, ddof=1)))
    silverman = gaussian_kde(x.T, bw_method="silverman").factor  # (n (d + 2) / 4)^(-1 / (d + 4))
    assert normal_reference_bandwidth(x) == pytest.approx(silverman * sigma, rel=1e-12)


def _brute_sj(x: np.ndarray) -> float:
    """Sheather-Jones solve-the-equation bandwidth with exact pair sums (no binning)."""
    from scipy.optimize import brentq

    n = len(x)
    dd = (x[:, None] - x[None, :]).ravel()

    def psum(g, order):
        u = dd / g
        phi = np.exp(-0.5 * u**2) / np.sqrt(2 * np.pi)
        k = (u**4 - 6 * u**2 + 3) * phi if order == 4 else (u**6 - 15 * u**4 + 45 * u**2 - 15) * phi
        k0 = (3 if order == 4 else -15) / np.sqrt(2 * np.pi)
        return k.sum() - n * k0

    lam = np.subtract(*np.percentile(x, [75, 25]))
    a, b = 0.920 * lam * n ** (-1 / 7), 0.912 * lam * n ** (-1 / 9)
    nn = n * (n - 1)
    ratio = abs((psum(a, 4) / (nn * a**5)) / (-psum(b, 6) / (nn * b**7)))

    def eq(h):
        g = 1.357 * ratio ** (1 / 7) * h ** (5 / 7)
        return h - (1 / (2 * np.sqrt(np.pi)) / (n * abs(psum(g, 4) / (nn * g**5)))) ** 0.2

    h_nr = 1.06 * min(x.std(ddof=1), lam / 1.349) * n ** (-0.2)
    return brentq(eq, h_nr * 1e-2, h_nr * 4)


def test_sheather_jones_binned_matches_exact_pair_sums():
    rng = np.random.default_rng(6)
    x = np.concatenate([rng.normal(0, 1, 300), rng.normal(4, 0.5, 200)])
    assert sheather_jones_bandwidth(x) == pytest.approx(_brute_sj(x), rel=0.02)


def test_kde_matches_direct_sum_fixed_and_per_point_bandwidth():
    rng = np.random.default_rng(7)
    x = rng.normal(size=(200, 2))
    e = rng.normal(size=(30, 2))
    for h in (0.4, rng.uniform(0.2, 0.8, 200)):
        hh = np.broadcast_to(h, (200,))
        d2 = ((e[:, None] - x[None]) ** 2).sum(-1)
        ref = (np.exp(-0.5 * d2 / hh**2) / (2 * np.pi * hh**2)).mean(1)  # eq 4.4 / 4.6, d = 2
        np.testing.assert_allclose(kde(e, x, h), ref, rtol=1e-10)


# ---------------------------------------------------------------------------------------------
# Mean shift


def _mixture(seed: int, centres, sds, n_each):
    rng = np.random.default_rng(seed)
    pts = [c + rng.normal(0, s, (n, len(c))) for c, s, n in zip(centres, sds, n_each, strict=True)]
    return np.concatenate(pts)


CENTRES = np.array([[0.0, 0.0], [6.0, 0.0], [0.0, 6.0], [6.0, 7.0]])


@pytest.mark.parametrize("bin_fraction", [0.0, 0.25])
def test_adaptive_mean_shift_finds_the_known_mixture_centres(bin_fraction):
    # Unequal spreads and sizes: the case adaptive bandwidths are for.
    x = _mixture(8, CENTRES, [0.5, 1.0, 0.7, 0.4], [300, 500, 250, 150])
    h0 = normal_reference_bandwidth(x)
    res = adaptive_mean_shift(x, h0, adaptive=True, bin_fraction=bin_fraction)
    assert res.n_clusters == 4
    d = np.sqrt(((res.modes[:, None] - CENTRES[None]) ** 2).sum(-1))
    assert np.all(d.min(1) < 0.25) and len(set(d.argmin(1))) == 4
    truth = np.repeat(np.arange(4), [300, 500, 250, 150])
    match = d.argmin(1)[res.labels]
    assert np.mean(match == truth) > 0.98


def test_adaptive_bandwidths_follow_eq_4_5():
    x = _mixture(9, CENTRES[:2], [0.3, 1.5], [200, 200])
    h0 = 0.8
    h = adaptive_bandwidths(x, h0)
    f = kde(x, x, h0)
    ref = h0 * np.sqrt(np.exp(np.mean(np.log(f))) / f)
    np.testing.assert_allclose(h, ref, rtol=1e-9)
    assert np.median(h[:200]) < np.median(h[200:])  # narrow where dense


def test_fixed_mean_shift_agrees_with_sklearn_modes():
    from sklearn.cluster import MeanShift

    x = _mixture(10, CENTRES, [0.5, 0.5, 0.5, 0.5], [150] * 4)
    ours = mean_shift(x, 1.0)
    sk = MeanShift(bandwidth=2.0).fit(x)  # flat kernel radius ~ 2 sigma of our Gaussian
    assert ours.n_clusters == len(sk.cluster_centers_) == 4
    d = np.sqrt(((ours.modes[:, None] - sk.cluster_centers_[None]) ** 2).sum(-1))
    assert np.all(d.min(1) < 0.2)


# ---------------------------------------------------------------------------------------------
# GMM and GMR


def _random_gmm(seed: int, k: int = 4, d: int = 4) -> GaussianMixture:
    rng = np.random.default_rng(seed)
    pri = rng.uniform(0.5, 1.5, k)
    means = rng.normal(0, 2, (k, d))
    means[:, 0] = np.linspace(0, 10, k)
    covs = np.empty((k, d, d))
    for j in range(k):
        a = rng.normal(size=(d, d))
        covs[j] = a @ a.T + 0.3 * np.eye(d)
    return GaussianMixture(pri / pri.sum(), means, covs)


def test_gmr_matches_gmr_package_means_and_covariances():
    from gmr import GMM

    g = _random_gmm(11)
    ref = GMM(n_components=4, priors=g.priors, means=g.means, covariances=g.covariances)
    t = np.linspace(-1, 11, 57)
    mean, cov = gmr(g.priors, g.means, g.covariances, t, (0,), "total")
    mean_ref = ref.predict(np.array([0]), t[:, None])
    np.testing.assert_allclose(mean, mean_ref, rtol=0, atol=1e-9)
    for i, ti in enumerate(t):
        cond = ref.condition([0], [ti])
        mvn = cond.to_mvn()
        np.testing.assert_allclose(mean[i], mvn.mean, atol=1e-9)
        np.testing.assert_allclose(cov[i], mvn.covariance, atol=1e-9)
        thesis = np.einsum("k,kij->ij", cond.priors**2, cond.covariances)
        _, cov_th = gmr(g.priors, g.means, g.covariances, [ti], (0,), "thesis")
        np.testing.assert_allclose(cov_th[0], thesis, atol=1e-9)


def test_gmr_conditions_on_two_inputs_like_gmr_package():
    from gmr import GMM

    g = _random_gmm(12, k=3, d=5)
    ref = GMM(n_components=3, priors=g.priors, means=g.means, covariances=g.covariances)
    x = np.random.default_rng(0).normal(size=(10, 2))
    mean, cov = gmr(g.priors, g.means, g.covariances, x, (1, 3))
    for i in range(10):
        mvn = ref.condition([1, 3], x[i]).to_mvn()
        np.testing.assert_allclose(mean[i], mvn.mean, atol=1e-9)
        np.testing.assert_allclose(cov[i], mvn.covariance, atol=1e-9)


def test_thesis_mixture_covariance_is_narrower_than_total():
    g = _random_gmm(13)
    t = np.linspace(0, 10, 50)
    _, c_tot = gmr(g.priors, g.means, g.covariances, t, (0,), "total")
    _, c_th = gmr(g.priors, g.means, g.covariances, t, (0,), "thesis")
    assert np.all(np.trace(c_th, axis1=1, axis2=2) <= np.trace(c_tot, axis1=1, axis2=2) + 1e-12)
    with pytest.raises(ValueError, match="mixture_covariance"):
        gmr(g.priors, g.means, g.covariances, t, (0,), "other")


def test_em_matches_sklearn_from_the_same_start():
    from sklearn.mixture import GaussianMixture as SkGMM

    rng = np.random.default_rng(14)
    x = _mixture(14, np.array([[0, 0, 0], [4, 1, 0], [1, 5, 2.0]]), [0.7, 1.0, 0.5], [300, 400, 300])
    x[:, 0] += 100.0  # far from the origin: the standardisation inside must handle it
    labels = rng.integers(0, 3, len(x))
    labels[:300], labels[300:700], labels[700:] = 0, 1, 2
    ours = fit_gmm(x, labels, reg_covar=1e-6, max_iter=30, tol=1e-12)
    sk = SkGMM(3, covariance_type="full", reg_covar=1e-6, max_iter=29, tol=1e-12,
               weights_init=[0.3, 0.4, 0.3], means_init=[x[labels == k].mean(0) for k in range(3)],
               precisions_init=[np.linalg.inv(np.cov(x[labels == k], rowvar=False) + 1e-6 * np.eye(3)
                                              + 1e-6 * np.diag(x.var(0))) for k in range(3)])
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sk.fit(x)
    np.testing.assert_allclose(ours.priors, sk.weights_, atol=1e-6)
    np.testing.assert_allclose(ours.means, sk.means_, atol=1e-6)
    np.testing.assert_allclose(ours.covariances, sk.covariances_, atol=1e-6)
    again = em_gmm(x, ours.priors, ours.means, ours.covariances, 1e-6, 1, 1e-12)
    assert again.log_likelihood == pytest.approx(sk.score(x), abs=1e-6)


def test_projection_back_eq_4_9_is_the_linear_map_of_the_latent_gmm():
    rng = np.random.default_rng(15)
    x = rng.normal(size=(400, 4)) @ rng.normal(size=(4, 4)) + [1, 2, 3, 4]
    p = fit_pca(x, 0.9, scale=np.array([1.0, 2.0, 0.5, 1.0]))
    g = _random_gmm(16, k=3, d=1 + p.n_components)
    back = project_back(g, p)
    # Sample the latent GMM, map samples to the original space: moments must match eq 4.9.
    for k in range(3):
        s = rng.multivariate_normal(g.means[k], g.covariances[k], 200_000)
        orig = np.column_stack([s[:, 0], p.inverse_transform(s[:, 1:])])
        tol = 0.05 * np.sqrt(back.covariances[k].max())
        np.testing.assert_allclose(orig.mean(0), back.means[k], atol=tol)
        np.testing.assert_allclose(np.cov(orig, rowvar=False), back.covariances[k],
                                   atol=0.03 * np.abs(back.covariances[k]).max())
    np.testing.assert_allclose(back.priors, g.priors)
