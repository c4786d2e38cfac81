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


class FlagSelector(LeafSystem):
    """Input ``flags`` (n); output ``selector`` (abstract InputPortIndex): ``off_index`` while any
    of the flags at ``indices`` is above 0.5, else ``on_index`` (e.g. a PortSwitch that drops the
    inner PD loop while the supervisor stops an arm).

    The output depends on ``flags`` alone: Drake recomputes it only when the flags change (at
    the supervisor's rate), not at every step of a faster loop that reads the switch.
    """

    def __init__(self, n_flags: int, indices, on_index: int, off_index: int) -> None:
        super().__init__()
        self._idx = [int(i) for i in indices]
        self._on, self._off = InputPortIndex(int(on_index)), InputPortIndex(int(off_index))
        self._flags = self.DeclareVectorInputPort("flags", int(n_flags))
        self.DeclareAbstractOutputPort(
            "selector", lambda: AbstractValue.Make(InputPortIndex(0)), self._calc,
            prerequisites_of_calc={self._flags.ticket()})

    def _calc(self, context, output) -> None:
        f = self._flags.Eval(context)
        output.set_value(self._off if any(f[i] > 0.5 for i in self._idx) else self._on)
