"""Complete guidance (3.2.5, the 3.4.1 tracking run) against a device, at the wall clock.

The controllers, reference and supervisor are wired by the same code as in the simulated Diagram
(:mod:`iras_drake.diagram`); only the station differs: a
:class:`~iras_drake.systems.device_station.DeviceStation` in place of the plant, friction and
sensors. The run is paced to the wall clock (``Simulator.set_target_realtime_rate(1)``) and
reports the link's figures (round trip, jitter, drops, overruns) beside the tracking errors.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from iras_drake.conventions import N_JOINTS
from iras_drake.device.host import DeviceLinkConfig, HostLink
from iras_drake.device.transport import DeviceClient, load_key
from iras_drake.scenario import Scenario
from iras_drake.trainer.tracking import TrackingErrors, tracking_errors


@dataclass
class DeviceDiagram:
    """The host Diagram against a device and its handles."""

    diagram: object
    station: object
    link: HostLink
    loggers: dict
    systems: dict


def build_device_guidance(scenario: Scenario, link: HostLink) -> DeviceDiagram:
    """The complete-guidance Diagram of ``scenario`` with the device station over ``link``."""
    from iras_drake.diagram import CommonParts, _wire_complete_guidance
    from iras_drake.systems.device_station import add_device_station

    b = DiagramBuilder()
    station, trainer, estop = add_device_station(b, scenario.plant, link)
    systems = {"station": station, "estop": estop}
    # the station gives measured state, wrench, presence and e-stop as the simulated parts do
    common = CommonParts(trainer, station, station, station, systems)
    wired = _wire_complete_guidance(b, common, scenario)
    systems.update(wired["systems"])
    period = 1.0 / scenario.logging.rate_hz
    ports = {"state": trainer.state, "handle_wrench": station.GetOutputPort("handle_wrench"),
             "device_ok": station.GetOutputPort("device_ok"), **wired["log"]}
    loggers = {}
    for k, port in ports.items():
        loggers[k] = LogVectorOutput(port, b, period)
        loggers[k].set_name(f"log_{k}")
    d = b.Build()
    d.set_name(f"{scenario.name}_device")
    return DeviceDiagram(d, station, link, loggers, systems)


def connect(cfg: DeviceLinkConfig) -> HostLink:
    """A :class:`HostLink` over a new client to ``cfg.endpoint`` with the key of ``cfg.key_file``."""
    return HostLink(DeviceClient(cfg.endpoint, load_key(cfg.key_file or None)), cfg)


@dataclass
class DeviceRun:
    """Logged signals of a run against a device and its figures (as :class:`GuidanceRun`)."""

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    errors: TrackingErrors
    link: dict
    wall_s: float


def run_device_guidance(built: DeviceDiagram, duration_s: float, realtime: float = 1.0,
                        on_time=None, rt_priority: int = 0) -> DeviceRun:
    """Run ``built`` for ``duration_s`` at ``realtime`` x the wall clock. ``on_time``: optional
    ``{t_s: callback}`` called once the simulation passes t_s (e.g. to kill the device).
    ``rt_priority``: run the loop at that ``SCHED_FIFO`` priority when permitted
    (:mod:`iras_drake.device.realtime`)."""
    from iras_drake.device.realtime import realtime_priority

    with realtime_priority(rt_priority) as rt:
        run = _run(built, duration_s, realtime, on_time)
    run.link["rt_priority"] = rt
    return run


def _run(built: DeviceDiagram, duration_s: float, realtime: float, on_time) -> DeviceRun:
    ctx = built.diagram.CreateDefaultContext()
    sim = Simulator(built.diagram, ctx)
    sim.set_target_realtime_rate(realtime)
    t0 = time.perf_counter()
    sim.Initialize()
    marks = sorted((on_time or {}).items())
    for t_mark, fn in marks:
        if t_mark < duration_s:
            sim.AdvanceTo(t_mark)
            fn()
    sim.AdvanceTo(duration_s)
    wall = time.perf_counter() - t0
    built.link.hold()
    state = built.loggers["state"].FindLog(ctx)
    ref = built.loggers["desired_state"].FindLog(ctx)
    ok = built.loggers["device_ok"].FindLog(ctx).data()[0]
    n = min(state.num_samples(), ref.num_samples())
    good = ok[:n] > 0.5
    q = state.data()[:N_JOINTS, :n].T
    q_ref = ref.data()[:N_JOINTS, :n].T
    err = tracking_errors(q[good], q_ref[good]) if good.any() else tracking_errors(q_ref[:1] * np.nan,
                                                                                     q_ref[:1])
    return DeviceRun(state.sample_times()[:n], q, q_ref, err, built.link.report(), wall)
