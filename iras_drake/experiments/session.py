"""A training session (thesis 6.1.2) for one trainee on the training Diagram.

The curriculum: familiarisation (the trainee operates freely), then ``cycles`` times a guided
replay of the expert's learned model (complete guidance: the robot moves the trainee's hands) and
a practice run with intention-aware haptic cues, then ``tests`` runs without guidance, then the
evaluation report against the expert. Every trial is recorded to ``out/trials/``; the session's
progress is written to ``out/session.json`` after each trial, so a stopped session resumes where
it stopped without losing or repeating a recorded trial.

Embedded defaults: the synthetic expert (``cohort("cholecystectomy_expert")``) and a synthetic
trainee of skill ``trainee_skill`` (their hand follows their own plan from
:func:`iras_drake.data.synthetic.generate_trial`); the built-in patient. Every default can be
replaced: the expert's recorded trials (``expert_dataset``), a learned skill model and a
recogniser (folders), the trainee's own plans (``trainee_dataset``).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iras_drake.config import ConfigError, check, load_yaml
from iras_drake.conventions import N_JOINTS, model_exists
from iras_drake.files import write_json_atomic

TASK = "cholecystectomy"
SUBTASKS = ("dissection", "clearance_check", "clipping", "division")
#: Right-port tool per subtask (5.3.1); the left port holds the grasping forceps (index 0).
RIGHT_TOOL = {"dissection": 1, "clearance_check": 2, "clipping": 3, "division": 4}
STATE_VERSION = 1


@dataclass
class SessionConfig:
    """What a session does; units s, m, rad. See the module docstring.

    ``max_trial_s`` > 0 cuts every trial to that many seconds (a quick look; the evaluation
    needs whole trials, so set ``report`` false with it). ``evaluate_phases``: whose trials the
    report scores against the expert (the thesis scored the tests). ``video``: record the
    laparoscope's video beside every trial (``<trial>.mp4``; see docs/architecture.md, "The
    laparoscope view").
    """

    out: str = "iras_out/session"
    trainee: str = "trainee"
    trainee_skill: float = 0.5
    seed: int = 7
    familiarisation: int = 1
    cycles: int = 1
    tests: int = 1
    expert_dataset: str = ""
    expert_subject: str = "expert"
    trainee_dataset: str = ""
    skill_model: str = ""
    recognizer: str = ""
    scenario: str = ""
    meshcat: bool = False
    video: bool = False
    max_trial_s: float = 0.0
    report: bool = True
    evaluate_phases: tuple[str, ...] = ("test",)

    def __post_init__(self) -> None:
        check(0.0 <= self.trainee_skill <= 1.0, "trainee_skill", self.trainee_skill, "must be in [0, 1]")
        for name in ("familiarisation", "cycles", "tests"):
            v = getattr(self, name)
            check(isinstance(v, int) and 0 <= v <= 50, name, v, "must be an integer in [0, 50]")
        for ph in self.evaluate_phases:
            check(ph in ("familiarisation", "practice", "test"), "evaluate_phases", ph,
                  "must be familiarisation, practice or test")
        if self.report:
            n = sum(self.curriculum().count(ph) for ph in self.evaluate_phases)
            check(n >= 1, "evaluate_phases", list(self.evaluate_phases),
                  "the evaluation report needs at least one trial of these phases (e.g. --tests 1)")
        check(self.max_trial_s >= 0, "max_trial_s", self.max_trial_s, "must be >= 0 (0: whole trials)")
        for name in ("expert_dataset", "trainee_dataset", "skill_model", "recognizer", "scenario"):
            v = getattr(self, name)
            if v and not model_exists(v):
                raise ConfigError("does not exist", field=name, value=v)

    def curriculum(self) -> list[str]:
        """The phases in order (6.1.2)."""
        return (["familiarisation"] * self.familiarisation + ["guided", "practice"] * self.cycles
                + ["test"] * self.tests)


def _progress(msg: str) -> None:
    print(f"[session] {msg}", file=sys.stderr, flush=True)


# --- inputs: expert, trainee plans, models ------------------------------------------------------


def check_trials(trials, what: str) -> None:
    """Refuse trials of another task, another trainer layout or without the session's subtasks."""
    if not trials:
        raise ConfigError(f"{what}: no trials")
    for t in trials:
        where = f"{what}: trial {t.meta.subject!r} #{t.meta.trial_number}"
        if t.meta.task != TASK:
            raise ConfigError(f"{where}: task = {t.meta.task!r}, the session trains {TASK!r}")
        if t.measured_js.shape[1:] != (N_JOINTS,):
            raise ConfigError(f"{where}: measured_js shape {t.measured_js.shape}: not this trainer's "
                              f"two 5-joint arms ({N_JOINTS} joints)")
        missing = [s for s in SUBTASKS if s not in tuple(t.meta.subtask_names)]
        if missing:
            raise ConfigError(f"{where}: subtask_names {list(t.meta.subtask_names)} lack {missing}")


def check_skill_model(model, where: str) -> None:
    """The model must be of the session's task, with one model per subtask."""
    if model.task != TASK:
        raise ConfigError(f"{where}: a model of task {model.task!r}; the session trains {TASK!r}")
    missing = [s for s in SUBTASKS if s not in model.subtasks]
    if missing:
        raise ConfigError(f"{where}: the model has no subtask model for {missing}")


def check_recognizer(model, where: str) -> None:
    """The recogniser must know the session's subtasks."""
    names = tuple(getattr(model, "subtask_names", ()) or ())
    if names and names != SUBTASKS:
        raise ConfigError(f"{where}: recognises subtasks {list(names)}, the session needs {list(SUBTASKS)}")


def expert_trials(cfg: SessionConfig):
    """The expert's trials: a dataset folder, or the built-in synthetic expert."""
    if cfg.expert_dataset:
        from iras_drake.data.dataset import Dataset

        ds = Dataset(cfg.expert_dataset)
        trials = list(ds.trials(subject=cfg.expert_subject))
        if not trials:
            raise ConfigError(f"expert_subject = {cfg.expert_subject!r}: no trials of that subject in "
                              f"{cfg.expert_dataset}")
    else:
        from iras_drake.data.synthetic import cohort

        trials = cohort("cholecystectomy_expert")
    check_trials(trials, "expert")
    return trials


def trainee_plan(cfg: SessionConfig, index: int, own=None):
    """The trial the simulated trainee intends at step ``index`` (their own recordings cycle)."""
    if own:
        return own[index % len(own)]
    from iras_drake.data.synthetic import generate_trial, make_profile

    profile = make_profile(cfg.trainee, cfg.trainee_skill, cfg.seed)
    return generate_trial(TASK, profile, index)


def learn_models(cfg: SessionConfig, experts, out: Path) -> tuple[str, str]:
    """Skill model and recogniser folders: the given ones, or learned from the expert now."""
    from iras_drake.learning.pipeline import SkillModel, fit_skill
    from iras_drake.scenario import load_scenario, scenarios_dir

    models = out / "models"
    skill_path = cfg.skill_model
    if skill_path:
        check_skill_model(SkillModel.load(skill_path), f"skill_model {skill_path}")
    else:
        skill_path = str(models / "skill_model")
        if not (Path(skill_path) / "model.json").is_file():
            _progress(f"learning the expert's skill model from {len(experts)} trials (DTW, PCA, mean "
                      "shift, GMM, GMR)")
            fit_skill(experts).save(skill_path)
    from iras_drake.recognition.stacked import StackedHMM

    sc_path = cfg.scenario or scenarios_dir() / "training_session.yaml"
    mode = load_scenario(sc_path).mode
    if getattr(getattr(mode, "estimator", None), "kind", "") == "segmental":  # the scenario's model
        return skill_path, cfg.recognizer or mode.recognizer  # checked when the Diagram is built
    rec_path = cfg.recognizer or str(default_recognizer_path())
    if not model_exists(rec_path):
        rec_path = str(models / "recognizer")
        if not model_exists(rec_path):
            train_default_recognizer(rec_path, experts)
    check_recognizer(StackedHMM.load(rec_path), f"recognizer {rec_path}")
    return skill_path, rec_path


def default_recognizer_path() -> Path:
    """The recogniser shipped with the project (``models/recognizer/cholecystectomy``)."""
    from iras_drake.conventions import models_dir

    return models_dir() / "recognizer" / "cholecystectomy"


def recognizer_config():
    """The stacked HMM configuration of the session's recogniser (a light one: it trains in
    about a minute and runs online at 42 Hz)."""
    from iras_drake.recognition.stacked import RecognitionConfig

    return RecognitionConfig(n_primitives=4, subtask_states=3, subtask_mix=1, subtask_window=120,
                             subtask_stride=6, max_frames_per_primitive=1000)


def train_default_recognizer(path: str | Path, experts=None, n_trainee_trials: int = 24, seed: int = 0):
    """Train the session's recogniser on the expert and ``n_trainee_trials`` random trials of the
    built-in trainee cohort (thesis 5.3.2 trained on many subjects), and save it at ``path``."""
    from iras_drake.data.synthetic import cohort
    from iras_drake.recognition.stacked import StackedHMM

    experts = experts if experts is not None else cohort("cholecystectomy_expert")
    trainees = cohort("cholecystectomy_trainees")
    pick = np.random.default_rng(seed).permutation(len(trainees))[:n_trainee_trials]
    _progress(f"training the stacked-HMM intention recogniser on {len(experts)} expert and "
              f"{len(pick)} trainee trials (about a minute)")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return StackedHMM(recognizer_config()).fit(list(experts) + [trainees[i] for i in pick]).save(path)


# --- the Diagram and one trial ------------------------------------------------------------------


def training_scenario(cfg: SessionConfig, skill_path: str, rec_path: str, force_subtask: int = -1):
    """The training scenario (``diagrams/training_session.yaml`` or ``cfg.scenario``) with the models."""
    from iras_drake.scenario import load_scenario, scenarios_dir

    path = cfg.scenario or scenarios_dir() / "training_session.yaml"
    sc = load_scenario(path)
    if sc.kind != "training":
        raise ConfigError(f"{path}: mode.kind = {sc.kind!r}, the session needs 'training'")
    sc.mode = dataclasses.replace(sc.mode, skill_model=skill_path, recognizer=rec_path,
                                  force_subtask=force_subtask)
    if cfg.meshcat:
        sc.visualizer.enabled = True
    if cfg.video:  # the laparoscope's video beside every trial (the scenario's laparoscope, or the default)
        from iras_drake.view.scope import LaparoscopeConfig

        sc.laparoscope = sc.laparoscope or LaparoscopeConfig()
        sc.laparoscope.video.enabled = True
    return sc


def guided_schedule(model, reference=None):
    """Tools, footswitch and labels over the guided replay (s): from the expert's reference trial
    when given (time-scaled to the model), else from the model's subtask bounds."""
    t = np.linspace(0.0, model.duration_s, max(2, int(model.duration_s * 10)))
    sub = np.zeros(t.size)
    for i, name in enumerate(SUBTASKS):
        lo, hi = model.subtask_bounds.get(name, (np.inf, np.inf))
        sub[(t >= lo) & (t <= hi)] = i
    tools = np.column_stack([np.zeros(t.size), [RIGHT_TOOL[SUBTASKS[int(k)]] for k in sub]])
    foot = np.zeros(t.size)
    if reference is not None:
        tr = (reference.time - reference.time[0]) * model.duration_s / max(reference.duration_s, 1e-9)
        idx = np.clip(np.searchsorted(tr, t), 0, len(tr) - 1)
        foot = reference.footswitch[idx].astype(float)
    return t, tools, foot, sub


def reference_start(built) -> np.ndarray:
    """Where the guided replay starts (10, project order): the Diagram's exported
    ``desired_state`` at t = 0."""
    ctx = built.create_context(phase="guided")
    return built.diagram.GetOutputPort("desired_state").Eval(ctx)[:N_JOINTS].copy()


def run_trial(built, phase: str, plan, path: Path, meta, reference=None, progress=_progress,
              max_s: float = 0.0) -> dict:
    """Simulate one trial of ``phase`` (at most ``max_s`` s if > 0) and record it to ``path``;
    returns its figures. The trial drives the training Diagram through its exported inputs: the
    trainee's plan (intent, tools, footswitch, labels) through the convenience player, the
    ``phase`` fixed (docs/architecture.md, "Composition root")."""

    from iras_drake.diagram import TrialPlan

    model = built.skill_model
    if phase == "guided":
        duration = model.duration_s
        t, tools, foot, sub = guided_schedule(model, reference)
        q0 = reference_start(built)
        trial_plan = TrialPlan.of(t, np.tile(q0, (t.size, 1)), tools, foot, sub)
    else:
        duration = plan.duration_s
        trial_plan = TrialPlan.of_trial(plan)
        q0 = plan.measured_js[0]
    if max_s > 0:
        duration = min(duration, max_s)
    device = None
    person = built.parts.person_at_handles  # a person at a device: the plan sets the trial's schedule
    if built.device is not None:  # at the wall clock; a link fault ends the trial
        from iras_drake.experiments.device import DeviceTrial

        # only the guided replay needs the instruments at its start (the controllers pull them
        # there); a person's own trial starts where their hands hold the instruments
        device = DeviceTrial(built, None if person and phase != "guided" else q0, meta)
    ctx = built.create_context(trial_plan, phase, q0)
    rec = built.recorder
    rec.start(path, meta, labels=not person)  # a person's gestures are not known: no labels
    video = built.video
    if video is not None:  # the laparoscope's video beside the trial file (docs/architecture.md)
        from iras_drake.view.video import video_path_for

        video.start(video_path_for(path, built.scenario.laparoscope.video.codec), ctx.get_time())
    record_view = built.visualizer is not None and phase == "guided"
    if record_view:
        built.visualizer.StartRecording()
    sim = built.simulator(ctx)
    wall0 = time.perf_counter()
    steps = max(1, int(duration // 10))
    try:
        sim.Initialize()
        if device is not None:
            device.attach(sim, ctx)
        for k in range(1, steps + 1):
            sim.AdvanceTo(duration * k / steps)
            if device is not None and device.faulted:
                duration = ctx.get_time()
                break
            progress(f"{phase}: {duration * k / steps:6.1f} / {duration:.1f} s simulated")
    except BaseException:
        rec.abort()
        if video is not None:
            video.abort()
        if device is not None:
            device.finish()
        raise
    dev = device.finish() if device is not None else {}
    if rec.writer is not None:
        rec.stop(device.meta() if device is not None else None)
    wall = time.perf_counter() - wall0
    if video is not None:  # after the trial: the render process finishing the file is not loop time
        video.stop(duration)
    if record_view:
        built.visualizer.StopRecording()
        built.visualizer.PublishRecording()
    logs = built.loggers
    cue = logs["cue_force"].FindLog(ctx).data().T.reshape(-1, 2, 3)
    return {"phase": phase, "file": str(path), "duration_s": float(duration), "wall_s": wall,
            "rtf": float(duration / wall) if wall > 0 else float("inf"),
            "max_cue_force_n": float(np.linalg.norm(cue, axis=-1).max()) if cue.size else 0.0,
            **({"video_frame_ms": 1e3 * float(np.median(video.frame_cost_s)),  # the loop's share
                "video_finish_s": video.finish_s}  # waited at the end for the render process
               if video is not None and video.frame_cost_s else {}), **dev}


def deviation_from_model(trial, model, rate_hz: float = 50.0) -> float:
    """Mean distance (m) of the trial's tips from the expert model's mean tip path (nearest point)."""
    from scipy.spatial import cKDTree

    from iras_drake.trainer.kinematics import tip_position_world

    t = np.arange(0.0, model.duration_s, 1.0 / rate_hz)
    ref = tip_position_world(np.nan_to_num(model.predict_joints(t)))
    tips = trial.tip_positions()
    d = [cKDTree(ref[:, a]).query(tips[:, a])[0] for a in range(2)]
    return float(np.mean(np.concatenate(d)))


# --- the session ---------------------------------------------------------------------------------


@dataclass
class SessionResult:
    """What a session produced: trial figures in curriculum order, the report, the figures."""

    out: Path
    trials: list[dict] = field(default_factory=list)
    report: Path | None = None
    figures: dict = field(default_factory=dict)


def run_session(cfg: SessionConfig, stop_after: int | None = None, progress=_progress,
                meshcat=None, draw_unrecorded: bool = True) -> SessionResult:
    """Run (or resume) a session; ``stop_after`` trials run in this call at most (then it returns,
    as a user stopping the session would; calling again resumes). ``meshcat``: draw the trials
    there (the guided replay is recorded into ``out/replay.html``). ``draw_unrecorded=False``
    (nobody watches the live Meshcat): the trials the replay does not record run on a second,
    otherwise identical Diagram without the drawing systems (the same trial files)."""
    from iras_drake.data.format import load_trial
    from iras_drake.data.trial import TrialMeta
    from iras_drake.diagram import build_diagram

    out = Path(cfg.out)
    (out / "trials").mkdir(parents=True, exist_ok=True)
    state_path = out / "session.json"
    state = {"version": STATE_VERSION, "config": dataclasses.asdict(cfg), "completed": []}
    if state_path.is_file():
        old = json.loads(state_path.read_text())
        if old.get("version") != STATE_VERSION:
            raise ConfigError(f"{state_path}: version = {old.get('version')!r}, "
                              f"this code reads {STATE_VERSION}")
        keep = {k: v for k, v in old["config"].items() if k not in ("meshcat", "out", "video")}
        now = {k: v for k, v in json.loads(json.dumps(dataclasses.asdict(cfg))).items()
               if k not in ("meshcat", "out", "video")}
        if keep != now:
            diff = sorted(k for k in now if keep.get(k) != now[k])
            raise ConfigError(f"{state_path}: a session with other settings ({diff}) is in this folder; "
                              "use another --out or the same settings to resume")
        state["completed"] = [c for c in old["completed"] if Path(c["file"]).is_file()]
    t_start = time.perf_counter()
    experts = expert_trials(cfg)
    own = None
    if cfg.trainee_dataset:
        from iras_drake.data.dataset import Dataset

        own = list(Dataset(cfg.trainee_dataset).trials(subject=cfg.trainee))
        check_trials(own, "trainee_dataset")
    skill_path, rec_path = learn_models(cfg, experts, out)
    state["models"] = {"skill_model": skill_path, "recognizer": rec_path}
    write_json_atomic(state_path, state)
    phases = cfg.curriculum()
    scenario = training_scenario(cfg, skill_path, rec_path)
    done = len(state["completed"])
    result = SessionResult(out, list(state["completed"]))
    if done < len(phases):
        progress(f"building the training Diagram ({len(phases) - done} of {len(phases)} trials to run)")
        if cfg.meshcat and meshcat is None:
            from iras_drake.diagram.visualizer import local_meshcat

            meshcat = local_meshcat()
            progress(f"Meshcat: {meshcat.web_url()}")
        built = build_diagram(scenario, meshcat=meshcat)
        quiet = None  # the Diagram without drawing, built at the first trial that needs it
        ref_trial = max(experts, key=lambda t: t.n_frames)
        ran = 0
        for i in range(done, len(phases)):
            if stop_after is not None and ran >= stop_after:
                return result
            phase = phases[i]
            plan = None if phase == "guided" else trainee_plan(cfg, i, own)
            meta = TrialMeta(subject=cfg.trainee, skill_level=f"trainee ({cfg.trainee_skill:.2f})", task=TASK,
                             trial_number=i, rate_hz=built.scenario.recorder.rate_hz, subtask_names=SUBTASKS,
                             extra={"phase": phase, "skill": cfg.trainee_skill,
                                    "test_session": phases[: i + 1].count("test")})
            path = out / "trials" / f"{i:02d}_{phase}.h5"
            if path.exists():
                path.unlink()  # an unfinished trial of a stopped session: record it again
            progress(f"trial {i + 1}/{len(phases)}: {phase}")
            runs_on = built
            if (not draw_unrecorded and phase != "guided" and built.meshcat is not None
                    and built.device is None):
                if quiet is None:
                    quiet = build_diagram(dataclasses.replace(
                        scenario, visualizer=dataclasses.replace(scenario.visualizer, enabled=False)))
                runs_on = quiet
            fig = run_trial(runs_on, phase, plan, path, meta, ref_trial, progress, cfg.max_trial_s)
            state["completed"].append(fig)
            write_json_atomic(state_path, state)
            result.trials.append(fig)
            ran += 1
            if fig.get("faulted"):  # the device faulted: the trial keeps what it recorded; stop here
                progress(f"trial {i + 1} ended at {fig['fault_time_s']:.2f} s by a device fault "
                         f"({', '.join(fig['device_link']['faults'])}); run again to continue")
                result.figures["device_fault"] = fig["device_link"]
                return result
        if built.meshcat is not None:
            lap = built.laparoscope
            if lap is not None:  # the replay opens on the laparoscope; a second file from outside
                from iras_drake.systems.laparoscope import set_outside_view, set_scope_view_opaque

                set_scope_view_opaque(built.meshcat, lap.camera.config)
            from iras_drake.view.replay import guided_trial, replay_with_video

            page = replay_with_video(built.meshcat.StaticHtml(), out / "replay.html",
                                     guided_trial(result.trials))
            (out / "replay.html").write_text(page)
            result.figures["replay_html"] = str(out / "replay.html")
            if lap is not None:
                set_outside_view(built.meshcat, lap.anatomy)
                (out / "replay_outside.html").write_text(built.meshcat.StaticHtml())
                result.figures["replay_outside_html"] = str(out / "replay_outside.html")
                set_scope_view_opaque(built.meshcat, lap.camera.config)
    if not cfg.report:
        result.figures = {**result.figures, "trials": len(result.trials),
                          "session_s": time.perf_counter() - t_start}
        return result
    # evaluation of the tests against the expert
    from iras_drake.evaluation.pipeline import evaluate
    from iras_drake.evaluation.report import write_report
    from iras_drake.learning.pipeline import SkillModel

    recorded = {c["phase"]: [] for c in result.trials}
    for c in result.trials:
        if not c.get("faulted"):  # a trial a device fault cut short is kept, not scored
            recorded[c["phase"]].append(load_trial(c["file"]))
    tests = [t for ph in cfg.evaluate_phases for t in recorded.get(ph, [])]
    progress(f"evaluating {len(tests)} {'/'.join(cfg.evaluate_phases)} trial(s) against the expert's HMMs")
    ev = evaluate(experts, tests, {cfg.trainee: "trainee"}, progress=lambda m: progress(m), shipped=True)
    person = scenario.person_at_handles
    notes = ["The trainee is the person at the trainer's handles." if person
             else "The trainee is simulated: a synthetic surgeon of the stated skill."]
    from iras_drake.view.replay import trial_videos

    result.report = write_report(ev, out / "report", title=f"IRAS training session: {cfg.trainee}",
                                 notes=notes, videos=trial_videos(result.trials))  # each trial's video
    model = SkillModel.load(skill_path)
    dev = {ph: float(np.mean([deviation_from_model(t, model) for t in ts])) * 1e3
           for ph, ts in recorded.items() if ph != "guided"}
    result.figures = {
        **result.figures,
        "trials": len(result.trials),
        "cue_bound_n": scenario.haptic_cue.max_force_n,
        "deviation_mm": dev,
        "max_cue_force_n": max((c["max_cue_force_n"] for c in result.trials), default=0.0),
        "rtf": {c["phase"]: c["rtf"] for c in result.trials},
        "report": str(result.report),
        "session_s": time.perf_counter() - t_start,
    }
    return result


def load_session_config(path: str | Path) -> SessionConfig:
    """A session configuration from YAML (strict)."""
    return load_yaml(SessionConfig, path)


__all__ = ["SessionConfig", "run_session", "run_trial", "deviation_from_model"]
