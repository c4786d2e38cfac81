"""Browser teleoperation, the pure parts: slider layout, keyboard bindings, slider -> joint mapping and
the record/stop/quit session logic (no Drake; the simulation adapter is
:mod:`iras_drake.systems.browser_teleop`).

A person drives both instruments from the project's control page
(:mod:`iras_drake.web.control`: loopback, the run's secret, origin check; Meshcat only shows the
trainer): one slider per joint in display units
(deg for pitch, yaw, roll and grasp; mm for the translation), each also moved by two keys (the
``decrement``/``increment`` codes below, JavaScript ``KeyboardEvent.code`` names), a slider per arm
for the instrument (an index into :data:`iras_drake.data.trial.TOOLS`), a footswitch button
(``Space`` toggles the cautery pedal), buttons to start and stop a trial and to quit, and one
switching the Meshcat view between the laparoscope (the default) and the outside view.

Keys, left arm / right arm: pitch W/S and I/K, yaw A/D and J/L, roll Q/E and U/O, translation
R/F and Y/H, grasp Z/X and N/M.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iras_drake.conventions import (
    ARMS,
    JOINT_LOWER,
    JOINT_NAMES,
    JOINT_UPPER,
    JOINTS,
    N_ARM_JOINTS,
    PRISMATIC,
    joint_display_unit,
    joint_to_display,
)
from iras_drake.data.trial import TOOLS

#: (decrement, increment) key codes per joint, project order.
KEYS: tuple[tuple[str, str], ...] = (
    ("KeyS", "KeyW"), ("KeyA", "KeyD"), ("KeyQ", "KeyE"), ("KeyF", "KeyR"), ("KeyZ", "KeyX"),
    ("KeyK", "KeyI"), ("KeyJ", "KeyL"), ("KeyU", "KeyO"), ("KeyH", "KeyY"), ("KeyN", "KeyM"),
)
#: Slider steps in display units: 0.5 deg, 1 mm.
STEP_DEG = 0.5
STEP_MM = 1.0

BUTTON_START = "Start trial"
BUTTON_STOP = "Stop trial"
BUTTON_QUIT = "Quit"
BUTTON_FOOTSWITCH = "Footswitch (Space)"
#: Switches the Meshcat view between the laparoscope's and the outside view (the same label as
#: the button Meshcat's own page gets).
BUTTON_VIEW = "Outside view / laparoscope"
FOOTSWITCH_KEY = "Space"


@dataclass(frozen=True)
class SliderSpec:
    """One Meshcat slider: label, joint index (or -1 for a tool slider), range and step in display
    units, initial value, and the two key codes."""

    name: str
    joint: int
    lower: float
    upper: float
    step: float
    value: float
    decrement_key: str = ""
    increment_key: str = ""


def default_start_q() -> np.ndarray:
    """A comfortable start pose: both tips 0.12 m inside, instruments upright, jaws closed (SI)."""
    q = np.zeros(10)
    q[3] = q[8] = 0.12
    return q


def joint_slider_name(j: int) -> str:
    """``"left pitch (deg)"`` style label of joint ``j``."""
    arm, joint = ARMS[j // N_ARM_JOINTS], JOINTS[j % N_ARM_JOINTS]
    return f"{arm} {joint} ({joint_display_unit(j)})"


def tool_slider_name(arm: str) -> str:
    """Label of an arm's instrument slider."""
    return f"{arm} tool (0-{len(TOOLS) - 1})"


def slider_specs(start_q=None, tools=(0, 4)) -> list[SliderSpec]:
    """The ten joint sliders (display units, limits of Fig 3-3) and the two tool sliders."""
    q0 = default_start_q() if start_q is None else np.asarray(start_q, float)
    if q0.shape != (10,):
        raise ValueError(f"start_q: shape {q0.shape}, expected (10,)")
    out = []
    for j in range(10):
        step = STEP_MM if j % N_ARM_JOINTS in PRISMATIC else STEP_DEG
        lo, hi = float(joint_to_display(JOINT_LOWER[j], j)), float(joint_to_display(JOINT_UPPER[j], j))
        val = float(np.clip(joint_to_display(q0[j], j), lo, hi))
        out.append(SliderSpec(joint_slider_name(j), j, lo, hi, step, val, *KEYS[j]))
    for arm, tool in zip(ARMS, tools, strict=True):
        out.append(SliderSpec(tool_slider_name(arm), -1, 0.0, float(len(TOOLS) - 1), 1.0, float(tool)))
    return out


def sliders_to_q(values: dict[str, float]) -> np.ndarray:
    """Joint targets (10, SI) from slider values in display units, clipped to the travel limits."""
    q = np.empty(10)
    for j in range(10):
        name = joint_slider_name(j)
        if name not in values:
            raise KeyError(f"slider {name!r} missing; have {sorted(values)}")
        v = float(values[name])
        q[j] = v * 1e-3 if j % N_ARM_JOINTS in PRISMATIC else np.deg2rad(v)
    return np.clip(q, JOINT_LOWER, JOINT_UPPER)


def sliders_to_tools(values: dict[str, float]) -> np.ndarray:
    """Tool indices (2) from the tool sliders."""
    return np.array([int(np.clip(round(values[tool_slider_name(a)]), 0, len(TOOLS) - 1)) for a in ARMS])


class TargetFilter:
    """First-order smoothing of slider targets with a velocity estimate (a hand does not jump).

    ``tau_s``: time constant (s). ``step(q_target, dt)`` returns the smoothed ``[q, qdot]`` (20).
    """

    def __init__(self, q0, tau_s: float = 0.15):
        if not tau_s > 0:
            raise ValueError(f"tau_s = {tau_s!r}: must be > 0 s")
        self.q = np.asarray(q0, float).copy()
        self.qd = np.zeros_like(self.q)
        self.tau = float(tau_s)

    def step(self, q_target, dt: float) -> np.ndarray:
        """Advance by ``dt`` s towards ``q_target``."""
        a = 1.0 - np.exp(-dt / self.tau)
        new = self.q + a * (np.asarray(q_target, float) - self.q)
        self.qd = (new - self.q) / dt
        self.q = new
        return np.concatenate([self.q, self.qd])


class Session:
    """Record/stop/quit logic from cumulative button click counts.

    :meth:`update` returns the actions due, in order: ``"start"`` (a new trial), ``"stop"``
    (finish the current one), ``"quit"`` (stop if recording, then end). A start while recording
    and a stop while idle are ignored. ``footswitch`` toggles with each click of its button.
    """

    def __init__(self) -> None:
        self.recording = False
        self.footswitch = False
        self._seen = {"start": 0, "stop": 0, "quit": 0, "foot": 0}
        self.trials_started = 0

    def update(self, start: int, stop: int, quit_: int, foot: int = 0) -> list[str]:
        """New actions since the last call."""
        actions = []
        if foot > self._seen["foot"]:
            if (foot - self._seen["foot"]) % 2:
                self.footswitch = not self.footswitch
            self._seen["foot"] = foot
        if stop > self._seen["stop"]:
            self._seen["stop"] = stop
            if self.recording:
                self.recording = False
                actions.append("stop")
        if start > self._seen["start"]:
            self._seen["start"] = start
            if not self.recording:
                self.recording = True
                self.trials_started += 1
                actions.append("start")
        if quit_ > self._seen["quit"]:
            self._seen["quit"] = quit_
            if self.recording:
                self.recording = False
                actions.append("stop")
            actions.append("quit")
        return actions


def teleop_channel(start_q=None, tools=(0, 4)):
    """The :class:`~iras_drake.web.control.ControlChannel` of browser teleoperation: the twelve
    sliders of :func:`slider_specs` and the buttons (start, stop, quit, footswitch, and the view:
    laparoscope or outside)."""
    from iras_drake.web.control import Control, ControlChannel

    controls = [Control(s.name, s.lower, s.upper, s.step, s.value, s.decrement_key, s.increment_key)
                for s in slider_specs(start_q, tools)]
    return ControlChannel(controls, [BUTTON_START, BUTTON_STOP, BUTTON_QUIT, BUTTON_FOOTSWITCH, BUTTON_VIEW])


__all__ = ["SliderSpec", "slider_specs", "teleop_channel", "sliders_to_q", "sliders_to_tools", "TargetFilter",
           "Session", "KEYS", "JOINT_NAMES"]
