"""Acquisition with a person at the browser (1.2): the acquisition Diagram with the
:class:`~iras_drake.systems.browser_teleop.BrowserTeleop` operator driving the hand, the recorder and
(optionally) the Meshcat visualizer, view only. The person drives through a
:class:`~iras_drake.web.control.ControlChannel` (served by
:class:`~iras_drake.web.control.ControlServer`: loopback, the run's secret, origin check); its
buttons start and stop trials (each one saved into the dataset as it ends) and quit.
``script(t, channel)`` lets a test (or a scripted demo) move sliders and press buttons in-process;
the command line passes none.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from iras_drake.operator.browser_teleop import BUTTON_QUIT, BUTTON_START, BUTTON_STOP, BUTTON_VIEW, Session
from iras_drake.systems.browser_teleop import BrowserTeleop


def run_browser_session(channel, dataset, subject: str, task: str = "free", skill_level: str = "unknown",
                        rate_hz: float = 100.0, max_trials: int | None = None,
                        max_trial_s: float | None = None, session_s: float | None = None,
                        realtime: bool = True, auto_start: bool = False, script: Callable | None = None,
                        step_s: float = 0.05, log=print, meshcat=None) -> list[Path]:
    """Acquisition with a person at the browser; returns the trial files written (see module doc).

    ``channel``: what the person's page drives
    (:func:`~iras_drake.operator.browser_teleop.teleop_channel`); ``meshcat``: a view, or None.
    With a view, Meshcat shows the laparoscope's view of the patient (the default scope of
    :class:`~iras_drake.view.scope.LaparoscopeConfig` when the scenario has none); the outside
    view is one click away (the control page's view button, or Meshcat's own).

    ``max_trials`` / ``max_trial_s`` end trials automatically, ``session_s`` ends the session (s of
    simulated time); ``auto_start`` starts the first trial without a click; ``realtime`` paces the
    simulation to the wall clock (off in tests).
    """

    from iras_drake.data.trial import TrialMeta
    from iras_drake.diagram import build_diagram
    from iras_drake.experiments.acquisition import acquisition_scenario

    teleop = BrowserTeleop(channel)
    sc = acquisition_scenario(rate_hz)
    if sc.laparoscope is None and meshcat is not None:  # the operative field, as the trainee sees it
        from iras_drake.view.scope import LaparoscopeConfig

        sc.laparoscope = LaparoscopeConfig()
    acq = build_diagram(sc, meshcat=meshcat, operator=teleop)
    lap_view = acq.laparoscope.view if acq.laparoscope is not None else None
    if lap_view is not None and BUTTON_VIEW in channel.buttons:  # the control page's view button too
        lap_view.also_clicked_by(lambda: channel.clicks(BUTTON_VIEW))
    ctx = acq.create_context(q0=np.asarray(teleop.start_q, float))
    sim = acq.simulator(ctx)
    lap = acq.laparoscope
    video = lap.video if lap is not None else None
    video_codec = acq.scenario.laparoscope.video.codec if video is not None else "h264"
    if realtime:
        if video is not None:  # a video rate this machine cannot keep: warn before the start
            from iras_drake.systems.laparoscope import warn_video_pacing

            warn_video_pacing(lap.camera, ctx)
        sim.set_target_realtime_rate(1.0)
    sim.Initialize()
    session = Session()
    written: list[Path] = []
    number = dataset.next_trial_number(subject, task)
    t_start = 0.0
    log(f"browser teleoperation: buttons '{BUTTON_START}', '{BUTTON_STOP}', '{BUTTON_QUIT}' on the "
        "control page" + (f"; the trainer is shown at {meshcat.web_url()}" if meshcat is not None else ""))

    def clicks(name: str) -> int:
        return channel.clicks(name)

    def begin():
        nonlocal number, t_start
        meta = TrialMeta(subject=subject, skill_level=skill_level, task=task, trial_number=number,
                         rate_hz=rate_hz, extra={"operator": "browser"})
        path = dataset.path_for(meta)
        path.parent.mkdir(parents=True, exist_ok=True)
        t_start = sim.get_context().get_time()
        # the first recorded frame is time 0
        acq.recorder.start(path, meta, t0=None, context=sim.get_mutable_context())
        if video is not None:  # the laparoscope's video beside the trial, frame 0 at the start
            from iras_drake.view.video import video_path_for

            video.start(video_path_for(path, video_codec), t_start)
        log(f"recording trial {number} -> {path}")

    def end():
        nonlocal number
        p = acq.recorder.stop()
        if video is not None:
            video.stop(sim.get_context().get_time())
        dataset.register(p)
        written.append(p)
        number += 1
        log(f"saved {p} ({acq.recorder.frames_recorded} frames)")

    pending_auto = auto_start
    try:
        while True:
            t = sim.get_context().get_time()
            if script is not None:
                script(t, channel)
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
            channel.publish(recording=acq.recorder.writer is not None, t=round(t, 3), trials=len(written))
            if done:
                break
            sim.AdvanceTo(t + step_s)
    finally:
        if acq.recorder.writer is not None:
            end()
        channel.publish(recording=False, done=True)
    return written
