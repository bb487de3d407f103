"""The compiled evaluator gives exactly the oracle's score, steps, visited set and node count.

The oracle (tests/support/oracle.py) is a plain-Python reading of the spec that shares no code
with common/. `make test` checks 200+ programs (all function sets, depths 2..6, and
evolved ones) on 4 varied rooms per behaviour, and programs of every function set on
rooms of several hundred walls (where the kernel reads through its wall index); `make
verify` checks 2,000 programs spread over every bundled room and more programs on large
rooms at the full budget. The `nojit` pass runs the kernel as plain Python.
"""

from __future__ import annotations

import json
import math
import os
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import numpy as np
import oracle
import pytest

from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.gp import operators
from islandgp.common.gp.evolution import Evolution
from islandgp.common.program import FUNCTION_SETS, parse, to_text
from islandgp.common.settings import GPSettings, RunSettings
from islandgp.common.world.room import Room, build_grid
from islandgp.common.world.world_settings import WorldSettings
from islandgp.rooms.catalog import room_names, rooms_dir

VARIED_ROOMS = ["rect-01", "doors-04", "free-walls-07", "pillars-05"]
NOJIT = os.environ.get("NUMBA_DISABLE_JIT") == "1"


def random_programs(count: int, seed: int) -> list[str]:
    """Programs over every function set, full and grow, depths 2..6."""
    rng = np.random.default_rng(seed)
    sets = sorted(FUNCTION_SETS)
    out = []
    for k in range(count):
        functions = sets[k % len(sets)]
        depth = 2 + (k // len(sets)) % 5
        make = operators.init_full if k % 2 else operators.init_grow
        out.append(to_text(make(rng, functions, depth)))
    return out


def evolved_programs(grids, behaviour: str, count: int) -> list[str]:
    """Programs from a short evolution: they move and use memory more than random ones."""
    settings = RunSettings(
        behaviour=behaviour,
        population=count,
        generations=3,
        seed=3,
        gp=GPSettings(init_depth=(3, 5)),
    )
    engine = Evolution(settings, grids)
    state, _ = engine.init()
    for _ in range(3):
        state, _ = engine.step(state)
    return [to_text(p) for p in state.population]


def load(name: str) -> dict:
    return json.loads((rooms_dir() / f"{name}.json").read_text())


def oracle_job(args):
    text, room_names_, behaviour = args
    return [oracle.run_room(text, load(n), behaviour) for n in room_names_]


def run_oracle(jobs):
    ctx = get_context("spawn")
    with ProcessPoolExecutor(max_workers=2, mp_context=ctx) as pool:
        return list(pool.map(oracle_job, jobs, chunksize=8))


def compare(texts: list[str], names_per_program: list[list[str]], behaviour: str):
    """Evaluate every program on its rooms both ways and report every mismatch."""
    by_rooms: dict[tuple[str, ...], list[int]] = {}
    for k, names in enumerate(names_per_program):
        by_rooms.setdefault(tuple(names), []).append(k)
    expected = run_oracle(
        [(t, n, behaviour) for t, n in zip(texts, names_per_program, strict=True)]
    )
    mismatches = []
    for names, idx in by_rooms.items():
        grids = [build_grid(oracle_room_to_engine(n)) for n in names]
        ev = Evaluator(grids, behaviour)
        res = ev.evaluate([parse(texts[k]) for k in idx], record_visits=True)
        for row, k in enumerate(idx):
            exp = expected[k]
            for q, grid in enumerate(grids):
                e = exp[q]
                got_cells = sorted(
                    [int(c % grid.ncols), int(c // grid.ncols)]
                    for c in np.flatnonzero(res.visit_masks[row][q])
                )
                got = (
                    int(res.visited[row, q]),
                    int(res.room_steps[row, q]),
                    int(res.nodes[row, q]),
                    int(res.targets[q]),
                    got_cells,
                )
                want = (
                    e["visited"],
                    e["steps"],
                    e["nodes"],
                    e["targets"],
                    sorted(list(c) for c in e["visited_cells"]),
                )
                if got != want:
                    mismatches.append((texts[k], names[q], got[:4], want[:4]))
            score = 100.0 * sum(e["visited"] for e in exp) / sum(e["targets"] for e in exp)
            if res.score[row] != score:
                mismatches.append((texts[k], "score", res.score[row], score))
    assert not mismatches, f"{len(mismatches)} mismatches, first: {mismatches[:3]}"
    return len(texts)


def oracle_room_to_engine(name):
    from islandgp.common.world.room import load_room

    return load_room(rooms_dir() / f"{name}.json")


@pytest.mark.parametrize("behaviour", ["wall", "coverage"])
def test_compiled_matches_oracle_on_varied_rooms(behaviour):
    """120 random programs (MEM0..MEM3, depths 2..6) plus 30 evolved ones agree with the oracle
    on 4 varied rooms: same visited targets, steps, node count, visited cells and score
    (`make verify` runs 2,000 over every bundled room)."""
    if NOJIT:
        pytest.skip("the full agreement check runs compiled; the nojit pass runs a subset")
    grids = [build_grid(oracle_room_to_engine(n)) for n in VARIED_ROOMS]
    texts = random_programs(120, seed=11 if behaviour == "wall" else 12)
    texts += evolved_programs(grids, behaviour, 30)
    assert compare(texts, [VARIED_ROOMS] * len(texts), behaviour) == 150


@pytest.mark.nojit
@pytest.mark.parametrize("behaviour", ["wall", "coverage"])
def test_kernel_logic_matches_oracle(behaviour):
    """The same check on fewer programs; under NUMBA_DISABLE_JIT=1 it runs the kernel's
    Python source, so coverage tools see every branch of it."""
    texts = random_programs(24, seed=21) + [
        "(IMEM1 (PROGN2 MF TL) (PROGN2 MB TR))",
        "(IMEM2 MF (PROGN2 TL MF) (PROGN2 MF MF))",
    ]
    compare(texts, [VARIED_ROOMS[:2]] * len(texts), behaviour)


@pytest.mark.slow
def test_compiled_matches_oracle_on_every_bundled_room():
    """2,000 programs, each on 4 rooms, cycling through every bundled room, both behaviours."""
    names = room_names()
    assert len(names) >= 60
    texts = random_programs(2000, seed=99)
    per = [[names[(4 * k + j) % len(names)] for j in range(4)] for k in range(len(texts))]
    half = len(texts) // 2
    assert compare(texts[:half], per[:half], "wall") == half
    assert compare(texts[half:], per[half:], "coverage") == len(texts) - half


# --- rooms of several hundred walls (the kernel reads them through its wall index) -----------


def large_rooms(full: bool = False) -> list[Room]:
    """A generated floor of 20-30 m and an occupancy map imported turned by 30 degrees (its
    walls are diagonal, nearly parallel to 4 sensor directions by rounding only); `full`
    adds a larger floor and the same map imported untouched."""
    from islandgp.rooms.indoor import indoor_plan, indoor_room
    from islandgp.rooms.occupancy import OccupancyMap, map_room

    def imported(seed, yaw):
        plan = indoor_plan(seed, size=(20, 30))
        free = OccupancyMap(plan.region.copy(), 0.05, (0.7, -1.9, yaw), f"<map {seed}>")
        return map_room(free, name=f"map-{seed[0]}-{seed[1]}-{yaw:.2f}")

    rooms = [indoor_room([23, 2], size=(20, 30)), imported([23, 3], math.pi / 6)]
    if full:
        rooms += [indoor_room([23, 0], size=(20, 30)), imported([23, 3], 0.0)]
    return rooms


class _KnownGrid(oracle.Grid):
    """An oracle Grid whose targets are given (so that the fast check spends its time on
    the runs; the slow check lets the oracle grid the rooms itself)."""

    known: dict = {}

    def __init__(self, room, behaviour, world):  # no call to super().__init__: no gridding
        self.room = room
        self.world = world
        self.xmin, self.ymin, self.ncols, self.nrows, targets = self.known[(room.name, behaviour)]
        self.targets = {tuple(c) for c in targets}
        self.reachable = set(self.targets)
        self.free = set(self.targets)
        self.start_cell = self.cell_of(room.start_x, room.start_y)


_ORACLE_GRID = oracle.Grid
_GRIDS: dict = {}


def _cached_grid(room, behaviour, world):
    key = (room.name, behaviour, repr(world))
    if key not in _GRIDS:
        _GRIDS[key] = _ORACLE_GRID(room, behaviour, world)
    return _GRIDS[key]


def large_room_job(args):
    """One program on the large rooms in the oracle, in a worker process."""
    text, rooms, behaviour, budget, known = args
    if known is None:
        oracle.Grid = _cached_grid  # each worker grids each room once
    else:
        _KnownGrid.known.update(known)
        oracle.Grid = _KnownGrid
    return [oracle.run_room(text, room, behaviour, budget=budget) for room in rooms]


def compare_large(texts: list[str], rooms: list[Room], behaviour: str, budget: int, fast: bool):
    """Every program on every room in the engine and the oracle: the same visited targets
    and cells, steps, node counts and score."""
    world = WorldSettings(budget=budget)
    grids = [build_grid(r, world) for r in rooms]
    ev = Evaluator(grids, behaviour, world)
    assert (ev.rooms.inx * ev.rooms.iny > 1).all()  # the wall index is in use
    assert min(len(r.walls) for r in rooms) > 250
    known = None
    if fast:
        known = {
            (g.room.name, behaviour): (
                g.xmin,
                g.ymin,
                g.ncols,
                g.nrows,
                [
                    (int(c % g.ncols), int(c // g.ncols))
                    for c in np.flatnonzero(g.targets(behaviour))
                ],
            )
            for g in grids
        }
    data = [r.to_json() for r in rooms]
    ctx = get_context("spawn")
    with ProcessPoolExecutor(max_workers=2, mp_context=ctx) as pool:
        expected = list(
            pool.map(large_room_job, [(t, data, behaviour, budget, known) for t in texts])
        )
    res = ev.evaluate([parse(t) for t in texts], record_visits=True)
    mismatches = []
    for k, text in enumerate(texts):
        for q, grid in enumerate(grids):
            e = expected[k][q]
            cells = sorted(
                [int(c % grid.ncols), int(c // grid.ncols)]
                for c in np.flatnonzero(res.visit_masks[k][q])
            )
            got = (int(res.visited[k, q]), int(res.room_steps[k, q]), int(res.nodes[k, q]))
            want = (e["visited"], e["steps"], e["nodes"])
            if got != want or int(res.targets[q]) != e["targets"] or cells != e["visited_cells"]:
                mismatches.append((text, rooms[q].name, got, want))
    assert not mismatches, f"{len(mismatches)} mismatches, first: {mismatches[:3]}"
    return res


LARGE_ROOM_MOVERS = [
    "(IFLTE S00 S09 (PROGN2 TL MF) (IFLTE S09 S08 (PROGN2 TR MF) MF))",
    "(IMEM1 (PROGN2 TL (IMEM2 MF TL MF)) (IFLTE S02 S10 (PROGN2 MF TR) (PROGN2 MF TL)))",
]


def test_compiled_matches_oracle_on_large_rooms():
    """Programs of every function set (two random ones each, and two that move far) on a
    floor of ~330 walls and a turned map of ~270 diagonal walls, at budget 150."""
    if NOJIT:
        pytest.skip("compiled only: the large rooms are too slow for the kernel as Python")
    texts = random_programs(8, seed=31) + LARGE_ROOM_MOVERS
    res = compare_large(texts, large_rooms(), "wall", 150, fast=True)
    assert res.room_steps.sum() > 1000 and res.visited.max() > 5


@pytest.mark.slow
@pytest.mark.parametrize("behaviour", ["wall", "coverage"])
def test_compiled_matches_oracle_on_large_rooms_full_budget(behaviour):
    """More programs (random ones of every function set, evolved ones) on four rooms of
    270-490 walls at the full budget, each room gridded by the oracle itself."""
    rooms = large_rooms(full=True)
    texts = random_programs(12, seed=32 if behaviour == "wall" else 33) + LARGE_ROOM_MOVERS
    texts += evolved_programs([build_grid(r) for r in rooms[:2]], behaviour, 6)[:4]
    compare_large(texts, rooms, behaviour, 600, fast=False)
