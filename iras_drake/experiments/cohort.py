"""A cohort: whole training sessions (thesis 6.1.2) of N synthetic trainees, in parallel on Dask.

The driver prepares what every session shares (the expert's skill model and the intention
recogniser, as folders of arrays + JSON), then runs one task per trainee. Every worker process
first builds its session kit (:func:`session_kit`: the models unpacked, the training Diagram
built) before the clock starts, and runs each of its sessions on that one Diagram with a fresh
Context per trial (the curriculum of :func:`iras_drake.experiments.session.run_session`, the same
trials), in a scratch folder; it returns the recorded trials as
:class:`~iras_drake.data.trial.Trial` objects (numpy arrays; Diagrams and Contexts never leave
the worker). The driver alone writes: each finished session's trials go into the one dataset
(``out/dataset``), the session's entry into ``out/cohort.json``, and at the end one evaluation
report (``out/report``) scores every trainee's tests against the expert.

Failure: a worker that dies mid-session loses nothing but that session's partial work; the
scheduler reruns the task on another worker (and should it give the task up, the driver submits
it again, up to three times), and since only the driver records, and only a finished task's
result, nothing is recorded twice (``Dataset.add`` also refuses an existing file). A driver
stopped and started again with the same settings skips the trainees already in ``cohort.json``.

Schedulers: a ``LocalCluster`` on loopback (``workers`` processes of one thread each, dashboard
off unless asked for, and then on loopback too), an existing scheduler (``scheduler`` address),
or ``workers = 0``: every session in this process, one after another (the reference the parallel
run must equal). Every fit and every session runs with one BLAS thread (``pinned()``).
"""

from __future__ import annotations

import atexit
import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iras_drake.config import check
from iras_drake.errors import ConfigError, ModelError
from iras_drake.files import write_json_atomic

COHORT_VERSION = 1
#: Times the driver submits a session again after the scheduler gave it up with a lost worker.
_RETRIES = 3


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


#: The session kit of this process (unpacked models, the expert's reference trial, the built
#: training Diagram), keyed by the models' content: a worker builds its Diagram once and runs
#: every later session on it, with a fresh Context per trial. One kit per process (Python
#: LeafSystems are never freed, so a second set of models replaces the first).
_KIT: dict = {}


def _models_key(models: dict) -> str:
    h = hashlib.sha256()
    for name in sorted(models):
        stem, files = models[name]
        h.update(f"{name}\0{stem}\0".encode())
        for rel in sorted(files):
            h.update(rel.encode() + b"\0" + hashlib.sha256(files[rel]).digest())
    return h.hexdigest()


def session_kit(models: dict) -> dict:
    """This process's kit for ``models`` (see :data:`_KIT`), built on first use: ``paths`` (the
    model folders), ``built`` (the training Diagram) and ``reference`` (the expert's longest
    trial, which times the guided replay's footswitch)."""
    key = _models_key(models)
    kit = _KIT.get(key)
    if kit is None:
        from iras_drake.diagram import build_diagram
        from iras_drake.experiments.session import (
            SessionConfig,
            expert_trials,
            learn_models,
            training_scenario,
        )
        from iras_drake.threads import pinned

        _KIT.clear()
        root = Path(tempfile.mkdtemp(prefix="iras-cohort-models-"))
        atexit.register(shutil.rmtree, root, True)
        paths = {k: unpack_folder(files, root / k, stem) for k, (stem, files) in models.items()}
        cfg = SessionConfig(out=str(root), report=False, **paths)
        with pinned():
            experts = expert_trials(cfg)
            skill, rec = learn_models(cfg, experts, root)
            built = build_diagram(training_scenario(cfg, skill, rec))
        kit = {"paths": paths, "built": built, "reference": max(experts, key=lambda t: t.n_frames)}
        _KIT[key] = kit
    return kit


def run_trainee(spec: dict, session: dict, models: dict) -> dict:
    """One trainee's whole session (a Dask task; also run in process): the curriculum of
    :func:`iras_drake.experiments.session.run_session` on this process's Diagram
    (:func:`session_kit`), each trial recorded in a scratch folder and read back.

    ``spec``: :meth:`CohortConfig.trainee_specs` entry; ``session``: SessionConfig fields shared
    by the cohort; ``models``: ``{"skill_model": (stem, files), "recognizer": (stem, files)}``.
    Returns ``{"spec", "trials": [Trial], "figures": [dict], "wall_s", "cpu_s", "pid"}`` (``pid``:
    the process that ran it; ``cpu_s``: its CPU seconds for this session).
    """
    from iras_drake.data.format import load_trial
    from iras_drake.data.trial import TrialMeta
    from iras_drake.experiments.session import SUBTASKS, TASK, SessionConfig, run_trial, trainee_plan
    from iras_drake.threads import pinned

    t0, c0 = time.perf_counter(), time.process_time()
    kit = session_kit(models)
    built = kit["built"]
    trials, figures = [], []
    with tempfile.TemporaryDirectory(prefix=f"iras-cohort-{spec['trainee']}-") as tmp, pinned():
        cfg = SessionConfig(out=tmp, trainee=spec["trainee"], trainee_skill=spec["skill"], seed=spec["seed"],
                            report=False, **session, **kit["paths"])
        phases = cfg.curriculum()
        for i, phase in enumerate(phases):  # as run_session records them
            plan = None if phase == "guided" else trainee_plan(cfg, i)
            meta = TrialMeta(subject=cfg.trainee, skill_level=f"trainee ({cfg.trainee_skill:.2f})", task=TASK,
                             trial_number=i, rate_hz=built.scenario.recorder.rate_hz, subtask_names=SUBTASKS,
                             extra={"phase": phase, "skill": cfg.trainee_skill,
                                    "test_session": phases[: i + 1].count("test")})
            path = Path(tmp) / f"{i:02d}_{phase}.h5"
            fig = run_trial(built, phase, plan, path, meta, kit["reference"], lambda m: None, cfg.max_trial_s)
            trials.append(load_trial(path))
            figures.append({k: v for k, v in fig.items() if k not in ("file", "wall_s", "rtf")})
    return {"spec": spec, "trials": trials, "figures": figures, "wall_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0, "pid": os.getpid()}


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
                                  "wall_s": res["wall_s"], "cpu_s": res["cpu_s"], "worker_pid": res["pid"]})
        done.add(name)
        cpu.append(res["cpu_s"])
        write_json_atomic(state_path, state)
        pbar.update(1)

    cpu: list[float] = []  # CPU seconds of each session recorded by this call
    clock = {"start": time.perf_counter(), "cpu": time.process_time()}  # reset once the workers are warm
    try:
        if todo and workers == 0 and scheduler is None:
            session_kit(models)  # warm, as the workers are
            clock.update(start=time.perf_counter(), cpu=time.process_time())
            for spec in todo:
                record(run_trainee(spec, session, models))
        elif todo:
            _run_dask(todo, session, models, workers, scheduler, dashboard, record, on_started, clock)
    finally:
        pbar.close()
    now = time.perf_counter()
    wall, sessions_wall = now - t0, now - clock["start"]
    driver_cpu = time.process_time() - clock["cpu"]
    state["sessions"].sort(key=lambda s: s["index"])
    write_json_atomic(state_path, state)
    result = CohortResult(out, dataset.root, state["sessions"])
    result.figures = {"trainees": cfg.trainees, "sessions_run": len(todo), "wall_s": wall,
                      "sessions_wall_s": sessions_wall,
                      "sessions_per_hour": 3600.0 * len(todo) / sessions_wall if todo else None,
                      "sessions_cpu_s": float(sum(cpu)), "driver_cpu_s": driver_cpu,
                      "cores_busy": float(sum(cpu)) / sessions_wall if todo else None,
                      "trials": len(dataset)}
    if cfg.report:
        result.report = _report(cfg, dataset, state["sessions"], out)
        result.figures["report"] = str(result.report)
    return result


def _warm(models: dict) -> int:
    """Build this worker's session kit (run on every worker before the clock starts)."""
    session_kit(models)
    return os.getpid()


def local_cluster(workers: int, dashboard: bool = False):
    """The cohort's LocalCluster: ``workers`` processes of one thread each on loopback (Dask's
    nanny starts them with one BLAS/OpenMP thread), the dashboard off unless asked for; the
    workers' statistical profiler (a thread sampling the session's stack every 10 ms) runs only
    with the dashboard, which shows it. The scheduler's HTTP server (its health and metrics
    routes, which run without the dashboard too) takes a free loopback port, not Dask's fixed
    8787, which a second cluster or a user's own dashboard may hold. A worker holds one session
    at a time (the scheduler's ``worker-saturation`` 1.0; Dask's default 1.1 hands a one-thread
    worker two): a session takes seconds, so the next one waits on the scheduler for the first
    worker to finish, not behind a busy worker while another one idles at the cohort's end."""
    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.worker.profile.enabled": bool(dashboard),
                          "distributed.scheduler.worker-saturation": 1.0}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                            dashboard_address="127.0.0.1:0" if dashboard else None,
                            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                            worker_dashboard_address=None, silence_logs=40)


def _run_dask(todo, session, models, workers, scheduler, dashboard, record, on_started, clock) -> None:
    from concurrent.futures import CancelledError

    from distributed import Client, KilledWorker, as_completed

    cluster = None
    if scheduler is None:
        cluster = local_cluster(workers, dashboard)
        if dashboard:
            print(f"[cohort] Dask dashboard (loopback): {cluster.dashboard_link}", flush=True)
    try:
        with Client(cluster if cluster is not None else scheduler) as client:
            if cluster is not None:
                client.wait_for_workers(workers)
            shared = {"session": session, "models": models}
            fut_models = client.scatter(shared, broadcast=True)
            client.run(_warm, models)
            clock.update(start=time.perf_counter(), cpu=time.process_time())
            tries = {spec["trainee"]: 0 for spec in todo}

            def key(spec: dict) -> str:
                n = tries[spec["trainee"]]
                return f"iras-cohort-{spec['trainee']}" + (f"-retry{n}" if n else "")

            def submit(spec: dict):
                fut = client.submit(_task, spec, fut_models, key=key(spec), pure=False)
                specs[fut.key] = spec
                return fut

            # the sessions in one call: the scheduler sees the whole group at once and queues it,
            # handing each worker one session at a time (local_cluster)
            first = client.map(_task, todo, [fut_models] * len(todo), key=[key(s) for s in todo], pure=False)
            specs: dict = {fut.key: spec for fut, spec in zip(first, todo, strict=True)}
            pending = as_completed(first)
            if on_started is not None:
                on_started(client)
            for fut in pending:
                spec = specs.pop(fut.key)
                try:
                    res = fut.result()
                except (CancelledError, KilledWorker):
                    # the scheduler gave the task up with a lost worker (its data, or too many
                    # deaths): run that session again, with the models sent again
                    tries[spec["trainee"]] += 1
                    if tries[spec["trainee"]] > _RETRIES:
                        raise
                    fut_models = client.scatter(shared, broadcast=True)
                    pending.add(submit(spec))
                    continue
                record(res)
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


__all__ = ["CohortConfig", "CohortResult", "local_cluster", "run_cohort", "run_trainee", "session_kit"]
