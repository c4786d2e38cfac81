"""LeafSystem that drives a PortSwitch's selector from a context parameter (the training phase)."""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, InputPortIndex, LeafSystem, NumericParameterIndex


class PhaseSelector(LeafSystem):
    """Output ``selector`` (abstract InputPortIndex) = the numeric parameter ``index``.

    The output depends on the parameter only, so Drake caches it: it is computed once per
    context, not per step. :meth:`select` sets it in a context.
    """

    def __init__(self, index: int = 0) -> None:
        super().__init__()
        self._p = self.DeclareNumericParameter(BasicVector([float(index)]))
        self.DeclareAbstractOutputPort(
            "selector", lambda: AbstractValue.Make(InputPortIndex(0)), self._calc,
            prerequisites_of_calc={self.numeric_parameter_ticket(NumericParameterIndex(self._p))})

    def select(self, context, index: int) -> None:
        """Route to input ``index`` in ``context`` (this system's own context)."""
        context.get_mutable_numeric_parameter(self._p).SetAtIndex(0, float(index))

    def _calc(self, context, output) -> None:
        output.set_value(InputPortIndex(int(context.get_numeric_parameter(self._p).GetAtIndex(0))))
