"""Switch a periodic LeafSystem's computation off in a context (the training Diagram's idle branch).

The training Diagram holds both controllers behind a phase switch; the branch the switch does not
select would still compute every period. :func:`gated` makes a subclass of a LeafSystem whose
periodic ``_update`` runs only while its input ``enabled`` (1) is above 0.5; otherwise the discrete
state (and so the output) holds. The training Diagram connects ``enabled`` to the flag of the
system's branch, computed from the Diagram's exported ``phase`` input (docs/architecture.md,
"Composition root"), so the phase is one value in the Context.
"""

from __future__ import annotations

from functools import cache


@cache
def gated(cls):
    """A subclass of ``cls`` (a LeafSystem with an ``_update(context, discrete_state)`` periodic
    callback) with an ``enabled`` input port (1; > 0.5: compute) and :meth:`is_enabled`."""

    class Gated(cls):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            self._enabled_in = self.DeclareVectorInputPort("enabled", 1)

        def is_enabled(self, context) -> bool:
            """Whether this system computes in ``context`` (its own context)."""
            return self._enabled_in.Eval(context)[0] > 0.5

        def _update(self, context, discrete_state) -> None:
            if self._enabled_in.Eval(context)[0] > 0.5:
                super()._update(context, discrete_state)

    Gated.__name__ = Gated.__qualname__ = f"Gated{cls.__name__}"
    return Gated
