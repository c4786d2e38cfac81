"""Expert models with users left out: a pool of expert HMMs keyed by the experts they exclude.

Every score of a trial comes from models that contain none of the trial's subject's trials
(leave-one-user-out). With few experts that is asymmetric: a scored expert meets a model of one
fewer expert than a novice does. The *symmetric* form scores every trial against models of the
same number of experts: each non-expert trial is scored against every model that leaves one expert
out and the scores are averaged, so every scored trial meets a model of ``n_experts - 1`` subjects.

:meth:`ModelPool.score` records, for every score, the subjects of the models behind it
(:attr:`ModelPool.log`), so the leave-one-user-out property can be checked afterwards
(:func:`check_leave_user_out`) rather than trusted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import combinations

import numpy as np

from iras_drake.data.trial import Trial
from iras_drake.evaluation.expert_model import ExpertModel, ExpertModelConfig


@dataclass
class PoolScore:
    """The score of one trial averaged over the models it was scored against."""

    loglik_per_frame: float
    megali: float
    model_subjects: list[tuple[str, ...]] = field(default_factory=list)


class ModelPool:
    """Expert models fitted on demand on ``experts`` minus an excluded set (cached)."""

    def __init__(
        self,
        trials: list[Trial],
        experts: list[str],
        config: ExpertModelConfig,
        progress=None,
        seed: int = 0,
        name: str = "",
    ):
        self.trials = trials
        self.experts = sorted(experts)
        self.config = config
        self.progress = progress
        self.seed = seed
        self.name = name
        self._models: dict[frozenset, ExpertModel | None] = {}
        self._scores: dict[tuple[int, frozenset, bool], tuple[float, float]] = {}
        self.log: list[tuple[str, tuple[str, ...], str]] = []  # (scored subject, model subjects, purpose)

    def model(self, excluded: frozenset) -> ExpertModel | None:
        """The model of the experts not in ``excluded`` (None when no expert is left)."""
        key = frozenset(excluded) & frozenset(self.experts)
        if key not in self._models:
            keep = [s for s in self.experts if s not in key]
            if not keep:
                self._models[key] = None
            else:
                tr = [t for t in self.trials if t.meta.subject in keep]
                if self.progress:
                    self.progress(f"{self.name}: expert HMMs of {keep}")
                self._models[key] = ExpertModel.fit(tr, self.config)
        return self._models[key]

    def exclusion_sets(self, required: frozenset, size: int | None) -> list[frozenset]:
        """The excluded sets a trial is scored with: ``required``, or every superset of size ``size``."""
        req = frozenset(required) & frozenset(self.experts)
        if size is None or size <= len(req):
            return [req]
        rest = [e for e in self.experts if e not in req]
        k = size - len(req)
        if k > len(rest) or len(self.experts) - size < 1:
            return [req]
        return [req | frozenset(c) for c in combinations(rest, k)]

    def score(
        self,
        index: int,
        required: frozenset,
        size: int | None = None,
        megali: bool = False,
        purpose: str = "score",
    ) -> PoolScore | None:
        """Score trial ``index`` against the models excluding ``required`` (symmetric: ``size``).

        None when no model is possible (every expert excluded).
        """
        trial = self.trials[index]
        required = frozenset(required) | ({trial.meta.subject} & set(self.experts))
        lls, mgs, members = [], [], []
        for s in self.exclusion_sets(required, size):
            m = self.model(s)
            if m is None:
                continue
            key = (index, s, megali)
            if key not in self._scores:
                rng = np.random.default_rng([self.seed, index])
                sc = m.score_trial(trial, rng) if megali else _score_no_megali(m, trial)
                self._scores[key] = (sc.loglik_per_frame, sc.megali)
            ll, mg = self._scores[key]
            lls.append(ll)
            mgs.append(mg)
            members.append(tuple(m.training_subjects))
            self.log.append((trial.meta.subject, tuple(m.training_subjects), purpose))
        if not lls:
            return None
        return PoolScore(float(np.mean(lls)), float(np.mean(mgs)) if megali else math.nan, members)


def _score_no_megali(model: ExpertModel, trial: Trial):
    """A score without Megali's sampling (the composite needs the log-likelihood only)."""
    import dataclasses

    saved = model.config
    model.config = dataclasses.replace(saved, megali_samples=0)
    try:
        return model.score_trial(trial)
    finally:
        model.config = saved


def check_leave_user_out(logs: list[list[tuple[str, tuple[str, ...], str]]], folds=()) -> bool:
    """True when no score came from a model containing the scored subject, and no composite fold
    was fitted on, standardised with, or used HMMs containing its held-out subject."""
    n = 0
    for log in logs:
        for subject, members, _ in log:
            n += 1
            if subject in members:
                return False
    for f in folds:
        n += 1
        if f.held_out in f.train_subjects or f.held_out in f.hmm_model_subjects:
            return False
    return n > 0
