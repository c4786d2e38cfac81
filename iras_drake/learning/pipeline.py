"""The skill-learning pipeline of thesis Fig 4-1: DTW -> PCA -> mean shift -> GMM -> GMR.

:class:`SkillLearner` has a scikit-learn shape: ``SkillLearner(config).fit(trials)`` learns a
:class:`SkillModel` (``learner.model_``) -- one GMM per arm for the whole task and, when the task
has several subtasks, one per subtask and arm -- and ``predict(t)`` returns the GMR trajectory.
Models are saved as a folder with ``model.json`` (metadata, versioned) and ``arrays.npz`` (plain
arrays, loaded with ``allow_pickle=False``): loading a model can never run code.

Units: time s; joints rad (translation m) inside the model; the PCA and the mean shift work in
display units (deg and mm, the thesis' units) unless ``scaling="standardize"``.
"""

from __future__ import annotations

import json
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from iras_drake.checks import covariances, guard, load_npz, numeric, probabilities, read_json
from iras_drake.config import check, check_positive
from iras_drake.conventions import ARMS, JOINTS, N_ARM_JOINTS, PRISMATIC, ROTATIONAL, arm_slice
from iras_drake.errors import DatasetError, ModelError
from iras_drake.learning.bandwidth import initial_bandwidth
from iras_drake.learning.dtw import align_segments
from iras_drake.learning.gmm import fit_gmm, project_back
from iras_drake.learning.gmr import gmr
from iras_drake.learning.meanshift import MeanShiftResult, adaptive_mean_shift, merge_small_clusters
from iras_drake.learning.pca import fit_pca

SCHEMA = "iras-skill-model"
SCHEMA_VERSION = 1

#: Display scale per arm joint: value_display = value_SI * DISPLAY (deg per rad, mm per m).
DISPLAY = np.array([1e3 if j in PRISMATIC else 180.0 / np.pi for j in range(N_ARM_JOINTS)])


class LearningError(DatasetError):
    """Demonstrations or a clustering that the pipeline cannot use; the message says why."""


@dataclass
class LearningConfig:
    """Settings of the pipeline (loadable from YAML with :func:`iras_drake.config.from_dict`).

    ``clustering``: ``adaptive`` (eq 4.5-4.7), ``fixed`` (mean shift with ``h_o``) or ``kmeans``
    (needs ``n_clusters``, else takes the adaptive method's count). ``bandwidth``:
    ``normal_reference``, ``sheather_jones`` or a number (latent units). ``use_pca=False`` clusters
    the scaled axes unrotated (Table 4-2). ``cluster_features``: ``latent`` (the thesis) or
    ``time_latent`` (time scaled to the latent spread added as a feature). ``min_cluster_fraction``:
    clusters holding fewer rows are merged into the nearest mode (reported in the model's info).
    ``mixture_covariance``: ``total`` (law of total covariance) or ``thesis`` (eq 4.13 beta^2).
    ``split_in_time``: split a cluster whose members occupy separate stretches of the aligned time
    (e.g. the rest pose at the start and again at the end) into one cluster per stretch
    (:func:`split_clusters_in_time`).
    """

    variance_fraction: float = 0.95
    scaling: Literal["display", "standardize"] = "display"
    use_pca: bool = True
    bandwidth: str | float = "normal_reference"
    clustering: Literal["adaptive", "fixed", "kmeans"] = "adaptive"
    n_clusters: int | None = None
    cluster_features: Literal["latent", "time_latent"] = "latent"
    bin_fraction: float = 0.25
    meanshift_max_iter: int = 300
    min_cluster_fraction: float = 0.01
    max_components: int = 40
    split_in_time: bool = False
    reg_covar: float = 1e-6
    gmm_max_iter: int = 100
    gmm_tol: float = 1e-3
    mixture_covariance: Literal["total", "thesis"] = "total"
    per_subtask: bool = True
    dtw_window_fraction: float | None = None
    arms: tuple[str, ...] = ARMS
    seed: int = 0

    def __post_init__(self) -> None:
        vf = self.variance_fraction
        check(isinstance(vf, int | float) and 0 < vf <= 1, "variance_fraction", vf, "must be in (0, 1]")
        if isinstance(self.bandwidth, str):
            check(self.bandwidth in ("normal_reference", "sheather_jones"), "bandwidth", self.bandwidth,
                  "must be 'normal_reference', 'sheather_jones' or a number > 0")
        else:
            check_positive("bandwidth", self.bandwidth)
        check(self.clustering in ("adaptive", "fixed", "kmeans"), "clustering", self.clustering,
              "must be 'adaptive', 'fixed' or 'kmeans'")
        check(self.scaling in ("display", "standardize"), "scaling", self.scaling,
              "must be 'display' or 'standardize'")
        check(self.cluster_features in ("latent", "time_latent"), "cluster_features",
              self.cluster_features, "must be 'latent' or 'time_latent'")
        check(self.mixture_covariance in ("total", "thesis"), "mixture_covariance",
              self.mixture_covariance, "must be 'total' or 'thesis'")
        if self.n_clusters is not None:
            check(isinstance(self.n_clusters, int) and self.n_clusters >= 2, "n_clusters", self.n_clusters,
                  "must be an integer >= 2")
        check(isinstance(self.meanshift_max_iter, int) and self.meanshift_max_iter >= 1, "meanshift_max_iter",
              self.meanshift_max_iter, "must be an integer >= 1")
        check(0 <= self.bin_fraction < 1, "bin_fraction", self.bin_fraction, "must be in [0, 1)")
        check(0 <= self.min_cluster_fraction < 0.5, "min_cluster_fraction", self.min_cluster_fraction,
              "must be in [0, 0.5)")
        check(isinstance(self.max_components, int) and self.max_components >= 2, "max_components",
              self.max_components, "must be an integer >= 2")
        check_positive("reg_covar", self.reg_covar)
        check_positive("gmm_tol", self.gmm_tol)
        check(isinstance(self.gmm_max_iter, int) and self.gmm_max_iter >= 1, "gmm_max_iter",
              self.gmm_max_iter, "must be an integer >= 1")
        if self.dtw_window_fraction is not None:
            check(0 < self.dtw_window_fraction <= 1, "dtw_window_fraction", self.dtw_window_fraction,
                  "must be in (0, 1]")
        self.arms = tuple(self.arms)
        a_ = self.arms
        ok = len(a_) >= 1 and all(a in ARMS for a in a_) and len(set(a_)) == len(a_)
        check(ok, "arms", self.arms, f"must be distinct names from {ARMS}")


# --------------------------------------------------------------------------------------------
# The model


@dataclass
class ArmSkill:
    """One arm's GMM in the original space ``[time s, 5 joints SI]`` over ``[t_start, t_end]`` s,
    with the latent GMM and PCA kept for figures, and the fit's diagnostics in ``info``."""

    arm: str
    priors: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    t_start: float
    t_end: float
    pca_mean: np.ndarray
    pca_scale: np.ndarray
    pca_components: np.ndarray
    latent_means: np.ndarray
    latent_covariances: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def n_primitives(self) -> int:
        """Number of Gaussian components (motion primitives)."""
        return int(len(self.priors))

    def predict(self, t: np.ndarray, mixture_covariance: str = "total",
                return_covariance: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """GMR (eq 4.10-4.13) at times ``t`` (s): mean ``(T, 5)`` and covariance ``(T, 5, 5)``."""
        return gmr(self.priors, self.means, self.covariances, np.asarray(t, dtype=float), (0,),
                   mixture_covariance, return_covariance)

    _ARRAYS = ("priors", "means", "covariances", "pca_mean", "pca_scale", "pca_components",
               "latent_means", "latent_covariances")


@dataclass
class SkillModel:
    """A learned skill: per arm a GMM for the whole task (``arms``) and, for tasks with several
    subtasks, per subtask (``subtasks``: name -> arm -> :class:`ArmSkill`). Time axis: the
    reference demonstration's, 0 to ``duration_s`` s."""

    task: str
    duration_s: float
    arms: dict[str, ArmSkill]
    subtasks: dict[str, dict[str, ArmSkill]] = field(default_factory=dict)
    subtask_bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    mixture_covariance: str = "total"
    meta: dict = field(default_factory=dict)

    def n_primitives(self) -> dict[str, int]:
        """Number of primitives per arm (whole-task model)."""
        return {a: m.n_primitives for a, m in self.arms.items()}

    def predict(self, t: np.ndarray, return_covariance: bool = False) -> dict[str, tuple]:
        """GMR per arm at times ``t`` (s): ``{arm: (mean (T, 5), covariance (T, 5, 5) or None)}``."""
        return {a: m.predict(t, self.mixture_covariance, return_covariance) for a, m in self.arms.items()}

    def predict_joints(self, t: np.ndarray) -> np.ndarray:
        """Mean joint trajectory ``(T, 10)`` in project order; joints of arms the model lacks are NaN."""
        t = np.asarray(t, dtype=float)
        out = np.full((len(t), 2 * N_ARM_JOINTS), np.nan)
        for a, (mean, _) in self.predict(t).items():
            out[:, arm_slice(a)] = mean
        return out

    # ---- persistence: arrays + JSON, no pickle ----------------------------------------------

    def save(self, path: str | Path) -> Path:
        """Write the model to folder ``path`` (``model.json`` + ``arrays.npz``); returns it."""
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {}
        entries = []
        for scope, arms in [("task", self.arms), *[(f"subtask:{k}", v) for k, v in self.subtasks.items()]]:
            for a, m in arms.items():
                key = f"{scope}/{a}"
                for name in ArmSkill._ARRAYS:
                    arrays[f"{key}/{name}"] = np.asarray(getattr(m, name), dtype=float)
                entries.append({"scope": scope, "arm": a, "key": key, "t_start": m.t_start, "t_end": m.t_end,
                                "n_primitives": m.n_primitives, "info": m.info})
        doc = {
            "schema": SCHEMA, "schema_version": SCHEMA_VERSION, "task": self.task,
            "duration_s": self.duration_s, "mixture_covariance": self.mixture_covariance,
            "subtask_bounds": {k: list(v) for k, v in self.subtask_bounds.items()},
            "joint_order": list(JOINTS), "units": {"time": "s", "joints": "rad (translation: m)"},
            "models": entries, "meta": self.meta,
        }
        (path / "model.json").write_text(json.dumps(_jsonable(doc), indent=2))
        np.savez(path / "arrays.npz", **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> SkillModel:
        """Read a model written by :meth:`save`; anything malformed is a :class:`ModelError`
        naming the file and field: wrong schema or version, missing arrays, shapes that do not
        match, non-finite values, priors that are not probabilities, covariances that are not
        positive definite, a model with no arm models."""
        path = Path(path)
        jf, af = path / "model.json", path / "arrays.npz"
        if not jf.is_file() or not af.is_file():
            raise ModelError("a skill model folder needs model.json and arrays.npz", file=path)
        doc = read_json(jf, ModelError)
        if not isinstance(doc, dict):
            raise ModelError("must be a JSON object", file=jf, value=type(doc).__name__)
        if doc.get("schema") != SCHEMA:
            raise ModelError(f"expected {SCHEMA!r}", file=jf, field="schema", value=doc.get("schema"))
        if doc.get("schema_version") != SCHEMA_VERSION:
            raise ModelError(f"this code reads {SCHEMA_VERSION}", file=jf, field="schema_version",
                             value=doc.get("schema_version"))
        arrays = load_npz(af, ModelError)
        arms: dict[str, ArmSkill] = {}
        subtasks: dict[str, dict[str, ArmSkill]] = {}
        models = doc.get("models")
        if not isinstance(models, list) or not models:
            raise ModelError("must be a non-empty list of arm models", file=jf, field="models", value=models)
        with guard(ModelError, jf, "skill model"):
            for i, e in enumerate(models):
                if e["arm"] not in ARMS:
                    raise ModelError(f"must be one of {list(ARMS)}", file=jf, field=f"models[{i}].arm",
                                     value=e["arm"])
                kw = {n: arrays[f"{e['key']}/{n}"] for n in ArmSkill._ARRAYS}
                m = ArmSkill(arm=e["arm"], t_start=float(e["t_start"]), t_end=float(e["t_end"]),
                             info=dict(e["info"]), **kw)
                _check_arm(m, f"models[{i}]", af)
                if e["scope"] == "task":
                    arms[e["arm"]] = m
                else:
                    subtasks.setdefault(e["scope"].split(":", 1)[1], {})[e["arm"]] = m
            duration = float(doc["duration_s"])
            if not (np.isfinite(duration) and 0 < duration < 1e6):
                raise ModelError("must be a number in (0, 1e6) s", file=jf, field="duration_s",
                                 value=duration)
            bounds = {str(k): tuple(float(x) for x in v) for k, v in doc["subtask_bounds"].items()}
            if not isinstance(doc["task"], str) or not isinstance(doc["meta"], dict):
                raise ModelError("task must be a string and meta an object", file=jf, field="task")
            return cls(task=doc["task"], duration_s=duration, arms=arms, subtasks=subtasks,
                       subtask_bounds=bounds, mixture_covariance=str(doc["mixture_covariance"]),
                       meta=doc["meta"])


def _check_arm(m: ArmSkill, where: str, file: Path) -> None:
    """Shapes, finiteness, priors and positive-definite covariances of one arm's GMM."""
    k = len(np.atleast_1d(m.priors))
    d = 1 + N_ARM_JOINTS
    if k == 0:
        raise ModelError("has no components", file=file, field=f"{where}.priors")
    probabilities(m.priors, f"{where}.priors", ModelError, file)
    numeric(m.means, f"{where}.means", ModelError, file, shape=(k, d))
    # the joint covariance may be rank-deficient (projected back from PCA); GMR needs its time
    # block (eq 4.11: Sigma_tt^-1) positive
    c = covariances(m.covariances, f"{where}.covariances", ModelError, file, semidefinite=True)
    if (c[:, 0, 0] <= 0).any():
        raise ModelError("time variance (Sigma_tt of eq 4.11) must be > 0", file=file,
                         field=f"{where}.covariances")
    if c.shape != (k, d, d):
        raise ModelError(f"has shape {c.shape}, expected {(k, d, d)}", file=file,
                         field=f"{where}.covariances")
    for n in ("pca_mean", "pca_scale", "pca_components", "latent_means", "latent_covariances"):
        numeric(getattr(m, n), f"{where}.{n}", ModelError, file)
    if not (np.isfinite(m.t_start) and np.isfinite(m.t_end) and m.t_start < m.t_end):
        raise ModelError("must satisfy t_start < t_end (finite)", file=file, field=f"{where}.t_end",
                         value=m.t_end)


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating | float):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


# --------------------------------------------------------------------------------------------
# Validation and alignment


def subtask_boundaries(trial, names: Sequence[str]) -> list[int]:
    """Start frames of the subtasks after the first, from ``meta.landmarks['<name>_start']``."""
    lm = trial.meta.landmarks
    out = []
    for k, name in enumerate(names):
        key = f"{name}_start"
        if key not in lm:
            raise LearningError(f"trial {trial.meta.trial_number} ({trial.meta.subject}): landmark {key!r} "
                                f"is missing (landmarks: {sorted(lm)})")
        v = int(lm[key])
        if not 0 <= v < trial.n_frames:
            raise LearningError(f"trial {trial.meta.trial_number}: landmark {key} = {v} is outside "
                                f"0..{trial.n_frames - 1}")
        if k > 0:
            out.append(v)
    if out != sorted(out) or len(set(out)) != len(out):
        raise LearningError(f"trial {trial.meta.trial_number}: subtask landmarks {out} are not increasing")
    return out


def validate_trials(trials: Sequence, arms: Sequence[str] = ARMS) -> tuple[str, tuple[str, ...]]:
    """Check the demonstrations before any work; returns ``(task, subtask names)``."""
    if len(trials) < 2:
        raise LearningError(f"number of demonstrations = {len(trials)}: need at least 2")
    tasks = sorted({t.meta.task for t in trials})
    if len(tasks) != 1:
        raise LearningError(f"demonstrations of different tasks: meta.task = {tasks}")
    names_set = {tuple(t.meta.subtask_names) for t in trials}
    if len(names_set) != 1:
        raise LearningError(f"demonstrations with different subtask names: {sorted(names_set)}")
    names = next(iter(names_set)) or (tasks[0],)
    for t in trials:
        js = np.asarray(t.measured_js)
        tag = f"trial {t.meta.trial_number} ({t.meta.subject})"
        if js.ndim != 2 or js.shape[1] != 2 * N_ARM_JOINTS:
            raise LearningError(f"{tag}: measured_js has shape {js.shape}, expected (N, 10) for two arms")
        if len(t.time) != len(js) or len(js) < 4:
            raise LearningError(f"{tag}: time has {len(t.time)} frames and measured_js {len(js)} (need >= 4)")
        if not np.all(np.isfinite(js)):
            bad = np.argwhere(~np.isfinite(js))[0]
            raise LearningError(f"{tag}: measured_js[{bad[0]}, {bad[1]}] = {js[bad[0], bad[1]]} (NaN/inf)")
        if not np.all(np.isfinite(t.time)) or np.any(np.diff(t.time) <= 0):
            raise LearningError(f"{tag}: time is not finite and strictly increasing")
        if not t.meta.landmarks:
            raise LearningError(f"{tag}: meta.landmarks is empty; the subtask landmarks are needed for DTW")
        if t.meta.subtask_names:
            subtask_boundaries(t, names)
    allx = np.concatenate([np.asarray(t.measured_js) for t in trials])
    for a in arms:
        sl = arm_slice(a)
        sd = allx[:, sl].std(axis=0)
        for j, s in enumerate(sd):
            if not s > 1e-9 * max(1.0, np.abs(allx[:, sl][:, j]).max()):
                raise LearningError(f"axis {a}_{JOINTS[j]} is constant over all demonstrations "
                                    f"(std = {s:g}): zero variance cannot be modelled; drop the arm "
                                    "or fix the data")
    return tasks[0], tuple(names)


# --------------------------------------------------------------------------------------------
# The learner


def rms_error(mean: np.ndarray, aligned: np.ndarray) -> dict[str, float]:
    """Eq 4.14: RMS of the reconstruction ``mean`` (n, 5) against aligned demos (M, n, 5), SI in.

    Returns ``rms_deg`` over the rotational joints (deg), ``rms_mm`` for translation (mm) and
    ``per_axis`` in display units.
    """
    err = (aligned - mean[None]) * DISPLAY
    rot = list(ROTATIONAL)
    pri = list(PRISMATIC)
    return {
        "rms_deg": float(np.sqrt(np.mean(err[..., rot] ** 2))),
        "rms_mm": float(np.sqrt(np.mean(err[..., pri] ** 2))),
        "per_axis": {JOINTS[j]: float(np.sqrt(np.mean(err[..., j] ** 2))) for j in range(N_ARM_JOINTS)},
    }


def split_clusters_in_time(labels: np.ndarray, frame: np.ndarray, n_frames: int, n_demos: int,
                           occupancy: float = 0.25, min_gap: float = 0.05) -> np.ndarray:
    """Split clusters into their separate stretches of aligned time.

    ``frame`` (N,): each row's reference frame index. A frame belongs to cluster c's time support
    when at least ``occupancy`` of the demos are in c there; support runs separated by more than
    ``min_gap`` x ``n_frames`` frames become separate clusters, and each row goes to the run of its
    cluster nearest in time. Returns new labels ``0..K'-1``.
    """
    out = np.empty_like(labels)
    nxt = 0
    gap = max(1, int(np.ceil(min_gap * n_frames)))
    for c in np.unique(labels):
        m = labels == c
        cnt = np.bincount(frame[m], minlength=n_frames)
        occ = np.flatnonzero(cnt >= max(1.0, occupancy * n_demos))
        if len(occ) == 0:
            out[m] = nxt
            nxt += 1
            continue
        breaks = np.flatnonzero(np.diff(occ) > gap)
        starts = np.concatenate([[occ[0]], occ[breaks + 1]])
        ends = np.concatenate([occ[breaks], [occ[-1]]])
        f = frame[m]
        d = np.maximum(starts[None, :] - f[:, None], 0) + np.maximum(f[:, None] - ends[None, :], 0)
        out[m] = nxt + np.argmin(d, axis=1)
        nxt += len(starts)
    _, new = np.unique(out, return_inverse=True)
    return new.ravel()


def cluster(z: np.ndarray, cfg: LearningConfig, h0: float, n_clusters: int | None = None) -> MeanShiftResult:
    """Cluster latent rows ``z`` by ``cfg.clustering`` (adaptive / fixed mean shift, K-means)."""
    if cfg.clustering in ("adaptive", "fixed"):
        return adaptive_mean_shift(z, h0, adaptive=cfg.clustering == "adaptive",
                                   bin_fraction=cfg.bin_fraction, max_iter=cfg.meanshift_max_iter)
    from sklearn.cluster import KMeans

    k = n_clusters or cfg.n_clusters
    if k is None:
        raise LearningError("clustering = 'kmeans' needs n_clusters")
    km = KMeans(n_clusters=k, n_init=10, random_state=cfg.seed).fit(z)
    sizes = np.bincount(km.labels_, minlength=k).astype(float)
    return MeanShiftResult(km.cluster_centers_, km.labels_, sizes, np.full(len(z), h0), int(km.n_iter_), k)


class SkillLearner:
    """Fig 4-1 as an estimator: ``fit(trials)`` -> ``model_`` (:class:`SkillModel`), ``predict(t)``.

    After ``fit``: ``aligned_`` (arm -> (M, n, 5) aligned demos, SI), ``time_`` (n,) the reference
    time axis (s), ``timings_`` seconds per stage, ``reference_`` index of the reference trial.
    ``progress(stage, fraction)`` is called as the stages run.
    """

    def __init__(self, config: LearningConfig | None = None,
                 progress: Callable[[str, float], None] | None = None) -> None:
        self.config = config or LearningConfig()
        self.progress = progress

    def _tick(self, stage: str, frac: float) -> None:
        if self.progress is not None:
            self.progress(stage, frac)

    def fit(self, trials: Sequence) -> SkillLearner:
        """Learn the skill model from demonstrations of one task (bad input raises before work)."""
        from threadpoolctl import threadpool_limits

        # One thread for BLAS and OpenMP: these problems are small, and threads on a shared
        # machine cost far more than they give (KMeans: 11.6 s with threads vs 0.34 s without).
        with threadpool_limits(1):
            return self._fit(trials)

    def _fit(self, trials: Sequence) -> SkillLearner:
        cfg = self.config
        task, names = validate_trials(trials, cfg.arms)
        timings = {"dtw": 0.0, "pca": 0.0, "bandwidth": 0.0, "clustering": 0.0, "gmm": 0.0, "gmr": 0.0}
        lens = [t.n_frames for t in trials]
        ref = int(np.argmax(lens))
        bnds = [subtask_boundaries(t, names) if t.meta.subtask_names else [] for t in trials]
        tref = np.asarray(trials[ref].time, dtype=float)
        tref = tref - tref[0]
        self.time_, self.reference_ = tref, ref
        self.aligned_ = {}
        n_steps = len(cfg.arms) * (1 + (len(names) if cfg.per_subtask and len(names) > 1 else 0))
        step = 0
        arms: dict[str, ArmSkill] = {}
        for a in cfg.arms:
            self._tick(f"dtw {a}", step / n_steps)
            t0 = _time.perf_counter()
            demos = [np.asarray(t.measured_js)[:, arm_slice(a)] for t in trials]
            scale = np.concatenate(demos).std(axis=0)
            self.aligned_[a] = align_segments(demos, bnds, ref, scale, cfg.dtw_window_fraction)
            timings["dtw"] += _time.perf_counter() - t0
            self._tick(f"model {a}", step / n_steps)
            arms[a] = self._fit_arm(a, self.aligned_[a], tref, timings)
            step += 1
        subtasks: dict[str, dict[str, ArmSkill]] = {}
        bounds: dict[str, tuple[float, float]] = {}
        segs = [0, *bnds[ref], len(tref)]
        for k, name in enumerate(names):
            bounds[name] = (float(tref[segs[k]]), float(tref[segs[k + 1] - 1]))
        if cfg.per_subtask and len(names) > 1:
            for k, name in enumerate(names):
                r0, r1 = segs[k], segs[k + 1]
                subtasks[name] = {}
                for a in cfg.arms:
                    self._tick(f"model {name} {a}", step / n_steps)
                    subtasks[name][a] = self._fit_arm(a, self.aligned_[a][:, r0:r1], tref[r0:r1], timings)
                    step += 1
        self._tick("done", 1.0)
        self.timings_ = timings
        meta = {"n_demos": len(trials), "reference_trial": int(trials[ref].meta.trial_number),
                "subjects": sorted({t.meta.subject for t in trials}),
                "rate_hz": float(trials[ref].meta.rate_hz),
                "config": _jsonable(asdict(cfg)), "timings_s": timings}
        self.model_ = SkillModel(task, float(tref[-1]), arms, subtasks, bounds, cfg.mixture_covariance, meta)
        return self

    def predict(self, t: np.ndarray) -> np.ndarray:
        """Mean joint trajectory ``(T, 10)`` at times ``t`` (s) of the learned model."""
        return self.model_.predict_joints(t)

    def _fit_arm(self, arm: str, aligned: np.ndarray, tref: np.ndarray, timings: dict) -> ArmSkill:
        """One arm over one time span: the rows ``{x_t, x_s}`` of eq 4.1 (aligned, eq 4.3 after the
        PCA), clustered, encoded by the GMM and projected back; RMS of eq 4.14 in ``info``."""
        cfg = self.config
        m, n, _ = aligned.shape
        x = aligned.reshape(-1, N_ARM_JOINTS)
        tt = np.tile(tref, m)
        t0 = _time.perf_counter()
        scale = 1.0 / DISPLAY if cfg.scaling == "display" else x.std(axis=0)
        pca = fit_pca(x, cfg.variance_fraction, scale, keep_all=not cfg.use_pca)
        z = pca.transform(x)
        t1 = _time.perf_counter()
        timings["pca"] += t1 - t0
        feats = z
        if cfg.cluster_features == "time_latent":
            spread = np.sqrt(np.mean(z.var(axis=0)))
            feats = np.column_stack([(tt - tt.mean()) / tt.std() * spread, z])
        if isinstance(cfg.bandwidth, str):
            h0 = initial_bandwidth(feats, cfg.bandwidth)
        else:
            h0 = float(cfg.bandwidth)
        t2 = _time.perf_counter()
        timings["bandwidth"] += t2 - t1
        n_clusters = cfg.n_clusters
        if cfg.clustering == "kmeans" and n_clusters is None:
            ad = LearningConfig(**{**asdict(cfg), "clustering": "adaptive"})
            n_clusters = merge_small_clusters(feats, cluster(feats, ad, h0),
                                              max(2, int(cfg.min_cluster_fraction * len(z)))).n_clusters
        res = cluster(feats, cfg, h0, n_clusters)
        n_raw = res.n_clusters
        min_size = max(feats.shape[1] + 2, int(np.ceil(cfg.min_cluster_fraction * len(z))))
        res = merge_small_clusters(feats, res, min_size)
        n_before_split = res.n_clusters
        if cfg.split_in_time:
            lab = split_clusters_in_time(res.labels, np.tile(np.arange(n), m), n, m)
            res = merge_small_clusters(feats, _relabel(feats, res, lab), min_size)
        t3 = _time.perf_counter()
        timings["clustering"] += t3 - t2
        k = res.n_clusters
        if k < 2:
            raise LearningError(f"arm {arm}: the {cfg.clustering} clustering collapsed to {k} component "
                                f"(h_o = {h0:.4g}); a one-component GMM cannot encode a trajectory")
        if k > cfg.max_components or len(z) < 5 * k * (z.shape[1] + 2):
            raise LearningError(f"arm {arm}: the {cfg.clustering} clustering gave {k} components "
                                f"(h_o = {h0:.4g}) for {len(z)} rows of dimension {z.shape[1]}: more "
                                f"than the data support (max_components = {cfg.max_components})")
        gl = fit_gmm(np.column_stack([tt, z]), res.labels, cfg.reg_covar, cfg.gmm_max_iter, cfg.gmm_tol,
                     cfg.seed)
        g = project_back(gl, pca)
        t4 = _time.perf_counter()
        timings["gmm"] += t4 - t3
        mean, _ = gmr(g.priors, g.means, g.covariances, tref, (0,), cfg.mixture_covariance, False)
        rms = rms_error(mean, aligned)
        timings["gmr"] += _time.perf_counter() - t4
        info = {"h0": h0, "n_latent": pca.n_components,
                "explained_variance_fraction": float(pca.explained_variance.sum() / pca.total_variance),
                "n_clusters_before_merge": int(n_raw), "n_clusters_merged": int(n_raw - n_before_split),
                "n_clusters_split_in_time": int(k - n_before_split),
                "cluster_sizes": res.sizes.astype(int).tolist(), "gmm_n_iter": gl.n_iter,
                "gmm_converged": gl.converged, "n_rows": int(len(z)), "n_demos": int(m),
                "q_min": x.min(axis=0).tolist(), "q_max": x.max(axis=0).tolist(), **rms}
        return ArmSkill(arm, g.priors, g.means, g.covariances, float(tref[0]), float(tref[-1]), pca.mean,
                        pca.scale, pca.components, gl.means, gl.covariances, info)


def _relabel(x: np.ndarray, res: MeanShiftResult, labels: np.ndarray) -> MeanShiftResult:
    k = int(labels.max()) + 1
    modes = np.array([x[labels == j].mean(0) for j in range(k)])
    sizes = np.bincount(labels, minlength=k).astype(float)
    return MeanShiftResult(modes, labels, sizes, res.bandwidths, res.n_iter, res.n_modes_raw)


def fit_skill(trials: Sequence, config: LearningConfig | None = None) -> SkillModel:
    """Shortcut: ``SkillLearner(config).fit(trials).model_``."""
    return SkillLearner(config).fit(trials).model_

