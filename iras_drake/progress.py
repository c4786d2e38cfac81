"""The one progress facility: tqdm bars on stderr, quiet when stderr is not a terminal.

``bar(total, desc)`` for counted work (trials, folds, frames); ``stages(desc)`` returns a callable
``progress(stage, fraction)`` for work reported as named stages with a fraction done in [0, 1].
Both are silent when ``enabled`` is False or stderr is not a TTY (pipes, CI, tests).
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from tqdm import tqdm

__all__ = ["bar", "stages", "is_interactive"]


def is_interactive(stream=None) -> bool:
    """True when ``stream`` (default stderr) is a terminal."""
    stream = sys.stderr if stream is None else stream
    return bool(getattr(stream, "isatty", lambda: False)())


def bar(total: int | None, desc: str = "", *, enabled: bool | None = None, unit: str = "it",
        stream=None) -> tqdm:
    """A tqdm bar of ``total`` steps; ``enabled=None`` means "only on a terminal"."""
    stream = sys.stderr if stream is None else stream
    on = is_interactive(stream) if enabled is None else bool(enabled)
    return tqdm(total=total, desc=desc, unit=unit, file=stream, disable=not on, leave=on,
                dynamic_ncols=True)


def stages(desc: str = "", *, enabled: bool | None = None, stream=None) -> Callable[[str, float], None]:
    """A ``progress(stage, fraction)`` callable drawing one bar of 1000 ticks."""
    b = bar(1000, desc, enabled=enabled, unit="‰", stream=stream)

    def progress(stage: str, fraction: float) -> None:
        f = min(max(float(fraction), 0.0), 1.0)
        b.set_postfix_str(stage, refresh=False)
        b.n = int(round(1000 * f))
        b.refresh()
        if f >= 1.0:
            b.close()

    return progress
