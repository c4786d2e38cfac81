"""Gaussian mixture regression, vectorised over components and query points (thesis 4.1.3.2).

Conditional covariance with the minus sign (the thesis text prints a plus in eq 2.11 / 4.11;
docs/architecture.md, Errata). The covariance of the
mixture is by default the law of total covariance,
``sum_k beta_k (Sigma_k + mu_k mu_k^T) - mu mu^T``; ``mixture_covariance="thesis"`` gives the
thesis' ``sum_k beta_k^2 Sigma_k`` (eq 4.13, after Calinon 2007), which is much narrower.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

MIXTURE_COVARIANCES = ("total", "thesis")


def gmr(
    priors: np.ndarray,
    means: np.ndarray,
    covariances: np.ndarray,
    x_in: np.ndarray,
    in_idx: Sequence[int] = (0,),
    mixture_covariance: str = "total",
    return_covariance: bool = True,
) -> tuple[np.ndarray, np.ndarray | None]:
    """GMR of eq 4.10-4.13: the outputs given the inputs ``x_in`` for a GMM in the joint space.

    ``priors`` (K,), ``means`` (K, D), ``covariances`` (K, D, D); ``in_idx`` the input dimensions
    (time: ``(0,)``), the rest are outputs in order. ``x_in``: (T,) or (T, I). Per component
    (eq 4.11, minus sign): ``m_k = mu_o + S_oi S_ii^-1 (x - mu_i)``,
    ``C_k = S_oo - S_oi S_ii^-1 S_io``; weights (eq 4.12)
    ``beta_k = pi_k N(x; mu_i, S_ii) / sum_j pi_j N(x; mu_ij, S_ii,j)``; mixture (eq 4.13)
    ``m = sum_k beta_k m_k`` and the covariance per ``mixture_covariance``.
    Returns ``(mean (T, O), covariance (T, O, O) or None)``.
    """
    if mixture_covariance not in MIXTURE_COVARIANCES:
        raise ValueError(f"mixture_covariance = {mixture_covariance!r}: must be one of {MIXTURE_COVARIANCES}")
    priors = np.asarray(priors, dtype=float)
    means = np.asarray(means, dtype=float)
    cov = np.asarray(covariances, dtype=float)
    k, d = means.shape
    ii = np.asarray(in_idx, dtype=int)
    oo = np.setdiff1d(np.arange(d), ii)
    x = np.asarray(x_in, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.shape[1] != len(ii):
        raise ValueError(f"x_in has {x.shape[1]} columns, in_idx names {len(ii)} inputs")
    mu_i, mu_o = means[:, ii], means[:, oo]
    s_ii = cov[:, ii][:, :, ii]
    s_oi = cov[:, oo][:, :, ii]
    s_oo = cov[:, oo][:, :, oo]
    s_ii_inv = np.linalg.inv(s_ii)
    diff = x[None, :, :] - mu_i[:, None, :]  # (K, T, I)
    sol = np.einsum("kij,ktj->kti", s_ii_inv, diff)
    maha = np.einsum("kti,kti->kt", diff, sol)
    _, logdet = np.linalg.slogdet(s_ii)
    with np.errstate(divide="ignore"):
        logp = np.log(priors)[:, None] - 0.5 * (maha + logdet[:, None] + len(ii) * np.log(2 * np.pi))
    logp -= logp.max(axis=0, keepdims=True)
    beta = np.exp(logp)
    beta /= beta.sum(axis=0, keepdims=True)  # (K, T)
    gain = np.einsum("koi,kij->koj", s_oi, s_ii_inv)  # S_oi S_ii^-1, (K, O, I)
    cmean = mu_o[:, None, :] + np.einsum("koi,kti->kto", gain, diff)  # (K, T, O)
    mean = np.einsum("kt,kto->to", beta, cmean)
    if not return_covariance:
        return mean, None
    ccov = s_oo - np.einsum("koi,kpi->kop", gain, s_oi)  # minus sign: errata of eq 4.11
    if mixture_covariance == "thesis":
        out = np.einsum("kt,kop->top", beta**2, ccov)
    else:
        dev = cmean - mean[None]
        out = np.einsum("kt,kop->top", beta, ccov) + np.einsum("kt,kto,ktp->top", beta, dev, dev)
    return mean, out
