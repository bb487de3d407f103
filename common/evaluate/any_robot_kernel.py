"""The kernel of any robot: sensors at any angles, any turn, a range, noise
(docs/robot-world.md, The robot as settings and Noise), and its parallel batch driver.
Each (program, room, trial) draws its noise from its own counter-based stream, so a
score does not depend on the order the cores take the pairs in."""

from __future__ import annotations

import math

import numpy as np

from islandgp.common.evaluate.kernel_steps import (
    _ACTION_BIT,
    _action_memory,
    _blocked,
    _blocked_indexed,
    _cell,
    _min3,
    _needed,
    _room,
    _visit,
)
from islandgp.common.jit import jit, parallel_jit, prange
from islandgp.common.program import IFLTE, IMEM1, IMEM2, MF, PROGN2, S12, SS, TL, TR
from islandgp.common.world.geometry import HEADINGS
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
from islandgp.common.world.spatial import sense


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
