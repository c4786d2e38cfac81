"""LeafSystem of the joint encoders (Table 3-1): the controllers see quantised positions."""

from __future__ import annotations

from pydrake.systems.framework import BasicVector, LeafSystem

from iras_drake.conventions import ENCODER_RESOLUTION, N_JOINTS
from iras_drake.trainer.sensors import quantise


class Encoders(LeafSystem):
    """Input ``state`` (20, true); output ``measured_state`` (20): positions rounded to the
    actuator resolution of Table 3-1 (rad; m through the pinion), velocities as the drives'
    velocity estimate (modelled as the true joint velocity). ``quantisation=False`` passes
    positions through."""

    def __init__(self, quantisation: bool = True) -> None:
        super().__init__()
        self._res = ENCODER_RESOLUTION.copy() if quantisation else None
        self._in = self.DeclareVectorInputPort("state", 2 * N_JOINTS)
        self.DeclareVectorOutputPort("measured_state", 2 * N_JOINTS, self._calc)

    def _calc(self, context, output: BasicVector) -> None:
        x = self._in.Eval(context)
        out = output.get_mutable_value()
        out[:] = x
        if self._res is not None:
            out[:N_JOINTS] = quantise(x[:N_JOINTS], self._res)
