"""Runs against a device (or ``iras device-emulator``): the same Diagram, paced to the wall clock.

:func:`device_scenario` turns a scenario into its device twin (``station.kind = device``, no
simulated hand); :func:`run_realtime` runs a built Diagram at the wall clock
(``Simulator.set_target_realtime_rate``), optionally at a real-time scheduling priority, and
returns the tracking errors over the samples the device vouched for (``device_ok``) with the
link's figures (round trip, jitter, drops, overruns, faults; docs/architecture.md, "Device
interface"). :class:`DeviceTrial` is one trial of a training session against a device: paced to
the wall clock, ended as *faulted* at a link fault with what was recorded before it, the link's
figures kept in the trial's metadata.
"""

from __future__ import annotations

import contextlib
import copy
import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator

from iras_drake.control.supervisor import stable_hold_time_constant
from iras_drake.conventions import N_JOINTS
from iras_drake.device.host import DeviceLinkConfig
from iras_drake.diagram import BuiltDiagram
from iras_drake.scenario import Scenario
from iras_drake.trainer.tracking import TrackingErrors, tracking_errors


def device_scenario(base: Scenario, endpoint: str, key_file: str, **link) -> Scenario:
    """``base`` driving the device at ``endpoint``: the station a device, the hand none (the hands
    at a device are real), the link period the controller's (``link``: more
    :class:`~iras_drake.device.host.DeviceLinkConfig` fields), and the supervisor's hold slowed,
    if it must be, to the fastest that settles with the link's delay
    (:func:`~iras_drake.control.supervisor.stable_hold_time_constant`: in process the 5 ms hold
    settles; over the link it rang up until a joint left the protocol's speed range)."""
    sc = copy.deepcopy(base)
    sc.station.kind = "device"
    sc.station.device = DeviceLinkConfig(endpoint=endpoint, key_file=str(key_file),
                                         period_s=link.pop("period_s", 1.0 / sc.controller.rate_hz), **link)
    sup = sc.supervisor
    sup.hold_time_constant_s = max(sup.hold_time_constant_s,
                                   stable_hold_time_constant(sup.period_s, sc.hold_delay()[0]))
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
    its ``extra["device_link"]``; at a link fault the recording stops there (the frames before it
    are kept, marked ``extra["device_faulted"]``; no file if there were none). The device is
    commanded to hold at the end."""
    import dataclasses

    from iras_drake.device.realtime import no_gc_pauses, realtime_priority

    rec = built.recorder
    device = built.parts.station.device
    if record_to is not None:
        if rec is None:
            from iras_drake.errors import ConfigError

            raise ConfigError("recording needs a recorder: section in the scenario", field="recorder")
        rec.start(record_to, meta)
        if device is not None:
            device.on_fault = lambda t_s: _stop_at_fault(rec, meta, device.link.report(), t_s)
    try:
        with realtime_priority(rt_priority) as rt, no_gc_pauses():
            run = _run(built, duration_s, realtime, on_time)
    except BaseException:
        if record_to is not None and rec.writer is not None:
            rec.abort()
        raise
    finally:
        if device is not None:
            device.on_fault = None
    if run.link:
        run.link["rt_priority"] = rt
    if record_to is not None and rec.writer is not None:
        rec.stop(dataclasses.replace(meta, extra={**meta.extra, "device_link": run.link}))
    return run


def _fault_meta(meta, link: dict, t_s: float):
    """``meta`` with the link's figures and the fault (names, reason, simulation time s)."""
    import dataclasses

    return dataclasses.replace(meta, extra={**meta.extra, "device_link": link, "device_faulted": {
        "time_s": float(t_s), "faults": link["faults"], "reason": link["fault_reason"]}})


def _stop_at_fault(rec, meta, link: dict, t_s: float) -> None:
    """Stop ``rec``'s trial at a link fault: the frames so far kept (marked), or no file without any."""
    if rec.writer is None:
        return
    if rec.writer.n_frames:
        rec.stop(_fault_meta(meta, link, t_s))
    else:
        rec.abort()


#: How far (rad; m for the translations) a device may be from the reference's start when a run
#: begins; farther, the controllers would pull it there at full effort.
START_TOLERANCE = np.array([0.05, 0.05, 0.05, 0.005, 0.05] * 2)


def _check_start(built: BuiltDiagram, device, ctx, q0=None) -> None:
    from iras_drake.errors import DeviceError

    q = device.GetOutputPort("measured_state").Eval(device.GetMyContextFromRoot(ctx))[:N_JOINTS]
    if not device.link.ok:
        return  # the link's fault already holds the device; the run reports it
    off = np.abs(q - (built.initial_q() if q0 is None else np.asarray(q0, float)))
    if (off > START_TOLERANCE).any():
        j = int(np.argmax(off / START_TOLERANCE))
        device.link.hold()
        raise DeviceError(f"the device is {off[j]:.3g} from the reference's start (tolerance "
                          f"{START_TOLERANCE[j]:g}): move the instruments to the start first",
                          field=f"measured_js.position[{j}]", value=float(q[j]))


_WARMED: list[bool] = []  # this process has loaded the kernels (warm_kernels)


def warm_kernels() -> None:
    """Compile or load every compiled per-step kernel of the project's loops (``iras_drake/jit.py``)
    in this process, before a run that must keep the wall clock: the 3.4.1 Diagram and the
    training Diagram's practice phase, each simulated for 20 ms, call every kernel with the types
    the loops pass. A kernel's first call
    compiles it in a fresh checkout (0.3-1 s) or loads it (about 0.3 s for the first,
    milliseconds for the next), which inside a 1 kHz loop against a device stalls it past the
    link's watchdogs. Once per process (a few seconds)."""
    if _WARMED:
        return
    from iras_drake.config import load_yaml
    from iras_drake.diagram import TrialPlan, build_diagram
    from iras_drake.scenario import scenarios_dir

    sc = Scenario(name="kernel_warm_up")
    sc.hand.mode = "none"
    training = load_yaml(Scenario, scenarios_dir() / "training_session.yaml")
    for built, phase in ((build_diagram(sc), None), (build_diagram(training), "practice")):
        ctx = built.create_context()
        if phase is not None:  # the trainee's hand holding the start pose; nothing recorded
            q0 = built.initial_q(ctx)
            ctx = built.create_context(TrialPlan.still(q0), phase, q0)
        sim = Simulator(built.diagram, ctx)
        sim.Initialize()
        sim.AdvanceTo(0.02)
    _WARMED.append(True)


def _run(built: BuiltDiagram, duration_s: float, realtime: float, on_time) -> RealtimeRun:
    warm_kernels()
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


class DeviceTrial:
    """One recorded trial of ``built`` (a device station) starting at ``q0`` (10; rad, m; None:
    wherever the device is, a person's own trial).

    Before the trial's context is initialised, an emulator with a stand-in hand
    (``link.emulated_hand``) is put at ``q0`` (emulator input ``POSE``); a real device must be
    there already (:meth:`attach` refuses to start farther than :data:`START_TOLERANCE`).
    :meth:`attach` paces the Simulator to the wall clock (at ``link.rt_priority`` when permitted)
    and stops it at a link fault; at the
    fault the recorder is stopped at once -- the trial keeps the frames before it, marked
    ``extra["device_faulted"]`` with the fault's names and time, and never a sample after it
    (the driver's outputs are NaN from then on). :meth:`finish` holds the device and returns the
    link's figures; :meth:`meta` is the trial's metadata with them (``extra["device_link"]``).
    """

    def __init__(self, built: BuiltDiagram, q0, meta) -> None:
        self.built, self.q0, self._meta = built, None if q0 is None else np.asarray(q0, float), meta
        self.device = built.parts.station.device
        warm_kernels()  # before the trial keeps the wall clock
        self.fault_time_s: float | None = None
        self._rt, self.rt = None, False
        if self.device.link.cfg.emulated_hand and self.q0 is not None:
            self.device.link.place(self.q0)
        self.device.on_fault = self._faulted

    @property
    def faulted(self) -> bool:
        return self.fault_time_s is not None

    def meta(self):
        import dataclasses

        link = self.device.link.report()
        if self.faulted:
            return _fault_meta(self._meta, link, self.fault_time_s)
        return dataclasses.replace(self._meta, extra={**self._meta.extra, "device_link": link})

    def _faulted(self, t_s: float) -> None:
        self.fault_time_s = float(t_s)
        if self.built.recorder is not None:
            _stop_at_fault(self.built.recorder, self._meta, self.device.link.report(), t_s)

    def attach(self, sim, ctx) -> None:
        """Pace ``sim`` to the wall clock and end it at a link fault; call after ``Initialize``
        (it checks the start pose, raising :class:`~iras_drake.errors.DeviceError`)."""
        from pydrake.systems.framework import EventStatus

        from iras_drake.device.realtime import no_gc_pauses, realtime_priority

        sim.set_target_realtime_rate(1.0)
        link, diagram = self.device.link, self.built.diagram
        self._rt = contextlib.ExitStack()
        self.rt = self._rt.enter_context(realtime_priority(link.cfg.rt_priority))
        self._rt.enter_context(no_gc_pauses())
        sim.set_monitor(lambda c: EventStatus.Succeeded() if link.ok
                        else EventStatus.ReachedTermination(diagram, "device link fault"))
        if self.q0 is not None:
            _check_start(self.built, self.device, ctx, self.q0)

    def finish(self) -> dict:
        """Hold the device, detach; the link's figures (and the fault, if any), JSON-ready."""
        self.device.link.hold()
        self.device.on_fault = None
        if self._rt is not None:
            self._rt.close()
            self._rt = None
        out = {"device_link": {**self.device.link.report(), "rt_priority": self.rt}, "faulted": self.faulted}
        if self.faulted:
            out["fault_time_s"] = self.fault_time_s
        return out
