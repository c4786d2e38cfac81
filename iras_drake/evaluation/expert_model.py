"""Expert HMMs that score a trainee (thesis 6.1.1): one Gaussian HMM per labelled unit, trained on experts.

A *unit* is what one model covers, chosen by the label layer (``ExpertModelConfig.labels``): a
subtask (``"subtask"``: ``trial.subtask``), a gesture / primitive (``"primitive"``: the one label
per frame ``trial.primitive_frame`` of a bimanual gesture, else the right arm's ``trial.primitive``
column), or the whole trial
(``"none"``: one model). Each unit model lambda_u is a Gaussian HMM with a full transition matrix
and full-covariance emissions (K-means initialisation, EM), trained through the project's one
hmmlearn wrapper :func:`iras_drake.recognition.hmm.fit_hmm` (its guard policy, pinned BLAS). The
number of states is chosen by cross-validation over the training trials (held-out log-likelihood
per frame), or fixed. Features (eq 6.1, :mod:`iras_drake.evaluation.features`) are standardised
with the training mean and standard deviation per unit, so the covariance floor ``min_covar`` is in
units of one expert standard deviation; log-likelihoods are densities of the standardised features
(nats).

A trial is scored per unit by log P(O | lambda_u) (forward algorithm): raw, per frame, and with the
normalisation of Megali et al. (eq 2.25-2.26). With subtasks every unit must be present in a scored
trial; with gestures a trial is scored on the gestures it has (real transcriptions miss rare
gestures). Saved form: :func:`iras_drake.recognition.hmm.save_hmms` (``.npz`` arrays + JSON header,
schema :data:`SCHEMA`), never a pickle.

Guard: a trial of a subject whose trials trained the model is refused unless the caller asks for it
explicitly (``allow_training_subject=True``); such scores are flagged ``in_model``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iras_drake.data.trial import Trial
from iras_drake.errors import DatasetError, ModelError
from iras_drake.evaluation.features import FeatureConfig, observation_features, subtask_name
from iras_drake.recognition.hmm import GuardPolicy, HmmParams, fit_hmm, load_hmms, save_hmms

SCHEMA = "iras-expert-hmm/2"
#: Label layers a model can be built on.
LABEL_LAYERS = ("subtask", "primitive", "none")
#: Subtask index passed to the features for a gesture or whole-trial unit (no footswitch swap).
_NO_SUBTASK = -2


@dataclass
class ExpertModelConfig:
    """How the expert HMMs are built.

    ``n_states``: states per subtask HMM; 0 chooses it by ``cv_folds``-fold cross-validation
    (folds are whole trials) among ``candidate_states``. ``n_iter``/``tol_per_frame``: EM stops
    after ``n_iter`` iterations or when the total log-likelihood gains less than
    ``tol_per_frame`` x frames (hmmlearn's tol is absolute). ``min_covar``: covariance
    floor (standardised units). ``decimate``: keep every k-th frame (1 = all). ``megali_samples``:
    sequences drawn from each model for eq 2.25-2.26 (0 = skip). ``min_frames_per_parameter``: the
    expert must supply at least this many frames per free parameter of a unit model (units with
    fewer frames are left out and reported). ``labels``: the label layer (:data:`LABEL_LAYERS`).
    ``min_unit_share``: with gestures, a gesture gets a model when it occurs in at least this share
    of the training trials.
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
    labels: str = "subtask"
    min_unit_share: float = 0.5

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
        check(self.labels in LABEL_LAYERS, "labels", self.labels, f"must be one of {list(LABEL_LAYERS)}")
        check(0 < self.min_unit_share <= 1, "min_unit_share", self.min_unit_share, "must be in (0, 1]")

    def policy(self) -> GuardPolicy:
        """The hmmlearn guard policy of these fits."""
        return GuardPolicy(min_covar=self.min_covar, tol_per_frame=self.tol_per_frame, n_iter=self.n_iter)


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


# --- units of a label layer ----------------------------------------------------------------------


def unit_labels(trial: Trial, layer: str) -> np.ndarray | None:
    """Per-frame unit label of ``trial`` in ``layer`` (-1 unlabelled), or None when it lacks the layer."""
    if layer == "subtask":
        return None if trial.subtask is None else np.asarray(trial.subtask)
    if layer == "primitive":
        got = trial.frame_labels("primitive")
        if got is None:
            return None
        lab, per_frame = got
        return np.asarray(lab) if per_frame else np.asarray(lab)[:, 1]
    return np.zeros(trial.n_frames, dtype=np.int64)


def units_present(trial: Trial, layer: str) -> list[int]:
    """Unit indices (>= 0) with at least one frame in ``trial``."""
    lab = unit_labels(trial, layer)
    return [] if lab is None else sorted(int(u) for u in np.unique(lab) if u >= 0)


def unit_name(trial: Trial, layer: str, index: int) -> str:
    """Display name of a unit."""
    if layer == "subtask":
        return subtask_name(trial, index)
    if layer == "primitive":
        names = trial.meta.primitive_names
        return names[index] if 0 <= index < len(names) else f"P{index}"
    return "whole trial"


def layer_available(trials: list[Trial], layer: str) -> bool:
    """True when every trial has at least one labelled frame in ``layer``."""
    return all(units_present(t, layer) for t in trials)


def choose_layer(trials: list[Trial], requested: str = "auto") -> str:
    """The label layer to use: ``requested``, or with ``"auto"`` subtasks when every trial has them,
    else gestures when at least half the trials have them, else none (whole-trial models).

    A requested layer that no trial has is a :class:`DatasetError`; trials without the chosen
    layer are left out by the caller (:func:`trials_without_layer`) and reported.
    """
    if requested == "auto":
        if layer_available(trials, "subtask"):
            return "subtask"
        if 2 * len(trials_without_layer(trials, "primitive")) <= len(trials):
            return "primitive"
        return "none"
    if requested not in LABEL_LAYERS:
        raise DatasetError(f"must be one of {['auto', *LABEL_LAYERS]}", field="labels", value=requested)
    if len(trials_without_layer(trials, requested)) == len(trials):
        raise DatasetError(f"no trial of the data has {requested} labels (use --labels none or a layer "
                           "the data has)", field="labels", value=requested)
    return requested


def trials_without_layer(trials: list[Trial], layer: str) -> list[Trial]:
    """The trials with no labelled frame in ``layer``."""
    return [t for t in trials if not units_present(t, layer)]


def _unit_frames(trial: Trial, layer: str, index: int) -> np.ndarray:
    return np.flatnonzero(unit_labels(trial, layer) == index)


def unit_features(trial: Trial, layer: str, index: int, cfg: ExpertModelConfig) -> np.ndarray:
    """Features of eq 6.1 of one unit of ``trial``, decimated, ``(n, d)``."""
    frames = _unit_frames(trial, layer, index)
    sub = index if layer == "subtask" else _NO_SUBTASK
    return observation_features(trial, sub, cfg.features, frames=frames)[:: cfg.decimate]


# --- one unit model ------------------------------------------------------------------------------


def fit_gaussian_hmm(sequences: list[np.ndarray], n_states: int, cfg: ExpertModelConfig, seed: int,
                     name: str = "expert") -> HmmParams:
    """Fit one full-transition, full-covariance Gaussian HMM to standardised sequences (K-means + EM)."""
    params, _ = fit_hmm(sequences, n_states, seed=seed, name=name, policy=cfg.policy())
    return params


@dataclass
class SubtaskModel:
    """lambda_u of one unit (subtask, gesture or whole trial): the HMM and its feature standardisation."""

    index: int
    name: str
    mean: np.ndarray
    std: np.ndarray
    params: HmmParams
    n_frames_trained: int
    converged: bool
    n_iter_run: int
    cv_table: dict[int, float] = field(default_factory=dict)  # n_states -> held-out loglik / frame

    @property
    def n_states(self) -> int:
        """Number of hidden states."""
        return int(self.params.shape[0])

    def standardise(self, x: np.ndarray) -> np.ndarray:
        """Features in units of the training standard deviation."""
        return (x - self.mean) / self.std

    def loglik(self, xs: np.ndarray) -> float:
        """log P(O | lambda_u) of a standardised sequence (forward algorithm), nats."""
        return self.params.score(xs)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """A standardised sequence of ``n`` frames drawn from the model."""
        p = self.params
        return sample_gaussian_hmm(p.startprob, p.transmat, p.means[:, 0], p.covars[:, 0], n, rng)


@dataclass
class SubtaskScore:
    """Scores of one unit of one trial. Log-likelihoods in nats; ``megali`` lower is better."""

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
    """Expert-model scores of one trial, per unit and combined; ``model_subjects`` trained the model."""

    subject: str
    trial_number: int
    skill_level: str
    duration_s: float
    subtasks: list[SubtaskScore]
    in_model: bool = False
    model_subjects: tuple[str, ...] = ()

    @property
    def loglik(self) -> float:
        """Sum of the raw unit log-likelihoods, nats."""
        return float(sum(s.loglik for s in self.subtasks))

    @property
    def loglik_per_frame(self) -> float:
        """Mean over units of the per-frame log-likelihood, nats/frame (higher = closer to expert)."""
        return float(np.mean([s.loglik_per_frame for s in self.subtasks]))

    @property
    def megali(self) -> float:
        """Mean over units of Megali's S_m (lower = closer to expert)."""
        return float(np.mean([s.megali for s in self.subtasks]))

    def to_json(self) -> dict:
        """Plain data."""
        return {
            "subject": self.subject,
            "trial_number": self.trial_number,
            "skill_level": self.skill_level,
            "duration_s": self.duration_s,
            "in_model": self.in_model,
            "model_subjects": list(self.model_subjects),
            "loglik": self.loglik,
            "loglik_per_frame": self.loglik_per_frame,
            "megali": self.megali,
            "subtasks": [vars(s).copy() for s in self.subtasks],
        }


def _trial_label(trial: Trial) -> str:
    return f"trial {trial.meta.subject!r} #{trial.meta.trial_number}"


class ExpertModel:
    """The experts' unit HMMs (thesis 6.1.1); build with :meth:`fit`, score with :meth:`score_trial`."""

    def __init__(self, models: dict[int, SubtaskModel], config: ExpertModelConfig, subjects: list[str],
                 skipped: dict[str, str] | None = None):
        self.models = dict(sorted(models.items()))
        self.config = config
        self.training_subjects = list(subjects)
        self.skipped = dict(skipped or {})  # unit name -> why it has no model

    # -- training --------------------------------------------------------------------------------

    @classmethod
    def fit(cls, trials: list[Trial], config: ExpertModelConfig | None = None, progress=None) -> ExpertModel:
        """Train one HMM per unit of the label layer. ``progress(msg)`` is optional."""
        cfg = config or ExpertModelConfig()
        layer = cfg.labels
        if not trials:
            raise ValueError("expert trials = []: need at least one trial")
        present = [set(units_present(t, layer)) for t in trials]
        if layer == "subtask":
            common = set.intersection(*present)
            if not common:
                raise DatasetError("no subtask is labelled in every expert trial (use --labels primitive "
                                   "or none)", field="labels", value=layer)
        else:
            counts: dict[int, int] = {}
            for p in present:
                for u in p:
                    counts[u] = counts.get(u, 0) + 1
            common = {u for u, c in counts.items() if c >= cfg.min_unit_share * len(trials)}
            if not common:
                raise DatasetError(f"no {layer} unit occurs in {cfg.min_unit_share:.0%} of the expert trials",
                                   field="labels", value=layer)
        subjects = sorted({t.meta.subject for t in trials})
        n_tr = len(trials)
        if cfg.n_states == 0 and n_tr < cfg.cv_folds:
            raise ValueError(
                f"expert trials = {n_tr}: choosing the number of states by {cfg.cv_folds}-fold "
                f"cross-validation needs at least {cfg.cv_folds} trials (or set n_states)"
            )
        models: dict[int, SubtaskModel] = {}
        skipped: dict[str, str] = {}
        for st in sorted(common):
            with_unit = [t for t in trials if st in units_present(t, layer)]
            name = unit_name(with_unit[0], layer, st)
            raw = [unit_features(t, layer, st, cfg) for t in with_unit]
            raw = [r for r in raw if len(r)]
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
                why = (f"expert trials = {n_tr} ({len(x_all)} frames of {layer} {name!r} after "
                       f"decimate={cfg.decimate}): {k} states x {d} features need at least {need(k)} "
                       f"training frames ({cfg.min_frames_per_parameter} per free parameter); "
                       "record more expert trials or use fewer states")
                if layer == "subtask" or len(common) == 1:
                    raise ValueError(why)
                skipped[name] = why
                continue
            if cfg.n_states == 0 and len(raw) < cfg.cv_folds:
                feasible = feasible[:1]
            mean = x_all.mean(axis=0)
            std = np.maximum(x_all.std(axis=0), 1e-3)  # floor: 1 mm, 1 mrad
            seqs = [(r - mean) / std for r in raw]
            cv_table: dict[int, float] = {}
            if cfg.n_states or len(feasible) == 1:
                k_best = feasible[0]
            else:
                folds = np.arange(len(seqs)) % cfg.cv_folds
                for k in feasible:
                    held = []
                    for f in range(cfg.cv_folds):
                        train = [s for s, g in zip(seqs, folds, strict=True) if g != f]
                        test = [s for s, g in zip(seqs, folds, strict=True) if g == f]
                        try:
                            m = fit_gaussian_hmm(train, k, cfg, cfg.seed + f, name)
                        except ModelError:
                            held.append(-np.inf)
                            continue
                        held.append(sum(m.score(s) for s in test) / sum(len(s) for s in test))
                    cv_table[int(k)] = float(np.mean(held))
                    if progress:
                        progress(f"{layer} {name}: {k} states, held-out {cv_table[int(k)]:.3f} nats/frame")
                k_best = max(cv_table, key=cv_table.get)
            params, rep = fit_hmm(seqs, k_best, seed=cfg.seed, name=name, policy=cfg.policy())
            models[st] = SubtaskModel(st, name, mean, std, params, int(len(x_all)), bool(rep.converged),
                                      int(rep.n_iter), cv_table)
            if progress:
                progress(f"{layer} {name}: {k_best} states, {len(x_all)} frames, EM {rep.n_iter} it")
        if not models:
            raise ModelError("every unit has too few training frames for its model: "
                             + "; ".join(skipped.values()), field="labels", value=layer)
        return cls(models, cfg, subjects, skipped)

    # -- scoring ---------------------------------------------------------------------------------

    def score_trial(
        self, trial: Trial, rng: np.random.Generator | int | None = None, allow_training_subject: bool = False
    ) -> TrialScore:
        """log P(O | lambda_u) per unit: raw, per frame and Megali-normalised (eq 2.26)."""
        in_model = trial.meta.subject in self.training_subjects
        if in_model and not allow_training_subject:
            raise ValueError(
                f"{_trial_label(trial)}: subject {trial.meta.subject!r} trained the expert model; "
                "score it with a model built without that subject (leave-subject-out)"
            )
        layer = self.config.labels
        present = set(units_present(trial, layer))
        missing = [self.models[s].name for s in self.models if s not in present]
        if missing and (layer == "subtask" or len(missing) == len(self.models)):
            raise ValueError(
                f"{_trial_label(trial)}: {layer}(s) {missing} of the expert model have no "
                "frames in this trial"
            )
        rng = np.random.default_rng(rng if rng is not None else self.config.seed)
        from iras_drake.threads import pinned

        with pinned():
            out = self._score_units(trial, rng, present)
        return TrialScore(
            trial.meta.subject,
            int(trial.meta.trial_number),
            str(trial.meta.skill_level),
            float(trial.duration_s),
            out,
            in_model,
            tuple(self.training_subjects),
        )

    def _score_units(self, trial: Trial, rng: np.random.Generator, present: set[int]) -> list[SubtaskScore]:
        cfg = self.config
        out = []
        for st, m in self.models.items():
            if st not in present:
                continue
            frames = _unit_frames(trial, cfg.labels, st)
            x = m.standardise(unit_features(trial, cfg.labels, st, cfg))
            ll = m.loglik(x)
            dur = float(trial.time[frames[-1]] - trial.time[frames[0]])
            sc = SubtaskScore(st, m.name, len(x), dur, ll, ll / len(x))
            if cfg.megali_samples >= 2:
                opt = np.array([m.loglik(m.sample(len(x), rng)) for _ in range(cfg.megali_samples)])
                sc.megali, sc.megali_lm = megali_normalise(ll, opt)
            out.append(sc)
        return out

    # -- persistence (arrays + JSON header, no pickle) --------------------------------------------

    def _info(self) -> dict:
        c = self.config
        cfg = {k: getattr(c, k) for k in ("n_states", "cv_folds", "n_iter", "tol_per_frame", "min_covar",
                                          "decimate", "megali_samples", "min_frames_per_parameter", "seed",
                                          "labels", "min_unit_share")}
        cfg["candidate_states"] = list(c.candidate_states)
        cfg["features"] = c.features.to_json()
        units = [{"index": m.index, "name": m.name, "n_frames_trained": m.n_frames_trained,
                  "converged": m.converged, "n_iter_run": m.n_iter_run,
                  "cv_table": {str(k): v for k, v in m.cv_table.items()}} for m in self.models.values()]
        return {"schema": SCHEMA, "training_subjects": self.training_subjects, "config": cfg,
                "columns": c.features.column_names(), "units": units, "skipped": self.skipped}

    def save(self, path: str | Path) -> Path:
        """Write the model with :func:`iras_drake.recognition.hmm.save_hmms` (``.npz``)."""
        hmms = {f"unit_{m.index}": m.params for m in self.models.values()}
        arrays = {}
        for m in self.models.values():
            arrays[f"unit_{m.index}_mean"] = m.mean
            arrays[f"unit_{m.index}_std"] = m.std
        return save_hmms(path, hmms, self._info(), arrays)

    @classmethod
    def load(cls, path: str | Path) -> ExpertModel:
        """Read a model file written by :meth:`save`; a wrong schema is a :class:`ModelError`."""
        from iras_drake.checks import guard, numeric

        hmms, info, arrays = load_hmms(path)
        if not isinstance(info, dict) or info.get("schema") != SCHEMA:
            raise ModelError(f"expected {SCHEMA!r}", file=path, field="schema",
                             value=info.get("schema") if isinstance(info, dict) else info)
        with guard(ModelError, path, "expert model"):  # a damaged header: named, never a KeyError
            c = dict(info["config"])
            c["features"] = FeatureConfig.from_json(c["features"])
            c["candidate_states"] = tuple(c["candidate_states"])
            cfg = ExpertModelConfig(**c)
            models = {}
            for u in info["units"]:
                k = int(u["index"])
                mean = numeric(arrays[f"unit_{k}_mean"], f"unit_{k}_mean", ModelError, path)
                std = numeric(arrays[f"unit_{k}_std"], f"unit_{k}_std", ModelError, path)
                if (std <= 0).any():
                    raise ModelError("must be > 0 (a normalisation scale)", file=path, field=f"unit_{k}_std")
                models[k] = SubtaskModel(k, u["name"], mean, std, hmms[f"unit_{k}"],
                                         int(u["n_frames_trained"]), bool(u["converged"]),
                                         int(u["n_iter_run"]),
                                         {int(kk): float(v) for kk, v in u["cv_table"].items()})
            return cls(models, cfg, info["training_subjects"], info.get("skipped"))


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
