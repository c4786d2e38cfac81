"""The hand part: the user's simulated hand on the two handles, or none."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import ConstantVectorSource

from iras_drake.diagram.station import StationHandles
from iras_drake.operator.hand import HandConfig
from iras_drake.systems.hand import SimulatedHand


@dataclass
class HandHandles:
    """``system`` (None without a hand), ``presence`` (2: 1 = hand on that handle; always 1
    without a hand, the unattended test of 3.4.1) and ``intended_state`` (20, the pose the user
    wants; an input only in the ``intent`` mode)."""

    system: SimulatedHand | None
    presence: OutputPort
    intended_state: InputPort | None


def add_hand(builder: DiagramBuilder, config: HandConfig, station: StationHandles) -> HandHandles:
    """The hand pushing on the station's handles (its force to ``hand_force``, its wrench to the
    force sensors); ``config.mode == "none"``: no hand, presence always on."""
    if config.mode == "none":
        on = builder.AddNamedSystem("presence_bypassed", ConstantVectorSource(np.ones(2)))
        return HandHandles(None, on.get_output_port(), None)
    hand = builder.AddNamedSystem("hand", SimulatedHand(config))
    builder.Connect(station.state, hand.GetInputPort("state"))
    builder.Connect(hand.GetOutputPort("hand_force"), station.hand_force)
    builder.Connect(hand.GetOutputPort("hand_wrench"), station.hand_wrench)
    intent = hand.GetInputPort("intended_state") if config.mode == "intent" else None
    return HandHandles(hand, hand.GetOutputPort("presence"), intent)
