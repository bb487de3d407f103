"""The compiled steps both kernels share: a room out of the packed rooms, the blocked-move
tests (plain and through the wall index), which readings a program needs, visits and
the action memory (docs/robot-world.md)."""

from __future__ import annotations

import math

import numpy as np

from islandgp.common.evaluate.packing import RoomArrays
from islandgp.common.jit import jit
from islandgp.common.program import IFLTE, IMEM1, IMEM2, MB, MF, PROGN2, SS, TL, TR
from islandgp.common.world.geometry import DIRECTIONS, HEADINGS, point_wall_distance
from islandgp.common.world.spatial import cell_range

# Bits of the action memory, one per motor terminal.
_ACTION_BIT = np.zeros(32, dtype=np.uint8)
_ACTION_BIT[MF], _ACTION_BIT[MB], _ACTION_BIT[TL], _ACTION_BIT[TR] = 1, 2, 4, 8
ALL_DIRECTIONS = (1 << HEADINGS) - 1  # a bit mask of directions
FRONT = (1 << 11) | 1 | 2  # S11, S00, S01: what a motor returns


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
