"""The cost of the learning protocol: one generation under the default protocol (fresh
indoor floors every generation, a validation hall of fame) against the study's fixed
rooms, on the same population, measured in one run.

    python -m benchmarks.protocol
"""

from __future__ import annotations

import sys
import time

from islandgp.common.evolution import Evolution
from islandgp.common.jit import set_threads
from islandgp.common.settings import RunSettings

POPULATION = 200  # one island of the 5 x 200
GENERATIONS = 6


def seconds_per_generation(settings: RunSettings) -> tuple[float, float]:
    """(seconds per bred generation, seconds of it spent drawing rooms)."""
    engine = Evolution(settings)
    state, _ = engine.init()
    drawing = 0.0
    t0 = time.perf_counter()
    for g in range(1, GENERATIONS + 1):
        d0 = time.perf_counter()
        engine.evaluator_at(g)  # the draw (generate, grid, pack) happens here
        drawing += time.perf_counter() - d0
        state, _ = engine.step(state)
    return (time.perf_counter() - t0) / GENERATIONS, drawing / GENERATIONS


def main() -> int:
    from rich.console import Console

    console = Console(width=140)
    set_threads(2)
    fixed = RunSettings(rooms="learning", population=POPULATION, generations=GENERATIONS, seed=1)
    default = RunSettings(population=POPULATION, generations=GENERATIONS, seed=1)
    Evolution(fixed).init()  # compile
    t_fixed, _ = seconds_per_generation(fixed)
    t_default, t_draw = seconds_per_generation(default)
    console.print(
        f"[bold]learning protocol[/bold] (population {POPULATION}, 2 threads, one run)\n"
        f"one generation, fixed rooms (the study's learning set):      {t_fixed:6.2f} s\n"
        f"one generation, default protocol ({default.learning.draw} fresh indoor floors, "
        f"validation): {t_default:6.2f} s  ({t_default / t_fixed:.1f} x; drawing rooms "
        f"{t_draw:.2f} s of it)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
