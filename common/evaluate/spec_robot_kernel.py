"""The kernel of the spec's robot (12 sensors 30 degrees apart, 30-degree turns, no range,
no noise) and its parallel batch driver: the fast path.

`_run_room` runs one program in one room exactly as the spec says, walking the tree
with an explicit stack; `_evaluate_batch` spreads (program, room) pairs over the cores.
Speed without changing results: sensor readings are kept per absolute direction, so a
turn rotates them instead of re-casting rays; rays, wall memory marks and visits are
recomputed only when the position changes (re-marking or re-visiting from the same
position changes nothing). Rays are cast only when a node needs a reading (sensors, SS,
IMEM1, the wall memory, a motor whose value is used), and then every direction that the
program can read; the wall memory is kept only by programs that have IMEM1. Rooms with
more than a few walls carry a wall index (common/world/spatial.py): a ray tests only a
short list of candidate walls and a blocked-move test only the walls of nearby cells,
with the same per-wall formulas, so a step costs nearly the same with 10 walls or 1000.
The plain-Python oracle in tests/ checks all of this.
"""

from __future__ import annotations

import numpy as np

from islandgp.common.evaluate.kernel_steps import (
    _ACTION_BIT,
    ALL_DIRECTIONS,
    FRONT,
    _action_memory,
    _blocked,
    _blocked_indexed,
    _cell,
    _mark_cell,
    _min3,
    _needed,
    _room,
    _visit,
)
from islandgp.common.jit import jit, parallel_jit, prange
from islandgp.common.program import IFLTE, IMEM1, IMEM2, MF, PROGN2, SS, TL, TR
from islandgp.common.world.geometry import DIRECTIONS, HEADINGS
from islandgp.common.world.spatial import sense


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
