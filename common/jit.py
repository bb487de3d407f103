"""The one place where numba flags are set for every compiled function.

`NUMBA_DISABLE_JIT=1` turns every decorated function back into plain Python (used by
the test pass that measures coverage of the kernels' logic).
"""

from __future__ import annotations

import numba

# No fastmath: the spec fixes IEEE float64 results, so no reassociation and no FMA.
FLAGS: dict = {"cache": True, "fastmath": False, "nogil": True, "error_model": "numpy"}


def jit(fn=None, **overrides):
    """numba.njit with the project's flags."""
    options = {**FLAGS, **overrides}
    if fn is None:
        return lambda f: numba.njit(**options)(f)
    return numba.njit(**options)(fn)


def parallel_jit(fn):
    """numba.njit(parallel=True) with the project's flags, for batch drivers."""
    return numba.njit(parallel=True, **FLAGS)(fn)


prange = numba.prange


def set_threads(count: int | None) -> int:
    """Use `count` threads for parallel kernels (None: all cores); returns the count used."""
    limit = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
    numba.set_num_threads(limit if count is None else max(1, min(count, limit)))
    return numba.get_num_threads()


def threads() -> int:
    """The threads parallel kernels launched from this thread use now."""
    return int(numba.get_num_threads())
