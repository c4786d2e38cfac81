"""BLAS/OpenMP thread pinning for fits, so results and timings do not depend on the machine.

Every numerical fit (hmmlearn, scikit-learn, numpy linear algebra in EM loops) runs inside
``pinned()``: one thread by default, so parallel fits (processes, Dask workers) never
oversubscribe the cores and the same seed gives the same figures on any thread count.
"""

from __future__ import annotations

from contextlib import AbstractContextManager

from threadpoolctl import threadpool_limits

__all__ = ["pinned", "FIT_THREADS"]

#: Threads a single fit may use (BLAS and OpenMP).
FIT_THREADS = 1


def pinned(n: int = FIT_THREADS) -> AbstractContextManager:
    """Context manager limiting BLAS and OpenMP pools to ``n`` threads."""
    return threadpool_limits(limits=int(n))
