"""Compile the evaluator's numba kernels once, into numba's on-disk cache.

Every kernel is `cache=True` (common/jit.py): compiled once per machine (and per image),
then loaded by every later process in well under a second. A first run that starts five
island processes at once used to compile in all five together, for minutes on a small
machine; `make install`, the image build (`islandgp compile`) and the launchers
(`islandgp run`, `evolve`, `worker`) call `compile_kernels` first, so the islands load
the cache instead, and say "compiling the evaluator" when the cache does not hold the
kernels yet.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numba

from islandgp.common.evaluate.any_robot_kernel import _evaluate_batch_robot
from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.evaluate.spec_robot_kernel import _evaluate_batch
from islandgp.common.program import check_program, node_depths, parse, subtree_ends, tree_depth
from islandgp.common.world.room import build_grid
from islandgp.common.world.world_settings import WorldSettings
from islandgp.rooms.catalog import resolve_rooms

# a room of at most 9 walls (plain loops) and a generated floor (the wall index), and
# programs that read, move, turn and use both memories
ROOMS = ("rect-01", "gen:indoor?count=1&seed=1&size=6-8")
PROGRAMS = (
    "(IFLTE S00 (PROGN2 MF S00) (PROGN2 TL MF) (IMEM2 MF SS TR))",
    "(IFLTE (IMEM1 S00 S03) SS (PROGN2 MB TR) (IMEM2 TL MF S06))",
)
COMPILING = "compiling the evaluator (first run on this machine only, about a minute)"


def cache_ready(world=None) -> bool:
    """Whether numba's cache holds the world's batch kernel for this machine's CPU (then
    the kernels load in about a second; else they are compiled). It reads numba's cache
    index; False when that cannot be read."""
    try:
        general = world is not None and not world.default_robot
        kernel = _evaluate_batch_robot if general else _evaluate_batch
        index = kernel._cache._cache_file._load_index()  # {} when the source changed
        magic = kernel.targetctx.codegen().magic_tuple()
        return any(key[1] == magic for key in index)
    except Exception:  # numba's internals moved: say it may compile
        return False


def compile_kernels(
    world=None, behaviour: str = "wall", on_compile: Callable[[str], None] | None = None
) -> float:
    """Compile, or load from numba's cache, the kernels a run of this world uses (the
    spec's robot by default); returns the seconds it took. When the cache does not hold
    them yet (a first run), `on_compile` is told first, with COMPILING."""
    if numba.config.DISABLE_JIT:  # type: ignore[attr-defined]
        return 0.0  # plain Python: nothing to compile

    world = world if world is not None else WorldSettings()
    if on_compile is not None and not cache_ready(world):
        on_compile(COMPILING)
    started = time.monotonic()
    grids = [build_grid(room, world) for room in resolve_rooms(list(ROOMS))]
    last = world.sensor_count - 1  # a robot with fewer sensors reads its last one instead
    programs = [
        parse(text.replace("S06", f"S{min(6, last):02d}").replace("S03", f"S{min(3, last):02d}"))
        for text in PROGRAMS
    ]
    for code in programs:  # what the operators use
        check_program(code, functions="MEM3", max_depth=17, sensors=world.sensor_count)
        node_depths(code), subtree_ends(code), tree_depth(code)
    ev = Evaluator(grids, behaviour, world, seed=1)
    ev.results(programs)
    for q in range(len(grids)):
        ev.trace(programs[0], q, readings=True)
        ev.trace(programs[1], q)
    return time.monotonic() - started
