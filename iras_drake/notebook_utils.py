"""Small helpers shared by the notebooks in ``notebooks/`` (no Drake import).

The notebooks run in two sizes: the full size (what a reader runs, a few minutes each) and the test
mode (environment variable ``IRAS_TEST_MODE=1``, what ``tests/test_notebooks.py`` runs), which
shortens long runs: fewer trials, shorter simulations.
"""

from __future__ import annotations

import os
from typing import TypeVar

T = TypeVar("T")

#: The environment variable that selects the test mode ("1", "true", "yes" or "on").
TEST_MODE_ENV = "IRAS_TEST_MODE"


def test_mode() -> bool:
    """Whether the notebooks run in the shortened test mode (``IRAS_TEST_MODE=1``)."""
    return os.environ.get(TEST_MODE_ENV, "").strip().lower() in ("1", "true", "yes", "on")


def pick(full: T, test: T) -> T:
    """``test`` in the test mode, else ``full`` (e.g. ``pick(20.0, 5.0)`` for a duration in s)."""
    return test if test_mode() else full


def setup_inline_plots() -> None:
    """Matplotlib defaults for notebooks: inline figures of a readable size."""
    import matplotlib.pyplot as plt

    plt.rcParams.update({"figure.figsize": (9, 4.5), "figure.dpi": 90, "axes.grid": True,
                         "grid.alpha": 0.3})
