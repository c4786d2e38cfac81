"""Every loader of a user-supplied file, by name (the fuzz tests and ``benchmarks/bad_input.py``
run each on hostile input; each must end in a valid object or the
:class:`~iras_drake.errors.IrasError` family, within a bounded time).

Each entry takes one path (a file or a folder, as the loader expects).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path


def _trial(p: Path):
    from iras_drake.data.format import load_trial

    return load_trial(p)


def _csv(p: Path):
    from iras_drake.data.csv_io import read_csv

    return read_csv(p)


def _index(p: Path):
    from iras_drake.data.dataset import Dataset

    ds = Dataset(p)
    return [ds.load(e) for e in ds.entries]


def _scenario(p: Path):
    from iras_drake.budget import check_budget
    from iras_drake.scenario import load_scenario

    sc = load_scenario(p)
    check_budget(sc)
    return sc


def _skill_model(p: Path):
    from iras_drake.learning.pipeline import SkillModel

    return SkillModel.load(p)


def _recognizer(p: Path):
    from iras_drake.recognition.stacked import StackedHMM

    return StackedHMM.load(p)


def _expert_model(p: Path):
    from iras_drake.evaluation.expert_model import ExpertModel

    return ExpertModel.load(p)


def _rating(p: Path):
    from iras_drake.evaluation.rating import load_sheet

    return load_sheet(p)


def _jigsaws(p: Path):
    from iras_drake.data.jigsaws import import_jigsaws

    return import_jigsaws(p)


def _session_config(p: Path):
    from iras_drake.experiments.session import load_session_config

    return load_session_config(p)


def _friction_fit(p: Path):
    from iras_drake.trainer.friction_id import load_fit_params

    return load_fit_params(p)


def _reference(p: Path):
    from iras_drake.control.haptic_cue import load_reference

    return load_reference(p)


def _trajectory_csv(p: Path):
    from iras_drake.trainer.trajectory import load_trajectory_csv

    return load_trajectory_csv(p)


#: name -> loader(path)
LOADERS: dict[str, Callable[[Path], object]] = {
    "trial": _trial,
    "csv": _csv,
    "index": _index,
    "scenario": _scenario,
    "skill_model": _skill_model,
    "recognizer": _recognizer,
    "expert_model": _expert_model,
    "rating": _rating,
    "jigsaws": _jigsaws,
    "session_config": _session_config,
    "friction_fit": _friction_fit,
    "haptic_reference": _reference,
    "trajectory_csv": _trajectory_csv,
}

__all__ = ["LOADERS"]


def copy_sample(sample: Path, dest: Path) -> Path:
    """Copy one of :func:`write_samples`' samples to ``dest`` (a folder, the recogniser's two files
    beside each other, or a file with a trajectory CSV's JSON sidecar): one fuzz case's input."""
    import shutil

    if sample.is_dir():
        shutil.copytree(sample, dest)
    elif sample.name == "recognizer":  # two files beside each other
        for s in (".json", ".npz"):
            shutil.copy(sample.with_suffix(s), dest.with_suffix(s))
    else:
        shutil.copy(sample, dest)
        if sample.suffix == ".csv" and sample.with_suffix(".json").is_file():  # the sidecar
            shutil.copy(sample.with_suffix(".json"), dest.with_suffix(".json"))
    return dest


def write_samples(root: str | Path) -> dict[str, Path]:
    """A small valid example of every loader's input under ``root`` (name -> path): the starting
    point the fuzz corpus mutates. Built from the project's own writers, in a few seconds."""
    import json
    import shutil

    import numpy as np

    from iras_drake.data.csv_io import write_csv
    from iras_drake.data.dataset import Dataset
    from iras_drake.data.format import save_trial
    from iras_drake.data.jigsaws import export_jigsaws
    from iras_drake.data.synthetic import generate_trial, make_profile
    from iras_drake.evaluation.rating import template_yaml
    from iras_drake.experiments.session import default_recognizer_path
    from iras_drake.learning.pipeline import ArmSkill, SkillModel
    from iras_drake.trainer.trajectory import builtin_trajectory, save_trajectory_csv

    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    trial = generate_trial("tissue_division", make_profile("S1", 0.8, 0), 0, 10.0)
    out: dict[str, Path] = {"trial": save_trial(trial, root / "trial.h5", overwrite=True)}
    out["csv"] = write_csv(trial, root / "trial.csv")
    ds = Dataset(root / "dataset", create=True)
    if not len(ds):
        ds.add(trial)
    out["index"] = ds.root
    (root / "scenario.yaml").write_text("name: fuzz\nplant:\n  time_step_s: 1e-3\ntrajectory:\n"
                                        "  duration_s: 2.0\n  rate_hz: 100\nlogging:\n  rate_hz: 50\n")
    out["scenario"] = root / "scenario.yaml"
    k, d = 2, 6
    cov = np.tile(np.eye(d) * 0.01, (k, 1, 1))
    arm = dict(priors=np.full(k, 0.5), means=np.zeros((k, d)), covariances=cov, t_start=0.0, t_end=2.0,
               pca_mean=np.zeros(5), pca_scale=np.ones(5), pca_components=np.eye(5),
               latent_means=np.zeros((k, 6)), latent_covariances=cov)
    arms = {a: ArmSkill(arm=a, **arm) for a in ("left", "right")}
    model = SkillModel(task="fuzz", duration_s=2.0, arms=arms, subtasks={}, subtask_bounds={},
                       mixture_covariance="total", meta={})
    out["skill_model"] = model.save(root / "skill_model")
    rec = default_recognizer_path()
    for suffix in (".json", ".npz"):
        shutil.copy(rec.with_suffix(suffix), root / f"recognizer{suffix}")
    out["recognizer"] = root / "recognizer"
    out["expert_model"] = root / "expert.npz"  # no valid sample: random and damaged content only
    np.savez(out["expert_model"], header=np.frombuffer(b"{}", np.uint8))
    out["rating"] = root / "sheet.yaml"
    import re

    sheet = re.sub(r"^(  \d+):      #", r"\1: 1 #", template_yaml("R1", "T1"), flags=re.M)
    out["rating"].write_text(sheet.replace(":      #", ": 3 #"))
    out["jigsaws"] = export_jigsaws([trial], root / "jigsaws", "Fuzz")
    out["session_config"] = root / "session.yaml"
    out["session_config"].write_text("trainee: T1\n")
    out["friction_fit"] = root / "fit.json"
    out["friction_fit"].write_text(json.dumps({"schema_version": 1, "axes": {
        "pitch": {"mu_e": 0.5, "a2": 0.1, "a1": 0.2, "a0": 0.3, "v_s": 0.02, "radius_m": 0.06}}}))
    out["haptic_reference"] = root / "reference.json"
    t = np.linspace(0.0, 1.0, 11)
    out["haptic_reference"].write_text(json.dumps({"t": t.tolist(),
                                                    "points": np.zeros((11, 2, 3)).tolist()}))
    out["trajectory_csv"] = root / "trajectory.csv"
    save_trajectory_csv(builtin_trajectory(1.0, 20.0), out["trajectory_csv"])
    return out


def json_slots(doc, limit: int = 50) -> list[tuple[object, object]]:
    """Every ``(container, key)`` of a JSON document, depth first (the first ``limit`` items of each
    list): the places a fuzz case may give a random value."""
    out: list[tuple[object, object]] = []

    def walk(x):
        if isinstance(x, dict):
            out.extend((x, k) for k in x)
            for v in x.values():
                walk(v)
        elif isinstance(x, list):
            out.extend((x, i) for i in range(min(len(x), limit)))
            for v in x[:limit]:
                walk(v)

    walk(doc)
    return out
