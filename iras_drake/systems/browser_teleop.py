"""LeafSystem of browser teleoperation: Meshcat sliders and keys drive both instruments.

:class:`BrowserTeleop` adds the controls of :mod:`iras_drake.operator.browser_teleop` to a
:class:`pydrake.geometry.Meshcat` and, at ``rate_hz``, reads them into its discrete state. Outputs:
``intended_state`` (20: the smoothed slider pose q (rad, m) and its rate) -- fed to the simulated
hand in its ``intent`` mode, so the person's intent moves the passive trainer through the hand's
spring and the plant's friction, and the recorder records the plant --, ``tool_id`` (2) and
``footswitch`` (1: 1 while toggled on).

:func:`iras_drake.experiments.browser.run_browser_session` runs acquisition with a person on it.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from iras_drake.conventions import N_JOINTS
from iras_drake.operator.browser_teleop import (
    BUTTON_FOOTSWITCH,
    BUTTON_QUIT,
    BUTTON_START,
    BUTTON_STOP,
    FOOTSWITCH_KEY,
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
