"""The stacked HMM of thesis 5.1-5.2: a primitive layer per instrument feeding a subtask layer.

Primitive layer (5.2.3): per arm, the training frames are clustered with K-means into ``k``
primitives (or taken from the trials' ``primitive`` labels, e.g. JIGSAWS gestures); windows of
``W`` frames are cut from the runs of each primitive (Fig 5-3) and one HMM is trained per
primitive. The recognised primitive at frame ``t`` is the HMM of highest log-likelihood on the
window ending at ``t`` (eq 5.3).

Subtask layer: every ``subtask_stride`` frames (the layers run at different rates, 5.1.2) the
primitive log-likelihoods form ``O_sub = {P_L, -P_R}`` (eq 5.6); one HMM per subtask is trained on
the whole subtask segments, and the recognised subtask is the HMM of highest log-likelihood on the
last ``subtask_window`` frames.

:class:`StackedHMM` is the model object (fit / predict / score, save / load as JSON + npz).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from iras_drake.checks import guard, load_npz, numeric, read_json
from iras_drake.config import ConfigError, check, check_positive, from_dict, to_dict
from iras_drake.errors import ModelError
from iras_drake.recognition import features as F
from iras_drake.recognition.hmm import FitReport, HmmBank, HmmParams, check_hmm_params, fit_hmm, window_loglik

SCHEMA = "iras_drake.recognition.stacked_hmm"
SCHEMA_VERSION = 1


@dataclass
class RecognitionConfig:
    """Configuration of the stacked HMM (defaults: the thesis' best spatial configuration)."""

    domain: Literal["spatial", "frequency"] = "spatial"
    #: number of primitive HMMs per arm (K-means clusters); ignored with primitive_labels="trial"
    n_primitives: int = 8
    primitive_labels: Literal["kmeans", "trial"] = "kmeans"
    #: what K-means clusters: the spatial observation O of eq 5.4 (p, v, a), p and v, or p alone
    cluster_on: Literal["observation", "position_velocity", "position"] = "position_velocity"
    primitive_states: int = 3
    #: Gaussian components per state (1: GaussianHMM, fast; > 1: GMMHMM)
    primitive_mix: int = 1
    primitive_covariance: Literal["full", "diag"] = "full"
    #: frames per primitive observation window (thesis: twenty)
    primitive_window: int = 20
    #: cap on training frames per primitive HMM (whole W-frame windows of its runs, drawn with the seed)
    max_frames_per_primitive: int = 2000
    subtask_states: int = 7
    subtask_mix: int = 3
    subtask_covariance: Literal["full", "diag"] = "diag"
    #: frames in the subtask observation window (thesis 100-600)
    subtask_window: int = 600
    #: frames between subtask-layer samples (the subtask layer runs at rate / stride)
    subtask_stride: int = 12
    #: lower clip of the per-frame primitive log-likelihood relative to the best HMM, nats
    loglik_floor: float = 30.0
    organ_point: str = "reference_point"
    n_iter: int = 10
    tol_per_frame: float = 1e-3
    #: covariance floor in normalised feature units (regularises near-still primitives)
    min_covar: float = 0.1
    seed: int = 0

    def __post_init__(self):
        for name in ("n_primitives", "primitive_states", "primitive_mix", "subtask_states", "subtask_mix",
                     "max_frames_per_primitive", "subtask_stride", "n_iter"):
            v = getattr(self, name)
            check(isinstance(v, int) and v >= 1, name, v, "must be an integer >= 1")
        check(self.n_primitives >= 2 or self.primitive_labels == "trial", "n_primitives",
              self.n_primitives, "must be >= 2 (one primitive cannot be recognised)")
        check(isinstance(self.primitive_window, int) and self.primitive_window >= 2, "primitive_window",
              self.primitive_window, "windows shorter than 2 frames cannot be scored by an HMM")
        check(isinstance(self.subtask_window, int) and self.subtask_window >= 2 * self.subtask_stride,
              "subtask_window", self.subtask_window,
              f"must hold at least 2 subtask samples (>= 2 x subtask_stride = {2 * self.subtask_stride})")
        check_positive("tol_per_frame", self.tol_per_frame)
        check_positive("min_covar", self.min_covar)
        check_positive("loglik_floor", self.loglik_floor)

    @property
    def subtask_samples(self) -> int:
        """Subtask-layer samples in one subtask window."""
        return self.subtask_window // self.subtask_stride

    @property
    def min_frames(self) -> int:
        """Shortest trial the model can recognise a subtask in, frames."""
        return self.primitive_window + (self.subtask_samples - 1) * self.subtask_stride


@dataclass
class TrialFeatures:
    """One trial reduced to what recognition needs: ``p`` features and labels."""

    p: np.ndarray  # (N, 2, 10) position part of eq 5.4
    rate_hz: float
    subtask: np.ndarray | None  # (N,)
    primitive: np.ndarray | None  # (N, 2)
    name: str = ""

    @property
    def n_frames(self) -> int:
        """Frames."""
        return int(self.p.shape[0])


def trial_features(trial, organ_point: np.ndarray) -> TrialFeatures:
    """Reduce a :class:`iras_drake.data.trial.Trial` (tool-tip poses + grasp angles) to features."""
    if isinstance(trial, TrialFeatures):
        return trial
    js = np.asarray(trial.measured_js, dtype=float)
    if js.ndim != 2 or js.shape[1] < 10:
        raise ValueError(f"trial {trial.meta.subject}/{trial.meta.trial_number}: measured_js has shape "
                         f"{js.shape}; expected (N, 10) with the grasp angles in columns 4 and 9")
    p = F.position_features_from_pose(trial.measured_cp, js[:, [4, 9]], organ_point)
    name = f"{trial.meta.subject}/{trial.meta.task}/{trial.meta.trial_number}"
    sub = None if trial.subtask is None else np.asarray(trial.subtask, dtype=int)
    prim = None if trial.primitive is None else np.asarray(trial.primitive, dtype=int)
    return TrialFeatures(p, float(trial.meta.rate_hz), sub, prim, name)


def domain_features(p: np.ndarray, rate_hz: float, domain: str) -> np.ndarray:
    """Raw (un-normalised) observation features per arm: ``(N, 2, 30)`` spatial or ``(N, 2, 90)`` PSD."""
    if domain == "spatial":
        return F.spatial_features(p, rate_hz)
    return np.stack([F.sliding_psd(p[:, a]) for a in range(p.shape[1])], axis=1)


def pure_window_mask(labels: np.ndarray, width: int) -> np.ndarray:
    """``mask[t]`` true when frames ``t - width + 1 .. t`` all carry the same label (>= 0)."""
    labels = np.asarray(labels)
    n = len(labels)
    mask = np.zeros(n, bool)
    if n < width:
        return mask
    change = np.concatenate([[0], (labels[1:] != labels[:-1]).astype(int)])
    cum = np.cumsum(change)
    ends = np.arange(width - 1, n)
    same = cum[ends] == cum[ends - width + 1]
    mask[width - 1:] = same & (labels[width - 1:] >= 0)
    return mask


def runs_of_labels(labels: np.ndarray, width: int) -> dict[int, list[tuple[int, int]]]:
    """``(start, stop)`` of every run of each label (>= 0) holding at least one ``width``-frame window.

    A run of ``L`` frames is ``floor(L / width)`` consecutive windows (Fig 5-3); the run is cut
    to that whole number of windows.
    """
    labels = np.asarray(labels)
    out: dict[int, list[tuple[int, int]]] = {}
    if len(labels) == 0:
        return out
    edges = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    starts = np.concatenate([[0], edges])
    stops = np.concatenate([edges, [len(labels)]])
    for s, e in zip(starts, stops, strict=True):
        n_win = (e - s) // width
        if labels[s] >= 0 and n_win:
            out.setdefault(int(labels[s]), []).append((int(s), int(s + n_win * width)))
    return out


def training_sequences(runs: list[np.ndarray], max_frames: int, width: int, rng: np.random.Generator,
                       max_sequences: int = 24) -> list[np.ndarray]:
    """Draw runs (random order, seeded) up to ``max_frames`` frames (whole windows), then join them
    into at most ``max_sequences`` sequences (hmmlearn's cost grows with the number of sequences)."""
    order = rng.permutation(len(runs))
    picked, total = [], 0
    for i in order:
        r = runs[i]
        if total + len(r) > max_frames:
            r = r[: ((max_frames - total) // width) * width]
        if len(r):
            picked.append(r)
            total += len(r)
        if total >= max_frames:
            break
    groups = np.array_split(np.arange(len(picked)), min(max_sequences, len(picked)))
    return [np.concatenate([picked[i] for i in g]) for g in groups if len(g)]


@dataclass
class Recognition:
    """Per-frame output of the stacked HMM on one trial."""

    primitive: np.ndarray  # (N, 2) recognised primitive per arm (-1 before the first full window)
    primitive_loglik: np.ndarray  # (N, kL + kR) window log-likelihoods (nan before)
    subtask: np.ndarray  # (N,) recognised subtask (-1 before the first full window)
    subtask_posterior: np.ndarray  # (N, S) posterior over subtasks (uniform before)
    subtask_frames: np.ndarray  # frames at which the subtask layer updated


@dataclass
class PrimitiveLayer:
    """Trained primitive layer: normaliser, optional K-means centres, one bank per arm."""

    norm_mean: np.ndarray  # (2, D)
    norm_std: np.ndarray
    banks: list[HmmBank]
    labels: list[np.ndarray]  # per arm: the label value of each HMM
    centres: list[np.ndarray] | None = None  # per arm K-means centres on normalised p
    p_mean: np.ndarray | None = None  # (2, 10) normaliser of the clustering features
    p_std: np.ndarray | None = None
    reports: list[FitReport] = field(default_factory=list)


class StackedHMM:
    """Two-layer stacked HMM (thesis 5.2), scikit-learn style: ``fit``, ``predict``, ``score``."""

    def __init__(self, config: RecognitionConfig | dict | None = None):
        if config is None:
            config = RecognitionConfig()
        elif isinstance(config, dict):
            config = from_dict(RecognitionConfig, config)
        self.config: RecognitionConfig = config
        self.primitive_layer: PrimitiveLayer | None = None
        self.subtask_bank: HmmBank | None = None
        self.subtask_labels: np.ndarray | None = None
        self.subtask_names: tuple[str, ...] = ()
        self.sub_mean: np.ndarray | None = None
        self.sub_std: np.ndarray | None = None
        self.reports: list[FitReport] = []
        self._warnings: list[str] = []
        self.organ_point: np.ndarray | None = None
        self.input_dim: int | None = None

    # ---------------------------------------------------------------- helpers
    def _organ_point(self) -> np.ndarray:
        if self.organ_point is None:
            from iras_drake.data.landmarks import default_landmarks

            self.organ_point = default_landmarks().point(self.config.organ_point)
        return self.organ_point

    def prepare(self, trials) -> list[TrialFeatures]:
        """Trials (or already prepared features) -> :class:`TrialFeatures`, checked."""
        op = self._organ_point()
        out = [trial_features(t, op) for t in trials]
        for tf in out:
            if tf.p.ndim != 3 or tf.p.shape[1:] != (2, F.N_P):
                raise ValueError(f"{tf.name}: position features have shape {tf.p.shape}; expected "
                                 f"(N, 2, {F.N_P})")
            need = self.config.primitive_window + (F.FFT_LEN if self.config.domain == "frequency" else 0)
            if tf.n_frames < need:
                raise ValueError(f"{tf.name}: {tf.n_frames} frames is shorter than the primitive window "
                                 f"({need} frames needed)")
        return out

    def _normalised(self, tf: TrialFeatures) -> np.ndarray:
        pl = self.primitive_layer
        x = domain_features(tf.p, tf.rate_hz, self.config.domain)
        if x.shape[-1] != pl.norm_mean.shape[-1]:
            raise ValueError(f"{tf.name}: feature dimension {x.shape[-1]} does not match the model's "
                             f"{pl.norm_mean.shape[-1]}")
        return (x - pl.norm_mean) / pl.norm_std

    def _cluster_features(self, tf: TrialFeatures) -> np.ndarray:
        if self.config.cluster_on == "position":
            return tf.p
        o = F.spatial_features(tf.p, tf.rate_hz)
        return o if self.config.cluster_on == "observation" else o[..., : 2 * F.N_P]

    def primitive_truth(self, tf: TrialFeatures) -> np.ndarray:
        """The primitive labels a trial is scored against ``(N, 2)``: K-means clusters or the trial's."""
        pl = self.primitive_layer
        if self.config.primitive_labels == "trial":
            if tf.primitive is None:
                raise ValueError(f"{tf.name}: primitive_labels='trial' needs trials with primitive labels")
            return tf.primitive
        z = (self._cluster_features(tf) - pl.p_mean) / pl.p_std
        out = np.empty((tf.n_frames, 2), int)
        for a in range(2):
            d = ((z[:, a, None, :] - pl.centres[a][None]) ** 2).sum(-1)
            out[:, a] = np.argmin(d, axis=1)
        return out

    # ---------------------------------------------------------------- primitive layer
    def fit_primitives(self, tfs: list[TrialFeatures], progress=None) -> None:
        """Train the primitive layer (K-means or labels -> windows -> one HMM per primitive)."""
        from sklearn.cluster import KMeans

        cfg = self.config
        rng = np.random.default_rng(cfg.seed)
        xs = [domain_features(tf.p, tf.rate_hz, cfg.domain) for tf in tfs]
        allx = np.concatenate(xs, axis=0)
        names_sp = F.spatial_feature_names()
        norms = []
        for a in range(2):
            names = names_sp if cfg.domain == "spatial" else tuple(
                f"psd{b}_{n}" for n in F.POSITION_FEATURES for b in range(F.N_PSD_BINS))
            norms.append(F.Normaliser.fit(allx[:, a], names, what=f"arm {a} {cfg.domain} features"))
        mean = np.stack([n.mean for n in norms])
        std = np.stack([n.std for n in norms])
        xn = [(x - mean) / std for x in xs]
        centres, p_mean, p_std = None, None, None
        if cfg.primitive_labels == "kmeans":
            allp = np.concatenate([self._cluster_features(tf) for tf in tfs], axis=0)
            p_mean, p_std = allp.mean(0), allp.std(0)
            p_std = np.where(p_std > 0, p_std, 1.0)
            centres = []
            for a in range(2):
                z = (allp[:, a] - p_mean[a]) / p_std[a]
                sub = z[rng.choice(len(z), size=min(len(z), 20000), replace=False)]
                km = KMeans(n_clusters=cfg.n_primitives, n_init=3, random_state=cfg.seed).fit(sub)
                centres.append(km.cluster_centers_)
        self.primitive_layer = PrimitiveLayer(mean, std, [], [], centres, p_mean, p_std)
        truths = [self.primitive_truth(tf) for tf in tfs]
        banks, labels, reports = [], [], []
        w = cfg.primitive_window
        for a in range(2):
            per_label: dict[int, list[np.ndarray]] = {}
            for x, tr in zip(xn, truths, strict=True):
                for lab, runs in runs_of_labels(tr[:, a], w).items():
                    per_label.setdefault(lab, []).extend(x[s:e, a] for s, e in runs)
            labs = sorted(per_label)
            if cfg.primitive_labels == "kmeans":
                missing = sorted(set(range(cfg.n_primitives)) - set(labs))
                short = max(2, cfg.primitive_states)
                for x, tr in zip(xn, truths, strict=True):  # fragmented clusters: shorter runs
                    for lab, runs in runs_of_labels(tr[:, a], short).items():
                        if lab in missing:
                            per_label.setdefault(lab, []).extend(x[s:e, a] for s, e in runs)
                if missing:
                    warn = f"arm {a}: primitives {missing} have no run of {w} frames; trained on shorter runs"
                    self._warnings.append(warn)
                labs = sorted(per_label)
                missing = sorted(set(range(cfg.n_primitives)) - set(labs))
                if missing:
                    raise ValueError(f"arm {a}: primitives {missing} have no run of {w} frames; use fewer "
                                     f"primitives (n_primitives = {cfg.n_primitives}) or a shorter window")
            if len(labs) < 2:
                raise ValueError(f"arm {a}: only {len(labs)} primitive label(s) in the training data")
            hmms, trained = [], []
            for lab in labs:
                wl = w if any(len(r) >= w for r in per_label[lab]) else max(2, cfg.primitive_states)
                seqs = training_sequences(per_label[lab], cfg.max_frames_per_primitive, wl, rng)
                try:
                    params, rep = fit_hmm(seqs, cfg.primitive_states, cfg.primitive_mix,
                                          cfg.primitive_covariance, cfg.n_iter, cfg.tol_per_frame,
                                          cfg.min_covar, seed=cfg.seed + 101 * a + lab,
                                          name=f"primitive arm {a} label {lab}")
                except ModelError as exc:
                    if cfg.primitive_labels == "kmeans":
                        raise
                    # a label too rare to train is backed off (its frames are never recognised)
                    self._warnings.append(f"arm {a}: primitive label {lab} backed off ({exc})")
                    continue
                hmms.append(params)
                trained.append(lab)
                reports.append(rep)
                if progress:
                    progress()
            if len(trained) < 2:
                raise ValueError(f"arm {a}: only {len(trained)} primitive label(s) could be trained")
            banks.append(HmmBank(hmms))
            labels.append(np.asarray(trained, int))
        self.primitive_layer.banks, self.primitive_layer.labels = banks, labels
        self.primitive_layer.reports = reports

    def primitive_scores(self, tf: TrialFeatures) -> np.ndarray:
        """Window log-likelihoods of all primitive HMMs ``(N, kL + kR)`` (nan before frame W-1)."""
        pl = self.primitive_layer
        x = self._normalised(tf)
        lb = np.concatenate([pl.banks[a].log_emission(x[:, a]) for a in range(2)], axis=1)
        pi = np.concatenate([b.pi for b in pl.banks])
        A = np.concatenate([b.A for b in pl.banks])
        w = self.config.primitive_window
        out = np.full((tf.n_frames, lb.shape[1]), np.nan)
        ends = np.arange(w - 1, tf.n_frames)
        if ends.size:
            out[w - 1:] = window_loglik(lb, pi, A, w, ends)
        return out

    def primitive_decision(self, scores: np.ndarray) -> np.ndarray:
        """Recognised primitive per arm from window log-likelihoods (eq 5.3): ``(N, 2)``, -1 unknown."""
        pl = self.primitive_layer
        k0 = len(pl.labels[0])
        out = np.full((len(scores), 2), -1, int)
        ok = np.all(np.isfinite(scores), axis=1)
        for a, sl in enumerate((slice(0, k0), slice(k0, None))):
            out[ok, a] = pl.labels[a][np.argmax(scores[ok, sl], axis=1)]
        return out

    # ---------------------------------------------------------------- subtask layer
    def subtask_frames(self, n_frames: int) -> np.ndarray:
        """Frames at which the subtask layer samples ``O_sub`` (every stride from frame W-1)."""
        return np.arange(self.config.primitive_window - 1, n_frames, self.config.subtask_stride)

    def subtask_observation_raw(self, scores: np.ndarray) -> np.ndarray:
        """Eq 5.6: O_sub = {P_L, -P_R} from window log-likelihoods ``(..., kL + kR)``.

        P are the per-frame log-likelihoods (window log-likelihood / W), each clipped from below at
        ``loglik_floor`` nats under the arm's best HMM (so a far-off model cannot dominate), then
        the right arm's are negated.
        """
        pl = self.primitive_layer
        k0 = len(pl.labels[0])
        s = scores / self.config.primitive_window
        out = np.empty_like(s)
        for sl, sign in ((slice(0, k0), 1.0), (slice(k0, None), -1.0)):
            part = s[..., sl]
            best = part.max(axis=-1, keepdims=True)
            out[..., sl] = sign * np.maximum(part, best - self.config.loglik_floor)
        return out

    def subtask_observations(self, tf: TrialFeatures, scores: np.ndarray | None = None) -> np.ndarray:
        """Normalised subtask-layer observations at :meth:`subtask_frames` ``(J, kL + kR)``."""
        if scores is None:
            scores = self.primitive_scores(tf)
        o = self.subtask_observation_raw(scores[self.subtask_frames(tf.n_frames)])
        if self.sub_mean is None:
            return o
        return (o - self.sub_mean) / self.sub_std

    def fit_subtasks(self, obs: list[np.ndarray], labels: list[np.ndarray], names: tuple[str, ...] = (),
                     progress=None) -> None:
        """Train one HMM per subtask on whole subtask segments of raw ``O_sub`` sequences."""
        cfg = self.config
        allo = np.concatenate(obs, axis=0)
        k0 = len(self.primitive_layer.labels[0])
        onames = tuple(f"P_L{i}" for i in range(k0)) + tuple(
            f"-P_R{i}" for i in range(allo.shape[1] - k0))
        nm = F.Normaliser.fit(allo, onames, what="subtask observations O_sub")
        self.sub_mean, self.sub_std = nm.mean, nm.std
        self.subtask_bank, self.subtask_labels, reps = fit_subtask_bank(
            [nm(o) for o in obs], labels, cfg.subtask_states, cfg.subtask_mix, cfg.subtask_covariance,
            cfg.n_iter, cfg.tol_per_frame, cfg.min_covar, cfg.seed, progress)
        self.subtask_names = tuple(names)
        self.reports = self.primitive_layer.reports + reps

    # ---------------------------------------------------------------- sklearn-style API
    def fit(self, trials, progress=None) -> StackedHMM:
        """Train both layers on trials with subtask labels (and primitive labels if configured)."""
        tfs = self.prepare(trials)
        has_sub = all(tf.subtask is not None for tf in tfs)
        self.fit_primitives(tfs, progress)
        self.input_dim = int(self.primitive_layer.norm_mean.shape[-1])
        if not has_sub:
            self.reports = list(self.primitive_layer.reports)
            return self
        obs, labs = [], []
        for tf in tfs:
            if tf.n_frames < self.config.min_frames:
                continue
            obs.append(self.subtask_observation_raw(self.primitive_scores(tf)[
                self.subtask_frames(tf.n_frames)]))
            labs.append(tf.subtask[self.subtask_frames(tf.n_frames)])
        if not obs:
            raise ValueError(f"no training trial is long enough for the subtask window "
                             f"({self.config.min_frames} frames)")
        names = getattr(getattr(trials[0], "meta", None), "subtask_names", ())
        self.fit_subtasks(obs, labs, names, progress)
        return self

    def _check_fitted(self):
        if self.primitive_layer is None:
            raise ValueError("the model is not fitted: call fit() or load() first")

    def predict_one(self, trial) -> Recognition:
        """Recognise primitives and subtasks of one trial, frame by frame (causal, like online)."""
        self._check_fitted()
        tf = self.prepare([trial])[0]
        scores = self.primitive_scores(tf)
        prim = self.primitive_decision(scores)
        n = tf.n_frames
        if self.subtask_bank is None:
            return Recognition(prim, scores, np.full(n, -1), np.zeros((n, 0)), np.zeros(0, int))
        frames = self.subtask_frames(n)
        o = self.subtask_observations(tf, scores)
        ll = subtask_window_scores(self.subtask_bank, o, self.config.subtask_samples)
        post = np.full((n, self.subtask_bank.n_hmm), 1.0 / self.subtask_bank.n_hmm)
        sub = np.full(n, -1)
        for j, f in enumerate(frames):
            if np.isfinite(ll[j, 0]):
                nxt = frames[j + 1] if j + 1 < len(frames) else n
                p = np.exp(ll[j] - ll[j].max())
                post[f:nxt] = p / p.sum()
                sub[f:nxt] = self.subtask_labels[np.argmax(ll[j])]
        return Recognition(prim, scores, sub, post, frames)

    def predict(self, trials) -> list[Recognition]:
        """:meth:`predict_one` for each trial."""
        return [self.predict_one(t) for t in trials]

    def score(self, trials) -> dict:
        """Recognition figures (fractions) per test trial and their mean and std.

        ``frame_accuracy`` (the headline): primitive decisions right over every labelled frame
        (frames before the first full window count as unrecognised, i.e. wrong).
        ``primitive_rate`` is the window-purity rate of the thesis: frames whose ``W``-frame window
        lies in one primitive; subtask rate: subtask samples whose window lies in one subtask.
        A test label that was never trained is not an error: its frames count as wrong and the
        labels are listed in ``untrained_labels``.
        """
        from iras_drake.recognition import metrics as M

        self._check_fitted()
        tfs = self.prepare(trials)
        truths, untrained = [], []
        for tf in tfs:
            truth = self.primitive_truth(tf)
            for a in range(2):
                known = set(self.primitive_layer.labels[a].tolist())
                unknown = set(np.unique(truth[:, a]).tolist()) - known - {-1}
                if unknown:
                    untrained.append(f"{tf.name}: arm {a} primitive label(s) {sorted(unknown)} never trained")
            if self.subtask_bank is not None and tf.subtask is not None:
                unknown = set(np.unique(tf.subtask).tolist()) - set(self.subtask_labels.tolist()) - {-1}
                if unknown:
                    untrained.append(f"{tf.name}: subtask label(s) {sorted(unknown)} never trained")
            truths.append(truth)
        prim_rates, sub_rates, acc = [], [], []
        for tf, truth in zip(tfs, truths, strict=True):
            rec = self.predict_one(tf)
            rates = []
            for a in range(2):
                m = pure_window_mask(truth[:, a], self.config.primitive_window)
                rates.append(float(np.mean(rec.primitive[m, a] == truth[m, a])) if m.any() else np.nan)
            prim_rates.append(rates)
            acc.append([M.frame_accuracy(rec.primitive[:, a], truth[:, a]) for a in range(2)])
            if self.subtask_bank is not None and tf.subtask is not None:
                sub_rates.append(subtask_rate(rec.subtask[rec.subtask_frames], tf.subtask[rec.subtask_frames],
                                              self.config.subtask_samples))
        pr = np.asarray(prim_rates, float)
        fa = np.asarray(acc, float)
        out = {"frame_accuracy": {"left": _ms(fa[:, 0]), "right": _ms(fa[:, 1])},
               "primitive_rate": {"left": _ms(pr[:, 0]), "right": _ms(pr[:, 1])},
               "primitive_rates": pr.tolist(), "untrained_labels": untrained}
        if sub_rates:
            out["subtask_rate"] = _ms(np.asarray(sub_rates))
            out["subtask_rates"] = list(map(float, sub_rates))
        return out

    # ---------------------------------------------------------------- persistence
    def save(self, path: str | Path) -> Path:
        """Write ``<path>.json`` (config, labels, reports, schema version) and ``<path>.npz`` (arrays)."""
        self._check_fitted()
        path = Path(path)
        base = path.with_suffix("") if path.suffix in (".json", ".npz") else path
        pl = self.primitive_layer
        arrays: dict[str, np.ndarray] = {"norm_mean": pl.norm_mean, "norm_std": pl.norm_std,
                                         "organ_point": self._organ_point()}
        if pl.centres is not None:
            for a in range(2):
                arrays[f"centres{a}"] = pl.centres[a]
            arrays["p_mean"], arrays["p_std"] = pl.p_mean, pl.p_std
        for a in range(2):
            arrays[f"plabels{a}"] = pl.labels[a]
            for i, h in enumerate(pl.banks[a].hmms):
                arrays.update(h.arrays(f"prim{a}_{i}_"))
        meta = {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, "config": to_dict(self.config),
                "n_primitive_hmms": [len(pl.labels[0]), len(pl.labels[1])],
                "subtask_names": list(self.subtask_names), "has_subtask_layer": self.subtask_bank is not None,
                "reports": [r.to_dict() for r in self.reports]}
        if self.subtask_bank is not None:
            arrays["sub_mean"], arrays["sub_std"] = self.sub_mean, self.sub_std
            arrays["sublabels"] = self.subtask_labels
            for i, h in enumerate(self.subtask_bank.hmms):
                arrays.update(h.arrays(f"sub_{i}_"))
        base.parent.mkdir(parents=True, exist_ok=True)
        np.savez(base.with_suffix(".npz"), **{k: np.asarray(v) for k, v in arrays.items()})
        base.with_suffix(".json").write_text(json.dumps(meta, indent=1))
        return base.with_suffix(".json")

    @classmethod
    def load(cls, path: str | Path) -> StackedHMM:
        """Read a model written by :meth:`save` (no pickle: arrays with ``allow_pickle=False``).

        Anything malformed is a :class:`~iras_drake.errors.ModelError` naming the file and the
        field, before any work: schema, missing arrays, non-finite values, probabilities that do not
        sum to 1, covariances that are not positive definite, a zero normalisation scale."""
        path = Path(path)
        base = path.with_suffix("") if path.suffix in (".json", ".npz") else path
        jp, npz = base.with_suffix(".json"), base.with_suffix(".npz")
        for p in (jp, npz):
            if not p.is_file():
                raise ModelError("model file does not exist", file=p)
        meta = read_json(jp, ModelError)
        if not isinstance(meta, dict):
            raise ModelError("must be a JSON object", file=jp, value=type(meta).__name__)
        if meta.get("schema") != SCHEMA:
            raise ModelError(f"expected {SCHEMA!r}", file=jp, field="schema", value=meta.get("schema"))
        if meta.get("schema_version") != SCHEMA_VERSION:
            raise ModelError(f"this code reads {SCHEMA_VERSION}", file=jp, field="schema_version",
                             value=meta.get("schema_version"))
        try:
            model = cls(from_dict(RecognitionConfig, meta.get("config")))
        except ConfigError as exc:
            raise ModelError(f"config: {exc}", file=jp) from None
        arr = load_npz(npz, ModelError)
        with guard(ModelError, npz, "recogniser"):
            centres = [arr["centres0"], arr["centres1"]] if "centres0" in arr else None
            banks, labels = [], []
            for a in range(2):
                k = int(meta["n_primitive_hmms"][a])
                if not 1 <= k <= 1000:
                    raise ModelError("must be in [1, 1000]", file=jp, field=f"n_primitive_hmms[{a}]", value=k)
                hmms = [HmmParams.from_arrays(arr, f"prim{a}_{i}_") for i in range(k)]
                for i, h in enumerate(hmms):
                    check_hmm_params(h, f"prim{a}_{i}", npz)
                banks.append(HmmBank(hmms))
                labels.append(numeric(arr[f"plabels{a}"], f"plabels{a}", ModelError, npz).astype(int))
            for name in ("norm_mean", "norm_std", "organ_point", "p_mean", "p_std", "centres0", "centres1"):
                if name in arr:
                    numeric(arr[name], name, ModelError, npz)
            for name in ("norm_std", "p_std"):
                if name in arr and (np.asarray(arr[name]) <= 0).any():
                    raise ModelError("must be > 0 (a normalisation scale)", file=npz, field=name)
            model.primitive_layer = PrimitiveLayer(arr["norm_mean"], arr["norm_std"], banks, labels, centres,
                                                   arr.get("p_mean"), arr.get("p_std"))
            model.organ_point = arr["organ_point"]
            model.input_dim = int(arr["norm_mean"].shape[-1])
            model.reports = [FitReport(**r) for r in meta.get("reports", [])]
            model.subtask_names = tuple(str(x) for x in meta.get("subtask_names", ()))
            if meta.get("has_subtask_layer"):
                labs = numeric(arr["sublabels"], "sublabels", ModelError, npz).astype(int)
                subs = [HmmParams.from_arrays(arr, f"sub_{i}_") for i in range(len(labs))]
                for i, h in enumerate(subs):
                    check_hmm_params(h, f"sub_{i}", npz)
                model.subtask_bank = HmmBank(subs)
                model.subtask_labels = labs
                model.sub_mean = numeric(arr["sub_mean"], "sub_mean", ModelError, npz)
                model.sub_std = numeric(arr["sub_std"], "sub_std", ModelError, npz)
                if (model.sub_std <= 0).any():
                    raise ModelError("must be > 0 (a normalisation scale)", file=npz, field="sub_std")
        return model

    def fit_problems(self) -> list[str]:
        """Human-readable list of non-converged fits and repaired covariances."""
        out = list(self._warnings)
        for r in self.reports:
            if not r.converged:
                out.append(f"{r.name}: not converged ({r.reason})")
            if r.floored_covariances:
                out.append(f"{r.name}: {r.floored_covariances} degenerate covariance(s) floored")
        return out


def _ms(x: np.ndarray) -> dict:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return {"mean": float(x.mean()) if x.size else float("nan"),
            "std": float(x.std()) if x.size else float("nan"), "n": int(x.size)}


def fit_subtask_bank(obs: list[np.ndarray], labels: list[np.ndarray], n_states: int, n_mix: int,
                     covariance: str, n_iter: int, tol_per_frame: float, min_covar: float, seed: int,
                     progress=None, max_sequences: int = 12) -> tuple[HmmBank, np.ndarray, list[FitReport]]:
    """One HMM per subtask label, trained on every labelled segment (the whole subtask) of ``obs``.

    Segments beyond ``max_sequences`` are joined end to end (in order) into that many sequences.
    """
    segs: dict[int, list[np.ndarray]] = {}
    for o, lab in zip(obs, labels, strict=True):
        s = 0
        while s < len(lab):
            e = s
            while e + 1 < len(lab) and lab[e + 1] == lab[s]:
                e += 1
            if lab[s] >= 0 and e - s + 1 >= 2:
                segs.setdefault(int(lab[s]), []).append(o[s:e + 1])
            s = e + 1
    labs = sorted(segs)
    if len(labs) < 2:
        raise ValueError(f"subtask layer: only {len(labs)} subtask label(s) in the training data")
    hmms, reps = [], []
    for lab in labs:
        seq = segs[lab]
        if len(seq) > max_sequences:  # hmmlearn's cost grows with the number of sequences
            groups = np.array_split(np.arange(len(seq)), max_sequences)
            seq = [np.concatenate([seq[i] for i in g]) for g in groups]
        p, r = fit_hmm(seq, n_states, n_mix, covariance, n_iter, tol_per_frame, min_covar,
                       seed=seed + 7 * lab, name=f"subtask {lab}")
        hmms.append(p)
        reps.append(r)
        if progress:
            progress()
    return HmmBank(hmms), np.asarray(labs, int), reps


def subtask_window_scores(bank: HmmBank, obs: np.ndarray, n_samples: int) -> np.ndarray:
    """Window log-likelihoods of every subtask HMM at every subtask sample ``(J, S)`` (nan before)."""
    out = np.full((len(obs), bank.n_hmm), np.nan)
    ends = np.arange(n_samples - 1, len(obs))
    if ends.size:
        out[n_samples - 1:] = window_loglik(bank.log_emission(obs), bank.pi, bank.A, n_samples, ends)
    return out


def subtask_rate(pred: np.ndarray, truth: np.ndarray, n_samples: int) -> float:
    """Fraction of subtask samples recognised correctly among those whose window is one subtask."""
    m = pure_window_mask(truth, n_samples) & (pred >= 0)
    return float(np.mean(pred[m] == truth[m])) if m.any() else float("nan")

