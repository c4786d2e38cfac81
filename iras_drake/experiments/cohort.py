"""A cohort: whole training sessions (thesis 6.1.2) of N synthetic trainees, in parallel on Dask.

The driver prepares what every session shares (the expert's skill model and the intention
recogniser, as folders of arrays + JSON), then runs one task per trainee: a worker process
builds its own training Diagram, runs that trainee's whole session
(:func:`iras_drake.experiments.session.run_session`) in a scratch folder of its own and returns the recorded
trials as :class:`~iras_drake.data.trial.Trial` objects (numpy arrays; Diagrams and Contexts never
leave the worker). The driver alone writes: each finished session's trials go into the one
dataset (``out/dataset``), the session's entry into ``out/cohort.json``, and at the end one
evaluation report (``out/report``) scores every trainee's tests against the expert.

Failure: a worker that dies mid-session loses nothing but that session's partial work; the
scheduler reruns the task on another worker, and since only the driver records, and only a
finished task's result, nothing is recorded twice (``Dataset.add`` also refuses an existing
file). A driver stopped and started again with the same settings skips the trainees already in
``cohort.json``.

Schedulers: a ``LocalCluster`` on loopback (``workers`` processes of one thread each, dashboard
off unless asked for, and then on loopback too), an existing scheduler (``scheduler`` address),
or ``workers = 0``: every session in this process, one after another (the reference the parallel
run must equal). Every fit and every session runs with one BLAS thread (``pinned()``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iras_drake.config import check
from iras_drake.errors import ConfigError, ModelError
from iras_drake.files import write_json_atomic

COHORT_VERSION = 1


@dataclass
class CohortConfig:
    """What a cohort runs. Units s; skills in [0, 1].

    ``trainees`` sessions; trainee i is ``trainee_<i:03d>`` with skill drawn uniformly from
    [``skill_min``, ``skill_max``] by ``seed`` and session seed ``seed * 1000 + i``.
    ``familiarisation``/``cycles``/``tests``/``max_trial_s``: each session's curriculum
    (:class:`iras_drake.experiments.session.SessionConfig`). ``skill_model``/``recognizer``: shared model
    folders (default: the shipped ones). ``report``: write the evaluation report of the tests.
    """

    out: str = "iras_out/cohort"
    trainees: int = 4
    seed: int = 0
    skill_min: float = 0.1
    skill_max: float = 0.9
    familiarisation: int = 0
    cycles: int = 1
    tests: int = 1
    max_trial_s: float = 0.0
    skill_model: str = ""
    recognizer: str = ""
    report: bool = True

    def __post_init__(self) -> None:
        check(isinstance(self.trainees, int) and 1 <= self.trainees <= 10000, "trainees", self.trainees,
              "must be an integer in [1, 10000]")
        check(0.0 <= self.skill_min <= self.skill_max <= 1.0, "skill_min/skill_max",
              (self.skill_min, self.skill_max), "need 0 <= skill_min <= skill_max <= 1")
        check(self.max_trial_s >= 0, "max_trial_s", self.max_trial_s, "must be >= 0 (0: whole trials)")
        check(self.tests >= 1 or not self.report, "tests", self.tests,
              "the report scores the tests: need at least one (or --no-report)")
        check(self.max_trial_s == 0 or not self.report, "max_trial_s", self.max_trial_s,
              "the report scores whole trials: use 0 (whole trials) or --no-report")

    def trainee_specs(self) -> list[dict]:
        """One plain dict per trainee (name, skill, seed): what a task needs besides the models."""
        skills = np.random.default_rng(self.seed).uniform(self.skill_min, self.skill_max, self.trainees)
        return [{"index": i, "trainee": f"trainee_{i:03d}", "skill": round(float(s), 4),
                 "seed": self.seed * 1000 + i} for i, s in enumerate(skills)]


# --- what travels to a worker: model folders as bytes ------------------------------------------


def pack_folder(path: str | Path) -> dict[str, bytes]:
    """A saved model as ``{relative name: bytes}`` to send to a worker: every file under a model
    folder, or the files of a model saved as a stem (``<stem>.json`` + ``<stem>.npz``)."""
    root = Path(path)
    if root.is_dir():
        return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}
    files = sorted(root.parent.glob(root.name + ".*"))
    if not files:
        raise ModelError("no model folder or model files there", file=root)
    return {"../" + p.name: p.read_bytes() for p in files}


def unpack_folder(files: dict[str, bytes], dest: Path, stem: str) -> str:
    """Write :func:`pack_folder`'s files as ``dest/<stem>``; returns the model path to load."""
    root = dest / stem
    for k, b in files.items():
        target = (root / k).resolve()
        if not target.is_relative_to(dest.resolve()):
            raise ConfigError("a packed model file lies outside its folder", field="model file", value=k)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(b)
    return str(root)


def run_trainee(spec: dict, session: dict, models: dict) -> dict:
    """One trainee's whole session in a scratch folder (a Dask task; also run in process).

    ``spec``: :meth:`CohortConfig.trainee_specs` entry; ``session``: SessionConfig fields shared
    by the cohort; ``models``: ``{"skill_model": (stem, files), "recognizer": (stem, files)}``.
    Returns ``{"spec", "trials": [Trial], "figures": [dict], "wall_s", "pid"}`` (``pid``: the
    process that ran it).
    """
    from iras_drake.data.format import load_trial
    from iras_drake.experiments.session import SessionConfig, run_session
    from iras_drake.threads import pinned

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"iras-cohort-{spec['trainee']}-") as tmp:
        paths = {k: unpack_folder(files, Path(tmp) / "models" / k, stem)
                 for k, (stem, files) in models.items()}
        cfg = SessionConfig(out=str(Path(tmp) / "session"), trainee=spec["trainee"],
                            trainee_skill=spec["skill"], seed=spec["seed"], report=False, **session, **paths)
        with pinned():
            result = run_session(cfg, progress=lambda m: None)
        trials = [load_trial(c["file"]) for c in result.trials]
        figures = [{k: v for k, v in c.items() if k not in ("file", "wall_s", "rtf")} for c in result.trials]
    return {"spec": spec, "trials": trials, "figures": figures, "wall_s": time.perf_counter() - t0,
            "pid": os.getpid()}


# --- the driver ----------------------------------------------------------------------------------


@dataclass
class CohortResult:
    """What a cohort produced."""

    out: Path
    dataset: Path
    sessions: list[dict] = field(default_factory=list)
    report: Path | None = None
    figures: dict = field(default_factory=dict)


def _models(cfg: CohortConfig) -> dict:
    from iras_drake.conventions import models_dir, resolve_path
    from iras_drake.experiments.session import default_recognizer_path

    skill = resolve_path(cfg.skill_model) if cfg.skill_model else models_dir() / "skills" / "cholecystectomy"
    rec = resolve_path(cfg.recognizer) if cfg.recognizer else default_recognizer_path()
    return {"skill_model": (Path(skill).name, pack_folder(skill)),
            "recognizer": (Path(rec).name, pack_folder(rec))}


def _state(cfg: CohortConfig, path: Path) -> dict:
    state = {"version": COHORT_VERSION, "config": dataclasses.asdict(cfg), "sessions": []}
    if path.is_file():
        old = json.loads(path.read_text())
        if old.get("version") != COHORT_VERSION:
            raise ConfigError("version is not the one this code reads", file=str(path),
                              field="version", value=old.get("version"))
        keep = {k: v for k, v in old["config"].items() if k != "out"}
        now = {k: v for k, v in state["config"].items() if k != "out"}
        if keep != now:
            diff = sorted(k for k in now if keep.get(k) != now[k])
            raise ConfigError("a cohort with other settings is in this folder; use another --out",
                              file=str(path), field=",".join(diff), value=[now[k] for k in diff])
        state["sessions"] = old["sessions"]
    return state


def run_cohort(cfg: CohortConfig, workers: int = 2, scheduler: str | None = None,
               dashboard: bool = False, on_started=None, progress: bool | None = None) -> CohortResult:
    """Run (or resume) the cohort; see the module docstring. ``workers`` 0 runs in process;
    ``scheduler`` (``tcp://host:port``) uses that cluster instead of a LocalCluster.
    ``on_started(client)`` is called once the tasks are submitted (tests use it)."""
    from iras_drake.data.dataset import Dataset
    from iras_drake.progress import bar

    check(isinstance(workers, int) and workers >= 0, "workers", workers, "must be an integer >= 0")
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    state_path = out / "cohort.json"
    state = _state(cfg, state_path)
    dataset = Dataset(out / "dataset", create=True)
    done = {s["trainee"] for s in state["sessions"]}
    todo = [s for s in cfg.trainee_specs() if s["trainee"] not in done]
    session = {"familiarisation": cfg.familiarisation, "cycles": cfg.cycles, "tests": cfg.tests,
               "max_trial_s": cfg.max_trial_s}
    models = _models(cfg)
    t0 = time.perf_counter()
    pbar = bar(cfg.trainees, "cohort sessions", unit="session", enabled=progress)
    pbar.update(len(done))

    def record(res: dict) -> None:
        name = res["spec"]["trainee"]
        if name in done:  # a duplicate result (cannot happen with one future per key): ignore
            return
        files = [os.path.relpath(dataset.add(t), dataset.root) for t in res["trials"]]
        state["sessions"].append({**res["spec"], "files": files, "figures": res["figures"],
                                  "wall_s": res["wall_s"], "worker_pid": res["pid"]})
        done.add(name)
        write_json_atomic(state_path, state)
        pbar.update(1)

    clock = {"start": time.perf_counter()}  # when the sessions start (after the workers are up)
    try:
        if todo and workers == 0 and scheduler is None:
            for spec in todo:
                record(run_trainee(spec, session, models))
        elif todo:
            _run_dask(todo, session, models, workers, scheduler, dashboard, record, on_started, clock)
    finally:
        pbar.close()
    now = time.perf_counter()
    wall, sessions_wall = now - t0, now - clock["start"]
    state["sessions"].sort(key=lambda s: s["index"])
    write_json_atomic(state_path, state)
    result = CohortResult(out, dataset.root, state["sessions"])
    result.figures = {"trainees": cfg.trainees, "sessions_run": len(todo), "wall_s": wall,
                      "sessions_wall_s": sessions_wall,
                      "sessions_per_hour": 3600.0 * len(todo) / sessions_wall if todo else None,
                      "trials": len(dataset)}
    if cfg.report:
        result.report = _report(cfg, dataset, state["sessions"], out)
        result.figures["report"] = str(result.report)
    return result


def _warm() -> int:
    """Import what a session needs (run on every worker before the clock starts)."""
    import iras_drake.diagram  # noqa: F401
    import iras_drake.experiments.session  # noqa: F401

    return os.getpid()


def _run_dask(todo, session, models, workers, scheduler, dashboard, record, on_started, clock) -> None:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address="127.0.0.1:0" if dashboard else None,
                               worker_dashboard_address=None, silence_logs=40)
        if dashboard:
            print(f"[cohort] Dask dashboard (loopback): {cluster.dashboard_link}", flush=True)
    try:
        with Client(cluster if cluster is not None else scheduler) as client:
            if cluster is not None:
                client.wait_for_workers(workers)
            client.run(_warm)
            clock["start"] = time.perf_counter()
            shared = {"session": session, "models": models}
            fut_models = client.scatter(shared, broadcast=True)
            futures = [client.submit(_task, spec, fut_models, key=f"iras-cohort-{spec['trainee']}",
                                     pure=False) for spec in todo]
            if on_started is not None:
                on_started(client)
            for fut in as_completed(futures):
                record(fut.result())
                fut.release()
    finally:
        if cluster is not None:
            cluster.close()


def _task(spec: dict, shared: dict) -> dict:
    return run_trainee(spec, shared["session"], shared["models"])


def _report(cfg: CohortConfig, dataset, sessions: list[dict], out: Path) -> Path:
    """One evaluation report: every trainee's tests against the expert's HMMs, grouped by skill
    (below / above the middle of the cohort's skill range)."""
    from iras_drake.data.synthetic import cohort
    from iras_drake.evaluation.pipeline import evaluate
    from iras_drake.evaluation.report import write_report
    from iras_drake.threads import pinned

    mid = 0.5 * (cfg.skill_min + cfg.skill_max)
    groups = {s["trainee"]: ("lower skill" if s["skill"] < mid else "higher skill") for s in sessions}
    tests = [t for t in dataset.trials() if t.meta.extra.get("phase") == "test"]
    with pinned():
        ev = evaluate(cohort("cholecystectomy_expert"), tests, groups, progress=lambda m: None)
    return write_report(ev, out / "report", title=f"IRAS cohort: {cfg.trainees} simulated trainees",
                        notes=["Every trainee is simulated: a synthetic surgeon of the stated skill.",
                               "Groups: skill below / above the middle of the cohort's range."])


__all__ = ["CohortConfig", "CohortResult", "run_cohort", "run_trainee"]
