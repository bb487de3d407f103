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
position changes nothing). Rays are cast only when a node needs a reading (sensors, SS,
IMEM1, the wall memory, a motor whose value is used), and then every direction that the
program can read; the wall memory is kept only by programs that have IMEM1. Rooms with
more than a few walls carry a wall index (common/world/spatial.py) built by `pack_rooms`: a
ray tests only a short list of candidate walls and a blocked-move test only the walls of
nearby cells, with the same per-wall formulas, so a step costs nearly the same with 10
walls or 1000. The plain-Python oracle in tests/ checks all of this.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np

from islandgp.common.jit import jit, parallel_jit, prange
from islandgp.common.program import (
    IFLTE,
    IMEM1,
    IMEM2,
    MB,
    MF,
    NAMES,
    PROGN2,
    S12,
    SS,
    TL,
    TR,
    check_program,
    subtree_ends,
    to_text,
)
from islandgp.common.program import key as program_key
from islandgp.common.world.geometry import DIRECTIONS, HEADINGS, point_wall_distance
from islandgp.common.world.robot import (
    CH_SLIP,
    CH_STEP,
    CH_TURN,
    direction,
    draw,
    noise_key,
    norm_angle,
    normal,
)
from islandgp.common.world.room import RoomGrid
from islandgp.common.world.spatial import build_index, cell_range, segments, sense
from islandgp.common.world.world_settings import WorldSettings

# One batch at a time per process: a batch already uses every core, and numba's
# workqueue threading layer (the fallback when no OpenMP or TBB is found) must not be
# entered from two threads at once.
_BATCH_LOCK = threading.Lock()

# Bits of the action memory, one per motor terminal.
_ACTION_BIT = np.zeros(32, dtype=np.uint8)
_ACTION_BIT[MF], _ACTION_BIT[MB], _ACTION_BIT[TL], _ACTION_BIT[TR] = 1, 2, 4, 8
ALL_DIRECTIONS = (1 << HEADINGS) - 1  # a bit mask of directions
FRONT = (1 << 11) | 1 | 2  # S11, S00, S01: what a motor returns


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
    seg: np.ndarray  # (W, 4) ax, ay, ex, ey with e = b - a, as the spec computes it
    # the wall index (common/world/spatial.py, WallIndex): grid corner, cell side, cells and
    # margin; per-cell walls (blocked tests), per direction and cell the ray candidates
    # (lstart/lwall/llo) and nearly parallel walls (hstart/hwall). One cell: no index.
    ix0: float
    iy0: float
    icell: float
    inx: int
    iny: int
    itol: float
    cstart: np.ndarray
    cwall: np.ndarray
    lstart: np.ndarray
    lwall: np.ndarray
    llo: np.ndarray
    hstart: np.ndarray
    hwall: np.ndarray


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
    seg: np.ndarray
    ix0: np.ndarray  # (R,) the wall index of each room
    iy0: np.ndarray
    icell: np.ndarray
    inx: np.ndarray
    iny: np.ndarray
    itol: np.ndarray
    cstart: np.ndarray  # room q: cstart[soff[q]:soff[q + 1]], into its cwall slice
    soff: np.ndarray
    cwall: np.ndarray  # room q: cwall[loff[q]:loff[q + 1]]
    loff: np.ndarray
    lstart: np.ndarray  # room q: lstart[roff[q]:roff[q + 1]], into its lwall/llo slice
    roff: np.ndarray
    lwall: np.ndarray  # room q: lwall[eoff[q]:eoff[q + 1]], and llo the same
    llo: np.ndarray
    eoff: np.ndarray
    hstart: np.ndarray  # room q: hstart[roff[q]:roff[q + 1]], into its hwall slice
    hwall: np.ndarray  # room q: hwall[hoff[q]:hoff[q + 1]]
    hoff: np.ndarray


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
        rooms.seg[w0:w1],
        rooms.ix0[q],
        rooms.iy0[q],
        rooms.icell[q],
        rooms.inx[q],
        rooms.iny[q],
        rooms.itol[q],
        rooms.cstart[rooms.soff[q] : rooms.soff[q + 1]],
        rooms.cwall[rooms.loff[q] : rooms.loff[q + 1]],
        rooms.lstart[rooms.roff[q] : rooms.roff[q + 1]],
        rooms.lwall[rooms.eoff[q] : rooms.eoff[q + 1]],
        rooms.llo[rooms.eoff[q] : rooms.eoff[q + 1]],
        rooms.hstart[rooms.roff[q] : rooms.roff[q + 1]],
        rooms.hwall[rooms.hoff[q] : rooms.hoff[q + 1]],
    )


@jit
def _readings_plain(x, y, walls, dens, dist, hit, nohit):
    """The 12 readings from (x, y) by the plain loop over every wall (per direction)."""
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


@jit
def _mark_cell(x, y, k, t, xmin, ymin, g, ncols, nrows, memoff):
    """The IMEM1 cell of a ray of direction k that hit at t: the grid cell of the point
    just short of the hit, or -1 outside the grid."""
    s = t - memoff
    px = x + s * DIRECTIONS[k, 0]
    py = y + s * DIRECTIONS[k, 1]
    i = math.floor((px - xmin) / g)
    j = math.floor((py - ymin) / g)
    if 0 <= i < ncols and 0 <= j < nrows:
        return j * ncols + i
    return -1


@jit
def _sense(x, y, walls, dens, dist, hit, mark, xmin, ymin, g, ncols, nrows, nohit, memoff):
    """Cast the 12 rays from (x, y): dist/hit per absolute direction, and IMEM1 cells."""
    _readings_plain(x, y, walls, dens, dist, hit, nohit)
    for k in range(HEADINGS):
        mark[k] = -1
        if hit[k]:
            mark[k] = _mark_cell(x, y, k, dist[k], xmin, ymin, g, ncols, nrows, memoff)


@jit
def _read(x, y, mask, room_io, out, how):
    """The readings from (x, y) of the directions in `mask` through the room's wall index
    and, for a program with IMEM1, their IMEM1 cells. Returns `mask`.

    room_io: (seg, dens, grid, lists) of the room; out: (dist, hit, mark);
    how: (memory, (xmin, ymin, g, ncols, nrows), nohit, memoff)."""
    seg, dens, grid, lists = room_io
    dist, hit, mark = out
    memory, cells, nohit, memoff = how
    sense(x, y, mask, seg, dens, grid, lists, dist, hit, nohit)
    if memory:
        xmin, ymin, g, ncols, nrows = cells
        for k in range(HEADINGS):
            if (mask >> k) & 1:
                mark[k] = -1
                if hit[k]:
                    mark[k] = _mark_cell(x, y, k, dist[k], xmin, ymin, g, ncols, nrows, memoff)
    return mask


@jit
def _rotated(rel, h):
    """The relative-direction mask `rel` turned to heading h (absolute directions)."""
    return ((rel << h) | (rel >> (HEADINGS - h))) & ALL_DIRECTIONS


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
def _blocked_indexed(qx, qy, walls, wbox, grid, cstart, cwall, r):
    """`_blocked` over the walls of the index cells that the reach square meets."""
    x0, y0, side, nx, ny, _ = grid
    reach = r + 1e-9
    i0, i1 = cell_range(qx, reach, x0, side, nx)
    j0, j1 = cell_range(qy, reach, y0, side, ny)
    for j in range(j0, j1 + 1):
        for i in range(i0, i1 + 1):
            c = j * nx + i
            for h in range(cstart[c], cstart[c + 1]):
                w = cwall[h]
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
def _needed(code, ends, root):
    """Per node of the tree at `root` (0-based from root), whether its value is used: by
    IFLTE's comparison, or passed up to such a use (a sensor or motor whose value is not
    used needs no reading); and the mask of sensors relative to the heading that the
    program may read (all of them with SS or IMEM1)."""
    n = ends[root] - root
    need = np.zeros(n, dtype=np.bool_)
    rel = 0
    for i in range(root, root + n):
        op = code[i]
        if op < SS and need[i - root]:
            rel |= 1 << int(op)
        elif op == SS and need[i - root]:
            rel = ALL_DIRECTIONS
        elif op in (MF, MB, TL, TR) and need[i - root]:
            rel |= FRONT
        elif op == IMEM1:
            rel = ALL_DIRECTIONS  # the wall memory's marks need every direction
        if op == PROGN2:
            need[ends[i + 1] - root] = need[i - root]
        elif op == IFLTE:
            b = ends[i + 1]
            c = ends[b]
            need[i + 1 - root] = True
            need[b - root] = True
            need[c - root] = need[i - root]
            need[ends[c] - root] = need[i - root]
        elif op == IMEM1:
            need[i + 1 - root] = need[i - root]
            need[ends[i + 1] - root] = need[i - root]
        elif op == IMEM2:
            need[i + 2 - root] = need[i - root]
            need[ends[i + 2] - root] = need[i - root]
    return need, rel


@jit
def _cell(x, y, xmin, ymin, g, ncols):
    """The flat index of the grid cell that holds (x, y)."""
    return math.floor((y - ymin) / g) * ncols + math.floor((x - xmin) / g)


@jit
def _visit(cell, visited, targets):
    """Visit a cell; 1 when it is a target visited for the first time, else 0."""
    if visited[cell]:
        return 0
    visited[cell] = True
    return 1 if targets[cell] else 0


@jit
def _action_memory(code, ends, cur, recorded):
    """IMEM2 at node `cur`, with `recorded` the action bits of the current cell: the
    node to descend next (a when its motor is recorded, else b; the motor argument is
    not entered)."""
    a = cur + 2
    if recorded & _ACTION_BIT[code[cur + 1]]:
        return a
    return ends[a]


@jit
def _run_room(code, ends, root, room, world, visit_out, record_visits, path, record_path):
    """One program in one room. Returns (targets visited, steps, node evaluations).

    `code`/`ends` may hold many programs; the tree starts at `root`, and `ends[i]` is the
    global index one past node i's subtree. `path` gets (x, y, h) after every action.

    Readings are kept per absolute direction. A room with a wall index reads them on
    demand (`known`: the directions read at the current position; a move clears it, a
    turn keeps it): when a sensor, SS, IMEM1, the wall memory or a motor whose value is
    used needs a direction not yet read, every direction the program may read at this
    heading is read at once (`rel`). A room without one reads all 12 after every move, as
    its plain loop over a few walls costs about as much (and measures faster so). Only a
    program with IMEM1 keeps the wall memory (no other node reads it).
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
    need, rel = _needed(code, ends, root)
    memory = False  # whether the program has IMEM1 (else the wall memory is never read)
    for i in range(root, root + n):
        memory = memory or code[i] == IMEM1

    # the wall index (common/world/spatial.py); a one-cell grid means the plain loops
    indexed = room.inx * room.iny > 1
    seg = room.seg
    grid = (room.ix0, room.iy0, room.icell, room.inx, room.iny, room.itol)
    lists = (room.lstart, room.lwall, room.llo, room.hstart, room.hwall)
    cstart = room.cstart
    cwall = room.cwall
    room_io = (seg, dens, grid, lists)
    out = (dist, hit, mark)
    how = (memory, (xmin, ymin, g, ncols, nrows), nohit, memoff)

    x = room.sx
    y = room.sy
    h = room.sh
    cell = _cell(x, y, xmin, ymin, g, ncols)
    # the directions whose dist/hit (and mark) hold the readings at (x, y); a room without
    # an index reads all 12 at once after every move (its plain loop is cheap)
    known = 0
    if not indexed:
        _sense(x, y, walls, dens, dist, hit, mark, xmin, ymin, g, ncols, nrows, nohit, memoff)
        known = ALL_DIRECTIONS
    nvisited = _visit(cell, visited, targets)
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
                    if (1 << h) & ~known:
                        mask = (_rotated(rel, h) | (1 << h)) & ~known
                        known |= _read(x, y, mask, room_io, out, how)
                    wall = hit[h] and mark[h] >= 0 and wallmem[mark[h]]
                    cur = cur + 1 if wall else ends[cur + 1]
                elif op == IMEM2:
                    cur = _action_memory(code, ends, cur, actmem[cell])
                else:
                    break
            # evaluate the terminal
            val = 0.0
            if op < SS:
                if need[cur - root]:
                    k = int((h + op) % HEADINGS)
                    if (1 << k) & ~known:
                        mask = (_rotated(rel, h) | (1 << k)) & ~known
                        known |= _read(x, y, mask, room_io, out, how)
                    val = dist[k]
            elif op == SS:
                if need[cur - root]:
                    if ALL_DIRECTIONS & ~known:
                        known |= _read(x, y, ALL_DIRECTIONS & ~known, room_io, out, how)
                    val = dist[0]
                    for j in range(1, HEADINGS):
                        if dist[j] < val:
                            val = dist[j]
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
                        if indexed:
                            blocked = _blocked_indexed(qx, qy, walls, wbox, grid, cstart, cwall, r)
                        else:
                            blocked = _blocked(qx, qy, walls, wbox, r)
                        if not blocked:
                            x = qx
                            y = qy
                            moved = True
                            known = 0
                            if not indexed:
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
                                known = ALL_DIRECTIONS
                    if memory and (moved or not marked):
                        if ALL_DIRECTIONS & ~known:
                            known |= _read(x, y, ALL_DIRECTIONS & ~known, room_io, out, how)
                        for j in range(HEADINGS):
                            if hit[j] and dist[j] <= near and mark[j] >= 0:
                                wallmem[mark[j]] = True
                        marked = True
                    if moved:
                        cell = _cell(x, y, xmin, ymin, g, ncols)
                        nvisited += _visit(cell, visited, targets)
                    if record_path:
                        path[steps, 0] = x
                        path[steps, 1] = y
                        path[steps, 2] = h
                    if nvisited == ntargets or steps >= budget:
                        ended = True
                if need[cur - root]:
                    front = _rotated(FRONT, h)
                    if front & ~known:
                        mask = (_rotated(rel, h) | front) & ~known
                        known |= _read(x, y, mask, room_io, out, how)
                    val = _min3(dist[(h + 11) % HEADINGS], dist[h], dist[(h + 1) % HEADINGS])
            # return the value to the innermost pending function (each continues by a descent)
            if sp == 0:
                break
            # (written out here and in _run_robot: as a function, even inlined, it measured
            # 23-40% slower on evolved programs)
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


# --- any robot: sensors at any angles, any turn, a range, noise (docs/robot-world.md) -------


class RobotArrays(NamedTuple):
    """The robot settings as the general kernel reads them."""

    angles: np.ndarray  # (n,) sensor directions, degrees from the heading
    n: int
    turn: float  # degrees
    maxread: float  # M: the range, or the no-hit reading without one
    ranged: bool
    sensor_noise: bool  # any sensor noise (then readings of M or more saturate)
    sr: float  # sensor noise, relative
    sa: float  # sensor noise, absolute (m)
    st: float  # turn noise, relative
    sl: float  # step noise, relative
    slip: float  # probability
    lcap: float  # the longest noisy step: max(L, 0.9999 * (2 r))


def robot_arrays(world: WorldSettings) -> RobotArrays:
    robot = world.robot
    noise = robot.noise
    return RobotArrays(
        angles=np.array(robot.sensors, dtype=np.float64),
        n=len(robot.sensors),
        turn=float(robot.turn),
        maxread=float(robot.range if robot.range is not None else world.no_hit_reading),
        ranged=robot.range is not None,
        sensor_noise=noise.sensors,
        sr=float(noise.sensor_relative),
        sa=float(noise.sensor_absolute),
        st=float(noise.turn),
        sl=float(noise.step),
        slip=float(noise.slip),
        lcap=max(world.step_length, 0.9999 * (2.0 * world.radius)),
    )


@jit
def _robot_read(x, y, theta, step, rio, robot, key, out, cells):
    """Every sensor's reading at (x, y), heading theta, time `step`, as the program sees
    it (`val`, noise included), whether it sees a wall (`seen`) and its IMEM1 cell
    (`mark`). Lattice directions read through the wall index when the room has one; the
    others (and every ray of a room without one) by the plain loop over every wall."""
    seg, dens, grid, lists, indexed, nohit = rio
    val, seen, mark, dxs, dys, lat, dist12, hit12 = out
    xmin, ymin, g, ncols, nrows, memoff = cells
    n = robot.n
    mask = 0
    plain = False
    for k in range(n):
        dx, dy, lk = direction(norm_angle(theta + robot.angles[k]))
        dxs[k] = dx
        dys[k] = dy
        lat[k] = lk if indexed else -1
        if lat[k] >= 0:
            mask |= 1 << lk
        else:
            plain = True
            val[k] = nohit
            seen[k] = False
    if mask:
        sense(x, y, mask, seg, dens, grid, lists, dist12, hit12, nohit)
        for k in range(n):
            if lat[k] >= 0:
                val[k] = dist12[lat[k]]
                seen[k] = hit12[lat[k]]
    if plain:
        for w in range(seg.shape[0]):
            ex = seg[w, 2]
            ey = seg[w, 3]
            apx = seg[w, 0] - x
            apy = seg[w, 1] - y
            tnum = apx * ey - apy * ex
            for k in range(n):
                if lat[k] >= 0:
                    continue
                den = dxs[k] * ey - dys[k] * ex
                if den == 0.0:
                    continue
                t = tnum / den
                if t >= 0.0 and (not seen[k] or t < val[k]):
                    u = (apx * dys[k] - apy * dxs[k]) / den
                    if 0.0 <= u <= 1.0:
                        val[k] = t
                        seen[k] = True
    big = robot.maxread
    saturate = robot.ranged or robot.sensor_noise
    for k in range(n):
        mark[k] = -1
        if not seen[k]:
            val[k] = big
            continue
        t = val[k]
        if robot.sensor_noise:
            sd = math.sqrt((robot.sr * t) * (robot.sr * t) + robot.sa * robot.sa)
            t = t + sd * normal(key, step, 2 * k)
            if t < 0.0:
                t = 0.0
        if saturate and t >= big:
            seen[k] = False
            val[k] = big
            continue
        val[k] = t
        s = t - memoff
        i = math.floor((x + s * dxs[k] - xmin) / g)
        j = math.floor((y + s * dys[k] - ymin) / g)
        if 0 <= i < ncols and 0 <= j < nrows:
            mark[k] = j * ncols + i


@jit
def _run_robot(code, ends, root, room, world, robot, key, vis, path, trace):
    """One program in one room with any robot (`RobotArrays`) and the noise of `key`
    (the run's `noise_key`). Returns (targets visited, steps, node evaluations).

    The same walk of the tree as `_run_room`, with a heading in degrees; all readings
    are taken at once, when a node first needs them after an action (noisy readings
    depend on the step, so nothing is kept across actions). vis: (visit_out,
    record_visits); path: (path, record_path) with (x, y, heading) after every action;
    trace: (readings, actions, record_trace), the readings before each action and its
    opcode."""
    visit_out, record_visits = vis
    path_out, record_path = path
    tr_read, tr_act, record_trace = trace
    walls = room.walls
    wbox = room.wbox
    targets = room.targets
    xmin = room.xmin
    ymin = room.ymin
    ncols = room.ncols
    nrows = room.nrows
    ntargets = room.ntargets
    r = world.r
    g = world.g
    budget = world.budget
    near = world.near
    ncells = ncols * nrows
    visited = np.zeros(ncells, dtype=np.bool_)
    wallmem = np.zeros(ncells, dtype=np.bool_)
    actmem = np.zeros(ncells, dtype=np.uint8)
    n = robot.n
    val = np.empty(n)
    seen = np.zeros(n, dtype=np.bool_)
    mark = np.full(n, -1, dtype=np.int64)
    out = (
        val,
        seen,
        mark,
        np.empty(n),
        np.empty(n),
        np.empty(n, dtype=np.int64),
        np.empty(HEADINGS),
        np.zeros(HEADINGS, dtype=np.bool_),
    )
    cells = (xmin, ymin, g, ncols, nrows, world.memoff)
    nodes_n = ends[root] - root
    st_node = np.empty(nodes_n + 1, dtype=np.int64)
    st_phase = np.empty(nodes_n + 1, dtype=np.int8)
    st_val = np.empty(nodes_n + 1)
    need, _ = _needed(code, ends, root)
    memory = False
    for i in range(root, root + nodes_n):
        memory = memory or code[i] == IMEM1
    indexed = room.inx * room.iny > 1
    grid = (room.ix0, room.iy0, room.icell, room.inx, room.iny, room.itol)
    lists = (room.lstart, room.lwall, room.llo, room.hstart, room.hwall)
    rio = (room.seg, room.dens, grid, lists, indexed, world.nohit)
    front1 = 1 if n > 1 else 0

    x = room.sx
    y = room.sy
    theta = 30.0 * room.sh
    cell = _cell(x, y, xmin, ymin, g, ncols)
    fresh = False  # whether val/seen/mark hold the readings of the current step
    nvisited = _visit(cell, visited, targets)
    if record_path:
        path_out[0, 0] = x
        path_out[0, 1] = y
        path_out[0, 2] = theta
    steps = 0
    nodes = 0
    ended = nvisited == ntargets or budget <= 0

    while not ended:
        acted = False
        cur = root
        sp = 0
        while True:
            while True:
                nodes += 1
                op = code[cur]
                if op == PROGN2 or op == IFLTE:
                    st_node[sp] = cur
                    st_phase[sp] = 0
                    sp += 1
                    cur += 1
                elif op == IMEM1:
                    if not fresh:
                        _robot_read(x, y, theta, steps, rio, robot, key, out, cells)
                        fresh = True
                    wall = seen[0] and mark[0] >= 0 and wallmem[mark[0]]
                    cur = cur + 1 if wall else ends[cur + 1]
                elif op == IMEM2:
                    cur = _action_memory(code, ends, cur, actmem[cell])
                else:
                    break
            v = 0.0
            if op < SS or op >= S12:
                if need[cur - root]:
                    if not fresh:
                        _robot_read(x, y, theta, steps, rio, robot, key, out, cells)
                        fresh = True
                    v = val[op if op < SS else op - S12 + 12]
            elif op == SS:
                if need[cur - root]:
                    if not fresh:
                        _robot_read(x, y, theta, steps, rio, robot, key, out, cells)
                        fresh = True
                    v = val[0]
                    for j in range(1, n):
                        if val[j] < v:
                            v = val[j]
            else:
                if not ended:
                    if record_trace:
                        if not fresh:
                            _robot_read(x, y, theta, steps, rio, robot, key, out, cells)
                            fresh = True
                        for j in range(n):
                            tr_read[steps, j] = val[j]
                        tr_act[steps] = op
                    acted = True
                    steps += 1
                    actmem[cell] |= _ACTION_BIT[op]
                    moved = False
                    if op == TL or op == TR:
                        tau = robot.turn
                        if robot.st > 0.0:
                            tau = tau * (1.0 + robot.st * normal(key, steps, CH_TURN))
                        if op == TL:
                            theta = norm_angle(theta + tau)
                        else:
                            theta = norm_angle(theta - tau)
                    elif not (robot.slip > 0.0 and draw(key, steps, CH_SLIP) < robot.slip):
                        length = world.step
                        if robot.sl > 0.0:
                            length = length * (1.0 + robot.sl * normal(key, steps, CH_STEP))
                            if length < 0.0:
                                length = 0.0
                            if length > robot.lcap:
                                length = robot.lcap
                        dx, dy, _ = direction(theta)
                        if op == MF:
                            qx = x + length * dx
                            qy = y + length * dy
                        else:
                            qx = x - length * dx
                            qy = y - length * dy
                        if indexed:
                            blocked = _blocked_indexed(
                                qx, qy, walls, wbox, grid, room.cstart, room.cwall, r
                            )
                        else:
                            blocked = _blocked(qx, qy, walls, wbox, r)
                        if not blocked:
                            x = qx
                            y = qy
                            moved = True
                    fresh = False
                    if memory:
                        _robot_read(x, y, theta, steps, rio, robot, key, out, cells)
                        fresh = True
                        for j in range(n):
                            if seen[j] and val[j] <= near and mark[j] >= 0:
                                wallmem[mark[j]] = True
                    if moved:
                        cell = _cell(x, y, xmin, ymin, g, ncols)
                        nvisited += _visit(cell, visited, targets)
                    if record_path:
                        path_out[steps, 0] = x
                        path_out[steps, 1] = y
                        path_out[steps, 2] = theta
                    if nvisited == ntargets or steps >= budget:
                        ended = True
                if need[cur - root]:
                    if not fresh:
                        _robot_read(x, y, theta, steps, rio, robot, key, out, cells)
                        fresh = True
                    v = _min3(val[n - 1], val[0], val[front1])
            if sp == 0:
                break
            top = sp - 1
            node = st_node[top]
            if code[node] == PROGN2:
                sp -= 1
                cur = ends[node + 1]
            elif st_phase[top] == 0:
                st_val[top] = v
                st_phase[top] = 1
                cur = ends[node + 1]
            else:
                sp -= 1
                c = ends[ends[node + 1]]
                cur = c if st_val[top] <= v else ends[c]
        if not acted:
            ended = True

    if record_visits:
        for c in range(ncells):
            visit_out[c] = visited[c] and targets[c]
    return nvisited, steps, nodes


@parallel_jit
def _evaluate_batch_robot(code, ends, offs, rooms, world, robot, noise, record_visits, visits):
    """(program, trial, room) triples in parallel; noise: (seed, generation, trials).
    Visits are recorded for trial 0."""
    seed, generation, trials = noise
    vstride = rooms.coff[-1]
    nprog = offs.shape[0] - 1
    nroom = rooms.woff.shape[0] - 1
    out_visited = np.zeros((nprog, trials, nroom), dtype=np.int64)
    out_steps = np.zeros((nprog, trials, nroom), dtype=np.int64)
    out_nodes = np.zeros((nprog, trials, nroom), dtype=np.int64)
    nopath = np.zeros((1, 3))
    noread = np.zeros((1, 1))
    noact = np.zeros(1, dtype=np.int8)
    for item in prange(nprog * trials * nroom):
        p = item // (trials * nroom)
        j = (item // nroom) % trials
        q = item % nroom
        c0 = rooms.coff[q]
        c1 = rooms.coff[q + 1]
        keep = record_visits and j == 0
        if keep:
            vout = visits[p * vstride + c0 : p * vstride + c1]
        else:
            vout = visits[0:0]
        v, s, nd = _run_robot(
            code,
            ends,
            offs[p],
            _room(rooms, q),
            world,
            robot,
            noise_key(seed, generation, q, j),
            (vout, keep),
            (nopath, False),
            (noread, noact, False),
        )
        out_visited[p, j, q] = v
        out_steps[p, j, q] = s
        out_nodes[p, j, q] = nd
    return out_visited, out_steps, out_nodes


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
    """Figures for P programs over R rooms and K trials (score and steps summed over the
    rooms; with K > 1, visited, steps and nodes add up every trial and the score is the
    mean trial score)."""

    score: np.ndarray  # (P,) 100 * sum(visited) / (K * sum(targets)): the mean trial score
    steps: np.ndarray  # (P,) summed steps
    visited: np.ndarray  # (P, R) targets visited
    room_steps: np.ndarray  # (P, R)
    nodes: np.ndarray  # (P, R) node evaluations
    targets: np.ndarray  # (R,) targets of each room (in one trial)
    visit_masks: list[list[np.ndarray]] | None = None  # [p][r] bool over the room's cells
    trials: int = 1
    trial_visited: np.ndarray | None = None  # (P, K, R)
    trial_steps: np.ndarray | None = None  # (P, K, R)

    @property
    def trial_scores(self) -> np.ndarray:
        """(P, K): each trial's score over every room."""
        if self.trial_visited is None:
            return self.score[:, None]
        return 100.0 * self.trial_visited.sum(axis=2) / int(self.targets.sum())

    @property
    def score_min(self) -> np.ndarray:
        return self.trial_scores.min(axis=1)

    @property
    def score_spread(self) -> np.ndarray:
        """The standard deviation of the trial scores (0 for one trial)."""
        return self.trial_scores.std(axis=1)


@dataclass
class Trace:
    """The path of one program in one room: (x, y, heading) at time 0 and after each step.

    `heading` is the index 0..11 of the spec's lattice heading (round(angle / 30) mod 12,
    exact for the spec's robot), `angle` the heading in degrees. With readings recorded,
    `readings[s]` holds the sensor values the program saw before action s and `actions[s]`
    that action's opcode."""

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
    angle: np.ndarray | None = None
    readings: np.ndarray | None = None  # (steps, n)
    actions: np.ndarray | None = None  # (steps,) opcodes

    def action_records(self) -> list[dict]:
        """One record per action, what `islandgp trace --json` prints: step, pose before
        the action (heading in degrees), the readings the program saw, the action."""

        if self.readings is None or self.actions is None or self.angle is None:
            raise ValueError("this trace was recorded without readings")
        return [
            {
                "step": s,
                "x": float(self.x[s]),
                "y": float(self.y[s]),
                "heading": float(self.angle[s]),
                "readings": [float(v) for v in self.readings[s]],
                "action": NAMES[int(self.actions[s])],
            }
            for s in range(self.steps)
        ]


def wall_arrays(walls: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(seg, dens, wbox) of (W, 4) walls: a.x, a.y, e.x, e.y with e = b - a; cross(d, e)
    for every direction, exactly as the spec orders it; and each wall's x/y extent."""
    walls = np.ascontiguousarray(walls, dtype=np.float64)
    seg = segments(walls)
    ex, ey = seg[:, 2], seg[:, 3]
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
    return np.ascontiguousarray(seg), np.ascontiguousarray(dens), np.ascontiguousarray(wbox)


def pack_rooms(grids: list[RoomGrid], behaviour: str, world: WorldSettings) -> PackedRooms:
    """Rooms flattened into the arrays the kernels take."""
    if not grids:
        raise ValueError("at least one room is needed")
    for grid in grids:
        if grid.world != world:
            raise ValueError(f"room {grid.room.name} was gridded with other world settings")
    walls_each = [np.ascontiguousarray(gr.room.walls, dtype=np.float64) for gr in grids]
    walls = np.concatenate(walls_each)
    seg, dens, wbox = wall_arrays(walls)
    masks = [gr.targets(behaviour) for gr in grids]
    starts = np.concatenate([[0], np.cumsum([w.shape[0] for w in walls_each])])
    indexes = [
        build_index(seg[starts[q] : starts[q + 1]], dens[starts[q] : starts[q + 1]])
        for q in range(len(grids))
    ]

    def offsets(sizes: list[int]) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)

    return PackedRooms(
        walls=walls,
        dens=dens,
        wbox=wbox,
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
        seg=seg,
        ix0=np.array([ix.x0 for ix in indexes], dtype=np.float64),
        iy0=np.array([ix.y0 for ix in indexes], dtype=np.float64),
        icell=np.array([ix.cell for ix in indexes], dtype=np.float64),
        inx=np.array([ix.nx for ix in indexes], dtype=np.int64),
        iny=np.array([ix.ny for ix in indexes], dtype=np.int64),
        itol=np.array([ix.tol for ix in indexes], dtype=np.float64),
        cstart=np.concatenate([ix.cstart for ix in indexes]),
        soff=offsets([ix.cstart.shape[0] for ix in indexes]),
        cwall=np.concatenate([ix.cwall for ix in indexes]).astype(np.int32),
        loff=offsets([ix.cwall.shape[0] for ix in indexes]),
        lstart=np.concatenate([ix.lstart for ix in indexes]),
        roff=offsets([ix.lstart.shape[0] for ix in indexes]),
        lwall=np.concatenate([ix.lwall for ix in indexes]).astype(np.int32),
        llo=np.concatenate([ix.llo for ix in indexes]).astype(np.float64),
        eoff=offsets([ix.lwall.shape[0] for ix in indexes]),
        hstart=np.concatenate([ix.hstart for ix in indexes]),
        hwall=np.concatenate([ix.hwall for ix in indexes]).astype(np.int32),
        hoff=offsets([ix.hwall.shape[0] for ix in indexes]),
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
    """One program in one room (with trials > 1: visited, targets, steps and node
    evaluations add up every trial, score is their mean)."""

    room: str
    score: float
    steps: int
    visited: int
    targets: int
    node_evaluations: int
    score_min: float | None = None  # with trials > 1: the worst trial's score
    score_spread: float | None = None  # and the standard deviation of the trial scores


@dataclass(frozen=True)
class ProgramResult:
    """One program over a set of rooms: the figures `islandgp eval --json` prints (with
    trials > 1, visited, targets, steps and node evaluations add up every trial, and
    score is the mean trial score, 100 * visited / targets)."""

    program: str
    score: float
    steps: int
    visited: int
    targets: int
    node_evaluations: int
    rooms: tuple[RoomResult, ...]
    trials: int = 1
    score_min: float | None = None  # the worst trial's score over all rooms
    score_spread: float | None = None  # the standard deviation of the trial scores

    def to_json(self) -> dict:
        doc = asdict(self)
        doc["rooms"] = [asdict(r) for r in self.rooms]
        if self.trials == 1:  # one trial: the figures as they always were
            for d in [doc, *doc["rooms"]]:
                for k in ("trials", "score_min", "score_spread"):
                    d.pop(k, None)
        return doc


class Evaluator:
    """Scores programs on a fixed set of rooms, with a cache keyed by program encoding.

    `seed` seeds the noise of a noisy world (docs/robot-world.md, Noise): generation g's
    run of room q in trial j draws from (seed, g, q, j), the same for every program."""

    def __init__(
        self,
        grids: list[RoomGrid],
        behaviour: str,
        world: WorldSettings | None = None,
        cache_size: int = 200_000,
        seed: int = 0,
        packed: PackedRooms | None = None,
    ):
        """`packed`: the grids' `pack_rooms(grids, behaviour, world)`, made elsewhere."""
        self.world = world or grids[0].world
        self.behaviour = behaviour
        self.grids = list(grids)
        if packed is not None and packed.ntargets.shape != (len(self.grids),):
            raise ValueError(f"packed rooms for {packed.ntargets.shape[0]} rooms, not {len(grids)}")
        self.rooms = packed if packed is not None else pack_rooms(self.grids, behaviour, self.world)
        self.constants = world_constants(self.world)
        self.robot = robot_arrays(self.world)
        self.general = not self.world.default_robot  # the general kernel (else the fast one)
        self.noisy = self.world.noisy
        self.trials = self.world.trials
        self.seed = int(seed)
        self.total_targets = int(self.rooms.ntargets.sum())
        # program key -> (score, steps, targets visited per room over the trials)
        self.cache: OrderedDict[bytes, tuple[float, int, np.ndarray]] = OrderedDict()
        self.cache_size = cache_size
        self._cache_generation = 0

    def _check(self, program: np.ndarray) -> np.ndarray:
        return check_program(program, sensors=self.world.sensor_count)

    def evaluate(
        self,
        programs: list[np.ndarray],
        record_visits: bool = False,
        validate: bool = True,
        generation: int = 0,
    ) -> BatchResult:
        """Run every program in every room (and trial) in one compiled, parallel batch."""
        if validate:
            programs = [self._check(p) for p in programs]
        code, ends, offs = pack_programs(programs)
        rm = self.rooms
        vstride = int(rm.coff[-1])
        visits = np.zeros(len(programs) * vstride if record_visits else 0, dtype=np.bool_)
        # without noise every trial is the same run: run one, count it K times
        runs = self.trials if self.noisy else 1
        with _BATCH_LOCK:
            if self.general:
                noise = (self.seed, int(generation), runs)
                tv, ts, tn = _evaluate_batch_robot(
                    code, ends, offs, rm, self.constants, self.robot, noise, record_visits, visits
                )
            else:
                v, st, nd = _evaluate_batch(
                    code, ends, offs, rm, self.constants, record_visits, visits, vstride
                )
                tv, ts, tn = v[:, None, :], st[:, None, :], nd[:, None, :]
        if runs != self.trials:
            tv, ts, tn = (np.repeat(a, self.trials, axis=1) for a in (tv, ts, tn))
        visited = tv.sum(axis=1)
        steps = ts.sum(axis=1)
        nodes = tn.sum(axis=1)
        score = 100.0 * visited.sum(axis=1) / (self.trials * self.total_targets)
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
            trials=self.trials,
            trial_visited=tv if self.trials > 1 else None,
            trial_steps=ts if self.trials > 1 else None,
        )

    def results(self, programs: list[np.ndarray], generation: int = 0) -> list[ProgramResult]:
        """Score, steps and per-room figures of each program, in one compiled batch."""
        res = self.evaluate(programs, generation=generation)
        k_ = self.trials
        many = k_ > 1
        out = []
        for k, program in enumerate(programs):
            rooms = []
            for q, grid in enumerate(self.grids):
                per_trial = None
                if many and res.trial_visited is not None:
                    per_trial = 100.0 * res.trial_visited[k, :, q] / int(res.targets[q])
                rooms.append(
                    RoomResult(
                        room=grid.room.name,
                        score=100.0 * int(res.visited[k, q]) / (k_ * int(res.targets[q])),
                        steps=int(res.room_steps[k, q]),
                        visited=int(res.visited[k, q]),
                        targets=k_ * int(res.targets[q]),
                        node_evaluations=int(res.nodes[k, q]),
                        score_min=float(per_trial.min()) if per_trial is not None else None,
                        score_spread=float(per_trial.std()) if per_trial is not None else None,
                    )
                )
            out.append(
                ProgramResult(
                    program=to_text(program),
                    score=float(res.score[k]),
                    steps=int(res.steps[k]),
                    visited=int(res.visited[k].sum()),
                    targets=k_ * int(res.targets.sum()),
                    node_evaluations=int(res.nodes[k].sum()),
                    rooms=tuple(rooms),
                    trials=k_,
                    score_min=float(res.score_min[k]) if many else None,
                    score_spread=float(res.score_spread[k]) if many else None,
                )
            )
        return out

    def fitness(
        self, programs: list[np.ndarray], generation: int = 0
    ) -> tuple[np.ndarray, np.ndarray, dict]:
        """(scores, steps, counts) for a population: each distinct program is run once,
        and programs seen before come from the cache (in a noisy world, only within the
        generation: each generation meets its own noise). counts: distinct, evaluated,
        seconds."""
        t0 = time.perf_counter()
        keys, evaluated = self._cached(programs, generation)
        scores = np.empty(len(programs))
        steps = np.empty(len(programs), dtype=np.int64)
        for i, k in enumerate(keys):
            s, st, _ = self.cache[k]
            self.cache.move_to_end(k)
            scores[i] = s
            steps[i] = st
        self._trim()
        counts = {
            "distinct": len(set(keys)),
            "evaluated": evaluated,
            "seconds": time.perf_counter() - t0,
        }
        return scores, steps, counts

    def cases(self, programs: list[np.ndarray], generation: int = 0) -> np.ndarray:
        """(P, R): each program's share of each room's targets (the mean over the trials),
        the cases of lexicase selection; from the cache where the programs were scored."""
        keys, _ = self._cached(programs, generation)
        per_room = self.trials * self.rooms.ntargets.astype(np.float64)
        out = np.empty((len(programs), len(self.grids)))
        for i, k in enumerate(keys):
            out[i] = self.cache[k][2] / per_room
        self._trim()
        return out

    def _cached(self, programs: list[np.ndarray], generation: int) -> tuple[list[bytes], int]:
        """The programs' cache keys, after running those not in the cache (in a noisy
        world the cache holds one generation: each generation meets its own noise)."""
        if self.noisy and generation != self._cache_generation:
            self.cache.clear()
            self._cache_generation = generation
        keys = [program_key(p) for p in programs]
        todo: dict[bytes, np.ndarray] = {}
        for k, p in zip(keys, programs, strict=True):
            if k not in self.cache and k not in todo:
                todo[k] = p
        if todo:
            res = self.evaluate(list(todo.values()), validate=False, generation=generation)
            for j, (k, s, st) in enumerate(
                zip(todo, res.score.tolist(), res.steps.tolist(), strict=True)
            ):
                self.cache[k] = (s, st, res.visited[j].copy())
        return keys, len(todo)

    def _trim(self) -> None:
        while len(self.cache) > self.cache_size:
            self.cache.popitem(last=False)

    def trace(
        self,
        program: np.ndarray,
        room_index: int = 0,
        *,
        generation: int = 0,
        trial: int = 0,
        readings: bool = False,
        general: bool | None = None,
    ) -> Trace:
        """Record the path of one program in one room (the batch's kernel), in trial
        `trial` of generation `generation`; with `readings`, also what the program saw
        and did before each action. `general` forces the kernel (tests)."""
        program = self._check(program)
        code, ends, offs = pack_programs([program])
        grid = self.grids[room_index]
        budget = self.world.budget
        path = np.zeros((budget + 1, 3))
        vout = np.zeros(grid.cells, dtype=np.bool_)
        room = _room(self.rooms, room_index)
        use_general = (self.general or readings) if general is None else general
        tr_read = np.zeros((budget if readings else 1, self.robot.n))
        tr_act = np.zeros(budget if readings else 1, dtype=np.int8)
        if use_general:
            key = np.uint64(noise_key(self.seed, int(generation), int(room_index), int(trial)))
            v, s, nd = _run_robot(
                code,
                ends,
                0,
                room,
                self.constants,
                self.robot,
                key,
                (vout, True),
                (path, True),
                (tr_read, tr_act, readings),
            )
            angle = path[: s + 1, 2].copy()
        else:
            v, s, nd = _run_room(code, ends, 0, room, self.constants, vout, True, path, True)
            angle = 30.0 * path[: s + 1, 2]
        return Trace(
            room=grid.room.name,
            x=path[: s + 1, 0].copy(),
            y=path[: s + 1, 1].copy(),
            heading=np.rint(angle / 30.0).astype(np.int64) % HEADINGS,
            visited_mask=vout,
            targets_mask=grid.targets(self.behaviour).copy(),
            visited=int(v),
            targets=int(self.rooms.ntargets[room_index]),
            steps=int(s),
            nodes=int(nd),
            angle=angle,
            readings=tr_read[:s].copy() if readings else None,
            actions=tr_act[:s].copy() if readings else None,
        )
