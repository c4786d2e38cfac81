"""The controller parts: position control (eq 3.9), the force chain (eq 3.10-3.12 with friction
compensation) and the safety supervisor between any controller and the plant."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort

from iras_drake.control.computed_torque import ComputedTorqueConfig
from iras_drake.control.config import CompensationConfig, ForceControlConfig, SupervisorConfig
from iras_drake.control.friction_compensation import make_compensator
from iras_drake.diagram.sources import ReferenceHandles
from iras_drake.diagram.station import StationHandles
from iras_drake.systems.computed_torque import ComputedTorqueController
from iras_drake.systems.force_controller import ForceController
from iras_drake.systems.friction_compensator import FrictionCompensatorSystem
from iras_drake.systems.gating import gated
from iras_drake.systems.supervisor import SafetySupervisor
from iras_drake.trainer.config import PlantConfig
from iras_drake.trainer.friction import JointFriction


def _maybe_gated(cls, gate: bool):
    return gated(cls) if gate else cls


def friction_estimate(plant: PlantConfig, scale: float, station: StationHandles) -> JointFriction:
    """The position controller's friction model: the plant's eq 3.17 scaled by ``scale``
    (``controller.friction_scale``: a mis-identified model), with the plant's sign bands."""
    est = JointFriction(tuple(p.scaled(scale) for p in plant.friction.per_arm()))
    if station.friction is not None:
        est.bands = station.friction.law.bands
    return est


@dataclass
class ControllerHandles:
    """A controller's ``system``, its ``command`` (10) and ``gravity_hold`` (10) outputs."""

    system: object
    command: OutputPort
    gravity_hold: OutputPort


def add_position_controller(builder: DiagramBuilder, config: ComputedTorqueConfig,
                            station: StationHandles, reference: ReferenceHandles,
                            friction: JointFriction, gate: bool = False) -> ControllerHandles:
    """Computed torque (eq 3.9) tracking ``reference`` on the measured state (3.2.5, active mode)."""
    ct = builder.AddNamedSystem("controller", _maybe_gated(ComputedTorqueController, gate)(
        station.urdf, config, friction))
    builder.Connect(station.measured_state, ct.GetInputPort("measured_state"))
    builder.Connect(reference.desired_state, ct.GetInputPort("desired_state"))
    builder.Connect(reference.desired_acceleration, ct.GetInputPort("desired_acceleration"))
    return ControllerHandles(ct, ct.GetOutputPort("actuation"), ct.GetOutputPort("gravity_hold"))


@dataclass
class ForceChainHandles:
    """The passive-mode ``controller`` and ``compensator``; outputs ``command`` (10),
    ``gravity_hold`` (10), ``rendered`` (10: the haptic force actually requested, per axis N; a
    NaN request never reaches the plant through it), ``measured`` (10, per axis N) and
    ``compensation`` (10); input ``applied_actuation`` (10: what reaches the plant, for the
    compensator; the composition connects it)."""

    controller: object
    compensator: object
    command: OutputPort
    gravity_hold: OutputPort
    rendered: OutputPort
    measured: OutputPort
    compensation: OutputPort
    applied_actuation: InputPort


def add_force_chain(builder: DiagramBuilder, force: ForceControlConfig, compensation: CompensationConfig,
                    handle_offset_m: float, station: StationHandles, haptic_force_desired: OutputPort,
                    radii, gate: bool = False) -> ForceChainHandles:
    """Force control (eq 3.10-3.12) rendering ``haptic_force_desired`` (per axis N, at the
    contact ``radii``) on the measured state and handle wrench, with friction compensation."""
    ctrl = builder.AddNamedSystem("force_controller", _maybe_gated(ForceController, gate)(
        station.model, force, radii, handle_offset_m))
    comp = builder.AddNamedSystem("friction_compensator", _maybe_gated(FrictionCompensatorSystem, gate)(
        make_compensator(compensation, force.period_s), station.model, force.period_s, handle_offset_m))
    for system in (ctrl, comp):
        builder.Connect(station.measured_state, system.GetInputPort("measured_state"))
        builder.Connect(station.handle_wrench, system.GetInputPort("handle_wrench"))
        builder.Connect(haptic_force_desired, system.GetInputPort("haptic_force_desired"))
    builder.Connect(comp.GetOutputPort("friction_compensation"), ctrl.GetInputPort("friction_compensation"))
    return ForceChainHandles(ctrl, comp, ctrl.GetOutputPort("actuation_command"),
                             ctrl.GetOutputPort("gravity_hold"), ctrl.GetOutputPort("haptic_force_rendered"),
                             ctrl.GetOutputPort("haptic_force_measured"),
                             comp.GetOutputPort("friction_compensation"), comp.GetInputPort("actuation"))


@dataclass
class SupervisorHandles:
    """The ``system``, its ``actuation`` (10, to the plant) and ``flags`` (9) outputs."""

    system: SafetySupervisor
    actuation: OutputPort
    flags: OutputPort


def add_supervisor(builder: DiagramBuilder, config: SupervisorConfig, mode: Literal["active", "passive"],
                   station: StationHandles, controller: ControllerHandles | ForceChainHandles,
                   presence: OutputPort, estop: OutputPort, name: str = "supervisor",
                   gate: bool = False) -> SupervisorHandles:
    """The safety supervisor between ``controller`` and the plant; ``presence`` (2) from the hand,
    ``estop`` (1, > 0.5 stops both arms) from the Diagram's exported ``estop`` input."""
    sup = builder.AddNamedSystem(name, _maybe_gated(SafetySupervisor, gate)(config, mode, station.model))
    builder.Connect(controller.command, sup.GetInputPort("actuation_command"))
    builder.Connect(controller.gravity_hold, sup.GetInputPort("gravity_hold"))
    builder.Connect(station.measured_state, sup.GetInputPort("measured_state"))
    builder.Connect(presence, sup.GetInputPort("presence"))
    builder.Connect(estop, sup.GetInputPort("estop"))
    return SupervisorHandles(sup, sup.GetOutputPort("actuation"), sup.GetOutputPort("supervisor_flags"))

