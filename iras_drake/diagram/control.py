"""The controller parts: position control (eq 3.9), the force chain (eq 3.10-3.12 with friction
compensation) and the safety supervisor between any controller and the plant."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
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
    """Computed torque (eq 3.9) tracking ``reference`` on the measured state (3.2.5, active mode);
    ``config.implementation == "drake_idc"``: Drake's C++ controller instead
    (:func:`add_drake_idc`, the speed benchmark's reference)."""
    if config.implementation == "drake_idc":
        if gate:
            from iras_drake.errors import ConfigError

            raise ConfigError("Drake's controller is the speed benchmark's reference of complete "
                              "guidance only", field="controller.implementation", value=config.implementation)
        return add_drake_idc(builder, config, station, reference)
    ct = builder.AddNamedSystem("controller", _maybe_gated(ComputedTorqueController, gate)(
        station.urdf, config, friction))
    builder.Connect(station.measured_state, ct.GetInputPort("measured_state"))
    builder.Connect(reference.desired_state, ct.GetInputPort("desired_state"))
    builder.Connect(reference.desired_acceleration, ct.GetInputPort("desired_acceleration"))
    return ControllerHandles(ct, ct.GetOutputPort("actuation"), ct.GetOutputPort("gravity_hold"))


def add_drake_idc(builder: DiagramBuilder, config: ComputedTorqueConfig, station: StationHandles,
                  reference: ReferenceHandles) -> ControllerHandles:
    """Drake's C++ InverseDynamicsController in the position controller's place, for the speed
    benchmark's reference: the same gains (eq 3.9's Kp, Kd, Ki) and the same model (the
    controller's URDF model with ``inertia_scale``), on the encoders' reading, its inputs in the
    plant's joint order through C++ permutation gains (its output is the actuation, already in
    the actuators' order, the project's); ``gravity_hold`` from a C++ gravity-compensation
    InverseDynamics on the same model. No friction estimate and no integral limit (the C++
    controller has neither); its integral is a continuous state."""
    from pydrake.systems.controllers import InverseDynamics, InverseDynamicsController
    from pydrake.systems.primitives import MatrixGain

    from iras_drake.conventions import N_JOINTS
    from iras_drake.systems.computed_torque import make_model_plant

    n = N_JOINTS
    model, mctx, perm, _ = make_model_plant(station.urdf, config.inertia_scale)
    kp, kd, ki = config.gains()
    big = np.zeros((2 * n, 2 * n))
    big[:n, :n] = big[n:, n:] = perm.T  # project order -> the model's order
    idc = builder.AddNamedSystem("controller", InverseDynamicsController(
        model, perm.T @ kp, perm.T @ ki, perm.T @ kd, True, mctx))
    hold = builder.AddNamedSystem("controller_gravity", InverseDynamics(
        model, InverseDynamics.InverseDynamicsMode.kGravityCompensation, mctx))
    x_in = builder.AddNamedSystem("controller_state_order", MatrixGain(big))
    xd_in = builder.AddNamedSystem("controller_desired_order", MatrixGain(big))
    a_in = builder.AddNamedSystem("controller_acceleration_order", MatrixGain(perm.T))
    g_out = builder.AddNamedSystem("controller_gravity_order", MatrixGain(perm))
    builder.Connect(station.measured_state, x_in.get_input_port())
    builder.Connect(reference.desired_state, xd_in.get_input_port())
    builder.Connect(reference.desired_acceleration, a_in.get_input_port())
    builder.Connect(x_in.get_output_port(), idc.get_input_port_estimated_state())
    builder.Connect(xd_in.get_output_port(), idc.get_input_port_desired_state())
    builder.Connect(a_in.get_output_port(), idc.get_input_port_desired_acceleration())
    builder.Connect(x_in.get_output_port(), hold.get_input_port_estimated_state())
    builder.Connect(hold.get_output_port_generalized_force(), g_out.get_input_port())
    # its control output is the actuation (actuator order, the project's); the hold is generalized
    return ControllerHandles(idc, idc.get_output_port_control(), g_out.get_output_port())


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
class InnerLoopHandles:
    """The multi-rate loop's inner PD (C++ primitives at the plant's rate): ``actuation`` (10, to
    the plant) and its systems by name."""

    actuation: OutputPort
    systems: dict


def add_inner_pd(builder: DiagramBuilder, config: ComputedTorqueConfig, station: StationHandles,
                 reference: ReferenceHandles, controller: ControllerHandles,
                 supervisor: SupervisorHandles, q_nominal) -> InnerLoopHandles:
    """The joint-level PD inner loop of the multi-rate Diagram (``controller.inner_pd``; the
    thesis' FPGA loop ran at 20 kHz): ``m (Kp (q_d - q) + Kd (v_d - v))`` on the encoders'
    reading at every plant step (a Multiplexer and a MatrixGain:
    :func:`iras_drake.control.computed_torque.inner_pd_gain`, ``m`` the controller model's
    mass-matrix diagonal at ``q_nominal``), added to the supervised model terms of eq 3.9 (at
    ``controller.rate_hz``) and saturated at the effort limits. A PortSwitch drops the inner PD
    while the supervisor reports a fault or stops either arm, so its hold or brake acts alone."""
    from pydrake.systems.primitives import (
        Adder,
        ConstantVectorSource,
        MatrixGain,
        Multiplexer,
        PortSwitch,
        Saturation,
    )

    from iras_drake.control.computed_torque import inner_pd_gain
    from iras_drake.control.supervisor import FLAG_NAMES
    from iras_drake.conventions import N_JOINTS
    from iras_drake.systems.phase_selector import FlagSelector

    ct = controller.system
    kp, kd, _ = config.gains()
    n = N_JOINTS
    mux = builder.AddNamedSystem("inner_pd_input", Multiplexer([2 * n, 2 * n]))
    builder.Connect(reference.desired_state, mux.get_input_port(0))
    builder.Connect(station.measured_state, mux.get_input_port(1))
    pd = builder.AddNamedSystem("inner_pd", MatrixGain(inner_pd_gain(kp, kd, ct.model_inertia(q_nominal))))
    builder.Connect(mux.get_output_port(), pd.get_input_port())
    off = builder.AddNamedSystem("inner_pd_off", ConstantVectorSource([0.0] * n))
    switch = builder.AddNamedSystem("inner_pd_switch", PortSwitch(n))
    on_in, off_in = switch.DeclareInputPort("on"), switch.DeclareInputPort("off")
    builder.Connect(pd.get_output_port(), on_in)
    builder.Connect(off.get_output_port(), off_in)
    stops = [FLAG_NAMES.index(k) for k in ("fault", "estop", "stop_left", "stop_right")]
    enable = builder.AddNamedSystem("inner_pd_enable", FlagSelector(
        len(FLAG_NAMES), stops, int(on_in.get_index()), int(off_in.get_index())))
    builder.Connect(supervisor.flags, enable.get_input_port())
    builder.Connect(enable.get_output_port(), switch.get_port_selector_input_port())
    total = builder.AddNamedSystem("inner_sum", Adder(2, n))
    builder.Connect(supervisor.actuation, total.get_input_port(0))
    builder.Connect(switch.get_output_port(), total.get_input_port(1))
    sat = builder.AddNamedSystem("inner_saturation", Saturation(-ct.limits, ct.limits))
    builder.Connect(total.get_output_port(), sat.get_input_port())
    systems = {"inner_pd_input": mux, "inner_pd": pd, "inner_pd_off": off, "inner_pd_switch": switch,
               "inner_pd_enable": enable, "inner_sum": total, "inner_saturation": sat}
    return InnerLoopHandles(sat.get_output_port(), systems)


@dataclass
class SupervisorHandles:
    """The ``system``, its ``actuation`` (10, to the plant) and ``flags`` (9) outputs."""

    system: SafetySupervisor
    actuation: OutputPort
    flags: OutputPort


def add_supervisor(builder: DiagramBuilder, config: SupervisorConfig, mode: Literal["active", "passive"],
                   station: StationHandles, controller: ControllerHandles | ForceChainHandles,
                   presence: OutputPort, estop: OutputPort, name: str = "supervisor",
                   gate: bool = False, health: OutputPort | None = None) -> SupervisorHandles:
    """The safety supervisor between ``controller`` and the plant; ``presence`` (2) from the hand,
    ``estop`` (1, > 0.5 stops both arms) from the Diagram's exported ``estop`` input, ``health``
    (1, optional: a model's or estimator's fault output; NaN or > 0.5 stops and is reported)."""
    sup = builder.AddNamedSystem(name, _maybe_gated(SafetySupervisor, gate)(config, mode, station.model))
    builder.Connect(controller.command, sup.GetInputPort("actuation_command"))
    builder.Connect(controller.gravity_hold, sup.GetInputPort("gravity_hold"))
    builder.Connect(station.measured_state, sup.GetInputPort("measured_state"))
    builder.Connect(presence, sup.GetInputPort("presence"))
    builder.Connect(estop, sup.GetInputPort("estop"))
    if health is not None:
        builder.Connect(health, sup.GetInputPort("health"))
    return SupervisorHandles(sup, sup.GetOutputPort("actuation"), sup.GetOutputPort("supervisor_flags"))

