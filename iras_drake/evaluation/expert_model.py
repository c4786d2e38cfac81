"""Expert HMMs that score a trainee (thesis 6.1.1): one Gaussian HMM per subtask, trained on the expert.

Each subtask model lambda_st is a :class:`hmmlearn.hmm.GaussianHMM` with a full transition matrix
and full-covariance Gaussian emissions, initialised by K-means (hmmlearn's ``init_params`` means
step runs :class:`sklearn.cluster.KMeans`) and fitted by EM (Baum-Welch). The number of states is
chosen by cross-validation over the expert's trials (held-out log-likelihood per frame), or fixed.
Features (eq 6.1, :mod:`iras_drake.evaluation.features`) are standardised with the expert's mean
and standard deviation per subtask before fitting, so the covariance floor ``min_covar`` is in
units of one expert standard deviation; log-likelihoods are densities of the standardised features
(nats).

A trial is scored per subtask by log P(O | lambda_st) (forward algorithm): raw, per frame, and with
the normalisation of Megali et al. (eq 2.25-2.26, :func:`megali_score`). The model file is JSON
(schema :data:`SCHEMA`), never a pickle.

Guard (DESIGN.md): a trial of a subject whose trials trained the model is refused unless the caller
asks for it explicitly (``allow_training_subject=True``); such scores are flagged ``in_model``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from iras_drake.data.trial import Trial
from iras_drake.evaluation.features import (
    FeatureConfig,
    observation_features,
    subtask_name,
    subtasks_present,
)

SCHEMA = "iras-expert-hmm/1"


@dataclass
class ExpertModelConfig:
    """How the expert HMMs are built.

    ``n_states``: states per subtask HMM; 0 chooses it by ``cv_folds``-fold cross-validation
    (folds are whole trials) among ``candidate_states``. ``n_iter``/``tol_per_frame``: EM stops
    after ``n_iter`` iterations or when the total log-likelihood gains less than
    ``tol_per_frame`` x frames (hmmlearn's tol is absolute; DESIGN.md). ``min_covar``: covariance
    floor (standardised units). ``decimate``: keep every k-th frame (1 = all). ``megali_samples``:
    sequences drawn from each model for eq 2.25-2.26 (0 = skip). ``min_frames_per_parameter``: the
    expert must supply at least this many frames per free parameter of a subtask model.
    """

    n_states: int = 0
    candidate_states: tuple[int, ...] = (2, 3, 4)
    cv_folds: int = 3
    n_iter: int = 30
    tol_per_frame: float = 1e-4
    min_covar: float = 1e-2
    decimate: int = 4
    megali_samples: int = 5
    min_frames_per_parameter: float = 2.0
    seed: int = 0
    features: FeatureConfig = field(default_factory=FeatureConfig)

    def __post_init__(self) -> None:
        from iras_drake.config import check, check_positive

        check(
            isinstance(self.n_states, int) and self.n_states >= 0,
            "n_states",
            self.n_states,
            "must be an integer >= 0 (0 = choose by cross-validation)",
        )
        self.candidate_states = tuple(self.candidate_states)
        check(
            len(self.candidate_states) > 0 and all(int(k) >= 1 for k in self.candidate_states),
            "candidate_states",
            self.candidate_states,
            "must be integers >= 1",
        )
        check(self.cv_folds >= 2, "cv_folds", self.cv_folds, "must be >= 2")
        check(self.n_iter >= 1, "n_iter", self.n_iter, "must be >= 1")
        check_positive("tol_per_frame", self.tol_per_frame)
        check_positive("min_covar", self.min_covar)
        check(self.decimate >= 1, "decimate", self.decimate, "must be >= 1")
        check(self.megali_samples >= 0, "megali_samples", self.megali_samples, "must be >= 0")
        check_positive("min_frames_per_parameter", self.min_frames_per_parameter)


def n_free_parameters(n_states: int, n_features: int) -> int:
    """Free parameters of a full-covariance Gaussian HMM: start, transitions, means, covariances."""
    k, d = n_states, n_features
    return (k - 1) + k * (k - 1) + k * d + k * d * (d + 1) // 2


# --- eq 2.24-2.26 -------------------------------------------------------------------------------


def megali_distance(loglik_s2_under_s1: float, loglik_s2_under_s2: float, duration_s2: float) -> float:
    """Model distance D_sm(lambda_S1, lambda_S2) of Megali et al. (eq 2.24), nats per unit duration.

    ``(log P(O^S2 | lambda_S1) - log P(O^S2 | lambda_S2)) / T_O^S2``.
    """
    if not duration_s2 > 0:
        raise ValueError(f"duration_s2 = {duration_s2!r}: must be > 0")
    return (loglik_s2_under_s1 - loglik_s2_under_s2) / duration_s2


def megali_normalise(loglik: float, optimal_logliks: np.ndarray) -> tuple[float, float]:
    """Megali's normalised score S_m (eq 2.26) and the mean optimal log-likelihood L_m (eq 2.25).

    ``optimal_logliks`` are log P(O^_i | lambda_S) of n sequences O^_i drawn from the expert model
    with the length of the scored sequence. L_m is their mean; S_m = |log P(O) - L_m| divided by
    the mean absolute deviation of the optimal log-likelihoods from L_m. S_m is 0 for a sequence as
    likely as the model's own and grows as the sequence departs from the expert (lower = better).
    """
    opt = np.asarray(optimal_logliks, dtype=float)
    if opt.ndim != 1 or opt.size < 2:
        raise ValueError(f"optimal_logliks = {opt!r}: need at least 2 values")
    l_m = float(opt.mean())
    spread = float(np.mean(np.abs(opt - l_m)))
    if spread <= 0:
        raise ValueError("optimal_logliks: all equal, the denominator of eq 2.26 is zero")
    return abs(loglik - l_m) / spread, l_m


def sample_gaussian_hmm(startprob, transmat, means, covars, n: int, rng: np.random.Generator) -> np.ndarray:
    """Draw one observation sequence of ``n`` frames from a full-covariance Gaussian HMM, ``(n, d)``.

    State runs are drawn as geometric durations (same law as frame-by-frame transitions), so the
    Python loop runs once per state change, not once per frame.
    """
    startprob, transmat = np.asarray(startprob), np.asarray(transmat)
    k = len(startprob)
    states = np.empty(n, dtype=int)
    s = int(rng.choice(k, p=startprob))
    t = 0
    while t < n:
        stay = float(transmat[s, s])
        run = n - t if stay >= 1.0 else int(rng.geometric(1.0 - stay))
        states[t : t + run] = s
        t += run
        if t >= n:
            break
        p = transmat[s].copy()
        p[s] = 0.0
        p /= p.sum()
        s = int(rng.choice(k, p=p))
    chol = np.linalg.cholesky(np.asarray(covars))
    z = rng.standard_normal((n, means.shape[1]))
    return np.asarray(means)[states] + np.einsum("nij,nj->ni", chol[states], z)


# --- one subtask model ----------------------------------------------------------------------------


def _make_hmm(n_states: int, cfg: ExpertModelConfig, n_frames: int, n_features: int, seed: int):
    from hmmlearn.hmm import GaussianHMM

    # hmmlearn adds ``covars_prior`` to the scatter matrix and divides by the state's occupancy, and
    # a scalar prior lands on every entry; a diagonal prior of min_covar x (expected frames per
    # state) keeps every covariance about min_covar above singular throughout EM. Dirichlet priors of
    # 2 (one pseudo-count per entry) and a weak mean prior at the expert mean (0 after
    # standardisation) keep a state that loses all its frames finite instead of NaN.
    d = n_features
    prior = np.broadcast_to(cfg.min_covar * (n_frames / n_states) * np.eye(d), (n_states, d, d)).copy()
    return GaussianHMM(
        n_components=n_states,
        covariance_type="full",
        min_covar=cfg.min_covar,
        n_iter=cfg.n_iter,
        tol=cfg.tol_per_frame * n_frames,
        random_state=seed,
        init_params="stmc",
        params="stmc",
        covars_prior=prior,
        covars_weight=d + 1.0,
        startprob_prior=2.0,
        transmat_prior=2.0,
        means_prior=0.0,
        means_weight=1e-3,
    )


def fit_gaussian_hmm(sequences: list[np.ndarray], n_states: int, cfg: ExpertModelConfig, seed: int):
    """Fit one full-transition, full-covariance Gaussian HMM to standardised sequences (K-means + EM)."""
    x = np.concatenate(sequences)
    lengths = [len(s) for s in sequences]
    import logging

    logging.getLogger("hmmlearn.base").setLevel(logging.ERROR)  # MAP-EM "not converging" chatter
    for attempt in range(3):
        model = _make_hmm(n_states, cfg, len(x), x.shape[1], seed + 7919 * attempt)
        # one BLAS thread: small matrices, and threads fighting over 2 shared cores ran EM 10x slower
        with np.errstate(invalid="ignore", divide="ignore"), threadpool_limits(1):
            model.fit(x, lengths)
        if _healthy(model):
            return model
    raise ValueError(
        f"n_states = {n_states}: EM ended with an empty state or a degenerate covariance on "
        f"{len(x)} frames in 3 attempts; use fewer states or more expert data"
    )


def _healthy(model) -> bool:
    """Finite parameters, stochastic rows and positive-definite covariances."""
    try:
        ok = (
            np.all(np.isfinite(model.means_))
            and np.all(np.isfinite(model.transmat_))
            and np.allclose(model.transmat_.sum(axis=1), 1.0)
            and np.isclose(model.startprob_.sum(), 1.0)
        )
        if ok:
            np.linalg.cholesky(model.covars_)
        return bool(ok)
    except (np.linalg.LinAlgError, ValueError):
        return False


@dataclass
class SubtaskModel:
    """lambda_st of one subtask: the HMM and the standardisation of its features."""

    index: int
    name: str
    mean: np.ndarray
    std: np.ndarray
    hmm: object
    n_frames_trained: int
    converged: bool
    n_iter_run: int
    cv_table: dict[int, float] = field(default_factory=dict)  # n_states -> held-out loglik / frame

    @property
    def n_states(self) -> int:
        """Number of hidden states."""
        return int(self.hmm.n_components)

    def standardise(self, x: np.ndarray) -> np.ndarray:
        """Features in units of the expert's standard deviation."""
        return (x - self.mean) / self.std

    def loglik(self, xs: np.ndarray) -> float:
        """log P(O | lambda_st) of a standardised sequence (forward algorithm), nats."""
        return float(self.hmm.score(xs))

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """A standardised sequence of ``n`` frames drawn from the model."""
        h = self.hmm
        return sample_gaussian_hmm(h.startprob_, h.transmat_, h.means_, h.covars_, n, rng)


@dataclass
class SubtaskScore:
    """Scores of one subtask of one trial. Log-likelihoods in nats; ``megali`` lower is better."""

    subtask: int
    name: str
    n_frames: int
    duration_s: float
    loglik: float
    loglik_per_frame: float
    megali: float = math.nan
    megali_lm: float = math.nan


@dataclass
class TrialScore:
    """Expert-model scores of one trial, per subtask and combined."""

    subject: str
    trial_number: int
    skill_level: str
    duration_s: float
    subtasks: list[SubtaskScore]
    in_model: bool = False

    @property
    def loglik(self) -> float:
        """Sum of the raw subtask log-likelihoods, nats."""
        return float(sum(s.loglik for s in self.subtasks))

    @property
    def loglik_per_frame(self) -> float:
        """Mean over subtasks of the per-frame log-likelihood, nats/frame (higher = closer to expert)."""
        return float(np.mean([s.loglik_per_frame for s in self.subtasks]))

    @property
    def megali(self) -> float:
        """Mean over subtasks of Megali's S_m (lower = closer to expert)."""
        return float(np.mean([s.megali for s in self.subtasks]))

    def to_json(self) -> dict:
        """Plain data."""
        return {
            "subject": self.subject,
            "trial_number": self.trial_number,
            "skill_level": self.skill_level,
            "duration_s": self.duration_s,
            "in_model": self.in_model,
            "loglik": self.loglik,
            "loglik_per_frame": self.loglik_per_frame,
            "megali": self.megali,
            "subtasks": [vars(s).copy() for s in self.subtasks],
        }


def _trial_label(trial: Trial) -> str:
    return f"trial {trial.meta.subject!r} #{trial.meta.trial_number}"


class ExpertModel:
    """The expert's subtask HMMs (thesis 6.1.1); build with :meth:`fit`, score with :meth:`score_trial`."""

    def __init__(self, models: dict[int, SubtaskModel], config: ExpertModelConfig, subjects: list[str]):
        self.models = dict(sorted(models.items()))
        self.config = config
        self.training_subjects = list(subjects)

    # -- training --------------------------------------------------------------------------------

    @classmethod
    def fit(cls, trials: list[Trial], config: ExpertModelConfig | None = None, progress=None) -> ExpertModel:
        """Train one HMM per subtask present in every expert trial. ``progress(msg)`` is optional."""
        cfg = config or ExpertModelConfig()
        if not trials:
            raise ValueError("expert trials = []: need at least one trial")
        common = set(subtasks_present(trials[0]))
        for t in trials[1:]:
            common &= set(subtasks_present(t))
        if not common:
            raise ValueError("expert trials: no subtask is labelled in every trial (trial.subtask)")
        subjects = sorted({t.meta.subject for t in trials})
        n_tr = len(trials)
        if cfg.n_states == 0 and n_tr < cfg.cv_folds:
            raise ValueError(
                f"expert trials = {n_tr}: choosing the number of states by {cfg.cv_folds}-fold "
                f"cross-validation needs at least {cfg.cv_folds} trials (or set n_states)"
            )
        models: dict[int, SubtaskModel] = {}
        for st in sorted(common):
            name = subtask_name(trials[0], st)
            raw = [observation_features(t, st, cfg.features)[:: cfg.decimate] for t in trials]
            x_all = np.concatenate(raw)
            d = x_all.shape[1]
            # in CV the training folds hold about (folds-1)/folds of the frames
            have = len(x_all) if cfg.n_states else len(x_all) * (cfg.cv_folds - 1) // cfg.cv_folds

            def need(k: int, d: int = d) -> int:
                return int(math.ceil(cfg.min_frames_per_parameter * n_free_parameters(k, d)))

            cands = [cfg.n_states] if cfg.n_states else list(cfg.candidate_states)
            feasible = [k for k in cands if have >= need(k)]
            if not feasible:
                k = cfg.n_states or min(cfg.candidate_states)
                raise ValueError(
                    f"expert trials = {n_tr} ({len(x_all)} frames of subtask {name!r} after "
                    f"decimate={cfg.decimate}): {k} states x {d} features need at least {need(k)} "
                    f"training frames ({cfg.min_frames_per_parameter} per free parameter); "
                    "record more expert trials or use fewer states"
                )
            mean = x_all.mean(axis=0)
            std = np.maximum(x_all.std(axis=0), 1e-3)  # floor: 1 mm, 1 mrad
            seqs = [(r - mean) / std for r in raw]
            cv_table: dict[int, float] = {}
            if cfg.n_states:
                k_best = cfg.n_states
            else:
                folds = np.arange(n_tr) % cfg.cv_folds
                for k in feasible:
                    held = []
                    for f in range(cfg.cv_folds):
                        train = [s for s, g in zip(seqs, folds, strict=True) if g != f]
                        test = [s for s, g in zip(seqs, folds, strict=True) if g == f]
                        try:
                            m = fit_gaussian_hmm(train, k, cfg, cfg.seed + f)
                        except ValueError:
                            held.append(-np.inf)
                            continue
                        held.append(sum(m.score(s) for s in test) / sum(len(s) for s in test))
                    cv_table[int(k)] = float(np.mean(held))
                    if progress:
                        progress(f"subtask {name}: {k} states, held-out {cv_table[int(k)]:.3f} nats/frame")
                k_best = max(cv_table, key=cv_table.get)
            hmm = fit_gaussian_hmm(seqs, k_best, cfg, cfg.seed)
            models[st] = SubtaskModel(
                st,
                name,
                mean,
                std,
                hmm,
                int(len(x_all)),
                bool(hmm.monitor_.converged),
                int(hmm.monitor_.iter),
                cv_table,
            )
            if progress:
                progress(f"subtask {name}: {k_best} states, {len(x_all)} frames, EM {hmm.monitor_.iter} it")
        return cls(models, cfg, subjects)

    # -- scoring ---------------------------------------------------------------------------------

    def score_trial(
        self, trial: Trial, rng: np.random.Generator | int | None = None, allow_training_subject: bool = False
    ) -> TrialScore:
        """log P(O | lambda_st) per subtask: raw, per frame and Megali-normalised (eq 2.26)."""
        in_model = trial.meta.subject in self.training_subjects
        if in_model and not allow_training_subject:
            raise ValueError(
                f"{_trial_label(trial)}: subject {trial.meta.subject!r} trained the expert model; "
                "score it with a model built without that subject (leave-subject-out)"
            )
        present = set(subtasks_present(trial))
        missing = [self.models[s].name for s in self.models if s not in present]
        if missing:
            raise ValueError(
                f"{_trial_label(trial)}: subtask(s) {missing} of the expert model have no "
                "frames in this trial"
            )
        rng = np.random.default_rng(rng if rng is not None else self.config.seed)
        with threadpool_limits(1):
            out = self._score_subtasks(trial, rng)
        return TrialScore(
            trial.meta.subject,
            int(trial.meta.trial_number),
            str(trial.meta.skill_level),
            float(trial.duration_s),
            out,
            in_model,
        )

    def _score_subtasks(self, trial: Trial, rng: np.random.Generator) -> list[SubtaskScore]:
        cfg = self.config
        out = []
        for st, m in self.models.items():
            frames = np.flatnonzero(np.asarray(trial.subtask) == st)
            x = m.standardise(observation_features(trial, st, cfg.features, frames=frames)[:: cfg.decimate])
            ll = m.loglik(x)
            dur = float(trial.time[frames[-1]] - trial.time[frames[0]])
            sc = SubtaskScore(st, m.name, len(x), dur, ll, ll / len(x))
            if cfg.megali_samples >= 2:
                opt = np.array([m.loglik(m.sample(len(x), rng)) for _ in range(cfg.megali_samples)])
                sc.megali, sc.megali_lm = megali_normalise(ll, opt)
            out.append(sc)
        return out

    # -- persistence (JSON, no pickle) ----------------------------------------------------------

    def to_json(self) -> dict:
        """The model as plain data (schema :data:`SCHEMA`)."""
        c = self.config
        cfg = {
            k: getattr(c, k)
            for k in (
                "n_states",
                "cv_folds",
                "n_iter",
                "tol_per_frame",
                "min_covar",
                "decimate",
                "megali_samples",
                "min_frames_per_parameter",
                "seed",
            )
        }
        cfg["candidate_states"] = list(c.candidate_states)
        cfg["features"] = c.features.to_json()
        subs = []
        for m in self.models.values():
            h = m.hmm
            subs.append(
                {
                    "index": m.index,
                    "name": m.name,
                    "n_states": m.n_states,
                    "feature_mean": m.mean.tolist(),
                    "feature_std": m.std.tolist(),
                    "startprob": h.startprob_.tolist(),
                    "transmat": h.transmat_.tolist(),
                    "means": h.means_.tolist(),
                    "covars": h.covars_.tolist(),
                    "n_frames_trained": m.n_frames_trained,
                    "converged": m.converged,
                    "n_iter_run": m.n_iter_run,
                    "cv_table": {str(k): v for k, v in m.cv_table.items()},
                }
            )
        return {
            "schema": SCHEMA,
            "training_subjects": self.training_subjects,
            "config": cfg,
            "columns": c.features.column_names(),
            "subtasks": subs,
        }

    def save(self, path: str | Path) -> Path:
        """Write the model as JSON."""
        path = Path(path)
        path.write_text(json.dumps(self.to_json()))
        return path

    @classmethod
    def from_json(cls, d: dict) -> ExpertModel:
        """Rebuild a model written by :meth:`to_json`; a wrong schema is an error."""
        from hmmlearn.hmm import GaussianHMM

        if d.get("schema") != SCHEMA:
            raise ValueError(f"schema = {d.get('schema')!r}: expected {SCHEMA!r}")
        c = dict(d["config"])
        c["features"] = FeatureConfig.from_json(c["features"])
        c["candidate_states"] = tuple(c["candidate_states"])
        cfg = ExpertModelConfig(**c)
        models = {}
        for s in d["subtasks"]:
            h = GaussianHMM(n_components=s["n_states"], covariance_type="full", min_covar=cfg.min_covar)
            h.n_features = len(s["feature_mean"])
            h.startprob_ = np.array(s["startprob"])
            h.transmat_ = np.array(s["transmat"])
            h.means_ = np.array(s["means"])
            h.covars_ = np.array(s["covars"])
            models[int(s["index"])] = SubtaskModel(
                int(s["index"]),
                s["name"],
                np.array(s["feature_mean"]),
                np.array(s["feature_std"]),
                h,
                int(s["n_frames_trained"]),
                bool(s["converged"]),
                int(s["n_iter_run"]),
                {int(k): float(v) for k, v in s["cv_table"].items()},
            )
        return cls(models, cfg, d["training_subjects"])

    @classmethod
    def load(cls, path: str | Path) -> ExpertModel:
        """Read a model file written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"model file {str(path)!r} does not exist")
        return cls.from_json(json.loads(path.read_text()))


# --- ranking (Table 6-1) ---------------------------------------------------------------------------


def top_n_shares(
    scores: np.ndarray,
    groups: list[str],
    group: str,
    top_n: tuple[int, ...] = (20, 40, 60),
    higher_is_better: bool = True,
) -> dict[int, float]:
    """Share of ``group`` among the best N of ``scores`` for each N (Table 6-1), 0..1.

    Ties are broken by order of appearance (stable sort). N larger than the number of scores
    uses all of them.
    """
    s = np.asarray(scores, dtype=float)
    if len(s) != len(groups):
        raise ValueError(f"groups: {len(groups)} labels for {len(s)} scores")
    order = np.argsort(-s if higher_is_better else s, kind="stable")
    g = np.asarray(groups)[order]
    return {int(n): float(np.mean(g[: min(n, len(g))] == group)) for n in top_n}
