"""Gaussian mixture model on [time, latent] by EM, and its projection back (thesis 4.1.3.1)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iras_drake.learning.pca import PCA


@dataclass
class GaussianMixture:
    """A GMM ``{pi_k, mu_k, Sigma_k}`` (eq 4.8): priors (K,), means (K, D), covariances (K, D, D)."""

    priors: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    n_iter: int = 0
    converged: bool = True
    log_likelihood: float = float("nan")

    @property
    def n_components(self) -> int:
        """K."""
        return int(len(self.priors))


def _quad_features(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows ``[x_i x_j (i <= j), x_i, 1]`` (N, F) and the index pairs of the quadratic terms."""
    n, d = x.shape
    iu, ju = np.triu_indices(d)
    return np.column_stack([x[:, iu] * x[:, ju], x, np.ones(n)]), iu, ju


def em_gmm(data: np.ndarray, priors: np.ndarray, means: np.ndarray, covariances: np.ndarray,
           reg_covar: float = 1e-6, max_iter: int = 100, tol: float = 1e-4) -> GaussianMixture:
    """Expectation-maximisation for the full-covariance GMM of eq 4.8 from the given start.

    Stops when the mean log-likelihood per row changes by less than ``tol`` (nats) or after
    ``max_iter`` iterations; ``reg_covar`` (data units squared) is added to every covariance
    diagonal. The data are standardised inside; each Mahalanobis distance is a linear form in
    the quadratic features of a row, so one E-step and one M-step are one matrix product each.
    """
    x0 = np.asarray(data, dtype=float)
    n, d = x0.shape
    loc, sc = x0.mean(0), x0.std(0)
    sc[sc == 0] = 1.0
    x = (x0 - loc) / sc
    phi, iu, ju = _quad_features(x)
    phit = np.ascontiguousarray(phi.T)
    off = iu != ju
    w = np.asarray(priors, dtype=float).copy()
    mu = (np.asarray(means, dtype=float) - loc) / sc
    cov = np.asarray(covariances, dtype=float) / np.outer(sc, sc)
    reg = reg_covar / sc**2
    prev = -np.inf
    converged = False
    it = 0
    ll = -np.inf
    k = len(w)
    for it in range(1, max_iter + 1):  # noqa: B007 (it is read after the loop)
        prec = np.linalg.inv(cov)
        _, logdet = np.linalg.slogdet(cov)
        pm = np.einsum("kij,kj->ki", prec, mu)
        coef = np.empty((k, phi.shape[1]))
        coef[:, :len(iu)] = prec[:, iu, ju] * np.where(off, 2.0, 1.0)
        coef[:, len(iu):len(iu) + d] = -2.0 * pm
        coef[:, -1] = (pm * mu).sum(1)
        maha = coef @ phit  # (K, N)
        with np.errstate(divide="ignore"):
            logp = (np.log(w) - 0.5 * (logdet + d * np.log(2.0 * np.pi)))[:, None] - 0.5 * maha
        top = logp.max(0)
        logp -= top
        r = np.exp(logp)
        tot = r.sum(0)
        ll = float(np.log(tot).mean() + top.mean() - np.log(sc).sum())
        r /= tot  # (K, N) responsibilities
        stats = r @ phi  # (K, F): sums of x_i x_j, x_i, 1
        nk = stats[:, -1] + 10 * np.finfo(float).eps
        w = nk / n
        mu = stats[:, len(iu):len(iu) + d] / nk[:, None]
        exx = np.zeros((k, d, d))
        exx[:, iu, ju] = stats[:, :len(iu)] / nk[:, None]
        exx[:, ju, iu] = exx[:, iu, ju]
        cov = exx - mu[:, :, None] * mu[:, None, :]
        cov[:, np.arange(d), np.arange(d)] += reg
        if abs(ll - prev) < tol:
            converged = True
            break
        prev = ll
    return GaussianMixture(w, mu * sc + loc, cov * np.outer(sc, sc), it, converged, ll)


def fit_gmm(
    data: np.ndarray,
    labels: np.ndarray,
    reg_covar: float = 1e-6,
    max_iter: int = 100,
    tol: float = 1e-4,
    seed: int = 0,
) -> GaussianMixture:
    """EM fit (:func:`em_gmm`) of the GMM of eq 4.8 to ``data`` (N, D), started from the clusters
    in ``labels``: component k starts with the share, mean and covariance of cluster k.

    ``seed`` is unused (the start is deterministic) and kept for a uniform signature.
    """
    data = np.asarray(data, dtype=float)
    labels = np.asarray(labels, dtype=int)
    ks = np.unique(labels)
    k = len(ks)
    n, d = data.shape
    w0 = np.empty(k)
    m0 = np.empty((k, d))
    c0 = np.empty((k, d, d))
    floor = reg_covar * np.eye(d) + 1e-6 * np.diag(data.var(0))
    for j, lab in enumerate(ks):
        xs = data[labels == lab]
        w0[j] = len(xs) / n
        m0[j] = xs.mean(0)
        c = np.cov(xs, rowvar=False) if len(xs) > 1 else np.zeros((d, d))
        c0[j] = np.atleast_2d(c) + floor
    return em_gmm(data, w0, m0, c0, reg_covar, max_iter, tol)


def project_back(gmm: GaussianMixture, pca: PCA) -> GaussianMixture:
    """Eq 4.9: a GMM on [time, latent] -> the GMM on [time, original axes].

    ``mu_k = B mu''_k + (0, mean)``, ``Sigma_k = B Sigma''_k B^T``, ``pi_k = pi''_k`` with
    ``B = [[1, 0], [0, A]]`` and ``A`` the PCA's back projection (D, d) (the thesis writes
    ``A_p`` for both directions and omits the centring offset, which the mean needs).
    """
    a = pca.back_projection
    big_d = a.shape[0]
    b = np.zeros((1 + big_d, 1 + a.shape[1]))
    b[0, 0] = 1.0
    b[1:, 1:] = a
    offset = np.concatenate([[0.0], pca.mean])
    means = gmm.means @ b.T + offset
    covs = np.einsum("ij,kjl,ml->kim", b, gmm.covariances, b)
    return GaussianMixture(gmm.priors.copy(), means, covs, gmm.n_iter, gmm.converged, gmm.log_likelihood)
