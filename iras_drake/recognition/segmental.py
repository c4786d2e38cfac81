"""A recogniser that competes on kinematics: discriminative window posteriors decoded with a gesture
grammar and a duration model (a hybrid, explicit-duration HMM), offline and causal.

1. Features (:mod:`iras_drake.recognition.kinematic`): set-up-invariant, normalised per trial
   (offline) or by running statistics (causal).
2. Context: means of the normalised features over several spans around frame ``t``
   (:func:`~iras_drake.recognition.kinematic.window_means`; past and future offline, past only in
   the causal variant), in seconds so that any rate gives the same windows.
3. Window posteriors ``P(g | x_t)``: a multinomial logistic regression (scikit-learn) on the
   context, trained on every labelled frame of the training trials (every ``train_stride``-th).
4. Emissions: the hybrid scaled likelihood ``lambda (log P(g | x_t) - log P(g))`` (Bourlard and
   Morgan's posterior / prior); ``lambda`` < 1 accounts for overlapping windows (consecutive
   frames are not independent) and is chosen by cross-validation inside the training subjects.
5. Decoding (:class:`GrammarDecoder`): each gesture is a left-to-right chain of ``n_g`` states
   with a common stay probability, which gives a negative-binomial duration with the mean and
   variance of that gesture's training segments; chains are joined by the gesture grammar (the
   first-gesture distribution and the gesture-to-gesture transition probabilities counted on the
   training transcriptions, smoothed). Offline: Viterbi over the whole trial. Causal: the scaled
   forward filter, deciding each frame from the past only (:mod:`iras_drake.recognition.online`).

Labels too rare to train (fewer than ``min_train_frames`` labelled frames or no segment in the
training trials) are backed off: left out of training and decoding, and reported in
:attr:`SegmentalRecognizer.backed_off`; their test frames still count (as errors).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from iras_drake.recognition import kinematic as K
from iras_drake.recognition import metrics as M

#: Offline context spans, s (relative to the frame): past, around, future.
OFFLINE_SPANS_S: tuple[tuple[float, float], ...] = (
    (-2.0, -1.0), (-1.0, -0.4), (-0.4, -0.1), (-0.1, 0.1), (0.1, 0.4), (0.4, 1.0), (1.0, 2.0))
#: Causal context spans, s (past only).
CAUSAL_SPANS_S: tuple[tuple[float, float], ...] = (
    (-3.0, -1.5), (-1.5, -0.7), (-0.7, -0.3), (-0.3, -0.1), (-0.1, 0.0), (0.0, 0.0))


@dataclass
class SegmentalConfig:
    """Configuration of :class:`SegmentalRecognizer` (defaults used by the benchmark)."""

    causal: bool = False
    #: inverse regularisation of the logistic regression
    C: float = 0.5
    #: every k-th labelled frame trains the classifier
    train_stride: int = 6
    #: stopping tolerance of the classifier's solver (lbfgs)
    tol: float = 1e-3
    #: candidates for the emission weight lambda (chosen by inner cross-validation)
    emission_weights: tuple[float, ...] = (0.03, 0.06, 0.12, 0.25, 0.5, 1.0)
    #: most chain states per gesture (duration model)
    max_stages: int = 8
    #: additive smoothing of the grammar counts (per transition)
    grammar_smoothing: float = 0.5
    #: inner cross-validation folds over the training groups (subjects)
    inner_folds: int = 3
    #: a label with fewer labelled training frames is backed off
    min_train_frames: int = 30
    max_iter: int = 100
    #: offline decoding runs at about this rate (emissions summed over blocks of frames), Hz
    decode_hz: float = 10.0
    seed: int = 0

    def decode_step(self, rate_hz: float) -> int:
        """Frames per decoding block (1 in the causal variant: no look-ahead)."""
        return 1 if self.causal else max(int(round(rate_hz / self.decode_hz)), 1)

    def spans(self, rate_hz: float) -> tuple[tuple[int, int], ...]:
        """Context spans in frames at ``rate_hz``."""
        base = CAUSAL_SPANS_S if self.causal else OFFLINE_SPANS_S
        return tuple((int(round(a * rate_hz)), int(round(b * rate_hz))) for a, b in base)


@dataclass
class RecTrial:
    """One trial reduced to what recognition needs."""

    name: str
    subject: str
    trial_number: int
    task: str
    rate_hz: float
    features: np.ndarray  # (N, d) raw set-up-invariant features
    labels: np.ndarray  # (N,) global label indices, -1 unlabelled

    @property
    def n_frames(self) -> int:
        """Frames."""
        return int(len(self.labels))


def context_features(x: np.ndarray, rate_hz: float, cfg: SegmentalConfig,
                     prior_var: np.ndarray | None = None) -> np.ndarray:
    """Normalised context features of one trial's raw features ``x (N, d)``."""
    if cfg.causal:
        z = K.RunningNormaliser(x.shape[1], prior_var=prior_var).transform(x)
    else:
        z = K.normalise_trial(x)
    return K.window_means(z, cfg.spans(rate_hz))


# --- the decoder ----------------------------------------------------------------------------------


class GrammarDecoder:
    """Gesture grammar + negative-binomial durations as an expanded-state HMM (module docstring).

    ``classes``: the label indices it decodes (columns of the emission matrix, in order).
    """

    def __init__(self, classes: np.ndarray, start: np.ndarray, trans: np.ndarray, stages: np.ndarray,
                 stay: np.ndarray):
        self.classes = np.asarray(classes, int)
        self.start = np.asarray(start, float)
        self.trans = np.asarray(trans, float)
        self.stages = np.asarray(stages, int)
        self.stay = np.asarray(stay, float)
        g = len(self.classes)
        self.owner = np.repeat(np.arange(g), self.stages)  # state -> class position
        self.first = np.concatenate([[0], np.cumsum(self.stages)[:-1]])
        self.last = self.first + self.stages - 1
        s = int(self.stages.sum())
        a = np.zeros((s, s))
        for k in range(g):
            p = self.stay[k]
            for j in range(self.first[k], self.last[k] + 1):
                a[j, j] = p
                if j < self.last[k]:
                    a[j, j + 1] = 1.0 - p
            a[self.last[k], self.first] += (1.0 - p) * self.trans[k]
        self.A = a
        pi = np.zeros(s)
        pi[self.first] = self.start
        self.pi = pi
        with np.errstate(divide="ignore"):
            self.logA = np.log(a)
            self.logpi = np.log(pi)

    @classmethod
    def fit(cls, label_seqs: list[np.ndarray], classes: np.ndarray, max_stages: int = 8,
            smoothing: float = 0.5) -> GrammarDecoder:
        """Start, transition and duration statistics of the labelled segments of ``label_seqs``."""
        classes = np.asarray(classes, int)
        pos = {int(c): i for i, c in enumerate(classes)}
        g = len(classes)
        start = np.full(g, smoothing)
        trans = np.full((g, g), smoothing)
        np.fill_diagonal(trans, 0.0)
        durs: list[list[int]] = [[] for _ in range(g)]
        for lab in label_seqs:
            segs = [s for s in M.segments(lab) if s[0] >= 0]
            segs = [s for s in segs if s[0] in pos]
            if not segs:
                continue
            start[pos[segs[0][0]]] += 1.0
            for a, b in zip(segs[:-1], segs[1:], strict=True):
                if a[0] != b[0]:
                    trans[pos[a[0]], pos[b[0]]] += 1.0
            for lab_, s, e in segs:
                durs[pos[lab_]].append(e - s)
        start /= start.sum()
        trans /= trans.sum(axis=1, keepdims=True)
        stages = np.ones(g, int)
        stay = np.zeros(g)
        all_d = [d for ds in durs for d in ds] or [30]
        for k in range(g):
            d = np.asarray(durs[k] if len(durs[k]) else all_d, float)
            mu = max(float(d.mean()), 1.0)
            var = float(d.var()) if d.size > 1 else mu * mu / 4.0
            n = int(np.clip(round(mu * mu / max(var + mu, 1e-9)), 1, max_stages))
            n = min(n, max(int(mu), 1))
            stages[k] = n
            stay[k] = float(np.clip(1.0 - n / mu, 0.0, 0.999))
        return cls(classes, start, trans, stages, stay)

    def viterbi(self, log_e: np.ndarray) -> np.ndarray:
        """Most likely class sequence ``(N,)`` (label indices) for emissions ``(N, G)``; emissions
        ``(B, N, G)`` decode B alternatives at once (``(B, N)``)."""
        le = np.asarray(log_e, float)
        single = le.ndim == 2
        le = le[None] if single else le
        le = le[:, :, self.owner]  # (B, N, S)
        b, n, s = le.shape
        back = np.empty((n, b, s), np.int32)
        delta = self.logpi[None] + le[:, 0]
        for t in range(1, n):
            cand = delta[:, :, None] + self.logA[None]
            bt = np.argmax(cand, axis=1)
            back[t] = bt
            delta = cand.max(axis=1) + le[:, t]  # the value at bt
        path = np.empty((b, n), np.int64)
        path[:, -1] = np.argmax(delta, axis=1)
        rows = np.arange(b)
        for t in range(n - 1, 0, -1):
            path[:, t - 1] = back[t, rows, path[:, t]]
        out = self.classes[self.owner[path]]
        return out[0] if single else out

    def filter(self, log_e: np.ndarray) -> np.ndarray:
        """Causal class posteriors ``(N, G)`` by the scaled forward recursion (past frames only);
        emissions ``(B, N, G)`` give ``(B, N, G)``."""
        le = np.asarray(log_e, float)
        single = le.ndim == 2
        le = le[None] if single else le
        le = le[:, :, self.owner]
        b, n, s = le.shape
        g = len(self.classes)
        onehot = np.zeros((s, g))
        onehot[np.arange(s), self.owner] = 1.0
        alpha = np.empty((b, n, s))
        prior = np.broadcast_to(self.pi, (b, s))
        for t in range(n):
            v = le[:, t] + np.log(np.maximum(prior, 1e-300))
            v = np.exp(v - v.max(axis=1, keepdims=True))
            a = v / v.sum(axis=1, keepdims=True)
            alpha[:, t] = a
            prior = a @ self.A
        out = alpha @ onehot
        return out[0] if single else out

    def arrays(self) -> dict[str, np.ndarray]:
        """Parameters as arrays (saved form)."""
        return {"classes": self.classes, "start": self.start, "trans": self.trans, "stages": self.stages,
                "stay": self.stay}


# --- the recogniser -------------------------------------------------------------------------------


@dataclass
class FitNotes:
    """What one fit chose and saw (for the report; names of trials only, never their data)."""

    emission_weight: float = float("nan")
    inner_scores: dict[str, float] = field(default_factory=dict)
    backed_off: dict[str, int] = field(default_factory=dict)
    selection_trials: list[str] = field(default_factory=list)
    inner_folds: list[list[str]] = field(default_factory=list)
    #: classifier fits that stopped at the iteration cap (counted, not printed)
    classifier_fits: int = 0
    classifier_not_converged: int = 0


class SegmentalRecognizer:
    """Fit on training trials (:class:`RecTrial`), predict label sequences of others."""

    def __init__(self, config: SegmentalConfig | None = None, label_names: tuple[str, ...] = ()):
        self.config = config or SegmentalConfig()
        self.label_names = tuple(label_names)
        self.notes = FitNotes()
        #: the training trials' data rate, Hz (durations of the decoder are counted in its frames)
        self.rate_hz: float | None = None
        #: what the saved file recorded about the model (e.g. ``labels``: the label layer)
        self.info: dict = {}

    # -- pieces --

    def _context(self, t: RecTrial) -> np.ndarray:
        return context_features(t.features, t.rate_hz, self.config, self._prior_var)

    def _fit_classifier(self, trials: list[RecTrial], classes: np.ndarray):
        from sklearn.linear_model import LogisticRegression

        from iras_drake.threads import pinned

        cfg = self.config
        xs, ys = [], []
        keep = set(int(c) for c in classes)
        for t in trials:
            z = self._context(t)
            idx = np.flatnonzero(np.isin(t.labels, list(keep)))[:: cfg.train_stride]
            xs.append(z[idx])
            ys.append(t.labels[idx])
        x, y = np.concatenate(xs), np.concatenate(ys)
        mean, sd = x.mean(0), x.std(0)
        sd = np.where(sd > 1e-12, sd, 1.0)
        with pinned(), np.errstate(all="ignore"):
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # lbfgs iteration cap: counted via n_iter_ below
                clf = LogisticRegression(C=cfg.C, max_iter=cfg.max_iter, tol=cfg.tol, random_state=cfg.seed)
                clf.fit((x - mean) / sd, y)
        self._fits = getattr(self, "_fits", [0, 0])
        self._fits[0] += 1
        self._fits[1] += int(np.max(clf.n_iter_) >= cfg.max_iter)
        prior = np.array([np.mean(y == c) for c in clf.classes_])
        return {"coef": clf.coef_.copy(), "intercept": clf.intercept_.copy(), "mean": mean, "sd": sd,
                "classes": clf.classes_.astype(int), "log_prior": np.log(np.maximum(prior, 1e-12))}

    @staticmethod
    def _log_posterior(clf: dict, z: np.ndarray) -> np.ndarray:
        s = ((z - clf["mean"]) / clf["sd"]) @ clf["coef"].T + clf["intercept"]
        if s.shape[1] == 1:  # binary logistic regression
            s = np.concatenate([-s / 2, s / 2], axis=1)
        s = s - s.max(axis=1, keepdims=True)
        return s - np.log(np.exp(s).sum(axis=1, keepdims=True))

    def _emissions(self, clf: dict, t: RecTrial, weight: float) -> np.ndarray:
        return weight * (self._log_posterior(clf, self._context(t)) - clf["log_prior"])

    def _trainable(self, trials: list[RecTrial]) -> tuple[np.ndarray, dict[str, int]]:
        counts: dict[int, int] = {}
        for t in trials:
            v, c = np.unique(t.labels[t.labels >= 0], return_counts=True)
            for a, b in zip(v, c, strict=True):
                counts[int(a)] = counts.get(int(a), 0) + int(b)
        ok = np.array(sorted(k for k, c in counts.items() if c >= self.config.min_train_frames), int)
        rare = {self._name(k): c for k, c in sorted(counts.items()) if c < self.config.min_train_frames}
        return ok, rare

    def _name(self, k: int) -> str:
        return self.label_names[k] if 0 <= k < len(self.label_names) else str(k)

    def _decode(self, dec: GrammarDecoder, clf: dict, t: RecTrial, weight) -> np.ndarray:
        """Labels ``(N,)`` for one emission weight, or ``(B, N)`` for a sequence of weights."""
        w = np.atleast_1d(np.asarray(weight, float))
        base = self._log_posterior(clf, self._context(t)) - clf["log_prior"]
        e = w[:, None, None] * base[None]
        out = self._decode_emissions(dec, clf, t, e)
        return out[0] if np.ndim(weight) == 0 else out

    def _decode_emissions(self, dec: GrammarDecoder, clf: dict, t: RecTrial, e: np.ndarray) -> np.ndarray:
        # columns of the classifier in the decoder's class order
        col = {int(c): i for i, c in enumerate(clf["classes"])}
        e = e[..., [col[int(c)] for c in dec.classes]]  # (B, N, G)
        if self.config.causal:
            return dec.classes[np.argmax(dec.filter(e), axis=-1)]
        st = self.config.decode_step(t.rate_hz)
        b, n, g = e.shape
        if st > 1:  # blocks of st frames: summed emissions, durations counted in blocks
            pad = (-n) % st
            e = np.concatenate([e, np.repeat(e[:, -1:], pad, axis=1)], axis=1).reshape(b, -1, st, g).sum(2)
            return np.repeat(dec.viterbi(e), st, axis=1)[:, :n]
        return dec.viterbi(e)

    def _fit_decoder(self, trials: list[RecTrial], classes: np.ndarray) -> GrammarDecoder:
        cfg = self.config
        seqs = [t.labels[:: cfg.decode_step(t.rate_hz)] for t in trials]
        return GrammarDecoder.fit(seqs, classes, cfg.max_stages, cfg.grammar_smoothing)

    # -- fit / predict --

    def fit(self, trials: list[RecTrial], groups: list[str] | None = None) -> SegmentalRecognizer:
        """Fit on ``trials``; the emission weight is chosen by ``inner_folds``-fold CV over ``groups``
        (one group name per trial, default its subject), inside these trials only."""
        from iras_drake.errors import DatasetError

        cfg = self.config
        if not trials:
            raise DatasetError("no training trials", field="recognition")
        groups = [t.subject for t in trials] if groups is None else list(groups)
        self._prior_var = None
        if cfg.causal:  # running normalisation starts from the training trials' per-trial variance
            self._prior_var = np.mean([np.var(t.features, axis=0) for t in trials], axis=0)
            self._prior_var = np.where(self._prior_var > 1e-12, self._prior_var, 1.0)
        self._fits = [0, 0]
        rates = sorted({float(t.rate_hz) for t in trials})
        self.rate_hz = rates[0] if len(rates) == 1 else None
        classes, rare = self._trainable(trials)
        if len(classes) < 2:
            raise DatasetError(f"only {len(classes)} label(s) with >= {cfg.min_train_frames} training "
                               "frames", field="labels", value=sorted(rare))
        notes = FitNotes(backed_off=rare, selection_trials=[t.name for t in trials])
        uniq = sorted(set(groups))
        rng = np.random.default_rng(cfg.seed)
        order = [uniq[i] for i in rng.permutation(len(uniq))]
        k = min(cfg.inner_folds, len(order))
        weights = list(cfg.emission_weights)
        if k >= 2 and len(weights) > 1:
            scores = np.zeros(len(weights))
            for f in range(k):
                held = set(order[f::k])
                tr = [t for t, g in zip(trials, groups, strict=True) if g not in held]
                va = [t for t, g in zip(trials, groups, strict=True) if g in held]
                notes.inner_folds.append(sorted(t.name for t in va))
                cls_in, _ = self._trainable(tr)
                if len(cls_in) < 2 or not va:
                    continue
                clf = self._fit_classifier(tr, cls_in)
                dec = self._fit_decoder(tr, clf["classes"])
                c = np.zeros(len(weights))
                n = 0
                for t in va:
                    preds = self._decode(dec, clf, t, weights)
                    for i in range(len(weights)):
                        c[i] += M.frame_counts(preds[i], t.labels)[0]
                    n += int(np.sum(t.labels >= 0))
                scores += c / max(n, 1) / k
            best = int(np.argmax(scores))
            notes.inner_scores = {f"{w:g}": float(s) for w, s in zip(weights, scores, strict=True)}
        else:
            best = 0
        notes.emission_weight = float(weights[best])
        self.clf = self._fit_classifier(trials, classes)
        self.decoder = self._fit_decoder(trials, self.clf["classes"])
        notes.classifier_fits, notes.classifier_not_converged = self._fits
        self.notes = notes
        return self

    def predict(self, trial: RecTrial) -> np.ndarray:
        """Label per frame ``(N,)`` (global label indices). The causal variant steps
        :class:`iras_drake.recognition.online.CausalRecognizer` through the trial frame by frame:
        the same law the Diagram's segmental estimator runs (its batch filter, equal, serves the
        inner cross-validation)."""
        if self.config.causal:
            from iras_drake.recognition.online import CausalRecognizer

            return CausalRecognizer(self, trial.rate_hz).run_features(trial.features)
        return self._decode(self.decoder, self.clf, trial, self.notes.emission_weight)

    # -- saved form --

    def save(self, path: str | Path, info: dict | None = None) -> Path:
        """``<path>.npz`` with the arrays and a JSON header (schema, version, config, labels); no pickle."""
        path = Path(path)
        path = path if path.suffix == ".npz" else path.with_name(path.name + ".npz")
        header = {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, "config": asdict(self.config),
                  "label_names": list(self.label_names), "emission_weight": self.notes.emission_weight,
                  "backed_off": self.notes.backed_off, "rate_hz": self.rate_hz,
                  "info": {**self.info, **(info or {})}}
        arrays = {f"clf/{k}": np.asarray(v) for k, v in self.clf.items()}
        arrays.update({f"dec/{k}": v for k, v in self.decoder.arrays().items()})
        if self._prior_var is not None:
            arrays["prior_var"] = self._prior_var
        arrays["header"] = np.frombuffer(json.dumps(header).encode(), np.uint8)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> SegmentalRecognizer:
        """Read :meth:`save`'s file (``allow_pickle=False``); a wrong file is a ModelError."""
        from iras_drake.errors import ModelError

        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                d = {k: z[k] for k in z.files}
            header = json.loads(bytes(d["header"]).decode())
        except (OSError, KeyError, ValueError) as exc:
            raise ModelError(f"not a recogniser file ({exc})", file=path) from None
        if header.get("schema") != SCHEMA or int(header.get("schema_version", 0)) > SCHEMA_VERSION:
            raise ModelError(f"expected {SCHEMA} version <= {SCHEMA_VERSION}", file=path, field="schema",
                             value=header.get("schema"))
        cfgd = dict(header["config"])
        cfgd["emission_weights"] = tuple(cfgd["emission_weights"])
        m = cls(SegmentalConfig(**cfgd), tuple(header["label_names"]))
        m.clf = {k[4:]: v for k, v in d.items() if k.startswith("clf/")}
        dec = {k[4:]: v for k, v in d.items() if k.startswith("dec/")}
        m.decoder = GrammarDecoder(dec["classes"], dec["start"], dec["trans"], dec["stages"], dec["stay"])
        m._prior_var = d.get("prior_var")
        m.notes = FitNotes(emission_weight=float(header["emission_weight"]), backed_off=header["backed_off"])
        m.rate_hz = None if header.get("rate_hz") is None else float(header["rate_hz"])
        m.info = dict(header.get("info") or {})
        return m


SCHEMA = "iras-segmental-recogniser"
SCHEMA_VERSION = 1
