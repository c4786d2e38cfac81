"""The trainer's friction (eq 3.17) as a compiled system fed back into the plant.

A Python LeafSystem evaluated at every step of a 1-20 kHz plant costs more than the plant itself
(measured: it cut the real-time factor from about 19 to 7). The friction law is therefore built
once as symbolic expressions -- from the same :func:`~iras_drake.trainer.friction.stribeck_magnitude`
the rest of the project uses -- and evaluated in C++ by a SymbolicVectorSystem, wrapped in a small
Diagram with named ports:

inputs ``state`` (20, project order) and ``haptic_force_desired`` (10, N: f_des of eq 3.17 per
axis), output ``friction_force`` (10, N*m or N), a direct function of the inputs (the discrete
plant samples it at the start of each step).
"""

from __future__ import annotations

from pydrake.symbolic import Variable, exp
from pydrake.symbolic import max as smax
from pydrake.symbolic import min as smin
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Multiplexer, SymbolicVectorSystem

from iras_drake.conventions import N_JOINTS
from iras_drake.trainer.friction import JointFriction, stribeck_magnitude


def friction_expressions(law: JointFriction, v, f_des) -> list:
    """Symbolic friction torques (10) of ``law`` for symbolic joint velocities and haptic outputs."""
    out = []
    for i in range(N_JOINTS):
        r = float(law.radius[i])
        speed = v[i] * r
        f = smax(f_des[i], -f_des[i])
        mag = stribeck_magnitude(speed, f, law.mu_e[i], law.a2[i], law.a1[i], law.a0[i], law.v_s[i], exp)
        sign = smin(smax(speed / float(law.bands[i]), -1.0), 1.0)
        out.append(-mag * sign * r)
    return out


class StribeckFriction(Diagram):
    """Eq 3.17 for the 10 joints; ports ``state``, ``haptic_force_desired`` -> ``friction_force``."""

    def __init__(self, law: JointFriction) -> None:
        super().__init__()
        self._law = law
        x = [Variable(f"x{i}") for i in range(2 * N_JOINTS)]
        f = [Variable(f"f_des{i}") for i in range(N_JOINTS)]
        builder = DiagramBuilder()
        mux = builder.AddNamedSystem("inputs", Multiplexer([2 * N_JOINTS, N_JOINTS]))
        law_sys = builder.AddNamedSystem("eq_3_17", SymbolicVectorSystem(
            input=x + f, output=friction_expressions(law, x[N_JOINTS:], f)))
        builder.Connect(mux.get_output_port(), law_sys.get_input_port())
        builder.ExportInput(mux.get_input_port(0), "state")
        builder.ExportInput(mux.get_input_port(1), "haptic_force_desired")
        builder.ExportOutput(law_sys.get_output_port(), "friction_force")
        builder.BuildInto(self)

    @property
    def law(self) -> JointFriction:
        """The friction law (eq 3.17 parameters and sign bands)."""
        return self._law
