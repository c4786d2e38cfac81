"""HMM maths for recognition (thesis 5.1): parameters, training with guards, vectorised scoring.

Training uses hmmlearn (GaussianHMM for one Gaussian per state, GMMHMM for a mixture); scoring
and the online estimator use this module's own scaled forward recursion over a *bank* of HMMs
that share states ``N``, mixtures ``M`` and dimension ``d`` (all HMMs of a layer at once), which
equals hmmlearn's ``score`` to rounding (tested to 1e-9).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

_LOG2PI = float(np.log(2.0 * np.pi))


@dataclass
class HmmParams:
    """One continuous HMM with Gaussian-mixture emissions, full covariances.

    ``startprob (N,)``, ``transmat (N, N)``, ``weights (N, M)``, ``means (N, M, d)``,
    ``covars (N, M, d, d)``.
    """

    startprob: np.ndarray
    transmat: np.ndarray
    weights: np.ndarray
    means: np.ndarray
    covars: np.ndarray

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(N states, M components, d dims)``."""
        return self.means.shape  # type: ignore[return-value]

    @classmethod
    def from_hmmlearn(cls, model) -> HmmParams:
        """Copy the parameters of a fitted hmmlearn GaussianHMM or GMMHMM (any covariance type)."""
        n = model.n_components
        if hasattr(model, "n_mix"):
            m, d = model.n_mix, model.means_.shape[-1]
            cv = np.asarray(model.covars_, dtype=float)
            ct = model.covariance_type
            if ct == "full":
                full = cv
            elif ct == "diag":
                full = np.einsum("nmi,ij->nmij", cv, np.eye(d))
            elif ct == "spherical":
                full = cv[..., None, None] * np.eye(d)
            else:  # tied: (N, d, d) shared by the mixture of a state
                full = np.repeat(cv[:, None], m, axis=1)
            return cls(model.startprob_.copy(), model.transmat_.copy(), model.weights_.copy(),
                       model.means_.copy(), full.copy())
        d = model.means_.shape[-1]
        full = np.asarray(model.covars_, dtype=float).reshape(n, 1, d, d)
        return cls(model.startprob_.copy(), model.transmat_.copy(), np.ones((n, 1)),
                   model.means_[:, None, :].copy(), full.copy())

    def to_hmmlearn(self):
        """An hmmlearn model with these parameters (full covariances), for reference scoring."""
        from hmmlearn.hmm import GMMHMM, GaussianHMM

        n, m, d = self.shape
        if m == 1:
            h = GaussianHMM(n_components=n, covariance_type="full", init_params="", params="")
            h.n_features = d
            h.startprob_, h.transmat_ = self.startprob, self.transmat
            h.means_, h.covars_ = self.means[:, 0], self.covars[:, 0]
        else:
            h = GMMHMM(n_components=n, n_mix=m, covariance_type="full", init_params="", params="")
            h.n_features = d
            h.startprob_, h.transmat_, h.weights_ = self.startprob, self.transmat, self.weights
            h.means_, h.covars_ = self.means, self.covars
        return h

    def arrays(self, prefix: str) -> dict[str, np.ndarray]:
        """The parameters as named arrays (for saving)."""
        return {f"{prefix}{k}": getattr(self, k) for k in
                ("startprob", "transmat", "weights", "means", "covars")}

    @classmethod
    def from_arrays(cls, arrays, prefix: str) -> HmmParams:
        """Inverse of :meth:`arrays`."""
        return cls(*(np.asarray(arrays[f"{prefix}{k}"], dtype=float) for k in
                     ("startprob", "transmat", "weights", "means", "covars")))


@dataclass
class FitReport:
    """What training one HMM did: iterations, convergence and covariance repairs."""

    name: str
    n_frames: int
    n_sequences: int
    n_iter: int
    converged: bool
    log_likelihood: float
    reason: str = ""
    floored_covariances: int = 0
    warnings: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        """JSON-able form."""
        return dict(self.__dict__)


def _check_sequences(seqs: list[np.ndarray], name: str, n_states: int) -> tuple[np.ndarray, list[int]]:
    if not seqs:
        raise ValueError(f"{name}: no training sequences")
    d = seqs[0].shape[1]
    for i, s in enumerate(seqs):
        if s.ndim != 2 or s.shape[1] != d:
            raise ValueError(f"{name}: sequence {i} has shape {s.shape}; expected (T, {d})")
        if not np.all(np.isfinite(s)):
            raise ValueError(f"{name}: sequence {i} contains NaN or inf")
    lengths = [len(s) for s in seqs]
    total = sum(lengths)
    if total < 2 * n_states:
        raise ValueError(f"{name}: {total} training frames cannot fit {n_states} states")
    return np.concatenate(seqs, axis=0), lengths


def repair_covariances(cov: np.ndarray, floor: float) -> tuple[np.ndarray, int]:
    """Symmetrise and lift every eigenvalue of ``cov [..., d, d]`` to ``floor``; count repairs."""
    cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    w, v = np.linalg.eigh(cov)
    bad = (w < floor) | ~np.isfinite(w)
    n_bad = int(np.any(bad, axis=-1).sum())
    if n_bad:
        w = np.where(np.isfinite(w), np.maximum(w, floor), floor)
        cov = np.einsum("...ij,...j,...kj->...ik", v, w, v)
    return cov, n_bad


def fit_hmm(seqs: list[np.ndarray], n_states: int, n_mix: int = 1, covariance_type: str = "full",
            n_iter: int = 20, tol_per_frame: float = 1e-3, min_covar: float = 1e-3,
            seed: int = 0, name: str = "hmm") -> tuple[HmmParams, FitReport]:
    """Train one full-transition HMM on sequences ``(T_i, d)`` with hmmlearn, with guards.

    GaussianHMM when ``n_mix == 1``, else GMMHMM. ``tol`` is scaled by the number of frames
    (hmmlearn's tol is absolute on the summed log-likelihood); GMMHMM gets a covariance prior so
    full covariances stay positive definite. Afterwards every covariance with an eigenvalue below
    ``min_covar`` (or not finite) is repaired, and non-convergence (iteration cap hit, likelihood
    decreasing, non-finite) is reported in the :class:`FitReport`, not raised.
    """
    from hmmlearn.hmm import GMMHMM, GaussianHMM

    if n_states < 1 or n_mix < 1:
        raise ValueError(f"{name}: n_states = {n_states}, n_mix = {n_mix}: both must be >= 1")
    x, lengths = _check_sequences(seqs, name, n_states)
    d = x.shape[1]
    tol = tol_per_frame * len(x)
    common = dict(n_components=n_states, covariance_type=covariance_type, n_iter=n_iter, tol=tol,
                  min_covar=min_covar, random_state=np.random.RandomState(seed))
    if n_mix == 1:
        model = GaussianHMM(**common)
    else:
        prior = None
        if covariance_type == "full":
            prior = np.broadcast_to(min_covar * np.eye(d), (n_states, n_mix, d, d)).copy()
        elif covariance_type == "diag":
            prior = np.full((n_states, n_mix, d), min_covar)
        model = GMMHMM(n_mix=n_mix, covars_prior=prior, **common)
    warn_msgs: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            model.fit(x, lengths)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise ValueError(f"{name}: hmmlearn failed to fit ({exc}); fewer states/components "
                             "or more data are needed") from None
    warn_msgs = sorted({str(w.message)[:200] for w in caught})
    mon = model.monitor_
    hist = list(mon.history)
    ll = float(hist[-1]) if hist else float("nan")
    reason = ""
    if not np.isfinite(ll):
        reason = "non-finite log-likelihood"
    elif mon.iter >= n_iter:
        reason = f"iteration cap {n_iter} reached"
    elif len(hist) >= 2 and hist[-1] < hist[-2] - 1e-9 * abs(hist[-2]):
        reason = "log-likelihood decreased"
    params = HmmParams.from_hmmlearn(model)
    # Degenerate rows of the transition matrix / start vector (a state never visited).
    for arr in (params.transmat,):
        rows = arr.sum(axis=-1)
        bad = ~np.isfinite(rows) | (rows <= 0)
        arr[bad] = 1.0 / n_states
    params.transmat = np.maximum(params.transmat, 1e-300)
    params.transmat /= params.transmat.sum(axis=1, keepdims=True)
    if not np.all(np.isfinite(params.startprob)) or params.startprob.sum() <= 0:
        params.startprob = np.full(n_states, 1.0 / n_states)
    params.weights = np.where(np.isfinite(params.weights), params.weights, 1.0 / n_mix)
    params.weights /= params.weights.sum(axis=1, keepdims=True)
    # Dead states: hmmlearn can leave NaN/inf means or covariances when a state loses all frames.
    bad_mean = ~np.all(np.isfinite(params.means), axis=-1)
    bad_cov = ~np.all(np.isfinite(params.covars), axis=(-1, -2))
    n_dead = int(np.sum(bad_mean | bad_cov))
    if n_dead:
        params.means[bad_mean] = 0.0
        params.covars[bad_mean | bad_cov] = np.eye(d)
        reason = reason or f"{n_dead} component(s) with non-finite parameters reset"
    params.covars, n_bad = repair_covariances(params.covars, min_covar)
    n_bad += n_dead
    report = FitReport(name=name, n_frames=int(len(x)), n_sequences=len(lengths),
                       n_iter=int(mon.iter), converged=not reason, log_likelihood=ll, reason=reason,
                       floored_covariances=n_bad, warnings=warn_msgs)
    return params, report


class HmmBank:
    """Several HMMs of equal ``(N, M, d)`` prepared for vectorised scoring (log matrices precomputed)."""

    def __init__(self, hmms: list[HmmParams]):
        if not hmms:
            raise ValueError("an HMM bank needs at least one HMM")
        shapes = {h.shape for h in hmms}
        if len(shapes) != 1:
            raise ValueError(f"HMMs of one bank must share (states, mixtures, dims); got {sorted(shapes)}")
        self.hmms = list(hmms)
        self.n_hmm = len(hmms)
        self.n_states, self.n_mix, self.dim = hmms[0].shape
        h, n, m, d = self.n_hmm, self.n_states, self.n_mix, self.dim
        self.pi = np.stack([x.startprob for x in hmms])  # (H, N)
        self.A = np.stack([x.transmat for x in hmms])  # (H, N, N)
        means = np.stack([x.means for x in hmms])  # (H, N, M, d)
        covs = np.stack([x.covars for x in hmms])  # (H, N, M, d, d)
        chol = np.linalg.cholesky(covs)
        inv = np.linalg.inv(chol)  # L^-1, so ||L^-1 (x - mu)||^2 is the Mahalanobis term
        logdet = 2.0 * np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(-1)
        with np.errstate(divide="ignore"):
            logw = np.log(np.stack([x.weights for x in hmms]))
        self.logconst = (logw - 0.5 * (d * _LOG2PI + logdet)).reshape(h * n * m)  # (C,)
        self.means = means.reshape(h * n * m, d)
        self.linv = inv.reshape(h * n * m, d, d)
        # Precomputed products for the one-frame path: y = L^-1 x - L^-1 mu.
        self.linv_flat = self.linv.reshape(h * n * m * d, d)
        self.linv_mu = np.einsum("cij,cj->ci", self.linv, self.means).reshape(h * n * m * d)

    def log_emission(self, x: np.ndarray, chunk: int = 4096) -> np.ndarray:
        """Log emission densities ``(T, H, N)`` of frames ``x (T, d)`` (or ``(T, H, d)``: one per HMM)."""
        x = np.asarray(x, dtype=float)
        h, n, m, d = self.n_hmm, self.n_states, self.n_mix, self.dim
        if x.shape[-1] != d:
            raise ValueError(f"observation dimension {x.shape[-1]} does not match the model's {d}")
        out = np.empty((len(x), h, n))
        for s in range(0, len(x), chunk):
            xs = x[s:s + chunk]
            t = len(xs)
            if xs.ndim == 2:
                y = xs @ self.linv_flat.T - self.linv_mu  # (t, C*d)
                y = y.reshape(t, h * n * m, d)
            else:
                if xs.shape[1] != h:
                    raise ValueError(f"per-HMM observations have {xs.shape[1]} rows; bank has {h}")
                y = np.einsum("cij,tcj->tci", self.linv, np.repeat(xs, n * m, axis=1)) - \
                    self.linv_mu.reshape(h * n * m, d)
            comp = self.logconst - 0.5 * np.einsum("tci,tci->tc", y, y)
            comp = comp.reshape(t, h, n, m)
            if m == 1:
                out[s:s + t] = comp[..., 0]
            else:
                mx = comp.max(-1)
                mx = np.where(np.isfinite(mx), mx, 0.0)
                out[s:s + t] = mx + np.log(np.exp(comp - mx[..., None]).sum(-1))
        return out

    def forward(self, log_b: np.ndarray) -> np.ndarray:
        """Scaled forward recursion over a whole sequence: total log-likelihood per HMM ``(H,)``.

        Implements the forward variable alpha_t(j) = [sum_i alpha_{t-1}(i) a_ij] b_j(o_t) with
        per-step scaling (the quantity P(O | lambda) of eq 5.3, in logs).
        """
        return window_loglik(log_b, self.pi, self.A, len(log_b), np.array([len(log_b) - 1]))[0]

    def score(self, x: np.ndarray) -> np.ndarray:
        """Log-likelihood ``log P(O | lambda_h)`` of the sequence ``x (T, d)`` under every HMM ``(H,)``."""
        return self.forward(self.log_emission(x))


def window_loglik(log_b: np.ndarray, pi: np.ndarray, A: np.ndarray, width: int,
                  ends: np.ndarray) -> np.ndarray:
    """Log-likelihood of the windows ``[e - width + 1, e]`` for every end ``e``: ``(len(ends), H)``.

    ``log_b (T, H, N)`` are log emissions, ``pi (H, N)``, ``A (H, N, N)``. Scaled forward
    recursion, vectorised over windows and HMMs; the same arithmetic as
    :class:`iras_drake.recognition.online.OnlineBank`.
    """
    ends = np.asarray(ends, dtype=int)
    if width < 1:
        raise ValueError(f"window width = {width}: must be >= 1 frame")
    if ends.size and (ends.min() < width - 1 or ends.max() >= len(log_b)):
        raise ValueError(f"window ends {ends.min()}..{ends.max()} do not fit width {width} in "
                         f"{len(log_b)} frames")
    starts = ends - width + 1
    total = np.zeros((len(ends), log_b.shape[1]))
    alpha = None
    with np.errstate(divide="ignore"):
        for s in range(width):
            lb = log_b[starts + s]  # (n, H, N)
            if alpha is None:
                v = np.log(pi)[None] + lb
            else:
                v = np.log(np.matmul(alpha[:, :, None, :], A[None])[:, :, 0, :]) + lb
            shift = v.max(-1)  # (n, H)
            alpha = np.exp(v - shift[..., None])
            c = alpha.sum(-1)
            alpha /= c[..., None]
            total += np.log(c) + shift
    return total
