"""The recognition protocol on any dataset: inputs, splits on whole trials, folds, pooled figures.

* Inputs (:func:`load_source`): an iras dataset folder (``index.json``) or a folder in the
  JIGSAWS layout (a task folder or the release's top folder), imported in memory. Labels come from
  the dataset itself (:func:`label_streams`): ``primitive`` (one label per frame when the trials
  carry ``primitive_frame``, e.g. JIGSAWS gestures; else one stream per arm) or ``subtask``.
* Splits (:func:`make_folds`), always of whole trials, never frames: ``louo`` leaves one user out;
  ``loso`` leaves one supertrial out (trial number i of every user, the JIGSAWS sense);
  ``kfold:K`` deals the trials into K folds (seeded shuffle); ``random`` holds out a seeded 30 %.
* Every configuration choice happens inside :meth:`SegmentalRecognizer.fit` on the training
  trials only (inner cross-validation over the training groups); the test fold is only predicted.
* Figures (:mod:`iras_drake.recognition.metrics`): frame-wise accuracy over every labelled frame,
  pooled over the test trials, edit and F1@{10,25,50} as means over test trials, per fold and
  pooled; the confusion matrix over all folds; labels backed off in a fold and test frames whose
  label had no training data (counted as errors) are reported.

A dataset with several tasks is run per task (:func:`run_dataset`).
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iras_drake.errors import DatasetError
from iras_drake.recognition import kinematic as K
from iras_drake.recognition import metrics as M
from iras_drake.recognition.segmental import RecTrial, SegmentalConfig, SegmentalRecognizer

SPLITS = ("louo", "loso", "kfold:K", "random")


@dataclass
class Fold:
    """One outer fold: its name and the indices of its training and test trials."""

    name: str
    train: list[int]
    test: list[int]


def parse_split(spec: str) -> tuple[str, int]:
    """``louo`` / ``loso`` / ``random`` -> (kind, 0); ``kfold:K`` -> ("kfold", K)."""
    from iras_drake.errors import ConfigError

    m = re.fullmatch(r"kfold:(\d+)", spec or "")
    if m:
        k = int(m.group(1))
        if k < 2:
            raise ConfigError("K must be >= 2", field="--split", value=spec)
        return "kfold", k
    if spec in ("louo", "loso", "random"):
        return spec, 0
    raise ConfigError(f"expected one of {', '.join(SPLITS)}", field="--split", value=spec)


def make_folds(trials: list[RecTrial], spec: str, seed: int = 0) -> list[Fold]:
    """Outer folds of whole trials (module docstring)."""
    kind, k = parse_split(spec)
    n = len(trials)
    if kind in ("louo", "loso"):
        key = [t.subject if kind == "louo" else str(t.trial_number) for t in trials]
        groups = sorted(set(key), key=lambda g: (len(g), g))
        if len(groups) < 2:
            raise DatasetError(f"{kind} needs at least 2 {'users' if kind == 'louo' else 'supertrials'}",
                               field="--split", value=groups)
        prefix = "user " if kind == "louo" else "supertrial "
        return [Fold(prefix + g, [i for i in range(n) if key[i] != g], [i for i in range(n) if key[i] == g])
                for g in groups]
    rng = np.random.default_rng(seed)
    order = rng.permutation(n)
    if kind == "random":
        n_test = max(1, int(round(0.3 * n)))
        if n - n_test < 1:
            raise DatasetError("a random split needs at least 2 trials", field="--split", value=n)
        test = sorted(order[:n_test].tolist())
        return [Fold("random", [i for i in range(n) if i not in set(test)], test)]
    if k > n:
        raise DatasetError(f"kfold:{k} needs at least {k} trials", field="--split", value=n)
    parts = [sorted(order[j::k].tolist()) for j in range(k)]
    return [Fold(f"fold {j + 1}/{k}", [i for i in range(n) if i not in set(p)], p)
            for j, p in enumerate(parts)]


# --- inputs ---------------------------------------------------------------------------------------


def load_source(path: str | Path) -> tuple[list, list[str]]:
    """Trials of a dataset folder or of a JIGSAWS-layout folder, and notes on what was skipped.

    Raises :class:`DatasetError` naming the folder when no trial is readable, and listing every
    transcription that does not match its kinematics (before any fitting).
    """
    from iras_drake.data.dataset import Dataset

    path = Path(path)
    if not path.exists():
        raise DatasetError("no such folder", file=path)
    if (path / "index.json").is_file():
        ds = Dataset(path)
        trials = list(ds)
        if not trials:
            raise DatasetError("the dataset holds no trial", file=path)
        return trials, []
    from iras_drake.data.jigsaws import ImportReport, import_jigsaws_report

    tasks = [path] if (path / "kinematics").is_dir() else sorted(
        d for d in path.iterdir() if (d / "kinematics").is_dir()) if path.is_dir() else []
    if not tasks:
        raise DatasetError("no readable trial: neither a dataset (index.json) nor a JIGSAWS-layout "
                           "folder (kinematics/)", file=path)
    rep = ImportReport()
    for d in tasks:
        rep.extend(import_jigsaws_report(d))
    mismatch = [f"{Path(f).name}: {w}" for f, w in rep.skipped if "after the last kinematics frame" in w]
    if mismatch:
        raise DatasetError(f"{len(mismatch)} label file(s) do not match the kinematics length: "
                           + "; ".join(mismatch), file=path)
    if not rep.trials:
        raise DatasetError("no readable trial (" + "; ".join(f"{Path(f).name}: {w}" for f, w in
                                                             rep.skipped[:5]) + ")", file=path)
    notes = [f"skipped {Path(f).name}: {w}" for f, w in rep.skipped]
    return rep.trials, notes


def label_streams(trials: list, layer: str) -> tuple[dict[str, list[RecTrial]], tuple[str, ...], list[str]]:
    """The label streams of ``layer`` ("primitive" or "subtask"): ``{"frame": [...]}`` for one
    label per frame, ``{"left": [...], "right": [...]}`` for per-arm labels; the label names (one
    vocabulary over the dataset, by name); notes on trials left out for lacking the layer.
    """
    from iras_drake.errors import ConfigError

    if layer not in ("primitive", "subtask"):
        raise ConfigError("expected primitive or subtask", field="--labels", value=layer)
    have, missing = [], []
    for t in trials:
        (have if t.frame_labels(layer) is not None else missing).append(t)
    if not have:
        names = [_trial_name(t) for t in missing]
        raise DatasetError(f"the dataset has no {layer!r} labels; trials without them: "
                           + ", ".join(names[:10]) + (" ..." if len(names) > 10 else ""),
                           field="--labels", value=layer)
    per_frame = {t.frame_labels(layer)[1] for t in have}
    if len(per_frame) > 1:
        raise DatasetError(f"some trials label {layer!r} per frame and others per arm", field="--labels",
                           value=layer)
    per_frame = per_frame.pop()
    vocab: list[str] = []
    attr = "subtask_names" if layer == "subtask" else "primitive_names"
    streams: dict[str, list[RecTrial]] = {"frame": []} if per_frame else {"left": [], "right": []}
    for t in have:
        names = list(getattr(t.meta, attr))
        lab, _ = t.frame_labels(layer)
        lab = np.asarray(lab, int)
        mapped = np.full(lab.shape, -1, int)
        for i in np.unique(lab[lab >= 0]):
            nm = names[i] if i < len(names) else str(i)
            if nm not in vocab:
                vocab.append(nm)
            mapped[lab == i] = vocab.index(nm)
        x = K.trial_features(t)
        base = dict(name=_trial_name(t), subject=str(t.meta.subject), trial_number=int(t.meta.trial_number),
                    task=str(t.meta.task), rate_hz=float(t.meta.rate_hz), features=x)
        if per_frame:
            streams["frame"].append(RecTrial(labels=mapped, **base))
        else:
            for a, arm in enumerate(("left", "right")):
                streams[arm].append(RecTrial(labels=mapped[:, a], **base))
    notes = [f"{len(missing)} trial(s) without {layer!r} labels left out: "
             + ", ".join(_trial_name(t) for t in missing)] if missing else []
    return streams, tuple(vocab), notes


def _trial_name(t) -> str:
    return str(t.meta.extra.get("jigsaws_name") or f"{t.meta.task}/{t.meta.subject}/{t.meta.trial_number}")


# --- running --------------------------------------------------------------------------------------


def inner_groups(trials: list[RecTrial], spec: str) -> list[str]:
    """Groups of the inner cross-validation: the outer split's unit (users for louo, supertrials
    for loso), users for kfold/random when there are at least 3, else trials."""
    kind, _ = parse_split(spec)
    if kind == "loso":
        return [str(t.trial_number) for t in trials]
    if kind == "louo" or len({t.subject for t in trials}) >= 3:
        return [t.subject for t in trials]
    return [t.name for t in trials]


def fit_method(method: str, train: list[RecTrial], groups: list[str], names: tuple[str, ...],
               config: SegmentalConfig):
    """A fitted model by name: ``segmental`` (the recogniser, ``config``) or ``baseline`` (one
    Gaussian HMM per label, fixed configuration)."""
    if method == "segmental":
        return SegmentalRecognizer(config, names).fit(train, groups)
    if method == "baseline":
        from iras_drake.recognition.baseline import GestureHmmBaseline

        return GestureHmmBaseline(label_names=names).fit(train)
    raise ValueError(f"method = {method!r}: expected 'segmental' or 'baseline'")


def run_fold(fold: Fold, trials: list[RecTrial], names: tuple[str, ...], split: str,
             config: SegmentalConfig, method: str = "segmental", catch: bool = False) -> dict:
    """Fit on the fold's training trials, predict its test trials, figures (one worker's job)."""
    from iras_drake.threads import pinned

    train = [trials[i] for i in fold.train]
    test = [trials[i] for i in fold.test]
    t0 = time.perf_counter()
    out = {"fold": fold.name, "test_trials": [t.name for t in test], "train_trials": [t.name for t in train]}
    try:
        with pinned():
            model = fit_method(method, train, inner_groups(train, split), names, config)
            preds = [model.predict(t) for t in test]
    except Exception as exc:  # noqa: BLE001 -- the benchmark counts crashed folds
        if not catch:
            raise
        out.update(crashed=f"{type(exc).__name__}: {exc}", fit_predict_s=time.perf_counter() - t0)
        return out
    trained = {int(v) for t in train for v in np.unique(t.labels[t.labels >= 0])}
    notes = getattr(model, "notes", None)
    backed = getattr(notes, "backed_off", None) or getattr(model, "backed_off", {})
    rows, untrained = [], 0
    conf = np.zeros((len(names), len(names) + 1), np.int64)
    for t, pred in zip(test, preds, strict=True):
        rows.append({"trial": t.name, **M.trial_figures(pred, t.labels, int(round(t.rate_hz)))})
        conf += M.confusion(pred, t.labels, len(names))
        lab = t.labels[t.labels >= 0]
        untrained += int(np.sum(~np.isin(lab, list(trained))))
    out.update(M.summarise(rows))
    out.update(fit_predict_s=time.perf_counter() - t0, backed_off=dict(backed),
               untrained_label_frames=untrained,
               emission_weight=getattr(notes, "emission_weight", None),
               selection_trials=list(getattr(notes, "selection_trials", [])),
               inner_folds=list(getattr(notes, "inner_folds", [])),
               rows=rows, confusion=conf.tolist(), fit_summary=_fit_summary(model))
    return out


def _fit_summary(model) -> str:
    """One line: what the fits of this fold did (hmmlearn tally or classifier convergence)."""
    tally = getattr(model, "tally", None)
    if tally is not None:
        return tally.summary()
    n = getattr(model, "notes", None)
    if n is None:
        return ""
    return (f"{n.classifier_fits} classifier fits, {n.classifier_not_converged} at the iteration cap; "
            f"lambda {n.emission_weight:g} chosen on the training users")


def run_stream(trials: list[RecTrial], names: tuple[str, ...], split: str, config: SegmentalConfig,
               seed: int = 0, progress=None, method: str = "segmental", n_jobs: int = 1,
               catch: bool = False) -> dict:
    """All outer folds of one label stream: per-fold and pooled figures, confusion, notes.

    ``method``: ``segmental`` or ``baseline`` (same folds, same data). ``n_jobs`` > 1 runs folds
    in worker processes (each fit pinned to one BLAS thread: the figures do not depend on it).
    ``catch``: a fold that raises is recorded as ``crashed`` instead of stopping the run.
    """
    folds = make_folds(trials, split, seed)
    if n_jobs > 1 and len(folds) > 1:
        from joblib import Parallel, delayed

        res = Parallel(n_jobs=n_jobs, backend="loky")(
            delayed(run_fold)(f, trials, names, split, config, method, catch) for f in folds)
        if progress:
            progress(len(folds))
    else:
        res = []
        for f in folds:
            res.append(run_fold(f, trials, names, split, config, method, catch))
            if progress:
                progress(1)
    rows_all = [r for f in res for r in f.get("rows", [])]
    conf = np.zeros((len(names), len(names) + 1), np.int64)
    for f in res:
        if "confusion" in f:
            conf += np.asarray(f.pop("confusion"))
        f.pop("rows", None)
    return {"folds": res, "pooled": M.summarise(rows_all), "confusion": conf.tolist(),
            "labels": list(names), "trials": rows_all,
            "crashed_folds": sum(1 for f in res if "crashed" in f)}


def run_dataset(trials: list, layer: str, split: str, config: SegmentalConfig | None = None,
                seed: int = 0, progress=None, n_jobs: int = 1) -> dict:
    """Every task of a dataset, every label stream: ``{task: {stream: run_stream(...)}}`` + notes."""
    cfg = config or SegmentalConfig(seed=seed)
    by_task: dict[str, list] = {}
    for t in trials:
        by_task.setdefault(str(t.meta.task), []).append(t)
    out, notes = {}, []
    for task, ts in sorted(by_task.items()):
        streams, names, n = label_streams(ts, layer)
        notes += [f"{task}: {x}" for x in n]
        out[task] = {s: run_stream(rt, names, split, cfg, seed, progress, n_jobs=n_jobs)
                     for s, rt in streams.items()}
    return {"tasks": out, "notes": notes}


def fit_layer_model(trials: list, layer: str, config: SegmentalConfig | None = None,
                    info: dict | None = None) -> SegmentalRecognizer:
    """One :class:`SegmentalRecognizer` on every trial of one task, on ``layer``'s labels (one
    label per frame); the model records the layer in ``info["labels"]`` (the online estimator
    maps a ``subtask`` model's labels onto the cue's subtasks by name)."""
    streams, names, _ = label_streams(trials, layer)
    if "frame" not in streams:
        raise DatasetError(f"the {layer!r} labels are per arm; one model per frame needs one label "
                           "per frame", field="labels", value=layer)
    tasks = sorted({str(t.meta.task) for t in trials})
    if len(tasks) != 1:
        raise DatasetError("trials of several tasks: fit one model per task", field="task", value=tasks)
    model = SegmentalRecognizer(config or SegmentalConfig(), names).fit(streams["frame"])
    model.info = {"labels": layer, "task": tasks[0], **(info or {})}
    return model


def default_segmental_path() -> Path:
    """The causal segmental subtask recogniser shipped for the training loop
    (``models/recognizer/cholecystectomy_segmental.npz``)."""
    from iras_drake.conventions import models_dir

    return models_dir() / "recognizer" / "cholecystectomy_segmental.npz"


def train_default_segmental(path: str | Path | None = None, n_trainee_trials: int = 24,
                            seed: int = 0) -> Path:
    """Fit the shipped causal segmental recogniser on the built-in cholecystectomy expert and
    ``n_trainee_trials`` random trainee trials (subtask labels, 42 Hz) and save it at ``path``."""
    from iras_drake.data.synthetic import cohort

    experts = list(cohort("cholecystectomy_expert"))
    trainees = cohort("cholecystectomy_trainees")
    pick = np.random.default_rng(seed).permutation(len(trainees))[:n_trainee_trials]
    trials = experts + [trainees[int(i)] for i in sorted(pick)]
    from iras_drake.threads import pinned

    with pinned():
        model = fit_layer_model(trials, "subtask", SegmentalConfig(causal=True, seed=seed),
                                info={"trained_on": f"cholecystectomy_expert + {len(pick)} trainee trials "
                                                    f"(seed {seed})"})
    return model.save(path or default_segmental_path())
