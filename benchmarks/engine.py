"""Engine benchmark: compiled evaluator against the plain-Python oracle, one generation,
and the cost of a step against the number of walls per room.

Prints, for the learning set at the default budget, measured in this one run:
simulated steps/s and evaluations/s with one and two threads, node evaluations/s, the
JIT compile time (fresh cache) and the warm start time (cached), the oracle's figures
and the ratio, and the wall time of one generation of 1000 programs.

Then the wall scaling table: steps/s with one thread on rooms of about 10, 50, 100, 200,
400 and 1000 walls (bundled rooms, generated indoor floors, and occupancy maps imported
from rasterised floors, one of them rotated so that its walls are diagonal), for
programs that move and sense on most steps (hand-written and random wall followers,
`MOVERS`) and for the best programs of the evolved population; each figure also as a
ratio to the ~10-wall figure of the same run, and the share of steps that moved (a move
makes the next reading cast rays again); then the movers on the ~10-wall rooms against the
oracle. `python -m benchmarks.engine --scaling` prints only this part.

Then the robot's costs, one thread, the same programs and rooms, measured in this run:
the noise-free speed of the spec's robot, the general kernel on the spec's robot, a robot
whose turns leave the 12-direction lattice (22.5-degree turns: every ray and move needs
the written-out sine and cosine and the plain loop over every wall), and K = 5 noisy
trials (sensor, turn and step noise of 5%, slips of 2%); each as steps/s and as the time
to score one program over the time without noise. `python -m benchmarks.engine --robot`
prints only this part.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "support"))

TARGET_STEPS_PER_CORE = 2_000_000
TARGET_ORACLE_RATIO = 300
TARGET_GENERATION_S = 3.0
TARGET_SCALING_400 = 0.5  # steps/s at ~400 walls over steps/s at ~10 walls
TARGET_MOVER_ORACLE_RATIO = 400  # movers, compiled 1 thread over the oracle

# Programs that move and sense (about half of all steps move): three hand-written wall
# followers (the first, the example, turns more than it moves in large rooms),
# then the programs of a random search over each function set (MEM0, MEM0, MEM1, MEM1,
# MEM2, MEM2, MEM3, MEM3) that moved on at least half their steps in every test room.
MOVERS = [
    "(IFLTE S09 S03 (IFLTE S00 S11 TL MF) (IFLTE S00 S01 TR MF))",
    "(PROGN2 MF (IFLTE S00 S03 TL (IFLTE S02 S10 MF TR)))",
    "(IFLTE S00 S09 (PROGN2 TL MF) (IFLTE S09 S08 (PROGN2 TR MF) MF))",
    "(PROGN2 (IFLTE (PROGN2 S05 S10) (IFLTE MF S00 S04 S10) (PROGN2 MB MB) (IFLTE TR MF TL MB))"
    " (IFLTE (PROGN2 S03 MB) (PROGN2 S11 S04) (IFLTE TR S07 S10 S09) (IFLTE MB TR S02 S06)))",
    "(PROGN2 (PROGN2 (IFLTE S11 TL MB SS) (IFLTE S09 S08 S05 TL)) (IFLTE (IFLTE MF MF S04 MF)"
    " (IFLTE S00 S04 S07 S03) (IFLTE S03 S05 S07 S05) (PROGN2 SS MB)))",
    "(PROGN2 (IFLTE (IFLTE TL S02 S09 S11) (IFLTE S01 S00 MF SS) (IFLTE S03 S10 S02 MF)"
    " (IFLTE S05 MF S01 MF)) (IMEM1 (IMEM1 MB S11) (PROGN2 S04 S04)))",
    "(IFLTE (IMEM1 (IFLTE S09 S03 S10 TR) (PROGN2 S00 MF)) (PROGN2 (PROGN2 MF S02) (IMEM1 TR S07))"
    " (PROGN2 (IMEM1 MF TR) (PROGN2 S00 MF)) (PROGN2 (PROGN2 S04 MF) (IFLTE S07 MB S05 S10)))",
    "(PROGN2 (IMEM2 MF (IMEM2 TR MF MF) (IFLTE S01 S10 MB S01)) (PROGN2 (IFLTE MF TR MB SS)"
    " (IFLTE S06 S00 MF S05)))",
    "(PROGN2 (PROGN2 (PROGN2 S09 S10) (IMEM2 MB TR S11)) (PROGN2 (IFLTE S09 MF S09 S05)"
    " (IFLTE MB S10 MB MB)))",
    "(IFLTE (PROGN2 (IFLTE S00 MB TR MF) (IMEM2 TL S05 MF)) (PROGN2 (IFLTE SS S01 S11 S00)"
    " (PROGN2 S04 S10)) (IMEM2 MF (IMEM1 SS S07) (IMEM2 MF S09 S01)) (IFLTE (IMEM2 MF MF S00)"
    " (PROGN2 MF TR) (IMEM1 S11 S04) (IMEM1 S05 S07)))",
    "(PROGN2 (IFLTE (IMEM1 S00 MF) (IMEM1 TR S06) (IMEM1 S09 TR) (IFLTE TR S02 S07 S06))"
    " (IMEM2 MF (PROGN2 MB MB) (PROGN2 S01 S04)))",
]

# (label, indoor floor size in metres or None for bundled rooms, walls wanted)
SCALING_TIERS = [
    ("bundled rooms", None, 10),
    ("indoor 5-9 m", (5, 9), 50),
    ("indoor 9-13 m", (9, 13), 100),
    ("indoor 14-20 m", (14, 20), 200),
    ("indoor 20-30 m", (20, 30), 400),
    ("indoor 35-50 m", (35, 50), 1000),
]
ROOMS_PER_TIER = 8

FIRST_CALL = """
import time; t0 = time.perf_counter()
from islandgp.common.world.room import build_grid
from islandgp.rooms.catalog import resolve_rooms
from islandgp.common.evaluate.evaluator import Evaluator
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
    from islandgp.common.gp.evolution import Evolution
    from islandgp.common.settings import RunSettings

    engine = Evolution(RunSettings(population=size, generations=generations, seed=1), grids)
    state, _ = engine.init()
    for _ in range(generations):
        state, _ = engine.step(state)
    return engine, state


def mark(ok: bool) -> str:
    return "meets target" if ok else "MISSES target"


def bundled_rooms_near(walls: int, count: int) -> list:
    """`count` bundled rooms with walls-2 .. walls+4 walls, spread over the name order."""
    from islandgp.rooms.catalog import resolve_rooms, room_names

    near = [r for r in resolve_rooms(room_names()) if walls - 2 <= len(r.walls) <= walls + 4]
    step = max(1, len(near) // count)
    return near[::step][:count]


def indoor_rooms_near(size: tuple[int, int], walls: int, count: int, seed: int = 14) -> list:
    """The first `count` indoor floors of stream (seed, k) within 25% of `walls` walls."""
    from islandgp.rooms.indoor import indoor_room

    rooms: list = []
    k = 0
    while len(rooms) < count and k < 40 * count:
        room = indoor_room([seed, k], size=size)
        if 0.75 * walls <= len(room.walls) <= 1.25 * walls:
            rooms.append(room)
        k += 1
    return rooms


def imported_maps(count: int, yaw: float, folder: Path) -> list:
    """Indoor floors of 20-30 m written as map_server maps (PGM + YAML) and imported again;
    a non-zero yaw turns the map so that its walls are no longer axis-aligned."""
    import yaml
    from PIL import Image

    from islandgp.rooms.indoor import indoor_plan
    from islandgp.rooms.occupancy import import_map

    rooms = []
    for k in range(count):
        plan = indoor_plan([15, k], size=(20, 30))
        pixels = np.where(plan.region[::-1], 254, 0).astype(np.uint8)
        Image.fromarray(pixels).save(folder / f"map-{k}.pgm")
        meta = {
            "image": f"map-{k}.pgm",
            "resolution": 0.05,
            "origin": [0.0, 0.0, yaw],
            "negate": 0,
            "occupied_thresh": 0.65,
            "free_thresh": 0.196,
        }
        path = folder / f"map-{k}-{yaw:.3f}.yaml"
        path.write_text(yaml.safe_dump(meta))
        rooms.append(import_map(path, name=f"map-{k}"))
    return rooms


def scaling_rooms(folder: Path) -> list[tuple[str, list]]:
    """(label, rooms) per tier, in the order of the table."""
    tiers = []
    for label, size, walls in SCALING_TIERS:
        if size is None:
            rooms = bundled_rooms_near(walls, ROOMS_PER_TIER)
        else:
            rooms = indoor_rooms_near(size, walls, ROOMS_PER_TIER)
        tiers.append((label, rooms))
    tiers.append(("imported maps", imported_maps(4, 0.0, folder)))
    tiers.append(("imported, turned 30 deg", imported_maps(4, math.pi / 6, folder)))
    return tiers


def steps_per_second(ev, programs, repeat: int = 3, min_s: float = 0.3) -> float:
    """Best steps/s over `repeat` timings, each of at least `min_s` seconds."""
    best = 0.0
    for _ in range(repeat):
        steps = 0
        t0 = time.perf_counter()
        while True:
            steps += int(ev.evaluate(programs, validate=False).steps.sum())
            dt = time.perf_counter() - t0
            if dt >= min_s:
                break
        best = max(best, steps / dt)
    return best


def moved_share(ev, programs) -> float:
    """The share of steps in which the robot changed place (and so re-read its sensors)."""
    moves = steps = 0
    for program in programs:
        for q in range(len(ev.grids)):
            tr = ev.trace(program, q)
            moves += int(np.count_nonzero((np.diff(tr.x) != 0) | (np.diff(tr.y) != 0)))
            steps += tr.steps
    return moves / max(steps, 1)


def wall_scaling(console, evolved: list) -> None:
    """Print steps/s (one thread) against walls per room, as ratios to the ~10-wall tier."""
    from islandgp.common.evaluate.evaluator import Evaluator
    from islandgp.common.jit import set_threads
    from islandgp.common.program import parse
    from islandgp.common.world.room import build_grid

    groups = [("movers", [parse(t) for t in MOVERS]), ("evolved", evolved)]
    with tempfile.TemporaryDirectory() as folder, console.status("generating rooms..."):
        tiers = scaling_rooms(Path(folder))
    console.print(
        f"wall scaling, 1 thread, budget 600, wall-following; {len(MOVERS)} movers and the "
        f"{len(evolved)} best evolved programs; x: over the first row; moved: share of steps "
        "that moved"
    )
    console.print(
        f"{'rooms':<26}{'walls':>7}{'build ms':>10}"
        + "".join(f"{g + ' M steps/s':>20}{'x':>7}{'moved':>7}" for g, _ in groups)
    )
    used = set_threads(1)
    base: dict[str, float] = {}
    near400: dict[str, list[tuple[str, float]]] = {g: [] for g, _ in groups}
    for label, rooms in tiers:
        grids = [build_grid(r) for r in rooms]
        t0 = time.perf_counter()
        ev = Evaluator(grids, "wall")
        build_ms = (time.perf_counter() - t0) * 1e3 / len(grids)
        walls = float(np.mean([len(r.walls) for r in rooms]))
        row = f"{label:<26}{walls:>7.0f}{build_ms:>10.1f}"
        for group, programs in groups:
            ev.evaluate(programs[:2], validate=False)
            rate = steps_per_second(ev, programs, repeat=5)
            base.setdefault(group, rate)
            if 300 <= walls <= 500:
                near400[group].append((label, rate / base[group]))
            row += f"{rate / 1e6:>20.2f}{rate / base[group]:>7.2f}{moved_share(ev, programs):>7.2f}"
        console.print(row)
    set_threads(None)
    for group, points in near400.items():
        worst = min(x for _, x in points)
        listed = ", ".join(f"{label} {x:.2f}" for label, x in points)
        console.print(
            f"{group}: steps/s at ~400 walls over ~10 walls: {listed}  "
            f"target >= {TARGET_SCALING_400}: {mark(worst >= TARGET_SCALING_400)} ({used} thread)"
        )
    movers_against_oracle(console, tiers[0][1], base["movers"])


def movers_against_oracle(console, rooms: list, compiled: float) -> None:
    """The movers on the ~10-wall rooms: compiled (1 thread) over the plain-Python oracle."""
    import oracle

    data = [r.to_json() for r in rooms]
    t0 = time.perf_counter()
    steps = 0
    with console.status(f"plain-Python oracle: {len(MOVERS)} movers x {len(rooms)} rooms..."):
        for text in MOVERS:
            steps += oracle.run_rooms(text, data, "wall")["steps"]
    rate = steps / (time.perf_counter() - t0)
    ratio = compiled / rate
    console.print(
        f"movers on the ~10-wall rooms: compiled {compiled / 1e6:.2f} M steps/s (1 thread), "
        f"oracle {rate / 1e3:.1f} k steps/s: {ratio:.0f} x  target >= {TARGET_MOVER_ORACLE_RATIO}:"
        f" {mark(ratio >= TARGET_MOVER_ORACLE_RATIO)}"
    )


ROBOT_NOISE = {"sensor_relative": 0.05, "turn": 0.05, "step": 0.05, "slip": 0.02}
ROBOT_CASES = [
    # (label, world settings, general kernel on the spec's robot)
    ("spec robot, noise-free", {}, False),
    ("spec robot, general kernel", {}, True),
    ("22.5-degree turns (off-lattice)", {"robot": {"turn": 22.5}}, False),
    ("K = 5 noisy trials", {"robot": {"noise": ROBOT_NOISE}, "trials": 5}, False),
]


def robot_costs(console, grids, programs) -> None:
    """Steps/s and the time to score a program, per robot, over the noise-free figure."""
    from islandgp.common.evaluate.evaluator import Evaluator
    from islandgp.common.jit import set_threads
    from islandgp.common.world.room import build_grid
    from islandgp.common.world.world_settings import WorldSettings

    console.print(
        f"robot costs, 1 thread, {len(programs)} programs x {len(grids)} rooms "
        "(x: time to score a program over the first row)"
    )
    used = set_threads(1)
    base = None
    for label, doc, general in ROBOT_CASES:
        world = WorldSettings.model_validate(doc)
        ev = Evaluator([build_grid(g.room, world) for g in grids], "wall", world, seed=1)
        ev.general = ev.general or general
        ev.evaluate(programs[:2], validate=False)  # compile outside the timing
        best = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            res = ev.evaluate(programs, validate=False)
            best = min(best, time.perf_counter() - t0)
        steps = int(res.steps.sum())
        base = best if base is None else base
        console.print(
            f"  {label:<34}{steps / best / 1e6:8.2f} M steps/s  "
            f"{len(programs) / best:8.0f} programs/s  {best / base:6.2f} x"
        )
    set_threads(None)
    console.print(f"  ({used} thread; the noisy figure counts every trial's steps)")


def best_distinct(engine, state, count: int) -> list:
    """The `count` best distinct programs of an evolved population (score, then steps)."""
    scores, steps, _ = engine.evaluator.fitness(state.population)
    order = np.lexsort((steps, -scores))
    seen: set[bytes] = set()
    out = []
    for k in order:
        blob = state.population[k].tobytes()
        if blob not in seen:
            seen.add(blob)
            out.append(state.population[k])
        if len(out) == count:
            break
    return out


def main(argv: list[str] | None = None) -> int:
    from rich.console import Console

    args = sys.argv[1:] if argv is None else argv
    if "--scaling" in args:
        from islandgp.common.world.room import build_grid
        from islandgp.rooms.catalog import resolve_rooms

        console = Console(width=160)
        grids = [build_grid(r) for r in resolve_rooms("learning")]
        with console.status("evolving a realistic population of 1000 (5 generations)..."):
            engine, state = evolved_population(grids, 1000, 5)
        wall_scaling(console, best_distinct(engine, state, 12))
        return 0
    if "--robot" in args:
        from islandgp.common.world.room import build_grid
        from islandgp.rooms.catalog import resolve_rooms

        console = Console(width=160)
        grids = [build_grid(r) for r in resolve_rooms("learning")]
        with console.status("evolving a realistic population of 200 (5 generations)..."):
            engine, state = evolved_population(grids, 200, 5)
        robot_costs(console, grids, state.population)
        return 0

    from islandgp.common.evaluate.evaluator import Evaluator
    from islandgp.common.jit import set_threads
    from islandgp.common.program import to_text
    from islandgp.common.world.room import build_grid
    from islandgp.rooms.catalog import resolve_rooms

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
    robot_costs(console, grids, state.population[:200])
    wall_scaling(console, best_distinct(engine, state, 12))
    return 0


if __name__ == "__main__":
    sys.exit(main())
