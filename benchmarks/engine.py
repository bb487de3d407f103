"""Engine benchmark: compiled evaluator against the plain-Python oracle, one generation.

Prints, for the learning set at the default budget, measured in this one run:
simulated steps/s and evaluations/s with one and two threads, node evaluations/s, the
JIT compile time (fresh cache) and the warm start time (cached), the oracle's figures
and the ratio, and the wall time of one generation of 1000 programs.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

TARGET_STEPS_PER_CORE = 2_000_000
TARGET_ORACLE_RATIO = 300
TARGET_GENERATION_S = 3.0

FIRST_CALL = """
import time; t0 = time.perf_counter()
from islandgp.common.room import build_grid
from islandgp.common.roomsets import resolve_rooms
from islandgp.common.evaluator import Evaluator
from islandgp.common.program import parse
grids = [build_grid(r) for r in resolve_rooms('learning')]
t1 = time.perf_counter()
Evaluator(grids, 'wall').evaluate([parse('(PROGN2 MF (IFLTE S00 S03 TL TR))')])
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def first_call(cache_dir: str) -> tuple[float, float]:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    out = subprocess.run(
        [sys.executable, "-c", FIRST_CALL],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    return float(out[0]), float(out[1])


def evolved_population(grids, size: int, generations: int):
    """A realistic population: what evolution holds after a few generations."""
    from islandgp.common.evolution import Evolution
    from islandgp.common.settings import RunSettings

    engine = Evolution(RunSettings(population=size, generations=generations, seed=1), grids)
    state, _ = engine.init()
    for _ in range(generations):
        state, _ = engine.step(state)
    return engine, state


def mark(ok: bool) -> str:
    return "meets target" if ok else "MISSES target"


def main() -> int:
    from rich.console import Console

    from islandgp.common.evaluator import Evaluator
    from islandgp.common.jit import set_threads
    from islandgp.common.program import to_text
    from islandgp.common.room import build_grid
    from islandgp.common.roomsets import resolve_rooms

    console = Console(width=160)
    console.print(
        "[bold]islandgp engine benchmark[/bold] (learning set, budget 600, wall-following)"
    )
    with tempfile.TemporaryDirectory() as cache:
        with console.status("JIT compile in a fresh process (empty numba cache)..."):
            load_cold, compile_s = first_call(cache)
        with console.status("warm start in a fresh process (numba cache filled)..."):
            load_warm, warm_s = first_call(cache)
    console.print(
        f"JIT compile, empty cache:        {compile_s:8.2f} s (room loading {load_cold:.2f} s)"
    )
    console.print(
        f"first call, cache filled:        {warm_s:8.2f} s (room loading {load_warm:.2f} s)"
    )

    grids = [build_grid(r) for r in resolve_rooms("learning")]
    with console.status("evolving a realistic population of 1000 (5 generations)..."):
        engine, state = evolved_population(grids, 1000, 5)
    programs = state.population
    ev = Evaluator(grids, "wall")
    ev.evaluate(programs[:4])
    figures = {}
    for threads in (1, 2):
        used = set_threads(threads)
        best = None
        for _ in range(3):
            t0 = time.perf_counter()
            res = ev.evaluate(programs, validate=False)
            dt = time.perf_counter() - t0
            best = dt if best is None or dt < best else best
        figures[threads] = (used, best, int(res.steps.sum()), int(res.nodes.sum()))
    set_threads(None)
    for used, dt, steps, nodes in figures.values():
        console.print(
            f"compiled, {used} thread{'s' if used > 1 else ' '}:             "
            f"{steps / dt / 1e6:8.2f} M steps/s  {len(programs) / dt:9.0f} programs/s "
            f"({len(programs) * len(grids) / dt:8.0f} room runs/s)  "
            f"{nodes / dt / 1e6:7.1f} M nodes/s"
        )
    one = figures[1][2] / figures[1][1]
    two = figures[2][2] / figures[2][1]
    console.print(f"two threads over one:            {two / one:8.2f} x")
    console.print(
        f"steps/s per core (1 thread):     {one / 1e6:8.2f} M   "
        f"target >= {TARGET_STEPS_PER_CORE / 1e6:.0f} M: {mark(one >= TARGET_STEPS_PER_CORE)}"
    )

    import oracle

    rooms_json = [json.loads(Path(g.room.source).read_text()) for g in grids]
    sample = [to_text(p) for p in programs[:: max(1, len(programs) // 12)][:12]]
    t0 = time.perf_counter()
    o_steps = o_nodes = 0
    with console.status(f"plain-Python oracle on {len(sample)} programs x 10 rooms..."):
        for text in sample:
            r = oracle.run_rooms(text, rooms_json, "wall")
            o_steps += r["steps"]
            o_nodes += r["nodes"]
    odt = time.perf_counter() - t0
    console.print(
        f"oracle (plain Python, 1 core):   {o_steps / odt / 1e6:8.4f} M steps/s  "
        f"{len(sample) / odt:9.2f} programs/s  {o_nodes / odt / 1e6:7.3f} M nodes/s"
    )
    ratio = one / (o_steps / odt)
    console.print(
        f"compiled 1 thread over oracle:   {ratio:8.0f} x   target >= {TARGET_ORACLE_RATIO}: "
        f"{mark(ratio >= TARGET_ORACLE_RATIO)}"
    )

    times = []
    with console.status("three generations of 1000 on the learning set..."):
        for _ in range(3):
            t0 = time.perf_counter()
            state, rep = engine.step(state)
            times.append(time.perf_counter() - t0)
    gen = float(np.median(times))
    console.print(
        f"one generation of 1000, 10 rooms: {gen:7.2f} s (median of 3; "
        f"{rep.evaluations} new programs evaluated)  target < {TARGET_GENERATION_S} s: "
        f"{mark(gen < TARGET_GENERATION_S)}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
