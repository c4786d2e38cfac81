"""Switch a periodic LeafSystem's computation off in a context (the training Diagram's idle branch).

The training Diagram holds both controllers behind a phase switch; the branch the switch does not
select would still compute every period. :func:`gated` makes a subclass of a LeafSystem whose
periodic ``_update`` runs only while its numeric parameter ``enabled`` is 1 in the context; while
0 the discrete state (and so the output) holds.
"""

from __future__ import annotations

from functools import cache

from pydrake.systems.framework import BasicVector


@cache
def gated(cls):
    """A subclass of ``cls`` (a LeafSystem with an ``_update(context, discrete_state)`` periodic
    callback) with an ``enabled`` parameter and :meth:`set_enabled`."""

    class Gated(cls):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            self._enabled_param = self.DeclareNumericParameter(BasicVector([1.0]))

        def set_enabled(self, context, on: bool) -> None:
            """Compute (True) or hold (False) in ``context`` (this system's own context)."""
            context.get_mutable_numeric_parameter(self._enabled_param).SetAtIndex(0, 1.0 if on else 0.0)

        def is_enabled(self, context) -> bool:
            """Whether this system computes in ``context`` (its own context)."""
            return context.get_numeric_parameter(self._enabled_param).GetAtIndex(0) > 0.5

        def _update(self, context, discrete_state) -> None:
            if context.get_numeric_parameter(self._enabled_param).GetAtIndex(0) > 0.5:
                super()._update(context, discrete_state)

    Gated.__name__ = Gated.__qualname__ = f"Gated{cls.__name__}"
    return Gated
