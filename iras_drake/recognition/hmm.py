"""HMM maths for recognition (thesis 5.1): parameters, training with guards, vectorised scoring.

Training uses hmmlearn (GaussianHMM for one Gaussian per state, GMMHMM for a mixture) through
:func:`fit_hmm`, the one hmmlearn wrapper of the project (guards in :class:`GuardPolicy`, counts
in :class:`FitTally`, saved form :func:`save_hmms` / :func:`load_hmms`); scoring
and the online estimator use this module's own scaled forward recursion over a *bank* of HMMs
that share states ``N``, mixtures ``M`` and dimension ``d`` (all HMMs of a layer at once), which
equals hmmlearn's ``score`` to rounding (tested to 1e-9).
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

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

    def score(self, x: np.ndarray) -> float:
        """Log-likelihood ``log P(O | lambda)`` of one sequence ``x (T, d)``, nats (forward algorithm)."""
        return float(HmmBank([self]).score(x)[0])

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
    """What training one HMM did: iterations, convergence, retries and covariance repairs."""

    name: str
    n_frames: int
    n_sequences: int
    n_iter: int
    converged: bool
    log_likelihood: float
    reason: str = ""
    floored_covariances: int = 0
    warnings: list[str] = field(default_factory=list)
    attempts: int = 1
    covariance_type: str = "full"
    dead_components: int = 0

    def to_dict(self) -> dict:
        """JSON-able form."""
        return dict(self.__dict__)

    @classmethod
    def from_dict(cls, d: dict) -> FitReport:
        """Inverse of :meth:`to_dict` (keys unknown to this version are ignored)."""
        names = {f for f in cls.__dataclass_fields__}
        return cls(**{k: v for k, v in d.items() if k in names})


@dataclass(frozen=True)
class GuardPolicy:
    """The one guard policy of every hmmlearn fit in iras-drake.

    * ``min_covar``: eigenvalue floor of every covariance (feature units squared) -- hmmlearn's
      ``min_covar`` during EM, a MAP covariance prior ``covars_prior = min_covar x (frames per
      component) x I`` (so a component with few frames stays about ``min_covar`` above singular;
      GMMHMM has no floor at all without it), and a final eigenvalue repair.
    * ``tol_per_frame``: EM stops when the total log-likelihood gains less than this x frames
      (hmmlearn's ``tol`` is absolute on the summed log-likelihood), nats per frame.
    * ``n_iter``: EM iteration cap.
    * ``retries``: further attempts when hmmlearn raises (e.g. "'covars' must be symmetric,
      positive-definite") or ends with non-finite parameters; each retry changes the seed and
      multiplies the floor by ``retry_floor_factor``; the last resort is diagonal covariances.
    * ``dirichlet``: pseudo-count added to start and transition counts (keeps rows of a state that
      lost all frames stochastic).
    """

    min_covar: float = 1e-3
    tol_per_frame: float = 1e-3
    n_iter: int = 20
    retries: int = 2
    retry_floor_factor: float = 10.0
    diag_fallback: bool = True
    dirichlet: float = 1.0

    def __post_init__(self) -> None:
        if not (self.min_covar > 0 and self.tol_per_frame > 0):
            raise ValueError(f"GuardPolicy: min_covar = {self.min_covar!r} and tol_per_frame = "
                             f"{self.tol_per_frame!r} must be > 0")
        if self.n_iter < 1 or self.retries < 0:
            raise ValueError(f"GuardPolicy: n_iter = {self.n_iter!r} must be >= 1 and retries = "
                             f"{self.retries!r} >= 0")


class FitTally:
    """Counts what many fits did, so a study prints one summary line instead of hundreds.

    ``add(report)`` after each fit (:func:`fit_hmm` does it when given ``tally=``); ``summary()``
    is one line; ``to_dict()`` the counts (JSON-able).
    """

    def __init__(self) -> None:
        self.fits = 0
        self.not_converged = 0
        self.retried = 0
        self.diag_fallbacks = 0
        self.floored = 0
        self.dead = 0
        self.messages: dict[str, int] = {}

    def add(self, report: FitReport) -> None:
        """Count one fit."""
        self.fits += 1
        self.not_converged += int(not report.converged)
        self.retried += int(report.attempts > 1)
        self.diag_fallbacks += int(report.covariance_type == "diag-fallback")
        self.floored += report.floored_covariances
        self.dead += report.dead_components
        for m in report.warnings:
            key = _warning_key(m)
            self.messages[key] = self.messages.get(key, 0) + 1

    def merge(self, other: FitTally | dict) -> None:
        """Add the counts of another tally (or its :meth:`to_dict`)."""
        d = other.to_dict() if isinstance(other, FitTally) else other
        for k in ("fits", "not_converged", "retried", "diag_fallbacks", "floored", "dead"):
            setattr(self, k, getattr(self, k) + int(d.get(k, 0)))
        for m, c in d.get("messages", {}).items():
            self.messages[m] = self.messages.get(m, 0) + int(c)

    def to_dict(self) -> dict:
        """The counts as a JSON-able dict."""
        return {"fits": self.fits, "not_converged": self.not_converged, "retried": self.retried,
                "diag_fallbacks": self.diag_fallbacks, "floored": self.floored, "dead": self.dead,
                "messages": dict(sorted(self.messages.items()))}

    def summary(self) -> str:
        """One line: fits, non-converged, retried, repairs and the distinct warnings with counts."""
        text = (f"{self.fits} HMM fits: {self.not_converged} not converged, {self.retried} retried "
                f"({self.diag_fallbacks} on diagonal covariances), {self.floored} covariance(s) floored, "
                f"{self.dead} dead component(s) reset")
        if self.messages:
            text += "; warnings: " + "; ".join(f"{m} (x{c})" for m, c in sorted(self.messages.items()))
        return text


def _warning_key(message: str) -> str:
    """A warning message without its numbers, so repeats of one kind count together."""
    import re

    return re.sub(r"[-+]?\d[\d.eE+-]*", "#", message)[:120]


class _CountingHandler:
    """Collects hmmlearn's log records (e.g. "Model is not converging") instead of printing them."""

    def __init__(self) -> None:
        import logging

        self.messages: list[str] = []
        self._logging = logging
        outer = self

        class _H(logging.Handler):
            def emit(self, record):  # noqa: D401 -- logging API
                outer.messages.append(record.getMessage())

        self.handler = _H()

    def __enter__(self) -> _CountingHandler:
        self.logger = self._logging.getLogger("hmmlearn")
        self._prop = self.logger.propagate
        self.logger.addHandler(self.handler)
        self.logger.propagate = False
        return self

    def __exit__(self, *exc) -> None:
        self.logger.removeHandler(self.handler)
        self.logger.propagate = self._prop


def _check_sequences(seqs: list[np.ndarray], name: str, n_states: int) -> tuple[np.ndarray, list[int]]:
    from iras_drake.errors import ModelError

    if not seqs:
        raise ModelError("no training sequences", field=name)
    d = seqs[0].shape[1]
    for i, s in enumerate(seqs):
        if s.ndim != 2 or s.shape[1] != d:
            raise ModelError(f"sequence {i} has shape {s.shape}; expected (T, {d})", field=name)
        if not np.all(np.isfinite(s)):
            raise ModelError(f"sequence {i} contains NaN or inf", field=name)
    lengths = [len(s) for s in seqs]
    total = sum(lengths)
    if total < 2 * n_states:
        raise ModelError(f"{total} training frames cannot fit {n_states} states", field=name)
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


def _make_model(n_states: int, n_mix: int, covariance_type: str, n_frames: int, d: int,
                policy: GuardPolicy, floor: float, seed: int):
    """An hmmlearn model configured by the guard policy (MAP covariance prior = the floor)."""
    from hmmlearn.hmm import GMMHMM, GaussianHMM

    per = max(n_frames / (n_states * n_mix), 1.0)  # expected frames per component
    common = dict(n_components=n_states, covariance_type=covariance_type, n_iter=policy.n_iter,
                  tol=policy.tol_per_frame * n_frames, min_covar=floor,
                  random_state=np.random.RandomState(seed),
                  startprob_prior=1.0 + policy.dirichlet, transmat_prior=1.0 + policy.dirichlet)
    if n_mix == 1:
        if covariance_type == "full":
            prior = np.broadcast_to(floor * per * np.eye(d), (n_states, d, d)).copy()
            return GaussianHMM(covars_prior=prior, covars_weight=d + 1.0, **common)
        return GaussianHMM(covars_prior=floor * per, covars_weight=2.0, **common)
    if covariance_type == "full":
        prior = np.broadcast_to(floor * per * np.eye(d), (n_states, n_mix, d, d)).copy()
    else:
        prior = np.full((n_states, n_mix, d), floor * per)
    return GMMHMM(n_mix=n_mix, covars_prior=prior, **common)


def fit_hmm(seqs: list[np.ndarray], n_states: int, n_mix: int = 1, covariance_type: str = "full",
            n_iter: int | None = None, tol_per_frame: float | None = None,
            min_covar: float | None = None, seed: int = 0, name: str = "hmm",
            policy: GuardPolicy | None = None, tally: FitTally | None = None
            ) -> tuple[HmmParams, FitReport]:
    """Train one full-transition HMM on sequences ``(T_i, d)`` with hmmlearn, under :class:`GuardPolicy`.

    This is the one hmmlearn wrapper of iras-drake (recognition and expert scoring use it).
    GaussianHMM when ``n_mix == 1``, else GMMHMM; ``covariance_type`` ``"full"`` or ``"diag"``.
    ``n_iter``, ``tol_per_frame`` and ``min_covar`` override the policy's fields. The fit runs
    with BLAS pinned to one thread (:func:`iras_drake.threads.pinned`), so the same seed gives
    the same parameters on any machine; hmmlearn's warnings and log lines are collected into the
    :class:`FitReport` (and counted in ``tally``), never printed. A fit that raises or ends with
    non-finite parameters is retried (new seed, larger floor, finally diagonal covariances);
    dead components (a state that lost all frames) are reset; every covariance is repaired to
    the floor; non-convergence (iteration cap, likelihood falling, non-finite) is reported in
    ``FitReport.converged/reason``, not raised. Raises :class:`iras_drake.errors.ModelError` for
    unusable input (no sequences, NaN, too few frames) or when every attempt failed.

    Returns ``(params, report)``; score with :class:`HmmBank` (``HmmBank([params]).score(x)``) or
    :meth:`HmmParams.to_hmmlearn`; save with :func:`save_hmms`.
    """
    from iras_drake.errors import ModelError
    from iras_drake.threads import pinned

    pol = policy or GuardPolicy()
    kw = {k: v for k, v in (("n_iter", n_iter), ("tol_per_frame", tol_per_frame),
                            ("min_covar", min_covar)) if v is not None}
    if kw:
        pol = dataclasses.replace(pol, **kw)
    if n_states < 1 or n_mix < 1:
        raise ModelError(f"n_states = {n_states}, n_mix = {n_mix}: both must be >= 1", field=name)
    if covariance_type not in ("full", "diag"):
        raise ModelError("must be 'full' or 'diag'", field=f"{name}: covariance_type", value=covariance_type)
    x, lengths = _check_sequences(seqs, name, n_states)
    d = x.shape[1]
    plans = [(covariance_type, pol.min_covar * pol.retry_floor_factor ** k, seed + 7919 * k)
             for k in range(pol.retries + 1)]
    if pol.diag_fallback and covariance_type == "full":
        plans.append(("diag", pol.min_covar * pol.retry_floor_factor ** pol.retries, seed + 104729))
    msgs: list[str] = []
    model, used, errors = None, None, []
    for attempt, (ctype, floor, s) in enumerate(plans, start=1):
        cand = _make_model(n_states, n_mix, ctype, len(x), d, pol, floor, s)
        with warnings.catch_warnings(record=True) as caught, _CountingHandler() as logs, \
                np.errstate(all="ignore"), pinned():
            warnings.simplefilter("always")
            try:
                cand.fit(x, lengths)
                ok = _finite(cand)
            except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:
                ok = False
                errors.append(str(exc).split("\n")[0][:160])
        msgs += [str(w.message)[:200] for w in caught] + logs.messages
        if ok:
            model, used = cand, (attempt, ctype, floor)
            break
    if model is None:
        raise ModelError(f"hmmlearn failed in {len(plans)} attempts ({'; '.join(errors) or 'non-finite'}"
                         "); fewer states/components or more data are needed", field=name)
    attempt, ctype, floor = used
    mon = model.monitor_
    hist = list(mon.history)
    ll = float(hist[-1]) if hist else float("nan")
    reason = ""
    if not np.isfinite(ll):
        reason = "non-finite log-likelihood"
    elif mon.iter >= pol.n_iter:
        reason = f"iteration cap {pol.n_iter} reached"
    elif len(hist) >= 2 and hist[-1] < hist[-2] - 1e-9 * abs(hist[-2]):
        reason = "log-likelihood decreased"
    params = HmmParams.from_hmmlearn(model)
    params, n_dead = _reset_dead(params, d)
    if n_dead:
        reason = reason or f"{n_dead} component(s) with non-finite parameters reset"
    params.covars, n_bad = repair_covariances(params.covars, floor)
    report = FitReport(name=name, n_frames=int(len(x)), n_sequences=len(lengths), n_iter=int(mon.iter),
                       converged=not reason, log_likelihood=ll, reason=reason,
                       floored_covariances=n_bad + n_dead,
                       warnings=sorted(set(msgs + [f"attempt failed: {e}" for e in errors])),
                       attempts=attempt,
                       covariance_type=ctype if ctype == covariance_type else "diag-fallback",
                       dead_components=n_dead)
    if tally is not None:
        tally.add(report)
    return params, report


def _finite(model) -> bool:
    """All fitted parameters finite (a covariance may still need the eigenvalue repair)."""
    return bool(np.all(np.isfinite(model.startprob_)) and np.all(np.isfinite(model.transmat_))
                and np.all(np.isfinite(model.means_)) and np.all(np.isfinite(model.covars_)))


def _reset_dead(params: HmmParams, d: int) -> tuple[HmmParams, int]:
    """Stochastic start/transition/weight rows and finite means/covariances; count reset components."""
    n, m = params.weights.shape
    rows = params.transmat.sum(axis=-1)
    bad = ~np.isfinite(rows) | (rows <= 0)
    params.transmat[bad] = 1.0 / n
    params.transmat = np.maximum(params.transmat, 1e-300)
    params.transmat /= params.transmat.sum(axis=1, keepdims=True)
    if not np.all(np.isfinite(params.startprob)) or params.startprob.sum() <= 0:
        params.startprob = np.full(n, 1.0 / n)
    params.weights = np.where(np.isfinite(params.weights), params.weights, 1.0 / m)
    params.weights /= params.weights.sum(axis=1, keepdims=True)
    bad_mean = ~np.all(np.isfinite(params.means), axis=-1)
    bad_cov = ~np.all(np.isfinite(params.covars), axis=(-1, -2))
    n_dead = int(np.sum(bad_mean | bad_cov))
    if n_dead:
        params.means[bad_mean] = 0.0
        params.covars[bad_mean | bad_cov] = np.eye(d)
    return params, n_dead


# --- saved form ---------------------------------------------------------------------------------

#: Schema of :func:`save_hmms` files.
HMM_SET_SCHEMA = "iras-hmm-set"
HMM_SET_VERSION = 1
_FIELDS = ("startprob", "transmat", "weights", "means", "covars")


def save_hmms(path: str | Path, hmms: dict[str, HmmParams], info: dict | None = None,
              arrays: dict[str, np.ndarray] | None = None) -> Path:
    """Write named HMMs (+ JSON ``info`` and further named ``arrays``) as one ``.npz`` file.

    The file holds plain float arrays ``hmm/<name>/<field>``, ``array/<key>`` and a UTF-8 JSON
    header (schema :data:`HMM_SET_SCHEMA`, version, names, ``info``) as a byte array -- no
    pickle, so loading a file from elsewhere cannot run code.
    """
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    header = {"schema": HMM_SET_SCHEMA, "schema_version": HMM_SET_VERSION, "names": list(hmms),
              "arrays": sorted(arrays or {}), "info": info or {}}
    out = {"header": np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)}
    for name, h in hmms.items():
        for k in _FIELDS:
            out[f"hmm/{name}/{k}"] = np.asarray(getattr(h, k), dtype=float)
    for k, v in (arrays or {}).items():
        out[f"array/{k}"] = np.asarray(v)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **out)
    return path


def check_hmm_params(h: HmmParams, name: str, file) -> None:
    """One HMM read from a file: start, transition and mixture probabilities sum to 1, means
    finite, covariances positive definite; else a :class:`~iras_drake.errors.ModelError`."""
    from iras_drake.checks import covariances, numeric, probabilities
    from iras_drake.errors import ModelError

    probabilities(h.startprob, f"{name}.startprob", ModelError, file)
    probabilities(h.transmat, f"{name}.transmat", ModelError, file)
    probabilities(h.weights, f"{name}.weights", ModelError, file)
    numeric(h.means, f"{name}.means", ModelError, file)
    covariances(h.covars, f"{name}.covars", ModelError, file)


def load_hmms(path: str | Path) -> tuple[dict[str, HmmParams], dict, dict[str, np.ndarray]]:
    """Read a :func:`save_hmms` file: ``(hmms, info, arrays)``; a wrong file is a ModelError."""
    from iras_drake.errors import ModelError

    path = Path(path)
    if not path.is_file():
        raise ModelError("no such model file", file=path)
    from iras_drake.checks import MALFORMED

    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
        header = json.loads(bytes(data["header"].astype(np.uint8)).decode())
        if not isinstance(header, dict):
            raise TypeError("the header is not a JSON object")
    except MALFORMED as exc:
        raise ModelError(f"not an HMM set file ({type(exc).__name__}: {exc})", file=path) from None
    if header.get("schema") != HMM_SET_SCHEMA:
        raise ModelError(f"expected {HMM_SET_SCHEMA!r}", file=path, field="schema",
                         value=header.get("schema"))
    ver = header.get("schema_version")
    if not isinstance(ver, int) or ver > HMM_SET_VERSION:
        raise ModelError(f"this code reads versions <= {HMM_SET_VERSION}", file=path,
                         field="schema_version", value=ver)
    from iras_drake.checks import guard

    hmms = {}
    with guard(ModelError, path, "HMM set"):
        for name in header["names"]:
            try:
                hmms[name] = HmmParams(*(np.asarray(data[f"hmm/{name}/{k}"], float) for k in _FIELDS))
            except KeyError as exc:
                raise ModelError("missing array", file=path, field=str(exc.args[0])) from None
            check_hmm_params(hmms[name], f"hmm/{name}", path)
        arrays = {k: data[f"array/{k}"] for k in header.get("arrays", [])}
    return hmms, header.get("info", {}), arrays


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
