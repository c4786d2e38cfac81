"""Principal component analysis keeping a fraction of the variance (thesis eq 4.2)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class PCA:
    """Linear map to the latent space, ``z = A_p (x - mean) / scale`` (eq 4.2).

    ``components`` is ``A_p`` with the eigenvectors as rows ``(d, D)``; ``scale`` (D,) divides
    each axis before the projection (ones for the plain covariance PCA of the thesis).
    """

    mean: np.ndarray
    scale: np.ndarray
    components: np.ndarray
    explained_variance: np.ndarray
    total_variance: float

    @property
    def n_components(self) -> int:
        """Latent dimension d."""
        return int(self.components.shape[0])

    def transform(self, x: np.ndarray) -> np.ndarray:
        """Original (N, D) -> latent (N, d)."""
        return ((np.asarray(x, dtype=float) - self.mean) / self.scale) @ self.components.T

    def inverse_transform(self, z: np.ndarray) -> np.ndarray:
        """Latent (N, d) -> original (N, D)."""
        return np.asarray(z, dtype=float) @ self.components * self.scale + self.mean

    @property
    def back_projection(self) -> np.ndarray:
        """Matrix ``(D, d)`` taking latent offsets to original offsets (the A_p of eq 4.9)."""
        return self.components.T * self.scale[:, None]


def fit_pca(x: np.ndarray, variance_fraction: float = 0.95, scale: np.ndarray | None = None,
            keep_all: bool = False) -> PCA:
    """Fit the PCA of eq 4.2 to ``x`` (N, D): the fewest eigenvectors of the covariance of the
    centred (and ``scale``-divided) data whose eigenvalues hold ``variance_fraction`` of the total.

    ``keep_all=True`` keeps every axis unrotated (identity components): the "without PCA"
    variant of Table 4-2.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or len(x) < 2:
        raise ValueError(f"PCA needs an (N, D) array with N >= 2, got shape {x.shape}")
    if not 0.0 < variance_fraction <= 1.0:
        raise ValueError(f"variance_fraction = {variance_fraction!r}: must be in (0, 1]")
    scale = np.ones(x.shape[1]) if scale is None else np.asarray(scale, dtype=float)
    mean = x.mean(axis=0)
    xc = (x - mean) / scale
    if keep_all:
        var = xc.var(axis=0, ddof=1)
        return PCA(mean, scale, np.eye(x.shape[1]), var, float(var.sum()))
    cov = np.cov(xc, rowvar=False)
    evals, evecs = np.linalg.eigh(cov)
    order = np.argsort(evals)[::-1]
    evals = np.clip(evals[order], 0.0, None)
    evecs = evecs[:, order]
    total = float(evals.sum())
    if total <= 0:
        raise ValueError("PCA: the data have zero variance")
    cum = np.cumsum(evals) / total
    d = int(np.searchsorted(cum, variance_fraction - 1e-12) + 1)
    d = min(d, x.shape[1])
    comps = evecs[:, :d].T.copy()
    # Deterministic sign: the largest-magnitude entry of each eigenvector is positive.
    signs = np.sign(comps[np.arange(d), np.argmax(np.abs(comps), axis=1)])
    comps *= signs[:, None]
    return PCA(mean, scale, comps, evals[:d], total)
