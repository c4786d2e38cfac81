"""A training session against ``iras device-emulator`` at the wall clock (the emulator's stand-in hand
follows the simulated trainee's intent). Serial and short: the xdist group of the wall-clock tests;
bounds loose enough for a loaded 2-core machine (the tight figures are ``benchmarks/device.py``'s)."""

from __future__ import annotations

import dataclasses
import threading
from pathlib import Path

import numpy as np
import pytest
from test_device_realtime import Emulator

from iras_drake.data.format import load_trial
from iras_drake.device.transport import write_key
from iras_drake.experiments.session import SessionConfig, run_session
from iras_drake.scenario import scenarios_dir

pytestmark = pytest.mark.xdist_group("device_wallclock")

SCENARIO = scenarios_dir() / "device" / "training_session.yaml"
#: Both watchdogs here (ms): the scenario's 20 ms hold on a quiet machine; at a load of ~15 on 2
#: cores a stall of 20-60 ms comes every few seconds (the benchmark measures the 20 ms figures).
BOUND_MS = 100


@pytest.fixture(scope="module")
def key_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("device_session") / "device.key"
    write_key(p)
    return p


def _emulator(key_file) -> Emulator:
    return Emulator(key_file, "--scenario", str(SCENARIO), "--emulator-inputs", "--rate", "500",
                    "--bound-ms", str(BOUND_MS))


def _config(tmp_path: Path, endpoint: str, key_file, name: str, seconds: float) -> SessionConfig:
    sc = tmp_path / f"{name}.yaml"
    sc.write_text(SCENARIO.read_text().replace("tcp://127.0.0.1:5600", endpoint)
                  .replace('key_file: ""', f"key_file: {key_file}\n    status_bound_s: {BOUND_MS / 1e3}"))
    return SessionConfig(out=str(tmp_path / name), familiarisation=0, cycles=1, tests=0, report=False,
                         max_trial_s=seconds, scenario=str(sc), skill_model="models/skills/cholecystectomy",
                         recognizer="models/recognizer/cholecystectomy")


def test_a_practice_trial_runs_against_the_emulator_with_the_link_figures(tmp_path, key_file):
    emu = _emulator(key_file)
    try:
        res = run_session(_config(tmp_path, emu.endpoint, key_file, "run", 1.5), progress=lambda m: None)
    finally:
        summary = emu.stop()
    assert [t["phase"] for t in res.trials] == ["guided", "practice"][: len(res.trials)]
    practice = res.trials[-1]
    assert not practice["faulted"], practice["device_link"]
    assert summary["emulator_inputs"] > 0.8 * summary["effort_commands"] > 0  # the stand-in's intent came
    trial = load_trial(practice["file"])
    link = trial.meta.extra["device_link"]  # the link's figures are kept with the trial
    for k in ("round_trip_us", "period_jitter_us", "dropped_per_10k", "overruns_per_10k"):
        assert k in link and k in practice["device_link"]
    assert link["faults"] == [] and link["dropped_per_10k"] <= 10 and link["modes_sent"]["EFFORT"] > 500
    assert 0 < link["round_trip_us"]["p50"] < 20e3
    assert np.isfinite(trial.measured_js).all() and abs(trial.time[-1] - 1.5) < 0.05
    # the device moved with the trainee's intent: the recorded pose follows the trainee's plan
    from iras_drake.experiments.session import trainee_plan

    plan = trainee_plan(_config(tmp_path, emu.endpoint, key_file, "run", 1.5), 1)
    t_plan = plan.time - plan.time[0]
    q_plan = np.array([np.interp(trial.time, t_plan, plan.measured_js[:, j]) for j in range(10)]).T
    moved = np.abs(q_plan[-1] - q_plan[0]).max()
    assert moved > 0.01 and np.abs(trial.measured_js - q_plan).max() < 0.5 * moved + 0.02


def test_a_device_fault_mid_trial_ends_it_as_faulted_and_keeps_the_good_samples(tmp_path, key_file):
    for attempt in range(3):  # a fault of its own before the kill (a stall on a loaded machine): again
        emu = _emulator(key_file)
        killed = []

        def progress(msg: str, emu=emu, killed=killed) -> None:  # kill the device ~1 s into the replay
            if msg.endswith("guided"):
                timer = threading.Timer(1.2, lambda: (emu.proc.kill(), killed.append(True)))
                timer.start()
                killed.append(timer)

        try:
            res = run_session(_config(tmp_path, emu.endpoint, key_file, f"fault{attempt}", 3.0),
                              progress=progress)
        finally:
            killed[0].join()
            emu.stop()
        last = res.trials[-1]
        if last.get("faulted") and last["device_link"]["faults"] == ["status_late"] and len(killed) == 2:
            break
    assert last["phase"] == "guided" and last["faulted"], last
    assert last["device_link"]["status_bound_ms"] == BOUND_MS
    assert "device_fault" in res.figures and len(res.trials) == 1  # the session stopped there
    assert 0.2 < last["fault_time_s"] < 2.9
    assert last["duration_s"] == pytest.approx(last["fault_time_s"], abs=0.01)
    trial = load_trial(last["file"])  # kept, marked, and only what the device vouched for
    assert trial.meta.extra["device_faulted"]["faults"] == ["status_late"]
    assert trial.n_frames >= 5 and np.isfinite(trial.measured_js).all()
    assert trial.time[-1] <= last["fault_time_s"] + 1e-9
    assert trial.meta.extra["device_link"]["faults"] == ["status_late"]


def test_a_session_trial_with_a_person_at_the_handles(tmp_path, key_file):
    """A real trainer: no simulated hand (``hand.mode: none``, no emulator inputs), so the person's
    hands move the device and the device's own pedal is theirs. The session runs unchanged: the
    trial starts where the instruments are, the pedal it records (and the patient gets) is the
    device's, and no gesture labels are recorded (nobody knows the person's). Nobody is at the
    emulator's handles, so its presence sensors say so (with them forced on, the light grasp axis,
    which nothing then holds, sped up under force control until the host refused its speed)."""
    emu = Emulator(key_file, "--scenario", str(SCENARIO), "--rate", "500", "--bound-ms", str(BOUND_MS),
                   "--footswitch-after", "0.5", "--presence-off-after", "0")
    try:
        cfg = _config(tmp_path, emu.endpoint, key_file, "person", 1.5)
        sc = Path(cfg.scenario)
        sc.write_text(sc.read_text().replace("  mode: intent\n", "  mode: none\n")
                      .replace("emulated_hand: true", "emulated_hand: false")
                      .replace("rendering: direct", "rendering: force_control"))  # by the motors
        cfg = dataclasses.replace(cfg, familiarisation=1, cycles=0)
        res = run_session(cfg, progress=lambda m: None)
    finally:
        summary = emu.stop()
    assert [t["phase"] for t in res.trials] == ["familiarisation"]
    fam = res.trials[0]
    assert not fam["faulted"], (fam["device_link"]["faults"], fam["device_link"]["fault_reason"])
    assert summary["emulator_inputs"] == 0 and summary["refused"] == 0 and summary["effort_commands"] > 500
    trial = load_trial(fam["file"])
    assert trial.subtask is None and trial.primitive is None  # unlabelled
    assert np.isfinite(trial.measured_js).all() and abs(trial.time[-1] - 1.5) < 0.05
    pressed = trial.footswitch > 0.5  # the emulator's pedal, pressed 0.5 s after the first effort
    assert not pressed[trial.time < 0.3].any() and pressed[trial.time > 0.8].all()
