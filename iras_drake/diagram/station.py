"""The station part: the trainer plant and its sensors (plant, friction, encoders, force sensors).

:func:`add_station` dispatches on the type of its config, so a new kind of station (a real device
behind a driver LeafSystem of the same ports, a laparoscope camera) is one more config type and
one more branch, not another builder. Today: :class:`SimulatedStation` and :class:`DeviceStation`
(a trainer behind the device protocol; docs/architecture.md, "Device interface").
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort

from iras_drake.systems.encoder import Encoders
from iras_drake.systems.force_controller import PlantModel
from iras_drake.systems.force_sensor import ForceSensors, noise_vector
from iras_drake.systems.trainer_plant import add_trainer_plant
from iras_drake.trainer.config import PlantConfig, SensorConfig


@dataclass(frozen=True)
class SimulatedStation:
    """The simulated trainer: ``plant`` (URDF, time step, gravity, friction of eq 3.17),
    ``sensors`` (encoder quantisation, force-sensor noise) and the force sensors' sample rate
    ``sensor_rate_hz`` (Hz; the controller's rate). ``live_plant_outputs``: the plant's live
    output ports (:func:`~iras_drake.systems.trainer_plant.add_trainer_plant`; the multi-rate
    loop, whose controller samples slower than the plant steps)."""

    plant: PlantConfig
    sensors: SensorConfig
    sensor_rate_hz: float = 1000.0
    live_plant_outputs: bool = False


@dataclass(frozen=True)
class DeviceStation:
    """A trainer (or ``iras device-emulator``) behind the device protocol: ``link`` (endpoint,
    key file, watchdog bound, period) and ``plant`` (the URDF the controllers' model is built
    from). The device has its own plant, friction and sensors; the Diagram holds a driver."""

    link: object  # iras_drake.device.host.DeviceLinkConfig
    plant: PlantConfig


#: The station configs :func:`add_station` knows (grows with the station kinds).
StationConfig = SimulatedStation | DeviceStation


@dataclass
class StationHandles:
    """The station's ports (project joint order, SI) and model.

    Outputs: ``state`` (20, q rad / m then v; the true state), ``measured_state`` (20, what the
    encoders read), ``handle_wrench`` (12, per arm force N, torque N*m at the handle, world frame).
    Inputs: ``actuation`` (10, N*m / N), ``haptic_force_desired`` (10, N per axis: the rendered
    output that loads the friction of eq 3.17; None without friction), ``hand_force`` (10,
    generalized force of the user's hand), ``hand_wrench`` (12, what the force sensors feel),
    ``tissue_force`` (10, the patient's generalized force when rendered directly). An input the
    composition leaves unconnected reads zero (:func:`iras_drake.diagram.build.build_diagram`
    connects zeros last).
    """

    plant: object
    scene_graph: object
    permutation: np.ndarray
    urdf: Path
    model: PlantModel
    friction: object | None
    state: OutputPort
    measured_state: OutputPort
    handle_wrench: OutputPort
    actuation: InputPort
    haptic_force_desired: InputPort | None
    hand_force: InputPort | None
    hand_wrench: InputPort | None
    tissue_force: InputPort | None
    #: a device's own signals (None for the simulated station: the hand part gives presence)
    presence: OutputPort | None = None
    footswitch: OutputPort | None = None
    estop: OutputPort | None = None
    device: object | None = None  # the DeviceStation driver system (its ``link`` has the figures)


def add_station(builder: DiagramBuilder, config: StationConfig) -> StationHandles:
    """Add the station ``config`` describes; see :class:`StationHandles` for its ports."""
    if isinstance(config, SimulatedStation):
        return _add_simulated(builder, config)
    if isinstance(config, DeviceStation):
        return _add_device(builder, config)
    raise TypeError(f"add_station: no station of type {type(config).__name__}")


def _add_simulated(builder: DiagramBuilder, config: SimulatedStation) -> StationHandles:
    trainer = add_trainer_plant(builder, config.plant, n_force_inputs=2,
                                live_outputs=config.live_plant_outputs)
    enc = builder.AddNamedSystem("encoders", Encoders(config.sensors.encoder_quantisation))
    builder.Connect(trainer.state, enc.get_input_port())
    s = config.sensors
    sensors = builder.AddNamedSystem("force_sensors", ForceSensors(
        config.sensor_rate_hz, noise_vector(s.force_noise_std_n, s.torque_noise_std_nm), s.seed))
    hand_force, tissue_force = trainer.generalized_force_inputs
    friction = trainer.friction
    return StationHandles(
        trainer.plant, trainer.scene_graph, trainer.permutation, trainer.urdf,
        PlantModel(trainer.plant, trainer.permutation), friction, trainer.state,
        enc.GetOutputPort("measured_state"), sensors.GetOutputPort("handle_wrench"), trainer.actuation,
        friction.GetInputPort("haptic_force_desired") if friction is not None else None,
        hand_force, sensors.GetInputPort("wrench"), tissue_force)


def _add_device(builder: DiagramBuilder, config: DeviceStation) -> StationHandles:
    """The driver of :mod:`iras_drake.systems.device_station` connected to ``config.link``; the
    controllers' model plant lives outside the Diagram. With ``link.emulated_hand`` the patient's
    ``tissue_force`` is the driver's (it travels to ``iras device-emulator --emulator-inputs``)."""
    from iras_drake.device.host import HostLink
    from iras_drake.device.transport import DeviceClient, load_key
    from iras_drake.systems.device_station import add_device_station

    cfg = config.link
    link = HostLink(DeviceClient(cfg.endpoint, load_key(cfg.key_file or None)), cfg)
    drv, trainer, _ = add_device_station(builder, config.plant, link)
    return StationHandles(
        trainer.plant, None, trainer.permutation, trainer.urdf,
        PlantModel(trainer.plant, trainer.permutation),
        None, drv.GetOutputPort("state"), drv.GetOutputPort("measured_state"),
        drv.GetOutputPort("handle_wrench"), drv.GetInputPort("actuation"), None,
        None, None, drv.GetInputPort("tissue_force") if cfg.emulated_hand else None,
        drv.GetOutputPort("presence"), drv.GetOutputPort("footswitch"), drv.GetOutputPort("estop"), drv)
