"""The wall index (common/world/spatial.py) gives exactly what the plain loops over every wall give.

Readings (`spatial.sense` against `evaluator._readings_plain`) and blocked-move decisions
(`_blocked_indexed` against `_blocked`) are compared point by point, bit for bit, in
rooms built to hit the index's edge cases: walls on the index's grid lines, rays run
exactly along grid lines and through grid corners, walls through many cells, collinear,
overlapping, duplicated and end-to-end walls (whose shared end points rounding may let a
ray slip through), walls along the 12 sensor directions and a hair off them (the nearly
parallel pairs that are always tested), random walls, a turned occupancy map and large
generated floors. Then whole runs: the indexed kernel against the plain one on many
programs, and against the oracle from a start exactly on a corner of the index's grid.
"""

from __future__ import annotations

import math

import numpy as np
import oracle
import pytest

from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.evaluate.kernel_steps import ALL_DIRECTIONS, _blocked, _blocked_indexed
from islandgp.common.evaluate.packing import wall_arrays
from islandgp.common.evaluate.spec_robot_kernel import _readings_plain
from islandgp.common.jit import jit
from islandgp.common.program import parse
from islandgp.common.world import spatial
from islandgp.common.world.geometry import (
    DIRECTIONS,
    HEADINGS,
    min_wall_distance,
    ray_wall,
    segment_wall_distance,
)
from islandgp.common.world.room import _link_clear, build_grid, parse_room
from islandgp.common.world.spatial import build_index, sense
from islandgp.common.world.world_settings import WorldSettings

NOHIT = 100.0
RADIUS = 0.2
OUTER = [[0.0, 0.0, 8.0, 0.0], [8.0, 0.0, 8.0, 6.0], [8.0, 6.0, 0.0, 6.0], [0.0, 6.0, 0.0, 0.0]]


class Built:
    """A set of walls with its index, as pack_rooms builds them."""

    def __init__(self, walls, cell=None):
        self.walls = np.ascontiguousarray(walls, dtype=np.float64)
        self.seg, self.dens, self.wbox = wall_arrays(self.walls)
        self.index = build_index(self.seg, self.dens, cell)
        ix = self.index
        self.grid = (ix.x0, ix.y0, ix.cell, ix.nx, ix.ny, ix.tol)
        self.lists = (ix.lstart, ix.lwall, ix.llo, ix.hstart, ix.hwall)

    def grid_lines(self):
        """The x and y values of the index's cell boundaries, exactly as the query has them."""
        ix = self.index
        xs = [ix.x0 + i * ix.cell for i in range(ix.nx + 1)]
        ys = [ix.y0 + j * ix.cell for j in range(ix.ny + 1)]
        return xs, ys

    def reading_mismatches(self, points):
        d1, d2 = np.empty(HEADINGS), np.empty(HEADINGS)
        h1, h2 = np.zeros(HEADINGS, np.bool_), np.zeros(HEADINGS, np.bool_)
        bad = []
        for x, y in points:
            sense(x, y, ALL_DIRECTIONS, self.seg, self.dens, self.grid, self.lists, d1, h1, NOHIT)
            _readings_plain(x, y, self.walls, self.dens, d2, h2, NOHIT)
            if not (np.array_equal(h1, h2) and np.array_equal(d1, d2)):
                bad.append((x, y, d1.copy(), d2.copy()))
        return bad

    def blocked_mismatches(self, points, r=RADIUS):
        ix = self.index
        bad = []
        for x, y in points:
            a = _blocked_indexed(x, y, self.walls, self.wbox, self.grid, ix.cstart, ix.cwall, r)
            if a != _blocked(x, y, self.walls, self.wbox, r):
                bad.append((x, y, a))
        return bad

    def check(self, points):
        assert self.index.cells > 1
        points = [(float(x), float(y)) for x, y in points]
        bad = self.reading_mismatches(points)
        assert not bad, f"{len(bad)} of {len(points)} points read differently, first {bad[0]}"
        bad = self.blocked_mismatches(points)
        assert not bad, f"{len(bad)} of {len(points)} blocked tests differ, first {bad[0]}"


def random_points(walls, count, seed):
    w = np.asarray(walls, dtype=np.float64)
    rng = np.random.default_rng(seed)
    lo = [min(w[:, 0].min(), w[:, 2].min()), min(w[:, 1].min(), w[:, 3].min())]
    hi = [max(w[:, 0].max(), w[:, 2].max()), max(w[:, 1].max(), w[:, 3].max())]
    return rng.uniform(lo, hi, size=(count, 2))


def wall_points(walls, seed):
    """End points, points on walls, points from which a sensor ray runs exactly through
    an end point, and points about r away from a wall (the blocked test's boundary)."""
    rng = np.random.default_rng(seed)
    out = []
    for x1, y1, x2, y2 in np.asarray(walls, dtype=np.float64):
        ex, ey = x2 - x1, y2 - y1
        length = math.hypot(ex, ey)
        out += [(x1, y1), (x2, y2), (x1 + 0.5 * ex, y1 + 0.5 * ey)]
        for k in rng.choice(HEADINGS, size=3, replace=False):
            s = float(rng.choice([0.1, 0.45, 1.0, 2.5]))
            out.append((x1 - s * DIRECTIONS[k, 0], y1 - s * DIRECTIONS[k, 1]))
            out.append((x2 - s * DIRECTIONS[k, 0], y2 - s * DIRECTIONS[k, 1]))
        u = rng.uniform()
        for off in (RADIUS, RADIUS * (1 + 1e-15), RADIUS * (1 - 1e-15), 0.5):
            nx, ny = -ey / length * off, ex / length * off
            out += [(x1 + u * ex + nx, y1 + u * ey + ny), (x1 + u * ex - nx, y1 + u * ey - ny)]
    return out


def line_points(built, count, seed):
    """Grid corners and points on the index's grid lines (rays along them: directions 0,
    3, 6, 9 from a point on a line run exactly along it)."""
    rng = np.random.default_rng(seed)
    xs, ys = built.grid_lines()
    out = [(x, y) for x in xs[::2] for y in ys[::2]]
    for _ in range(count):
        out.append((xs[rng.integers(len(xs))], rng.uniform(ys[0], ys[-1])))
        out.append((rng.uniform(xs[0], xs[-1]), ys[rng.integers(len(ys))]))
    return out


def along(x, y, k, length):
    """A wall from (x, y) along sensor direction k (exactly as the table gives it)."""
    return [x, y, x + length * DIRECTIONS[k, 0], y + length * DIRECTIONS[k, 1]]


def turned(x, y, angle, length):
    return [x, y, x + length * math.cos(angle), y + length * math.sin(angle)]


# --- readings and blocked tests, point by point ---------------------------------------------


def test_walls_on_grid_lines_and_rays_along_them():
    """Inner walls lying exactly on the index's cell boundaries (so in the lists of the
    cells on both sides), walls crossing many cells, and queries from grid corners and
    grid lines, where rays run exactly along a boundary."""
    base = Built(OUTER, cell=0.5)
    xs, ys = base.grid_lines()
    walls = [*OUTER]
    walls += [[xs[3], ys[2], xs[3], ys[9]], [xs[5], ys[4], xs[14], ys[4]]]  # on grid lines
    walls += [[xs[7], ys[7], xs[12], ys[7]], [xs[7], ys[7], xs[7], ys[10]]]  # an L on lines
    walls += [[0.3, 0.2, 7.7, 5.9], [0.2, 5.7, 7.9, 0.4]]  # diagonals through many cells
    walls += [[1.0, 5.0, 7.0, 5.0]]  # long, parallel to a grid line but off it
    for cell in (0.5, 0.3, 1.7):
        built = Built(walls, cell=cell)
        if cell == 0.5:
            assert built.grid_lines() == (xs, ys)  # the inner walls really are on lines
        built.check(
            line_points(built, 300, 1) + wall_points(walls, 2) + list(random_points(walls, 400, 3))
        )


def test_collinear_overlapping_duplicated_and_end_to_end_walls():
    """Walls on one line that overlap, a wall given twice, walls meeting end to end and at
    corners (a ray through the shared point may slip between them by rounding), a T, and
    zero-gap joints on the diagonals."""
    walls = [*OUTER]
    walls += [[1.0, 1.0, 3.0, 1.0], [2.0, 1.0, 4.0, 1.0], [2.5, 1.0, 3.5, 1.0]]  # overlapping
    walls += [[1.0, 2.0, 3.0, 2.0], [1.0, 2.0, 3.0, 2.0]]  # duplicated
    walls += [[4.0, 2.0, 5.0, 2.0], [5.0, 2.0, 6.0, 2.0], [6.0, 2.0, 6.0, 3.0]]  # end to end
    walls += [[2.0, 3.0, 4.0, 3.0], [3.0, 3.0, 3.0, 4.5]]  # a T
    walls += [along(5.0, 4.0, 1, 1.2), along(*along(5.0, 4.0, 1, 1.2)[2:], 1, 0.7)]
    walls += [along(1.0, 4.0, 2, 1.0), along(1.0, 4.0, 10, 1.0)]  # a V at (1, 4)
    walls += [[6.5, 0.5, 7.5, 1.5], [7.5, 1.5, 6.5, 1.5], [6.5, 1.5, 6.5, 0.5]]  # a triangle
    for cell in (None, 0.5, 0.37):
        Built(walls, cell=cell).check(wall_points(walls, 4) + list(random_points(walls, 1500, 5)))


def test_walls_along_and_nearly_along_the_sensor_directions():
    """Walls along each of the 12 directions (den 0 or rounding-small: the nearly parallel
    pairs that the index always tests where a ray can meet them) and turned by 1e-12 to
    1e-3 rad around them, and queries from points on their lines, ahead and behind."""
    rng = np.random.default_rng(6)
    walls = [*OUTER]
    for k in range(HEADINGS):
        x, y = rng.uniform(2.5, 5.5), rng.uniform(2.0, 4.0)
        walls.append(along(x, y, k, rng.uniform(0.5, 2.0)))
        for eps in (1e-12, 1e-9, 1e-6, 1e-4, 1e-3):
            angle = math.radians(30 * k) + eps * rng.choice([-1.0, 1.0])
            walls.append(turned(rng.uniform(2.0, 6.0), rng.uniform(1.5, 4.5), angle, 1.5))
    points = wall_points(walls, 7)
    for x1, y1, x2, y2 in walls[4:]:
        for s in (-3.0, -1.0, -0.25, 0.3, 1.7):  # on the wall's line, behind and ahead
            points.append((x1 + s * (x2 - x1), y1 + s * (y2 - y1)))
    built = Built(walls)
    assert built.index.hwall.size > 0  # there are nearly parallel pairs to test
    built.check(points + list(random_points(walls, 1000, 8)))


@pytest.mark.parametrize("k", [0, 3, 6, 9])
def test_nearly_parallel_wall_across_a_band_edge(k):
    """A wall a hair off direction k (its offset across the ray, |den|, is 1e-5 m) that
    straddles the edge between two rows of cells of the index, read from the row its start
    is not in: the nearly parallel walls of a cell must cover all of [n_a, n_a + den]."""
    base = Built(OUTER, cell=0.5)
    xs, ys = base.grid_lines()
    gap = 1e-5
    if k in (0, 6):  # rays along x: the band edge is a row boundary y = ys[5] - margin
        edge = ys[5] - base.index.tol
        wall = [3.0, edge - gap / 2, 5.0, edge + gap / 2]
        probe = (1.0 if k == 0 else 7.0, edge + gap / 4)
    else:
        edge = xs[8] - base.index.tol
        wall = [edge - gap / 2, 2.0, edge + gap / 2, 4.0]
        probe = (edge + gap / 4, 1.0 if k == 3 else 5.0)
    built = Built([*OUTER, wall], cell=0.5)
    assert built.grid_lines() == (xs, ys)
    assert spatial.hard_pairs(built.seg, built.dens)[4, k]  # always tested, where needed
    d = np.empty(HEADINGS)
    h = np.zeros(HEADINGS, np.bool_)
    _readings_plain(*probe, built.walls, built.dens, d, h, NOHIT)
    assert d[k] < 4.0  # the probe's ray does hit the wall (the outer one is farther)
    built.check([probe, (probe[0], probe[1] + 1e-9), (probe[0] + 1e-9, probe[1])])


def test_a_blocker_covers_only_strips_it_crosses_with_room_to_spare():
    """A blocker ending exactly on a strip's edge (as two walls meeting at a corner do,
    where a ray may slip through by rounding) does not cover that strip."""
    cover = np.full(spatial.BINS, math.inf)
    margin = 1e-8
    width = 0.1
    newly = spatial._cover(cover, 0.0, 0.3, 5.0, 0.0, width, margin, 0, spatial.BINS - 1)
    assert newly == 1 and list(np.isfinite(cover[:4])) == [False, True, False, False]
    newly = spatial._cover(cover, -1.0, 0.2 + 2 * margin, 4.0, 0.0, width, margin, 0, 5)
    assert newly == 1 and list(cover[:3]) == [4.0, 4.0, math.inf]


def test_random_walls():
    """Hundreds of random walls of every length and angle, three cell sizes."""
    rng = np.random.default_rng(9)
    starts = rng.uniform([0.1, 0.1], [7.9, 5.9], size=(300, 2))
    angles = rng.uniform(0, 2 * math.pi, 300)
    lengths = rng.choice([0.02, 0.3, 1.0, 4.0], size=300)
    ends = np.clip(
        starts + lengths[:, None] * np.stack([np.cos(angles), np.sin(angles)], 1), 0, [8, 6]
    )
    walls = OUTER + [[*a, *b] for a, b in zip(starts, ends, strict=True) if (a != b).any()]
    for cell in (None, 0.25, 1.1):
        Built(walls, cell=cell).check(
            wall_points(walls[::5], 10) + list(random_points(walls, 1500, 11))
        )


def test_rays_that_hit_nothing():
    """A room open on one side (and through a slit): rays that leave the index's grid hit
    nothing, read `nohit` and count as unknown for IMEM1, on both paths."""
    walls = [OUTER[0], OUTER[1], OUTER[3], [0.0, 6.0, 2.0, 6.0], [2.1, 6.0, 3.0, 6.0]]
    walls += [[2.0, 2.0, 6.0, 2.0], [4.0, 3.0, 4.0, 5.0], along(1.0, 1.0, 1, 0.8)]
    built = Built(walls, cell=0.5)
    d = np.empty(HEADINGS)
    h = np.zeros(HEADINGS, np.bool_)
    points = list(random_points(walls, 1500, 21)) + [(3.1, y) for y in np.linspace(0.5, 5.5, 40)]
    misses = 0
    for x, y in points:
        _readings_plain(x, y, built.walls, built.dens, d, h, NOHIT)
        misses += int((~h).sum())
        assert (d[~h] == NOHIT).all()
    assert misses > 1000  # many rays leave through the open side or the slit
    built.check(points + wall_points(walls, 22))
    Built(walls, cell=1.3).check(points)


def test_far_from_the_origin():
    """A room in map coordinates far from the origin (as UTM eastings and northings are):
    the rounding of every coordinate is larger there, and so must be the margin."""
    rng = np.random.default_rng(18)
    local = OUTER + [[1.0, 1.0, 3.0, 1.0], [2.0, 1.0, 4.0, 1.0], along(5.0, 4.0, 1, 1.2)]
    local += [turned(4.0, 3.0, math.radians(60) + 1e-9, 1.5), [6.0, 2.0, 6.0, 3.0]]
    local += [[*a, *(a + rng.uniform(-1, 1, 2))] for a in rng.uniform([1, 1], [7, 5], (60, 2))]
    shift = np.array([654321.25, 5312345.5, 654321.25, 5312345.5])
    walls = np.asarray(local) + shift
    Built(walls).check(wall_points(walls, 19) + list(random_points(walls, 1500, 20)))


def rotated_map(yaw: float):
    """A generated floor written as an occupancy map and imported turned by `yaw`."""
    from islandgp.rooms.indoor import indoor_plan
    from islandgp.rooms.occupancy import OccupancyMap, map_room

    plan = indoor_plan(5, size=(12, 16))
    return map_room(OccupancyMap(plan.region.copy(), 0.05, (1.3, -2.7, yaw), "<test>"))


@pytest.mark.parametrize("yaw", [math.pi / 6, 0.3])
def test_turned_map(yaw):
    """An imported map turned by 30 degrees (its walls nearly parallel to 4 of the 12
    directions, by rounding only) or by 0.3 rad."""
    room = rotated_map(yaw)
    walls = room.walls
    assert len(walls) > 100
    Built(walls).check(wall_points(walls[::3], 12) + list(random_points(walls, 1500, 13)))


def test_large_generated_floor():
    from islandgp.rooms.indoor import indoor_room

    room = indoor_room([21, 0], size=(20, 30))
    assert len(room.walls) > 250
    built = Built(room.walls)
    built.check(
        line_points(built, 200, 14)
        + wall_points(room.walls[::4], 15)
        + list(random_points(room.walls, 1500, 16))
    )


def test_few_walls_get_the_plain_loops():
    assert Built(OUTER).index.cells == 1
    assert Built(OUTER * 4).index.cells > 1


# --- whole runs --------------------------------------------------------------------------------


def plain_and_indexed(grids, behaviour, monkeypatch):
    monkeypatch.setattr(spatial, "BRUTE_WALLS", 10**9)
    plain = Evaluator(grids, behaviour)
    monkeypatch.setattr(spatial, "BRUTE_WALLS", 0)
    indexed = Evaluator(grids, behaviour)
    monkeypatch.undo()
    assert (plain.rooms.inx * plain.rooms.iny == 1).all()
    assert (indexed.rooms.inx * indexed.rooms.iny > 1).all()
    return plain, indexed


def test_indexed_runs_equal_plain_runs(monkeypatch):
    """Many random programs of every function set, in generated floors, a turned map and
    a bundled room: the indexed kernel gives the plain kernel's visits, steps, node counts
    and (for a sample) trajectories, bit for bit."""
    from test_evaluator_oracle import random_programs

    from islandgp.rooms.catalog import resolve_rooms
    from islandgp.rooms.indoor import indoor_room

    rooms = [indoor_room([22, k], size=(10, 20)) for k in range(2)]
    rooms += [rotated_map(math.pi / 6), *resolve_rooms("pillars-05")]
    grids = [build_grid(r) for r in rooms]
    programs = [parse(t) for t in random_programs(160, seed=17)]
    for behaviour in ("wall", "coverage"):
        plain, indexed = plain_and_indexed(grids, behaviour, monkeypatch)
        a = plain.evaluate(programs, record_visits=True)
        b = indexed.evaluate(programs, record_visits=True)
        assert np.array_equal(a.visited, b.visited)
        assert np.array_equal(a.room_steps, b.room_steps)
        assert np.array_equal(a.nodes, b.nodes)
        assert all(
            np.array_equal(x, y)
            for p, q in zip(a.visit_masks, b.visit_masks, strict=True)
            for x, y in zip(p, q, strict=True)
        )
    assert a.room_steps.sum() > 100_000
    for program in programs[::16]:
        for q in range(len(grids)):
            ta, tb = plain.trace(program, q), indexed.trace(program, q)
            assert np.array_equal(ta.x, tb.x) and np.array_equal(ta.y, tb.y)
            assert np.array_equal(ta.heading, tb.heading)


PROGRAMS = [
    "(IFLTE S09 S03 (IFLTE S00 S11 TL MF) (IFLTE S00 S01 TR MF))",
    "(PROGN2 MF (IFLTE S00 S03 TL (IFLTE S02 S10 MF TR)))",
    "(IMEM1 (PROGN2 TL (IMEM2 MF TL MF)) (IFLTE S02 S10 (PROGN2 MF TR) (PROGN2 MF TL)))",
    "(IFLTE S00 SS (PROGN2 MF TL) (IMEM2 MF TR MF))",
    "(PROGN2 (IMEM1 TR MF) (PROGN2 MB (IFLTE S06 S00 MF TL)))",
    "(PROGN2 (IMEM2 MF (IMEM2 TR MF MF) (IFLTE S01 S10 MB S01)) (PROGN2 (IFLTE MF TR MB SS)"
    " (IFLTE S06 S00 MF S05)))",
    "(IFLTE (IMEM1 (IFLTE S09 S03 S10 TR) (PROGN2 S00 MF)) (PROGN2 (PROGN2 MF S02) (IMEM1 TR S07))"
    " (PROGN2 (IMEM1 MF TR) (PROGN2 S00 MF)) (PROGN2 (PROGN2 S04 MF) (IFLTE S07 MB S05 S10)))",
]


def corner_start_room():
    """A room of 13 walls whose start lies exactly on a corner of the index's grid (and so
    on two cell boundaries), with walls on grid lines next to it."""
    walls = [*OUTER, [2.0, 1.0, 2.0, 5.0], [2.0, 5.0, 6.0, 5.0], [6.0, 1.0, 6.0, 4.0]]
    walls += [[3.0, 2.0, 5.0, 2.0], [3.5, 3.5, 4.5, 4.2], [0.5, 0.5, 1.5, 0.5]]
    walls += [along(6.5, 4.5, 4, 1.0), [7.0, 1.0, 7.0, 3.0], [4.0, 0.0, 4.0, 1.0]]
    built = Built(walls)
    assert built.index.cells > 1
    xs, ys = built.grid_lines()
    x, y = xs[9], ys[6]  # about (4.5, 3.0): between the walls, clear of them
    room = {"name": "corner-start", "walls": walls, "start": {"x": x, "y": y, "heading": 2}}
    return room, built


@pytest.mark.parametrize("behaviour", ["wall", "coverage"])
def test_start_on_an_index_cell_corner_matches_the_oracle(behaviour):
    room, built = corner_start_room()
    world = WorldSettings(budget=200)
    grid = build_grid(parse_room(room), world)
    ev = Evaluator([grid], behaviour, world)
    assert ev.rooms.inx[0] * ev.rooms.iny[0] > 1
    for text in PROGRAMS:
        want = oracle.run_room(text, room, behaviour, budget=200)
        tr = ev.trace(parse(text), 0)
        assert (tr.visited, tr.steps, tr.nodes) == (want["visited"], want["steps"], want["nodes"])
        assert [
            (float(a), float(b), int(c)) for a, b, c in zip(tr.x, tr.y, tr.heading, strict=True)
        ] == [(float(a), float(b), int(c)) for a, b, c in want["trajectory"]]


@pytest.mark.nojit
def test_indexed_kernel_logic_matches_the_oracle(monkeypatch):
    """The indexed branches of the kernel (forced on a small room) against the oracle;
    under NUMBA_DISABLE_JIT=1 this runs their Python source."""
    monkeypatch.setattr(spatial, "BRUTE_WALLS", 0)
    room, _ = corner_start_room()
    grid = build_grid(parse_room(room))
    for behaviour in ("wall", "coverage"):
        ev = Evaluator([grid], behaviour)
        assert ev.rooms.inx[0] * ev.rooms.iny[0] > 1
        res = ev.evaluate([parse(t) for t in PROGRAMS], record_visits=True)
        for k, text in enumerate(PROGRAMS):
            want = oracle.run_room(text, room, behaviour, budget=600)
            got = (int(res.visited[k, 0]), int(res.room_steps[k, 0]), int(res.nodes[k, 0]))
            assert got == (want["visited"], want["steps"], want["nodes"]), text


# --- the room grid's build (common/world/room.py) queries the same cell lists -----------------


@jit
def _plain_distances(cx, cy, walls):
    out = np.empty(cx.shape[0])
    for k in range(cx.shape[0]):
        out[k] = min_wall_distance(cx[k], cy[k], walls)
    return out


@jit
def _plain_links(cx, cy, ncols, nrows, free, walls, r):
    """(cell, right or up neighbour) pairs of free cells linked under every wall."""
    out = np.zeros((cx.shape[0], 2), dtype=np.bool_)
    for c in range(cx.shape[0]):
        i, j = c % ncols, c // ncols
        for s, n in enumerate((c + 1 if i + 1 < ncols else -1, c + ncols if j + 1 < nrows else -1)):
            if n < 0 or not (free[c] and free[n]):
                continue
            ok = True
            for w in range(walls.shape[0]):
                a = walls[w]
                if segment_wall_distance(cx[c], cy[c], cx[n], cy[n], a[0], a[1], a[2], a[3]) < r:
                    ok = False
                    break
            out[c, s] = ok
    return out


@jit
def _plain_open(cx, cy, cells, walls):
    """(cell index, heading) of every ray that hits no wall at all."""
    out = []
    for k in range(cells.shape[0]):
        for h in range(HEADINGS):
            hit = False
            for w in range(walls.shape[0]):
                a = walls[w]
                t = ray_wall(
                    cx[cells[k]],
                    cy[cells[k]],
                    DIRECTIONS[h, 0],
                    DIRECTIONS[h, 1],
                    a[0],
                    a[1],
                    a[2],
                    a[3],
                )
                if t >= 0.0:
                    hit = True
                    break
            if not hit:
                out.append(k * HEADINGS + h)
    return out


@jit
def _listed_links(cx, cy, ncols, nrows, free, walls, r, x0, y0, side, nx, ny, tol, cstart, cwall):
    """The same pairs, decided by the grid build's link test over its cell lists."""
    out = np.zeros((cx.shape[0], 2), dtype=np.bool_)
    for c in range(cx.shape[0]):
        i, j = c % ncols, c // ncols
        for s, n in enumerate((c + 1 if i + 1 < ncols else -1, c + ncols if j + 1 < nrows else -1)):
            if n >= 0 and free[c] and free[n]:
                out[c, s] = _link_clear(
                    cx[c], cy[c], cx[n], cy[n], walls, r, x0, y0, side, nx, ny, tol, cstart, cwall
                )
    return out


def _plain_reachable(grid, walls, r):
    links = _plain_links(grid.centre_x, grid.centre_y, grid.ncols, grid.nrows, grid.free, walls, r)
    seen = {grid.start_cell}
    todo = [grid.start_cell]
    while todo:
        c = todo.pop()
        nbrs = [(c + 1, links[c, 0]), (c + grid.ncols, links[c, 1])]
        if c % grid.ncols:
            nbrs.append((c - 1, links[c - 1, 0]))
        if c >= grid.ncols:
            nbrs.append((c - grid.ncols, links[c - grid.ncols, 1]))
        for n, linked in nbrs:
            if linked and n not in seen:
                seen.add(n)
                todo.append(n)
    mask = np.zeros(grid.cells, dtype=bool)
    mask[list(seen)] = True
    return mask


GRID_ROOMS = [
    "learning",
    "gen:indoor?count=6&seed=3&size=6-16&rough=0.15",
    "gen:indoor?count=4&seed=4&size=12-30",
    "gen:indoor?count=4&seed=5&size=6-16&diagonals=1",
]


@pytest.mark.parametrize("item", GRID_ROOMS)
def test_room_grid_equals_plain_loops_over_every_wall(item):
    """Wall distances, reachable cells and the open-room check of `build_grid`, which look
    only at the walls listed near each query, are bit for bit what loops over every wall
    give: rooms of 4 to 3,000 walls, diagonal walls, and a finer world."""
    from islandgp.rooms.catalog import resolve_rooms

    for room in resolve_rooms(item):
        for world in (WorldSettings(), WorldSettings(radius=0.1, cell_size=0.1, step_length=0.1)):
            grid = build_grid(room, world)
            walls = np.ascontiguousarray(room.walls)
            plain = _plain_distances(grid.centre_x, grid.centre_y, walls)
            assert np.array_equal(grid.wall_distance, plain), room.name
            links = (grid.centre_x, grid.centre_y, grid.ncols, grid.nrows, grid.free, walls)
            near = spatial.wall_cells(spatial.segments(walls))
            assert np.array_equal(
                _listed_links(*links, world.radius, *near), _plain_links(*links, world.radius)
            )
            assert np.array_equal(grid.reachable, _plain_reachable(grid, walls, world.radius))
            cells = np.flatnonzero(grid.reachable).astype(np.int64)
            assert _plain_open(grid.centre_x, grid.centre_y, cells, walls) == []


def test_room_grid_finds_the_same_first_open_ray_as_plain_loops():
    """Rooms with one wall taken away, some of them open: `build_grid` refuses exactly
    those whose plain loops find a ray that hits nothing, naming the same first cell and
    heading, and grids the rest as plain loops do."""
    from dataclasses import replace

    from islandgp.common.errors import RoomError
    from islandgp.rooms.catalog import resolve_rooms

    rng = np.random.default_rng(7)
    refused = 0
    for room in (
        resolve_rooms("gen:indoor?count=6&seed=9&size=6-16&rough=0.15") + resolve_rooms("pool")[:20]
    ):
        walls = np.delete(room.walls, rng.integers(len(room.walls)), axis=0)
        broken = replace(room, walls=walls, name=room.name + "-broken")
        world = WorldSettings()
        try:
            grid = build_grid(broken, world)
        except RoomError as exc:
            if "open room" not in str(exc):
                continue  # the start lost its clearance: not what this test is about
            refused += 1
            # the same first open ray, found by plain loops over the reachable cells
            free_grid = _free_grid(broken, world)
            reach = _plain_reachable(free_grid, walls, world.radius)
            cells = np.flatnonzero(reach).astype(np.int64)
            first = _plain_open(free_grid.centre_x, free_grid.centre_y, cells, walls)[0]
            c = int(cells[first // HEADINGS])
            assert f"cell ({c % free_grid.ncols}, {c // free_grid.ncols})" in str(exc)
            assert f"heading {first % HEADINGS} " in str(exc)
            continue
        cells = np.flatnonzero(grid.reachable).astype(np.int64)
        assert np.array_equal(grid.reachable, _plain_reachable(grid, walls, world.radius))
        assert _plain_open(grid.centre_x, grid.centre_y, cells, walls) == []
    assert refused >= 5


def _free_grid(room, world):
    """The cells, free mask and start of a room that build_grid refuses as open."""
    from types import SimpleNamespace

    g = world.cell_size
    xmin, ymin, xmax, ymax = room.bounds
    ncols, nrows = math.ceil((xmax - xmin) / g), math.ceil((ymax - ymin) / g)
    ii, jj = np.meshgrid(np.arange(ncols), np.arange(nrows))
    cx = (xmin + (ii.ravel() + 0.5) * g).astype(np.float64)
    cy = (ymin + (jj.ravel() + 0.5) * g).astype(np.float64)
    walls = np.ascontiguousarray(room.walls)
    free = _plain_distances(cx, cy, walls) >= world.radius
    start = math.floor((room.start_y - ymin) / g) * ncols + math.floor((room.start_x - xmin) / g)
    return SimpleNamespace(
        centre_x=cx,
        centre_y=cy,
        ncols=ncols,
        nrows=nrows,
        free=free,
        start_cell=start,
        cells=ncols * nrows,
    )


def test_a_link_blocked_by_a_wall_end_in_the_next_cell():
    """A link between two free cell centres that only a wall's end blocks, 0.17 m to the
    side of its middle and in the next cell of the lists (x = 2.545, the cell from 2.5 m):
    the listed test sees that cell too and blocks the link, as the plain loop does."""
    clutter = [[6.0 + 0.2 * k, 5.0, 6.1 + 0.2 * k, 5.0] for k in range(6)]
    walls = np.array(OUTER + clutter + [[2.545, 1.25, 4.0, 1.25]], dtype=np.float64)
    near = spatial.wall_cells(spatial.segments(walls))
    assert near.cell == 0.5 and near.nx > 5  # cells of 0.5 m from x = 0 (within the margin)
    link = (2.375, 1.125, 2.375, 1.375)
    assert min(segment_wall_distance(*link, *w) for w in walls) < RADIUS
    assert min(min_wall_distance(x, y, walls) for x, y in ((2.375, 1.125), (2.375, 1.375))) > RADIUS
    assert not _link_clear(*link, walls, RADIUS, *near)
    assert _link_clear(2.125, 1.125, 2.125, 1.375, walls, RADIUS, *near)
