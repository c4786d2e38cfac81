"""The recorder part: the trial file written while the Diagram runs (acquisition, 1.2 / 3.2.5)."""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.systems.framework import DiagramBuilder, OutputPort

from iras_drake.diagram.sources import TrialInputs
from iras_drake.diagram.station import StationHandles
from iras_drake.systems.recorder import Recorder


@dataclass
class RecorderHandles:
    """The ``system`` (start / stop a trial on it)."""

    system: Recorder


def add_recorder(builder: DiagramBuilder, config, station: StationHandles, plan: TrialInputs | None = None,
                 events: OutputPort | None = None, pedal: OutputPort | None = None) -> RecorderHandles:
    """A recorder at ``config.rate_hz`` of the station's state and handle wrench, with the plan's
    tools, footswitch and labels (if a plan plays) and the patient's ``events`` (if any).
    ``pedal``: the footswitch to record instead of the plan's (a person's, at a device)."""
    rec = builder.AddNamedSystem("recorder", Recorder(config.rate_hz))
    builder.Connect(station.state, rec.GetInputPort("state"))
    builder.Connect(station.handle_wrench, rec.GetInputPort("handle_wrench"))
    if pedal is None and plan is None and station.footswitch is not None:
        pedal = station.footswitch  # a device's own pedal
    if plan is not None:
        for name in ("tool_id", "footswitch", "subtask", "primitive"):
            if not (name == "footswitch" and pedal is not None):
                builder.Connect(getattr(plan, name), rec.GetInputPort(name))
    if pedal is not None:
        builder.Connect(pedal, rec.GetInputPort("footswitch"))
    if events is not None:
        builder.Connect(events, rec.GetInputPort("events"))
    return RecorderHandles(rec)
