"""The one place where numba flags are set for every compiled function, and where its
cache lives.

`NUMBA_DISABLE_JIT=1` turns every decorated function back into plain Python (used by
the test pass that measures coverage of the kernels' logic).

numba's cache knows a compiled function by its own file only: a kernel whose callee in
another file changed is loaded from the cache as it was, with the old callee compiled
in (a documented limitation of numba's cache). So the cache is kept in a folder named
by a digest of every module of `common/` that holds compiled functions
(`KERNEL_MODULES`): a change to any of them is a new folder, and every kernel is
compiled again. The folder is `numba-<digest>` under `$NUMBA_CACHE_DIR` when it is set,
else under `__pycache__` beside this file (or under `~/.cache/islandgp` where that
cannot be written).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

# every module of common/ that defines compiled functions, as paths under common/
# (test_kernel_cache checks the list)
KERNEL_MODULES = (
    "evaluate/kernel_steps",
    "evaluate/spec_robot_kernel",
    "evaluate/any_robot_kernel",
    "world/geometry",
    "program",
    "world/robot",
    "world/room",
    "world/spatial",
)


def sources_digest(folder: Path = Path(__file__).parent) -> str:
    """A digest of the kernel modules' sources in `folder`."""
    h = hashlib.sha256()
    for name in KERNEL_MODULES:
        h.update(name.encode() + b"\0" + (folder / f"{name}.py").read_bytes() + b"\0")
    return h.hexdigest()[:16]


def kernel_cache_dir() -> Path:
    """Where numba keeps this version's compiled kernels (see the module docstring)."""
    name = f"numba-{sources_digest()}"
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given:
        return Path(given) / name
    beside = Path(__file__).parent / "__pycache__"
    try:
        beside.mkdir(exist_ok=True)
        if os.access(beside, os.W_OK):
            return beside / name
    except OSError:
        pass
    return Path(os.environ.get("ISLANDGP_CACHE", Path.home() / ".cache" / "islandgp")) / name


numba.config.CACHE_DIR = str(kernel_cache_dir())  # type: ignore[attr-defined]  # read per kernel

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
