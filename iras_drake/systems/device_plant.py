"""The emulated trainer of ``iras device-emulator``: plant, friction and sensors as one Diagram.

The same parts the simulated station uses (:func:`~iras_drake.systems.trainer_plant.add_trainer_plant`
with eq 3.17 friction, :class:`~iras_drake.systems.encoder.Encoders`,
:class:`~iras_drake.systems.force_sensor.ForceSensors`) with the actuation as the Diagram's one
input; nobody holds the handles (the handle wrench is sensor noise). It implements the plant
interface of :class:`iras_drake.device.emulator.DeviceCore`: ``advance`` steps the discrete plant
up to a wall-clock time, ``brake`` freezes it (velocities zero, the pose held, as a mechanical
brake), ``release`` restarts the simulation clock at the given time.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from iras_drake.conventions import N_JOINTS
from iras_drake.systems.encoder import Encoders
from iras_drake.systems.force_sensor import ForceSensors, noise_vector
from iras_drake.systems.trainer_plant import add_trainer_plant
from iras_drake.trainer.config import PlantConfig, SensorConfig


class EmulatedTrainer:
    """The trainer's plant for the emulator, starting at rest at ``q0`` (10; rad, m)."""

    def __init__(self, plant_cfg: PlantConfig, sensor_cfg: SensorConfig, q0, rate_hz: float = 1000.0) -> None:
        b = DiagramBuilder()
        tr = add_trainer_plant(b, plant_cfg, n_force_inputs=0, name="device")
        enc = b.AddNamedSystem("encoders", Encoders(sensor_cfg.encoder_quantisation))
        b.Connect(tr.state, enc.get_input_port())
        noise = noise_vector(sensor_cfg.force_noise_std_n, sensor_cfg.torque_noise_std_nm)
        sens = b.AddNamedSystem("force_sensors", ForceSensors(rate_hz, noise, sensor_cfg.seed))
        nobody = b.AddNamedSystem("no_hand_wrench", ConstantVectorSource(np.zeros(12)))
        b.Connect(nobody.get_output_port(), sens.GetInputPort("wrench"))
        if tr.friction is not None:
            zero = b.AddNamedSystem("no_haptic_output", ConstantVectorSource(np.zeros(N_JOINTS)))
            b.Connect(zero.get_output_port(), tr.friction.GetInputPort("haptic_force_desired"))
        b.ExportInput(tr.actuation, "actuation")
        b.ExportOutput(enc.GetOutputPort("measured_state"), "measured_state")
        b.ExportOutput(sens.GetOutputPort("handle_wrench"), "handle_wrench")
        self.diagram = b.Build()
        self.plant, self.perm = tr.plant, tr.permutation
        self.sim = Simulator(self.diagram)
        self.ctx = self.sim.get_mutable_context()
        self.plant_ctx = self.plant.GetMyMutableContextFromRoot(self.ctx)
        self.plant.SetPositions(self.plant_ctx, self.perm.T @ np.asarray(q0, float))
        self._u = self.diagram.get_input_port(0)
        self._u.FixValue(self.ctx, np.zeros(N_JOINTS))
        self._meas = self.diagram.get_output_port(0)
        self._wrench = self.diagram.get_output_port(1)
        self.sim.Initialize()
        self._hold = np.asarray(q0, float).copy()
        self._read = None

    def advance(self, t_s: float, effort) -> None:
        """Apply ``effort`` (10; N*m, N) and step the plant up to time ``t_s`` (s)."""
        if t_s > self.ctx.get_time():
            self._u.FixValue(self.ctx, np.asarray(effort, float))
            self.sim.AdvanceTo(t_s)
            self._read = None

    def brake(self, t_s: float) -> None:
        """Engage the brake: velocities zero, the current pose held."""
        x = self._meas.Eval(self.ctx)
        self._hold = x[:N_JOINTS].copy()
        self.plant.SetVelocities(self.plant_ctx, np.zeros(N_JOINTS))
        self._read = None

    def release(self, t_s: float) -> None:
        """Release the brake at wall-clock time ``t_s`` (the simulation resumes from there)."""
        self.ctx.SetTime(max(t_s, self.ctx.get_time()))
        self.sim.Initialize()
        self._read = None

    def hold_pose(self) -> np.ndarray:
        return self._hold

    def read(self):
        """(measured q (10), v (10), handle wrench (12)) at the current time."""
        if self._read is None:
            x = self._meas.Eval(self.ctx)
            self._read = (x[:N_JOINTS].copy(), x[N_JOINTS:].copy(), self._wrench.Eval(self.ctx).copy())
        return self._read
