"""LeafSystem of browser teleoperation: Meshcat sliders and keys drive both instruments.

:class:`BrowserTeleop` adds the controls of :mod:`iras_drake.operator.browser_teleop` to a
:class:`pydrake.geometry.Meshcat` and, at ``rate_hz``, reads them into its discrete state. Outputs:
``intended_state`` (20: the smoothed slider pose q (rad, m) and its rate) -- fed to the simulated
hand in its ``intent`` mode, so the person's intent moves the passive trainer through the hand's
spring and the plant's friction, and the recorder records the plant --, ``tool_id`` (2) and
``footswitch`` (1: 1 while toggled on).

:func:`run_browser_session` runs acquisition with a person: the trainer, the hand, the teleop
system, the recorder and the Meshcat visualizer in one diagram; the buttons start and stop trials
(each one saved into the dataset as it ends) and quit. ``script(t, meshcat)`` lets a test (or a
scripted demo) move sliders and press buttons programmatically; the command line passes none.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.systems.framework import LeafSystem

from iras_drake.conventions import N_JOINTS
from iras_drake.operator.browser_teleop import (
    BUTTON_FOOTSWITCH,
    BUTTON_QUIT,
    BUTTON_START,
    BUTTON_STOP,
    FOOTSWITCH_KEY,
    Session,
    TargetFilter,
    slider_specs,
    sliders_to_q,
    sliders_to_tools,
)


class BrowserTeleop(LeafSystem):
    """Sliders/keys in Meshcat -> ``intended_state``, ``tool_id``, ``footswitch``; see the module doc."""

    def __init__(self, meshcat, start_q=None, tools=(0, 4), rate_hz: float = 50.0, tau_s: float = 0.15,
                 buttons: bool = True) -> None:
        super().__init__()
        if not rate_hz > 0:
            raise ValueError(f"rate_hz = {rate_hz!r}: must be > 0 Hz")
        self.meshcat = meshcat
        self.specs = slider_specs(start_q, tools)
        for s in self.specs:
            meshcat.AddSlider(s.name, s.lower, s.upper, s.step, s.value, s.decrement_key, s.increment_key)
        meshcat.AddButton(BUTTON_FOOTSWITCH, FOOTSWITCH_KEY)
        if buttons:
            for b in (BUTTON_START, BUTTON_STOP, BUTTON_QUIT):
                meshcat.AddButton(b)
        self._dt = 1.0 / rate_hz
        self._tau = tau_s
        q0 = sliders_to_q(self.slider_values())
        self.start_q = q0
        x0 = np.concatenate([q0, np.zeros(N_JOINTS), sliders_to_tools(self.slider_values()), [0.0]])
        self._x = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        def out(lo: int, hi: int):
            return lambda c, o: o.SetFromVector(c.get_discrete_state(self._x).value()[lo:hi])

        self.DeclareVectorOutputPort("intended_state", 2 * N_JOINTS, out(0, 20))
        self.DeclareVectorOutputPort("tool_id", 2, out(20, 22))
        self.DeclareVectorOutputPort("footswitch", 1, out(22, 23))

    def slider_values(self) -> dict[str, float]:
        """Current slider values by name (display units)."""
        return {s.name: self.meshcat.GetSliderValue(s.name) for s in self.specs}

    def _update(self, context, discrete_state) -> None:
        x = context.get_discrete_state(self._x).value()
        vals = self.slider_values()
        filt = TargetFilter(x[:10], self._tau)
        qs = filt.step(sliders_to_q(vals), self._dt)
        foot = float(self.meshcat.GetButtonClicks(BUTTON_FOOTSWITCH) % 2)
        discrete_state.get_mutable_vector(self._x).SetFromVector(
            np.concatenate([qs, sliders_to_tools(vals), [foot]]))

    def delete_controls(self) -> None:
        """Remove the sliders and buttons from the page."""
        for s in self.specs:
            self.meshcat.DeleteSlider(s.name)
        for b in (BUTTON_FOOTSWITCH, BUTTON_START, BUTTON_STOP, BUTTON_QUIT):
            try:
                self.meshcat.DeleteButton(b)
            except RuntimeError:
                pass


def run_browser_session(meshcat, dataset, subject: str, task: str = "free", skill_level: str = "unknown",
                        rate_hz: float = 100.0, max_trials: int | None = None,
                        max_trial_s: float | None = None, session_s: float | None = None,
                        realtime: bool = True, auto_start: bool = False, script: Callable | None = None,
                        step_s: float = 0.05, log=print) -> list[Path]:
    """Acquisition with a person at the browser; returns the trial files written (see module doc).

    ``max_trials`` / ``max_trial_s`` end trials automatically, ``session_s`` ends the session (s of
    simulated time); ``auto_start`` starts the first trial without a click; ``realtime`` paces the
    simulation to the wall clock (off in tests).
    """
    from pydrake.systems.analysis import Simulator

    from iras_drake.data.trial import TrialMeta
    from iras_drake.diagram import build_diagram
    from iras_drake.experiments.acquisition import acquisition_scenario

    teleop = BrowserTeleop(meshcat)
    acq = build_diagram(acquisition_scenario(rate_hz), meshcat=meshcat, operator=teleop)
    ctx = acq.create_context(q0=np.asarray(teleop.start_q, float))
    sim = Simulator(acq.diagram, ctx)
    if realtime:
        sim.set_target_realtime_rate(1.0)
    sim.Initialize()
    session = Session()
    written: list[Path] = []
    number = len(dataset.select(subject=subject, task=task)) if len(dataset) else 0
    t_start = 0.0
    log(f"browser teleoperation: open {meshcat.web_url()} ; buttons '{BUTTON_START}', '{BUTTON_STOP}', "
        f"'{BUTTON_QUIT}'")

    def clicks(name: str) -> int:
        return meshcat.GetButtonClicks(name)

    def begin():
        nonlocal number, t_start
        meta = TrialMeta(subject=subject, skill_level=skill_level, task=task, trial_number=number,
                         rate_hz=rate_hz, extra={"operator": "browser"})
        path = dataset.path_for(meta)
        path.parent.mkdir(parents=True, exist_ok=True)
        t_start = sim.get_context().get_time()
        acq.recorder.start(path, meta, t0=None)  # the first recorded frame is time 0
        log(f"recording trial {number} -> {path}")

    def end():
        nonlocal number
        p = acq.recorder.stop()
        dataset.register(p)
        written.append(p)
        number += 1
        log(f"saved {p} ({acq.recorder.frames_recorded} frames)")

    pending_auto = auto_start
    try:
        while True:
            t = sim.get_context().get_time()
            if script is not None:
                script(t, meshcat)
            actions = session.update(clicks(BUTTON_START), clicks(BUTTON_STOP), clicks(BUTTON_QUIT))
            if pending_auto:
                session.recording, pending_auto = True, False
                actions.insert(0, "start")
            if session.recording and max_trial_s is not None and t - t_start >= max_trial_s - 1e-9 \
                    and acq.recorder.writer is not None:
                session.recording = False
                actions.append("stop")
                if max_trials is None or len(written) + 1 < max_trials:
                    session.recording = True
                    actions.append("start")
            done = False
            for a in actions:
                if a == "start":
                    begin()
                elif a == "stop":
                    end()
                elif a == "quit":
                    done = True
            if max_trials is not None and len(written) >= max_trials:
                done = True
            if session_s is not None and t >= session_s - 1e-9:
                done = True
            if done:
                break
            sim.AdvanceTo(t + step_s)
    finally:
        if acq.recorder.writer is not None:
            end()
        teleop.delete_controls()
    return written
