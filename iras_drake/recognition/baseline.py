"""The plain-HMM baseline of the recognition benchmark (fixed configuration, no selection).

One hmmlearn GaussianHMM per label (3 states, full covariance) trained on that label's segments
of the training trials, on the same per-trial normalised features as the recogniser, sampled at
6 Hz (every ``rate / 6``-th frame); each frame is labelled by the HMM of highest log-likelihood
over the 10 samples at 6 Hz ending at that frame (fewer at a trial's start). Fits go through the
project's one hmmlearn wrapper (:func:`iras_drake.recognition.hmm.fit_hmm`); a label too rare to
fit (fewer than 2 x states samples) is backed off and reported.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from iras_drake.recognition import kinematic as K
from iras_drake.recognition import metrics as M
from iras_drake.recognition.hmm import FitTally, GuardPolicy, HmmBank, fit_hmm, window_loglik


@dataclass
class BaselineConfig:
    """The benchmark's fixed baseline configuration."""

    n_states: int = 3
    rate_hz: float = 6.0
    window: int = 10
    n_iter: int = 20
    tol_per_frame: float = 1e-3
    min_covar: float = 1e-3
    seed: int = 0


@dataclass
class GestureHmmBaseline:
    """Fit one HMM per label; :meth:`predict` labels every frame."""

    config: BaselineConfig = field(default_factory=BaselineConfig)
    label_names: tuple[str, ...] = ()

    def _step(self, rate_hz: float) -> int:
        return max(int(round(rate_hz / self.config.rate_hz)), 1)

    def fit(self, trials, tally: FitTally | None = None) -> GestureHmmBaseline:
        """``trials``: :class:`~iras_drake.recognition.segmental.RecTrial` objects."""
        cfg = self.config
        self.tally = tally if tally is not None else FitTally()
        segs: dict[int, list[np.ndarray]] = {}
        for t in trials:
            z = K.normalise_trial(t.features)
            st = self._step(t.rate_hz)
            for lab, s, e in M.segments(t.labels):
                if lab >= 0:
                    seq = z[s:e:st]
                    if len(seq) >= 1:
                        segs.setdefault(lab, []).append(seq)
        hmms, labels, self.backed_off = [], [], {}
        pol = GuardPolicy(min_covar=cfg.min_covar, tol_per_frame=cfg.tol_per_frame, n_iter=cfg.n_iter)
        for lab in sorted(segs):
            n = sum(len(s) for s in segs[lab])
            if n < 2 * cfg.n_states:
                self.backed_off[self._name(lab)] = n
                continue
            p, _ = fit_hmm(segs[lab], cfg.n_states, 1, "full", policy=pol, seed=cfg.seed + lab,
                           name=f"baseline {self._name(lab)}", tally=self.tally)
            hmms.append(p)
            labels.append(lab)
        self.bank = HmmBank(hmms)
        self.labels = np.asarray(labels, int)
        return self

    def _name(self, k: int) -> str:
        return self.label_names[k] if 0 <= k < len(self.label_names) else str(k)

    def predict(self, trial) -> np.ndarray:
        """Label of every frame ``(N,)``: best HMM on the last ``window`` samples at 6 Hz."""
        cfg = self.config
        z = K.normalise_trial(trial.features)
        st = self._step(trial.rate_hz)
        n = len(z)
        out = np.empty(n, np.int64)
        for r in range(st):
            y = z[r::st]
            if not len(y):
                continue
            lb = self.bank.log_emission(y)
            m = len(y)
            ll = np.empty((m, self.bank.n_hmm))
            w = cfg.window
            if m >= w:
                ends = np.arange(w - 1, m)
                ll[w - 1:] = window_loglik(lb, self.bank.pi, self.bank.A, w, ends)
            for e in range(min(w - 1, m)):  # the trial's first samples: shorter windows
                ll[e] = window_loglik(lb, self.bank.pi, self.bank.A, e + 1, np.array([e]))[0]
            out[r::st] = self.labels[np.argmax(ll, axis=1)]
        return out
