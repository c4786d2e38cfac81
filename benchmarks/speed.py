"""Speed benchmark: the per-step cost of the loops, the multi-rate 20 kHz loop, the demo's CPU
time, the fair baselines of learning and recognition, and cohorts on Dask; one run.

Real-time factors are simulated time over wall time (the best of ``--repeats``, each after a
short warm-up run, so the compiled kernels' one-off loading is not counted per step), measured in
this run beside their baselines:

* ``us_per_step_1khz`` / ``rtf_1khz``: the 3.4.1 loop (complete guidance of the built-in
  trajectory, controller model mismatched, no user) at 1 kHz. Its Diagram: the discrete plant
  (TAMSI, 1 ms, SceneGraph, C++ joint-order gains), the Stribeck friction (eq 3.17, Python), the
  encoders (Python), the force sensors (Python, 1 kHz), the reference (C++ TrajectorySource and
  Demultiplexer), the computed-torque controller (eq 3.9, Python, 1 kHz), the safety supervisor
  (Python, 1 kHz), the presence and e-stop sources and five C++ loggers (100 Hz).
* ``rtf_cpp_reference_1khz``: the same Diagram with only the position controller swapped for
  Drake's C++ InverseDynamicsController (``controller.implementation = "drake_idc"``: same gains,
  same mismatched model, its inputs through C++ permutation gains, a C++ gravity-compensation
  InverseDynamics for the supervisor's hold; its integral is a continuous state, advanced by one
  explicit step per plant step); ``rtf_vs_cpp`` = ``rtf_1khz / rtf_cpp_reference_1khz``. The
  earlier reference (a bare plant with friction and the C++ controller: no encoders, force
  sensors or supervisor) is printed to stderr only.
* ``rtf_20khz``: the multi-rate loop (plant, friction, encoders and the joint-level inner PD at
  20 kHz, the computed-torque model terms and the supervisor at 1 kHz).
* ``rtf_full_loop``: the training loop (``diagrams/training_session.yaml``, shipped models) in
  the practice phase at its session rate.
* ``demo_cpu_s``: ``iras demo --no-serve`` as a subprocess, user + system CPU seconds (the
  compiled kernels loaded from their cache; the same with an empty cache, as a fresh checkout's
  first run compiles them, is printed to stderr).
* ``meanshift_vs_sklearn_same_seeds`` / ``_bin_seeding`` and ``meanshift_modes``; ``gmr_means_vs_
  gmr_predict``: see ``benchmarks/learning.py`` (same functions, same data).
* ``estimator_vs_numpy_rescoring`` / ``estimator_vs_hmmlearn``: see ``benchmarks/recognition.py``,
  here on the shipped recogniser and a trial of the synthetic trainee cohort.
* ``cohort_sessions_per_hour``: ``iras cohort``'s sessions (``--cohort-trainees`` trainees,
  trials cut to ``--cohort-trial-s``) on a LocalCluster of 1 and of 2 workers, workers warm (their
  Diagrams built), the two run in turn ``--cohort-rounds`` times (median; the machine's speed
  drifts between rounds); the cores the sessions got are logged
  (on a shared machine 2 workers cannot get 2 cores: read the ratio with the load).
* ``load_average_1min``: the mean of the 1-minute load average read before each measurement (the
  machine is shared: figures taken under load are pessimistic).

Last line: one JSON object with exactly these keys. Usage: ``python benchmarks/speed.py
[--speed-duration S] [--repeats N] [--no-demo] [--no-cohort]`` (about 10-20 minutes).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

_loads: list[float] = []


def _log(msg: str) -> None:
    _loads.append(os.getloadavg()[0])
    print(f"[speed] {msg} (load {_loads[-1]:.1f})", file=sys.stderr, flush=True)


def multirate_scenario(duration_s: float | None = None):
    """The 3.4.1 scenario of ``benchmarks/tracking.py`` as the multi-rate loop: plant at 20 kHz,
    the inner PD at the plant's rate, model terms and supervisor at 1 kHz."""
    import tracking

    sc = tracking.mismatched()
    sc.name = "tracking_multirate"
    sc.plant.time_step_s = 1.0 / 20000.0
    sc.controller.rate_hz = 1000.0
    sc.controller.inner_pd = True
    if duration_s is not None:
        sc.trajectory.duration_s = duration_s
    return sc


def rtf_multirate(duration: float) -> float:
    """Real-time factor of the multi-rate loop without a user."""
    from tracking import timed_rtf

    from iras_drake.diagram import build_diagram

    sc = multirate_scenario()
    sc.hand.mode = "none"
    built = build_diagram(sc)
    return timed_rtf(built.diagram, built.create_context(), duration)


def rtf_training_loop(trial_s: float) -> float:
    """Real-time factor of the training Diagram in the practice phase (shipped models)."""
    from iras_drake.config import load_yaml
    from iras_drake.data.trial import TrialMeta
    from iras_drake.diagram import build_diagram
    from iras_drake.experiments.session import SUBTASKS, TASK, SessionConfig, run_trial, trainee_plan
    from iras_drake.scenario import Scenario, scenarios_dir

    built = build_diagram(load_yaml(Scenario, scenarios_dir() / "training_session.yaml"))
    plan = trainee_plan(SessionConfig(out=tempfile.mkdtemp(), trainee_skill=0.3, report=False), 3)
    meta = TrialMeta(subject="trainee", skill_level="trainee", task=TASK, trial_number=3, rate_hz=42.0,
                     subtask_names=SUBTASKS, extra={"phase": "practice"})
    path = Path(tempfile.mkdtemp(prefix="iras-speed-")) / "practice.h5"
    # a warm-up trial first: the compiled kernels' one-off loading is not a per-step cost
    run_trial(built, "practice", plan, path.with_name("warm-up.h5"), meta, None, lambda m: None, 0.2)
    return float(run_trial(built, "practice", plan, path, meta, None, lambda m: None, trial_s)["rtf"])


def demo_cpu_seconds(cold_kernels: bool = False) -> float | None:
    """CPU seconds (user + system, the process and its children) of ``iras demo --no-serve``;
    ``cold_kernels``: with an empty kernel cache (``NUMBA_CACHE_DIR``), as on a fresh checkout,
    whose first run compiles every compiled kernel once."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = tempfile.mkdtemp(prefix="iras-speed-demo-")
    env = dict(os.environ)
    if cold_kernels:
        env["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="iras-speed-kernels-")
    proc = subprocess.run([sys.executable, "-m", "iras_drake.cli", "demo", "--no-serve", "--out", out],
                          stdin=subprocess.DEVNULL, capture_output=True, text=True, env=env)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        print(proc.stderr[-3000:], file=sys.stderr)
        return None
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def learning_baselines() -> dict:
    """Mean shift and GMR against sklearn and gmr, as ``benchmarks/learning.py`` measures them."""
    from learning import gmr_baselines, latent_rows, meanshift_baselines

    from iras_drake.data.synthetic import cohort
    from iras_drake.learning.bandwidth import normal_reference_bandwidth
    from iras_drake.learning.pipeline import LearningConfig, SkillLearner

    trials = cohort("tissue_division")
    learner = SkillLearner(LearningConfig()).fit(trials)
    z = latent_rows(learner)
    ms = meanshift_baselines(z, normal_reference_bandwidth(z), _log)
    ms["meanshift_modes"]["true"] = int(trials[0].meta.extra["n_primitives_true"]["left"])
    model = learner.model_
    g = gmr_baselines(model.arms["left"], np.linspace(0, model.duration_s, 10_000), _log)
    return {**ms, **g}


def estimator_figures() -> dict:
    """The online estimator against batched numpy rescoring and hmmlearn (shipped recogniser)."""
    from recognition import estimator_baselines

    from iras_drake.data.synthetic import cohort
    from iras_drake.experiments.session import default_recognizer_path
    from iras_drake.recognition.stacked import StackedHMM

    model = StackedHMM.load(default_recognizer_path())
    tf = model.prepare([cohort("cholecystectomy_trainees")[0]])[0]
    return estimator_baselines(model, tf, 600)


def cohort_rates(trainees: int, trial_s: float, rounds: int = 3) -> dict:
    """Sessions per hour of the same cohort (same trainees, seeds and trial length) on a
    LocalCluster of 1 and of 2 single-threaded workers, both clusters up and warm (every worker has
    built its Diagram) before any clock starts; the two run in turn ``rounds`` times, so they share
    the machine's load, and each figure is the median of its rounds. Logged beside each run: the
    load, the sessions' CPU seconds over the wall (the cores they got) and the driver's CPU."""
    from iras_drake.experiments.cohort import CohortConfig, local_cluster, run_cohort

    spin = ("import time\nt = time.perf_counter() + 1.0\nwhile time.perf_counter() < t: pass\n"
            "print(time.process_time())")

    def cores_available() -> float:
        """CPU seconds two processes spinning for 1 s together get: the cores a 2-worker cohort
        can have now (on a shared machine the kernel shares the CPU between sessions, so two
        processes of one session may get no more than one)."""
        procs = [subprocess.Popen([sys.executable, "-c", spin], stdout=subprocess.PIPE, text=True)
                 for _ in range(2)]
        return sum(float(p.communicate()[0]) for p in procs)

    clusters = {k: local_cluster(k) for k in (1, 2)}
    rates: dict[int, list[float]] = {1: [], 2: []}
    try:
        for r in range(rounds):
            for k, cluster in clusters.items():
                folder = tempfile.mkdtemp(prefix=f"iras-speed-cohort-{k}-")
                cfg = CohortConfig(out=folder, trainees=trainees, seed=1, max_trial_s=trial_s, report=False)
                load0, cores = os.getloadavg()[0], cores_available()
                f = run_cohort(cfg, scheduler=cluster.scheduler_address, progress=False).figures
                rates[k].append(f["sessions_per_hour"])
                _log(f"cohort round {r + 1}/{rounds}, {k} worker(s): {trainees} sessions in "
                     f"{f['sessions_wall_s']:.1f} s ({f['sessions_per_hour']:.0f}/h), sessions' CPU "
                     f"{f['sessions_cpu_s']:.1f} s = {f['cores_busy']:.2f} cores busy, driver CPU "
                     f"{f['driver_cpu_s']:.1f} s; before: load {load0:.1f}, two spinning processes got "
                     f"{cores:.2f} cores")
    finally:
        for cluster in clusters.values():
            cluster.close()
    out = {"1_worker": float(np.median(rates[1])), "2_workers": float(np.median(rates[2]))}
    _log(f"cohort: 2 workers / 1 worker = {out['2_workers'] / out['1_worker']:.2f} (rounds: "
         + ", ".join(f"{b / a:.2f}" for a, b in zip(rates[1], rates[2], strict=True)) + ")")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--speed-duration", type=float, default=5.0, help="simulated s per 1 kHz measurement")
    ap.add_argument("--repeats", type=int, default=3, help="measurements to take the best of")
    ap.add_argument("--trial-s", type=float, default=20.0, help="simulated s of the training-loop run")
    ap.add_argument("--cohort-trainees", type=int, default=6, help="trainees of the cohort measurement")
    ap.add_argument("--cohort-trial-s", type=float, default=3.0, help="trials cut to this many s")
    ap.add_argument("--cohort-rounds", type=int, default=3, help="1- and 2-worker runs in turn (median)")
    ap.add_argument("--no-demo", action="store_true", help="skip timing `iras demo` (demo_cpu_s null)")
    ap.add_argument("--no-cohort", action="store_true", help="skip the cohort (its key null)")
    args = ap.parse_args()

    from tracking import cpp_bare_rtf, cpp_rtf, ours_rtf

    d, reps = args.speed_duration, args.repeats
    _log("the 3.4.1 loop at 1 kHz, and with Drake's C++ InverseDynamicsController")
    rtf_1k = max(ours_rtf(1000.0, d) for _ in range(reps))
    rtf_cpp = max(cpp_rtf(d) for _ in range(reps))
    _log(f"the earlier bare-plant C++ reference (no encoders, force sensors, supervisor): rtf "
         f"{max(cpp_bare_rtf(d) for _ in range(reps)):.2f}")
    _log(f"rtf 1 kHz {rtf_1k:.2f}, C++ reference {rtf_cpp:.2f}; the multi-rate 20 kHz loop")
    rtf_20k = max(rtf_multirate(d / 5) for _ in range(reps))
    _log(f"rtf 20 kHz {rtf_20k:.2f}; the training loop")
    rtf_full = max(rtf_training_loop(args.trial_s) for _ in range(reps))
    _log(f"rtf full loop {rtf_full:.2f}; learning baselines")
    learn = learning_baselines()
    _log("estimator baselines")
    est = estimator_figures()
    demo = None
    if not args.no_demo:
        _log("iras demo --no-serve")
        demo = demo_cpu_seconds()
        _log(f"iras demo --no-serve: {demo} CPU s; again with an empty kernel cache (a fresh checkout)")
        _log(f"iras demo --no-serve with an empty kernel cache: {demo_cpu_seconds(cold_kernels=True)} CPU s")
    cohort = None
    if not args.no_cohort:
        _log("cohorts on Dask")
        cohort = cohort_rates(args.cohort_trainees, args.cohort_trial_s, args.cohort_rounds)
    _log("done")
    out = {
        "us_per_step_1khz": 1e3 / rtf_1k,
        "rtf_1khz": rtf_1k,
        "rtf_cpp_reference_1khz": rtf_cpp,
        "rtf_vs_cpp": rtf_1k / rtf_cpp,
        "rtf_20khz": rtf_20k,
        "rtf_full_loop": rtf_full,
        "demo_cpu_s": demo,
        "meanshift_vs_sklearn_same_seeds": learn["meanshift_vs_sklearn_same_seeds"],
        "meanshift_vs_sklearn_bin_seeding": learn["meanshift_vs_sklearn_bin_seeding"],
        "meanshift_modes": learn["meanshift_modes"],
        "estimator_vs_numpy_rescoring": est["estimator_vs_numpy_rescoring"],
        "estimator_vs_hmmlearn": est["estimator_vs_hmmlearn"],
        "gmr_means_vs_gmr_predict": learn["gmr_means_vs_gmr_predict"],
        "cohort_sessions_per_hour": cohort,
        "load_average_1min": float(np.mean(_loads)),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
