"""Runs against a device (or ``iras device-emulator``): the same Diagram, paced to the wall clock.

:func:`device_scenario` turns a scenario into its device twin (``station.kind = device``, no
simulated hand); :func:`run_realtime` runs a built Diagram at the wall clock
(``Simulator.set_target_realtime_rate``), optionally at a real-time scheduling priority, and
returns the tracking errors over the samples the device vouched for (``device_ok``) with the
link's figures (round trip, jitter, drops, overruns, faults; docs/architecture.md, "Device
interface").
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator

from iras_drake.conventions import N_JOINTS
from iras_drake.device.host import DeviceLinkConfig
from iras_drake.diagram import BuiltDiagram
from iras_drake.scenario import Scenario
from iras_drake.trainer.tracking import TrackingErrors, tracking_errors


def device_scenario(base: Scenario, endpoint: str, key_file: str, **link) -> Scenario:
    """``base`` driving the device at ``endpoint``: the station a device, the hand none (the hands
    at a device are real), the link period the controller's (``link``: more
    :class:`~iras_drake.device.host.DeviceLinkConfig` fields)."""
    sc = copy.deepcopy(base)
    sc.station.kind = "device"
    sc.station.device = DeviceLinkConfig(endpoint=endpoint, key_file=str(key_file),
                                         period_s=link.pop("period_s", 1.0 / sc.controller.rate_hz), **link)
    sc.hand.mode = "none"
    sc.visualizer.enabled = False
    return sc


@dataclass
class RealtimeRun:
    """A wall-clock run: ``t``, ``q``, ``q_ref`` (logged), ``ok`` (per sample: the device's status
    was good), ``errors`` over the good samples, ``link`` (the link's report; empty for a
    simulated station), ``wall_s``."""

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    ok: np.ndarray
    errors: TrackingErrors | None
    link: dict
    wall_s: float
    context: object = None  # the run's root context (its logs)


def run_realtime(built: BuiltDiagram, duration_s: float, realtime: float = 1.0, on_time=None,
                 rt_priority: int = 0, record_to=None, meta=None) -> RealtimeRun:
    """Run ``built`` for ``duration_s`` at ``realtime`` x the wall clock. ``on_time``: optional
    ``{t_s: callback}``, each called once the simulation reaches t_s (e.g. to stop the device).
    ``rt_priority``: run at that ``SCHED_FIFO`` priority when permitted
    (:mod:`iras_drake.device.realtime`). ``record_to``: record the run to this trial file (the
    scenario needs a ``recorder``) with ``meta`` (a TrialMeta); the link's figures are kept in
    its ``extra["device_link"]``. The device is commanded to hold at the end."""
    from iras_drake.device.realtime import realtime_priority

    rec = built.recorder
    if record_to is not None:
        if rec is None:
            from iras_drake.errors import ConfigError

            raise ConfigError("recording needs a recorder: section in the scenario", field="recorder")
        rec.start(record_to, meta)
    try:
        with realtime_priority(rt_priority) as rt:
            run = _run(built, duration_s, realtime, on_time)
    except BaseException:
        if record_to is not None:
            rec.abort()
        raise
    if run.link:
        run.link["rt_priority"] = rt
    if record_to is not None:
        import dataclasses

        rec.stop(dataclasses.replace(meta, extra={**meta.extra, "device_link": run.link}))
    return run


#: How far (rad; m for the translations) a device may be from the reference's start when a run
#: begins; farther, the controllers would pull it there at full effort.
START_TOLERANCE = np.array([0.05, 0.05, 0.05, 0.005, 0.05] * 2)


def _check_start(built: BuiltDiagram, device, ctx) -> None:
    from iras_drake.errors import DeviceError

    q = device.GetOutputPort("measured_state").Eval(device.GetMyContextFromRoot(ctx))[:N_JOINTS]
    if not device.link.ok:
        return  # the link's fault already holds the device; the run reports it
    off = np.abs(q - built.initial_q())
    if (off > START_TOLERANCE).any():
        j = int(np.argmax(off / START_TOLERANCE))
        device.link.hold()
        raise DeviceError(f"the device is {off[j]:.3g} from the reference's start (tolerance "
                          f"{START_TOLERANCE[j]:g}): move the instruments to the start first",
                          field=f"measured_js.position[{j}]", value=float(q[j]))


def _run(built: BuiltDiagram, duration_s: float, realtime: float, on_time) -> RealtimeRun:
    ctx = built.create_context()
    sim = Simulator(built.diagram, ctx)
    sim.set_target_realtime_rate(realtime)
    device = built.parts.station.device
    t0 = time.perf_counter()
    try:
        sim.Initialize()
        if device is not None:
            _check_start(built, device, ctx)
        for t_mark, fn in sorted((on_time or {}).items()):
            if t_mark < duration_s:
                sim.AdvanceTo(t_mark)
                fn()
        sim.AdvanceTo(duration_s)
    finally:
        if device is not None:
            device.link.hold()
    wall = time.perf_counter() - t0
    state = built.loggers["state"].FindLog(ctx)
    ref = built.loggers["desired_state"].FindLog(ctx) if "desired_state" in built.loggers else None
    n = state.num_samples() if ref is None else min(state.num_samples(), ref.num_samples())
    q = state.data()[:N_JOINTS, :n].T
    q_ref = ref.data()[:N_JOINTS, :n].T if ref is not None else np.full_like(q, np.nan)
    ok = (built.loggers["device_ok"].FindLog(ctx).data()[0, :n] > 0.5 if device is not None
          else np.ones(n, bool))
    errors = tracking_errors(q[ok], q_ref[ok]) if ok.any() and ref is not None else None
    return RealtimeRun(state.sample_times()[:n], q, q_ref, ok, errors,
                       device.link.report() if device is not None else {}, wall, ctx)
