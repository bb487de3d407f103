"""The cost of the learning protocol: one generation under the default protocol (fresh
indoor floors every generation, a validation hall of fame) against the study's fixed
rooms, on the same population, measured in one run.

    python -m benchmarks.protocol

Two populations: the first generations of a run (random programs, most of which stop or
stall early, so the fresh floors' drawing dominates), and a late one
(`late-population.txt`: an island's 200 programs after 60 generations of the criterion
run, which use their 600 steps in nearly every floor), where evaluation does.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.gp.evolution import Evolution
from islandgp.common.jit import set_threads
from islandgp.common.program import parse
from islandgp.common.settings import RunSettings
from islandgp.common.world.room import build_grid
from islandgp.rooms.catalog import resolve_rooms
from islandgp.rooms.learning import LearningRooms

POPULATION = 200  # one island of the 5 x 200
GENERATIONS = 6
LATE = Path(__file__).with_name("late-population.txt")


def seconds_per_generation(settings: RunSettings) -> tuple[float, float]:
    """(seconds per bred generation, seconds of it spent drawing rooms)."""
    engine = Evolution(settings, learning=LearningRooms(settings))
    state, _ = engine.init()
    drawing = 0.0
    t0 = time.perf_counter()
    for g in range(1, GENERATIONS + 1):
        d0 = time.perf_counter()
        engine.evaluator_at(g)  # the draw (generate, grid, pack) happens here
        drawing += time.perf_counter() - d0
        state, _ = engine.step(state)
    return (time.perf_counter() - t0) / GENERATIONS, drawing / GENERATIONS


def late_generation(programs: list) -> tuple[float, float, float]:
    """(seconds to draw 8 fresh default floors and build their evaluator, seconds to score
    `programs` on them, seconds to score them on the fixed learning set), each the mean
    over GENERATIONS draws."""
    settings = RunSettings(population=len(programs), generations=60, seed=1)
    engine = Evolution(settings, learning=LearningRooms(settings))
    fixed = [build_grid(r) for r in resolve_rooms("learning")]
    draw = score = score_fixed = 0.0
    for g in range(1, GENERATIONS + 1):
        t0 = time.perf_counter()
        evaluator = engine.evaluator_at(g)
        t1 = time.perf_counter()
        evaluator.fitness(programs, generation=g)
        t2 = time.perf_counter()
        Evaluator(fixed, "wall").fitness(programs)  # a fresh cache, as for new offspring
        t3 = time.perf_counter()
        draw, score, score_fixed = draw + t1 - t0, score + t2 - t1, score_fixed + t3 - t2
    return draw / GENERATIONS, score / GENERATIONS, score_fixed / GENERATIONS


def main() -> int:
    from rich.console import Console

    console = Console(width=140)
    set_threads(2)
    fixed = RunSettings(rooms="learning", population=POPULATION, generations=GENERATIONS, seed=1)
    default = RunSettings(population=POPULATION, generations=GENERATIONS, seed=1)
    Evolution(fixed, learning=LearningRooms(fixed)).init()  # compile
    t_fixed, _ = seconds_per_generation(fixed)
    t_default, t_draw = seconds_per_generation(default)
    console.print(
        f"[bold]learning protocol[/bold] (population {POPULATION}, 2 threads, one run)\n"
        f"one generation, fixed rooms (the study's learning set):      {t_fixed:6.2f} s\n"
        f"one generation, default protocol ({default.learning.draw} fresh indoor floors, "
        f"validation): {t_default:6.2f} s  ({t_default / t_fixed:.1f} x; drawing rooms "
        f"{t_draw:.2f} s of it)"
    )
    late = [parse(line) for line in LATE.read_text().splitlines() if line.strip()]
    draw, score, score_fixed = late_generation(late)
    console.print(
        f"a late population ({len(late)} programs after 60 generations): scored on the fixed "
        f"learning set {score_fixed:6.2f} s; under the default protocol {draw + score:6.2f} s "
        f"a generation, of which drawing {draw:.2f} s ({100 * draw / (draw + score):.0f}%) "
        f"and scoring {score:.2f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
