"""The compiled evaluator: run programs in rooms and score them.

Three layers, as in stumpy/pynndescent:
- `Evaluator` (plain Python) validates, packs rooms and programs into flat arrays, keeps
  the fitness cache, and unpacks results;
- `_evaluate_batch` (compiled, parallel) spreads (program, room) pairs over the cores;
- `_run_room` (compiled) is the kernel: one program in one room, exactly as the spec
  says, walking the tree with an explicit stack.

Speed without changing results: sensor readings are kept per absolute direction, so a
turn rotates them instead of re-casting rays; rays, wall memory marks and visits are
recomputed only when the position changes (re-marking or re-visiting from the same
position changes nothing). The plain-Python oracle in tests/ checks all of this.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np

from islandgp.common.geometry import DIRECTIONS, HEADINGS, point_wall_distance
from islandgp.common.jit import jit, parallel_jit, prange
from islandgp.common.program import (
    IFLTE,
    IMEM1,
    IMEM2,
    MB,
    MF,
    PROGN2,
    SS,
    TL,
    TR,
    check_program,
    subtree_ends,
    to_text,
)
from islandgp.common.program import key as program_key
from islandgp.common.room import RoomGrid
from islandgp.common.settings import WorldSettings

# One batch at a time per process: a batch already uses every core, and numba's
# workqueue threading layer (the fallback when no OpenMP or TBB is found) must not be
# entered from two threads at once.
_BATCH_LOCK = threading.Lock()

# Bits of the action memory, one per motor terminal.
_ACTION_BIT = np.zeros(32, dtype=np.uint8)
_ACTION_BIT[MF], _ACTION_BIT[MB], _ACTION_BIT[TL], _ACTION_BIT[TR] = 1, 2, 4, 8


class RoomArrays(NamedTuple):
    """One room as the kernel reads it (numba takes a NamedTuple as one argument)."""

    walls: np.ndarray  # (W, 4) float64
    dens: np.ndarray  # (W, 12) cross(d(h), e) per wall and direction, in the spec's order
    wbox: np.ndarray  # (W, 4) xmin, xmax, ymin, ymax of each wall
    targets: np.ndarray  # (cells,) bool
    xmin: float
    ymin: float
    ncols: int
    nrows: int
    sx: float  # start
    sy: float
    sh: int
    ntargets: int


class PackedRooms(NamedTuple):
    """Many rooms flattened: room q owns walls woff[q]:woff[q+1] and cells coff[q]:coff[q+1]."""

    walls: np.ndarray
    dens: np.ndarray
    wbox: np.ndarray
    woff: np.ndarray
    targets: np.ndarray
    coff: np.ndarray
    xmin: np.ndarray
    ymin: np.ndarray
    ncols: np.ndarray
    nrows: np.ndarray
    sx: np.ndarray
    sy: np.ndarray
    sh: np.ndarray
    ntargets: np.ndarray


class WorldConstants(NamedTuple):
    """The world settings as plain numbers, for the kernel."""

    r: float
    step: float
    g: float
    budget: int
    nohit: float
    near: float
    memoff: float


@jit
def _room(rooms, q):
    """Room q of a PackedRooms, as RoomArrays (views, no copies)."""
    w0 = rooms.woff[q]
    w1 = rooms.woff[q + 1]
    c0 = rooms.coff[q]
    c1 = rooms.coff[q + 1]
    return RoomArrays(
        rooms.walls[w0:w1],
        rooms.dens[w0:w1],
        rooms.wbox[w0:w1],
        rooms.targets[c0:c1],
        rooms.xmin[q],
        rooms.ymin[q],
        rooms.ncols[q],
        rooms.nrows[q],
        rooms.sx[q],
        rooms.sy[q],
        rooms.sh[q],
        rooms.ntargets[q],
    )


@jit
def _sense(x, y, walls, dens, dist, hit, mark, xmin, ymin, g, ncols, nrows, nohit, memoff):
    """Cast the 12 rays from (x, y): dist/hit per absolute direction, and IMEM1 cells."""
    for k in range(HEADINGS):
        dist[k] = nohit
        hit[k] = False
    for w in range(walls.shape[0]):
        ax = walls[w, 0]
        ay = walls[w, 1]
        ex = walls[w, 2] - ax
        ey = walls[w, 3] - ay
        apx = ax - x
        apy = ay - y
        tnum = apx * ey - apy * ex
        for k in range(HEADINGS):
            den = dens[w, k]
            if den == 0.0:
                continue
            t = tnum / den
            if t >= 0.0 and (not hit[k] or t < dist[k]):
                u = (apx * DIRECTIONS[k, 1] - apy * DIRECTIONS[k, 0]) / den
                if 0.0 <= u <= 1.0:
                    dist[k] = t
                    hit[k] = True
    for k in range(HEADINGS):
        mark[k] = -1
        if hit[k]:
            s = dist[k] - memoff
            px = x + s * DIRECTIONS[k, 0]
            py = y + s * DIRECTIONS[k, 1]
            i = math.floor((px - xmin) / g)
            j = math.floor((py - ymin) / g)
            if 0 <= i < ncols and 0 <= j < nrows:
                mark[k] = j * ncols + i


@jit
def _blocked(qx, qy, walls, wbox, r):
    """True when q is closer than r to some wall (bounding boxes skip far walls safely)."""
    reach = r + 1e-9
    for w in range(walls.shape[0]):
        if (
            qx < wbox[w, 0] - reach
            or qx > wbox[w, 1] + reach
            or qy < wbox[w, 2] - reach
            or qy > wbox[w, 3] + reach
        ):
            continue
        d = point_wall_distance(qx, qy, walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3])
        if d < r:
            return True
    return False


@jit
def _min3(a, b, c):
    m = a
    if b < m:
        m = b
    if c < m:
        m = c
    return m


@jit
def _run_room(code, ends, root, room, world, visit_out, record_visits, path, record_path):
    """One program in one room. Returns (targets visited, steps, node evaluations).

    `code`/`ends` may hold many programs; the tree starts at `root`, and `ends[i]` is the
    global index one past node i's subtree. `path` gets (x, y, h) after every action.
    """
    walls = room.walls
    dens = room.dens
    wbox = room.wbox
    targets = room.targets
    xmin = room.xmin
    ymin = room.ymin
    ncols = room.ncols
    nrows = room.nrows
    ntargets = room.ntargets
    r = world.r
    step = world.step
    g = world.g
    budget = world.budget
    nohit = world.nohit
    near = world.near
    memoff = world.memoff
    ncells = ncols * nrows
    visited = np.zeros(ncells, dtype=np.bool_)
    wallmem = np.zeros(ncells, dtype=np.bool_)
    actmem = np.zeros(ncells, dtype=np.uint8)
    dist = np.empty(HEADINGS)
    hit = np.zeros(HEADINGS, dtype=np.bool_)
    mark = np.empty(HEADINGS, dtype=np.int64)
    n = ends[root] - root
    st_node = np.empty(n + 1, dtype=np.int64)
    st_phase = np.empty(n + 1, dtype=np.int8)
    st_val = np.empty(n + 1)

    x = room.sx
    y = room.sy
    h = room.sh
    cell = math.floor((y - ymin) / g) * ncols + math.floor((x - xmin) / g)
    _sense(x, y, walls, dens, dist, hit, mark, xmin, ymin, g, ncols, nrows, nohit, memoff)
    nvisited = 0
    if targets[cell]:
        nvisited = 1
    visited[cell] = True
    if record_path:
        path[0, 0] = x
        path[0, 1] = y
        path[0, 2] = h
    steps = 0
    nodes = 0
    marked = False  # wall memory not yet updated (it never is at time 0)
    ended = nvisited == ntargets or budget <= 0

    while not ended:
        acted = False
        cur = root
        sp = 0
        while True:
            # descend to a terminal
            while True:
                nodes += 1
                op = code[cur]
                if op == PROGN2 or op == IFLTE:
                    st_node[sp] = cur
                    st_phase[sp] = 0
                    sp += 1
                    cur += 1
                elif op == IMEM1:
                    known = hit[h] and mark[h] >= 0 and wallmem[mark[h]]
                    cur = cur + 1 if known else ends[cur + 1]
                elif op == IMEM2:
                    a = cur + 2  # the motor argument is not entered
                    if actmem[cell] & _ACTION_BIT[code[cur + 1]]:
                        cur = a
                    else:
                        cur = ends[a]
                else:
                    break
            # evaluate the terminal
            if op < SS:
                val = dist[(h + op) % HEADINGS]
            elif op == SS:
                val = dist[0]
                for k in range(1, HEADINGS):
                    if dist[k] < val:
                        val = dist[k]
            else:
                if not ended:
                    acted = True
                    steps += 1
                    actmem[cell] |= _ACTION_BIT[op]
                    moved = False
                    if op == TL:
                        h = (h + 1) % HEADINGS
                    elif op == TR:
                        h = (h + HEADINGS - 1) % HEADINGS
                    else:
                        if op == MF:
                            qx = x + step * DIRECTIONS[h, 0]
                            qy = y + step * DIRECTIONS[h, 1]
                        else:
                            qx = x - step * DIRECTIONS[h, 0]
                            qy = y - step * DIRECTIONS[h, 1]
                        if not _blocked(qx, qy, walls, wbox, r):
                            x = qx
                            y = qy
                            moved = True
                    if moved:
                        _sense(
                            x,
                            y,
                            walls,
                            dens,
                            dist,
                            hit,
                            mark,
                            xmin,
                            ymin,
                            g,
                            ncols,
                            nrows,
                            nohit,
                            memoff,
                        )
                    if moved or not marked:
                        for k in range(HEADINGS):
                            if hit[k] and dist[k] <= near and mark[k] >= 0:
                                wallmem[mark[k]] = True
                        marked = True
                    if moved:
                        cell = math.floor((y - ymin) / g) * ncols + math.floor((x - xmin) / g)
                        if not visited[cell]:
                            visited[cell] = True
                            if targets[cell]:
                                nvisited += 1
                    if record_path:
                        path[steps, 0] = x
                        path[steps, 1] = y
                        path[steps, 2] = h
                    if nvisited == ntargets or steps >= budget:
                        ended = True
                val = _min3(dist[(h + 11) % HEADINGS], dist[h], dist[(h + 1) % HEADINGS])
            # return the value to the innermost pending function (each continues by a descent)
            if sp == 0:
                break
            top = sp - 1
            node = st_node[top]
            if code[node] == PROGN2:
                sp -= 1
                cur = ends[node + 1]
            elif st_phase[top] == 0:
                st_val[top] = val
                st_phase[top] = 1
                cur = ends[node + 1]
            else:
                sp -= 1
                c = ends[ends[node + 1]]
                cur = c if st_val[top] <= val else ends[c]
        if not acted:
            ended = True

    if record_visits:
        for c in range(ncells):
            visit_out[c] = visited[c] and targets[c]
    return nvisited, steps, nodes


@parallel_jit
def _evaluate_batch(code, ends, offs, rooms, world, record_visits, visits, vstride):
    nprog = offs.shape[0] - 1
    nroom = rooms.woff.shape[0] - 1
    out_visited = np.zeros((nprog, nroom), dtype=np.int64)
    out_steps = np.zeros((nprog, nroom), dtype=np.int64)
    out_nodes = np.zeros((nprog, nroom), dtype=np.int64)
    nopath = np.zeros((1, 3))
    for item in prange(nprog * nroom):
        p = item // nroom
        q = item % nroom
        c0 = rooms.coff[q]
        c1 = rooms.coff[q + 1]
        if record_visits:
            vout = visits[p * vstride + c0 : p * vstride + c1]
        else:
            vout = visits[0:0]
        v, s, nd = _run_room(
            code, ends, offs[p], _room(rooms, q), world, vout, record_visits, nopath, False
        )
        out_visited[p, q] = v
        out_steps[p, q] = s
        out_nodes[p, q] = nd
    return out_visited, out_steps, out_nodes


@dataclass
class BatchResult:
    """Figures for P programs over R rooms (score and steps summed over the rooms)."""

    score: np.ndarray  # (P,) 100 * sum(visited) / sum(targets)
    steps: np.ndarray  # (P,) summed steps
    visited: np.ndarray  # (P, R) targets visited
    room_steps: np.ndarray  # (P, R)
    nodes: np.ndarray  # (P, R) node evaluations
    targets: np.ndarray  # (R,)
    visit_masks: list[list[np.ndarray]] | None = None  # [p][r] bool over the room's cells


@dataclass
class Trace:
    """The path of one program in one room: (x, y, heading) at time 0 and after each step."""

    room: str
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    visited_mask: np.ndarray
    targets_mask: np.ndarray
    visited: int
    targets: int
    steps: int
    nodes: int


def pack_rooms(grids: list[RoomGrid], behaviour: str, world: WorldSettings) -> PackedRooms:
    """Rooms flattened into the arrays the kernels take."""
    if not grids:
        raise ValueError("at least one room is needed")
    for grid in grids:
        if grid.world != world:
            raise ValueError(f"room {grid.room.name} was gridded with other world settings")
    walls_each = [np.ascontiguousarray(gr.room.walls, dtype=np.float64) for gr in grids]
    walls = np.concatenate(walls_each)
    ex = walls[:, 2] - walls[:, 0]
    ey = walls[:, 3] - walls[:, 1]
    # den = cross(d, e) for every wall and direction, exactly as the spec orders it
    dens = DIRECTIONS[None, :, 0] * ey[:, None] - DIRECTIONS[None, :, 1] * ex[:, None]
    wbox = np.stack(
        [
            np.minimum(walls[:, 0], walls[:, 2]),
            np.maximum(walls[:, 0], walls[:, 2]),
            np.minimum(walls[:, 1], walls[:, 3]),
            np.maximum(walls[:, 1], walls[:, 3]),
        ],
        axis=1,
    )
    masks = [gr.targets(behaviour) for gr in grids]

    def offsets(sizes: list[int]) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)

    return PackedRooms(
        walls=walls,
        dens=np.ascontiguousarray(dens),
        wbox=np.ascontiguousarray(wbox),
        woff=offsets([w.shape[0] for w in walls_each]),
        targets=np.concatenate(masks).astype(np.bool_),
        coff=offsets([m.shape[0] for m in masks]),
        xmin=np.array([gr.xmin for gr in grids], dtype=np.float64),
        ymin=np.array([gr.ymin for gr in grids], dtype=np.float64),
        ncols=np.array([gr.ncols for gr in grids], dtype=np.int64),
        nrows=np.array([gr.nrows for gr in grids], dtype=np.int64),
        sx=np.array([gr.room.start_x for gr in grids], dtype=np.float64),
        sy=np.array([gr.room.start_y for gr in grids], dtype=np.float64),
        sh=np.array([gr.room.start_heading for gr in grids], dtype=np.int64),
        ntargets=np.array([int(m.sum()) for m in masks], dtype=np.int64),
    )


def world_constants(world: WorldSettings) -> WorldConstants:
    return WorldConstants(
        r=world.radius,
        step=world.step_length,
        g=world.cell_size,
        budget=world.budget,
        nohit=world.no_hit_reading,
        near=world.near_wall,
        memoff=world.memory_offset,
    )


def pack_programs(programs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Concatenate opcode arrays; ends hold global indexes (one past each subtree)."""
    sizes = np.fromiter((p.shape[0] for p in programs), dtype=np.int64, count=len(programs))
    offs = np.zeros(len(programs) + 1, dtype=np.int64)
    np.cumsum(sizes, out=offs[1:])
    code = np.concatenate(programs).astype(np.int8) if programs else np.zeros(0, np.int8)
    ends = np.empty(code.shape[0], dtype=np.int64)
    for k, prog in enumerate(programs):
        ends[offs[k] : offs[k + 1]] = subtree_ends(prog) + offs[k]
    return code, ends, offs


@dataclass(frozen=True)
class RoomResult:
    """One program in one room."""

    room: str
    score: float
    steps: int
    visited: int
    targets: int
    node_evaluations: int


@dataclass(frozen=True)
class ProgramResult:
    """One program over a set of rooms: the figures `islandgp eval --json` prints."""

    program: str
    score: float
    steps: int
    visited: int
    targets: int
    node_evaluations: int
    rooms: tuple[RoomResult, ...]

    def to_json(self) -> dict:
        doc = asdict(self)
        doc["rooms"] = [asdict(r) for r in self.rooms]
        return doc


class Evaluator:
    """Scores programs on a fixed set of rooms, with a cache keyed by program encoding."""

    def __init__(
        self,
        grids: list[RoomGrid],
        behaviour: str,
        world: WorldSettings | None = None,
        cache_size: int = 200_000,
    ):
        self.world = world or grids[0].world
        self.behaviour = behaviour
        self.grids = list(grids)
        self.rooms = pack_rooms(self.grids, behaviour, self.world)
        self.constants = world_constants(self.world)
        self.total_targets = int(self.rooms.ntargets.sum())
        self.cache: OrderedDict[bytes, tuple[float, int]] = OrderedDict()
        self.cache_size = cache_size

    def evaluate(
        self, programs: list[np.ndarray], record_visits: bool = False, validate: bool = True
    ) -> BatchResult:
        """Run every program in every room in one compiled, parallel batch."""
        if validate:
            programs = [check_program(p) for p in programs]
        code, ends, offs = pack_programs(programs)
        rm = self.rooms
        vstride = int(rm.coff[-1])
        visits = np.zeros(len(programs) * vstride if record_visits else 0, dtype=np.bool_)
        with _BATCH_LOCK:
            visited, steps, nodes = _evaluate_batch(
                code, ends, offs, rm, self.constants, record_visits, visits, vstride
            )
        score = 100.0 * visited.sum(axis=1) / self.total_targets
        masks = None
        if record_visits:
            per = visits.reshape(len(programs), vstride) if programs else visits.reshape(0, 0)
            masks = [
                [per[p, rm.coff[q] : rm.coff[q + 1]].copy() for q in range(len(self.grids))]
                for p in range(len(programs))
            ]
        return BatchResult(
            score=score,
            steps=steps.sum(axis=1),
            visited=visited,
            room_steps=steps,
            nodes=nodes,
            targets=rm.ntargets.copy(),
            visit_masks=masks,
        )

    def results(self, programs: list[np.ndarray]) -> list[ProgramResult]:
        """Score, steps and per-room figures of each program, in one compiled batch."""
        res = self.evaluate(programs)
        out = []
        for k, program in enumerate(programs):
            rooms = tuple(
                RoomResult(
                    room=grid.room.name,
                    score=100.0 * int(res.visited[k, q]) / int(res.targets[q]),
                    steps=int(res.room_steps[k, q]),
                    visited=int(res.visited[k, q]),
                    targets=int(res.targets[q]),
                    node_evaluations=int(res.nodes[k, q]),
                )
                for q, grid in enumerate(self.grids)
            )
            out.append(
                ProgramResult(
                    program=to_text(program),
                    score=float(res.score[k]),
                    steps=int(res.steps[k]),
                    visited=int(res.visited[k].sum()),
                    targets=int(res.targets.sum()),
                    node_evaluations=int(res.nodes[k].sum()),
                    rooms=rooms,
                )
            )
        return out

    def fitness(self, programs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, dict]:
        """(scores, steps, counts) for a population: each distinct program is run once,
        and programs seen before come from the cache. counts: distinct, evaluated, seconds."""
        t0 = time.perf_counter()
        keys = [program_key(p) for p in programs]
        todo: dict[bytes, np.ndarray] = {}
        for k, p in zip(keys, programs, strict=True):
            if k not in self.cache and k not in todo:
                todo[k] = p
        if todo:
            res = self.evaluate(list(todo.values()), validate=False)
            for k, s, st in zip(todo, res.score.tolist(), res.steps.tolist(), strict=True):
                self.cache[k] = (s, st)
        scores = np.empty(len(programs))
        steps = np.empty(len(programs), dtype=np.int64)
        for i, k in enumerate(keys):
            s, st = self.cache[k]
            self.cache.move_to_end(k)
            scores[i] = s
            steps[i] = st
        while len(self.cache) > self.cache_size:
            self.cache.popitem(last=False)
        counts = {
            "distinct": len(set(keys)),
            "evaluated": len(todo),
            "seconds": time.perf_counter() - t0,
        }
        return scores, steps, counts

    def trace(self, program: np.ndarray, room_index: int = 0) -> Trace:
        """Record the path of one program in one room (same kernel as the batch)."""
        program = check_program(program)
        code, ends, offs = pack_programs([program])
        grid = self.grids[room_index]
        path = np.zeros((self.world.budget + 1, 3))
        vout = np.zeros(grid.cells, dtype=np.bool_)
        v, s, nd = _run_room(
            code, ends, 0, _room(self.rooms, room_index), self.constants, vout, True, path, True
        )
        return Trace(
            room=grid.room.name,
            x=path[: s + 1, 0].copy(),
            y=path[: s + 1, 1].copy(),
            heading=path[: s + 1, 2].astype(np.int64),
            visited_mask=vout,
            targets_mask=grid.targets(self.behaviour).copy(),
            visited=int(v),
            targets=int(self.rooms.ntargets[room_index]),
            steps=int(s),
            nodes=int(nd),
        )
