"""LeafSystem of the two handle force sensors (ATI Nano17, 3.2.4): noise and quantisation."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from iras_drake.trainer.sensors import WRENCH_RESOLUTION, force_sensor_reading


class ForceSensors(LeafSystem):
    """Input ``wrench`` (12: per arm fx fy fz (N) tx ty tz (N*m), world frame); output
    ``handle_wrench`` (12), sampled at ``rate_hz`` with Gaussian noise (``noise_std`` per
    component) and quantised to the Nano17 resolution. Seeded: the same seed gives the same noise.
    """

    def __init__(self, rate_hz: float, noise_std: np.ndarray, seed: int = 0) -> None:
        super().__init__()
        self._rng = np.random.default_rng(seed)
        self._seed = seed
        self._std = np.asarray(noise_std, float)
        self._in = self.DeclareVectorInputPort("wrench", 12)
        idx = self.DeclareDiscreteState(12)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate_hz, 0.0, self._update)
        self.DeclareStateOutputPort("handle_wrench", idx)

    def reset_noise(self) -> None:
        """Restart the noise sequence from the seed (for a repeated simulation)."""
        self._rng = np.random.default_rng(self._seed)

    def _update(self, context, discrete_state) -> None:
        w = self._in.Eval(context)
        discrete_state.get_mutable_vector().SetFromVector(
            force_sensor_reading(w, self._rng, self._std, WRENCH_RESOLUTION))


def noise_vector(force_std_n: float, torque_std_nm: float) -> np.ndarray:
    """Per-component noise standard deviations (12) from force (N) and torque (N*m) values."""
    return np.tile(np.r_[np.full(3, force_std_n), np.full(3, torque_std_nm)], 2)


__all__ = ["ForceSensors", "noise_vector", "BasicVector"]
