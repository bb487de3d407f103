"""Compile the evaluator's numba kernels once, into numba's on-disk cache.

Every kernel is `cache=True` (common/jit.py): compiled once per machine (and per image),
then loaded by every later process in well under a second. A first run that starts five
island processes at once used to compile in all five together, for minutes on a small
machine; `make install`, the image build (`islandgp compile`) and the launchers
(`islandgp run`, `evolve`, `worker`) call `compile_kernels` first, so the islands load
the cache instead.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

# a room of at most 9 walls (plain loops) and a generated floor (the wall index), and
# programs that read, move, turn and use both memories
ROOMS = ("rect-01", "gen:indoor?count=1&seed=1&size=6-8")
PROGRAMS = (
    "(IFLTE S00 (PROGN2 MF S00) (PROGN2 TL MF) (IMEM2 MF SS TR))",
    "(IFLTE (IMEM1 S00 S03) SS (PROGN2 MB TR) (IMEM2 TL MF S06))",
)
SLOW_MESSAGE = (
    "preparing the evaluator: compiling it on a first run on this machine (about a "
    "minute), else loading it from numba's cache"
)


def compile_kernels(
    world=None,
    behaviour: str = "wall",
    on_slow: Callable[[str], None] | None = None,
    after: float = 2.0,
) -> float:
    """Compile, or load from numba's cache, the kernels a run of this world uses (the
    spec's robot by default); returns the seconds it took. When it takes longer than
    `after` seconds (compiling, not loading), `on_slow` is told once, with SLOW_MESSAGE."""
    import numba

    if numba.config.DISABLE_JIT:  # type: ignore[attr-defined]
        return 0.0  # plain Python: nothing to compile
    from islandgp.common.evaluator import Evaluator
    from islandgp.common.program import check_program, node_depths, parse, subtree_ends, tree_depth
    from islandgp.common.room import build_grid
    from islandgp.common.roomsets import resolve_rooms
    from islandgp.common.settings import WorldSettings

    done = threading.Event()
    if on_slow is not None:

        def tell() -> None:
            if not done.wait(after):
                on_slow(SLOW_MESSAGE)

        threading.Thread(target=tell, daemon=True).start()
    started = time.monotonic()
    try:
        world = world if world is not None else WorldSettings()
        grids = [build_grid(room, world) for room in resolve_rooms(list(ROOMS))]
        programs = [parse(text) for text in PROGRAMS]
        for code in programs:  # what the operators use
            check_program(code, functions="MEM3", max_depth=17, sensors=world.sensor_count)
            node_depths(code), subtree_ends(code), tree_depth(code)
        ev = Evaluator(grids, behaviour, world, seed=1)
        ev.results(programs)
        for q in range(len(grids)):
            ev.trace(programs[0], q, readings=True)
            ev.trace(programs[1], q)
    finally:
        done.set()
    return time.monotonic() - started
