"""Rooms: parsing and validating room files, and the grid of cells a room implies.

A `Room` is what the file says (walls and start). A `RoomGrid` is a room seen with a
given `WorldSettings`: cell grid, free and reachable cells, and the checks that depend
on the robot's size (start clearance, open rooms).
"""

from __future__ import annotations

import hashlib
import json
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from importlib.resources.abc import Traversable
from pathlib import Path

import numpy as np

from islandgp.common.errors import RoomError
from islandgp.common.jit import jit
from islandgp.common.world.behaviours import get_behaviour
from islandgp.common.world.geometry import (
    DIRECTIONS,
    HEADINGS,
    min_wall_distance,
    point_wall_distance,
    ray_wall,
    segment_wall_distance,
)
from islandgp.common.world.spatial import cell_range, segments, wall_cells
from islandgp.common.world.world_settings import WorldSettings

ROOM_KEYS = {"name", "walls", "start"}
MAX_COORDINATE = 1e6  # metres: a room a thousand kilometres across is a mistake
MAX_GRID_CELLS = 4_000_000  # cells of one room's grid (2000 x 2000)
MAX_WALLS = 100_000
START_KEYS = {"x", "y", "heading"}


@dataclass(frozen=True, eq=False)
class Room:
    """A room as its file describes it."""

    name: str
    walls: np.ndarray  # float64, shape (W, 4): x1, y1, x2, y2
    start_x: float
    start_y: float
    start_heading: int
    source: str = "<memory>"

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "walls": [[float(v) for v in w] for w in self.walls],
            "start": {"x": self.start_x, "y": self.start_y, "heading": self.start_heading},
        }

    @property
    def digest(self) -> str:
        """Content hash of walls and start (not the name): equal digests, equal worlds."""
        h = hashlib.sha256(np.ascontiguousarray(self.walls).tobytes())
        h.update(repr((self.start_x, self.start_y, self.start_heading)).encode())
        return h.hexdigest()[:16]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        w = self.walls
        return (
            float(min(w[:, 0].min(), w[:, 2].min())),
            float(min(w[:, 1].min(), w[:, 3].min())),
            float(max(w[:, 0].max(), w[:, 2].max())),
            float(max(w[:, 1].max(), w[:, 3].max())),
        )


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_keys(data: dict, want: set[str], source: str, where: str = "") -> None:
    missing = want - data.keys()
    if missing:
        raise RoomError(source, f"{where}missing key {sorted(missing)[0]!r}")
    unknown = data.keys() - want
    if unknown:
        raise RoomError(source, f"{where}unknown key {sorted(unknown)[0]!r}")


def _parse_walls(walls: object, source: str) -> np.ndarray:
    if not isinstance(walls, list):
        raise RoomError(source, "walls must be a list of [x1, y1, x2, y2]")
    if not walls:
        raise RoomError(source, "the room has no walls")
    if len(walls) > MAX_WALLS:
        raise RoomError(source, f"{len(walls)} walls, more than {MAX_WALLS}")
    for k, wall in enumerate(walls):
        if not (isinstance(wall, list) and len(wall) == 4 and all(map(_is_number, wall))):
            raise RoomError(source, f"wall {k} must be four numbers [x1, y1, x2, y2]")
        if not all(math.isfinite(v) for v in wall):
            raise RoomError(source, f"wall {k} has a coordinate that is not finite")
        if not all(abs(v) <= MAX_COORDINATE for v in wall):
            raise RoomError(source, f"wall {k} has a coordinate beyond {MAX_COORDINATE:g} m")
        if wall[0] == wall[2] and wall[1] == wall[3]:
            raise RoomError(source, f"wall {k} is degenerate (zero length)")
    return np.array(walls, dtype=np.float64).reshape(-1, 4)


def _parse_start(start: object, source: str) -> tuple[float, float, int]:
    if not isinstance(start, dict):
        raise RoomError(source, "start must be an object with x, y and heading")
    _check_keys(start, START_KEYS, source, "start: ")
    for key in ("x", "y"):
        if not _is_number(start[key]) or not math.isfinite(start[key]):
            raise RoomError(source, f"start.{key} must be a finite number")
    heading = start["heading"]
    if not isinstance(heading, int) or isinstance(heading, bool):
        raise RoomError(source, "start.heading must be an integer 0..11 (no fraction or exponent)")
    if not 0 <= heading < HEADINGS:
        raise RoomError(source, f"start.heading must be in 0..11, got {heading}")
    return float(start["x"]), float(start["y"]), heading


def parse_room(data: object, source: str = "<memory>") -> Room:
    """Check a decoded room file's structure and build a `Room` (no world checks yet)."""
    if not isinstance(data, dict):
        raise RoomError(source, "a room must be a JSON object")
    _check_keys(data, ROOM_KEYS, source)
    name = data["name"]
    if not isinstance(name, str):
        raise RoomError(source, f"name must be a string, got {type(name).__name__}")
    if not name.strip():
        raise RoomError(source, "name must not be empty")
    walls = _parse_walls(data["walls"], source)
    x, y, heading = _parse_start(data["start"], source)
    return Room(name=name, walls=walls, start_x=x, start_y=y, start_heading=heading, source=source)


def read_text(path: Path | Traversable, kind: str) -> str:
    """A user's file as UTF-8 text; a missing or unreadable one is a RoomError naming it
    ("no such {kind} file", "cannot read: ...")."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RoomError(str(path), f"no such {kind} file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RoomError(str(path), f"cannot read: {exc}") from None


def load_room(path: str | Path | Traversable) -> Room:
    """Read and parse a room file (a path, or package data); errors name the file."""
    if isinstance(path, str):
        path = Path(path)
    source = str(path)
    text = read_text(path, "room")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RoomError(source, f"not valid JSON: {exc.msg} at line {exc.lineno}") from None
    except RecursionError:
        raise RoomError(source, "not a room file: nested too deeply") from None
    return parse_room(data, source)


# --- compiled helpers for the grid (same geometry functions as the evaluator) -------------
#
# Each query looks only at the walls that `spatial.wall_cells` lists near it, and its
# answer is bit for bit the one a loop over every wall gives: a minimum over a superset
# of the walls that can attain it, an any-test over a superset of the walls that can
# pass it, or (rays) a "hit" found among a subset, with every wall tested where none is.


@jit
def _nearest_wall(px, py, walls, x0, y0, side, nx, ny, margin, cstart, cwall):
    """min_wall_distance(px, py, walls), searching rings of cells outward from p's."""
    ci = min(max(int(math.floor((px - x0) / side)), 0), nx - 1)
    cj = min(max(int(math.floor((py - y0) / side)), 0), ny - 1)
    best = math.inf
    ring = 0
    while True:
        i0, i1, j0, j1 = ci - ring, ci + ring, cj - ring, cj + ring
        for j in range(max(j0, 0), min(j1, ny - 1) + 1):
            edge = j == j0 or j == j1
            step = 1 if edge else max(i1 - i0, 1)
            for i in range(i0, i1 + 1, step):
                if i < 0 or i >= nx:
                    continue
                c = j * nx + i
                for q in range(cstart[c], cstart[c + 1]):
                    w = cwall[q]
                    d = point_wall_distance(
                        px, py, walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3]
                    )
                    if d < best:
                        best = d
        # a wall listed in none of these cells has no point in their box, so it is at
        # least `bound` away (sides at the grid's edge have no walls beyond them)
        bound = math.inf
        if i0 > 0:
            bound = min(bound, px - (x0 + i0 * side))
        if i1 < nx - 1:
            bound = min(bound, x0 + (i1 + 1) * side - px)
        if j0 > 0:
            bound = min(bound, py - (y0 + j0 * side))
        if j1 < ny - 1:
            bound = min(bound, y0 + (j1 + 1) * side - py)
        if bound == math.inf or best < bound - 4.0 * margin:
            return best
        ring += 1


@jit
def _cell_wall_distances(cx, cy, walls, x0, y0, side, nx, ny, margin, cstart, cwall):
    out = np.empty(cx.shape[0])
    for k in range(cx.shape[0]):
        out[k] = _nearest_wall(cx[k], cy[k], walls, x0, y0, side, nx, ny, margin, cstart, cwall)
    return out


@jit
def _link_clear(x1, y1, x2, y2, walls, r, x0, y0, side, nx, ny, margin, cstart, cwall):
    """No wall within r of the segment: the walls of the cells its r-box meets."""
    reach = r + 4.0 * margin
    i0 = cell_range(min(x1, x2), reach, x0, side, nx)[0]
    i1 = cell_range(max(x1, x2), reach, x0, side, nx)[1]
    j0 = cell_range(min(y1, y2), reach, y0, side, ny)[0]
    j1 = cell_range(max(y1, y2), reach, y0, side, ny)[1]
    for j in range(j0, j1 + 1):
        for i in range(i0, i1 + 1):
            c = j * nx + i
            for q in range(cstart[c], cstart[c + 1]):
                w = cwall[q]
                d = segment_wall_distance(
                    x1, y1, x2, y2, walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3]
                )
                if d < r:
                    return False
    return True


@jit
def _reachable(
    start, free, ncols, nrows, cx, cy, walls, r, x0, y0, side, nx, ny, margin, cstart, cwall
):
    seen = np.zeros(free.shape[0], dtype=np.bool_)
    queue = np.empty(free.shape[0], dtype=np.int64)
    seen[start] = True
    queue[0] = start
    head = 0
    tail = 1
    while head < tail:
        c = queue[head]
        head += 1
        i = c % ncols
        j = c // ncols
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            ni = i + di
            nj = j + dj
            if ni < 0 or nj < 0 or ni >= ncols or nj >= nrows:
                continue
            n = nj * ncols + ni
            if seen[n] or not free[n]:
                continue
            if _link_clear(
                cx[c], cy[c], cx[n], cy[n], walls, r, x0, y0, side, nx, ny, margin, cstart, cwall
            ):
                seen[n] = True
                queue[tail] = n
                tail += 1
    return seen


@jit
def _ray_hits(px, py, dx, dy, walls, first, last, order):
    for q in range(first, last):
        w = order[q]
        if ray_wall(px, py, dx, dy, walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3]) >= 0.0:
            return True
    return False


@jit
def _ray_hits_near(px, py, dx, dy, walls, x0, y0, side, nx, ny, cstart, cwall):
    """Whether a wall listed in a cell the ray crosses (walked cell by cell) is hit."""
    i = min(max(int(math.floor((px - x0) / side)), 0), nx - 1)
    j = min(max(int(math.floor((py - y0) / side)), 0), ny - 1)
    si = 1 if dx > 0.0 else -1
    sj = 1 if dy > 0.0 else -1
    tx = (x0 + (i + 1 if si > 0 else i) * side - px) / dx if dx != 0.0 else math.inf
    ty = (y0 + (j + 1 if sj > 0 else j) * side - py) / dy if dy != 0.0 else math.inf
    ddx = side / abs(dx) if dx != 0.0 else math.inf
    ddy = side / abs(dy) if dy != 0.0 else math.inf
    while 0 <= i < nx and 0 <= j < ny:
        c = j * nx + i
        if _ray_hits(px, py, dx, dy, walls, cstart[c], cstart[c + 1], cwall):
            return True
        if tx < ty:
            i += si
            tx += ddx
        else:
            j += sj
            ty += ddy
    return False


@jit
def _first_open_ray(cells, cx, cy, walls, directions, x0, y0, side, nx, ny, cstart, cwall):
    """Index into `cells` * 12 + direction of the first ray that hits nothing, or -1."""
    every = np.arange(walls.shape[0])
    for k in range(cells.shape[0]):
        c = cells[k]
        for h in range(directions.shape[0]):
            dx, dy = directions[h, 0], directions[h, 1]
            if _ray_hits_near(cx[c], cy[c], dx, dy, walls, x0, y0, side, nx, ny, cstart, cwall):
                continue
            if not _ray_hits(cx[c], cy[c], dx, dy, walls, 0, walls.shape[0], every):
                return k * directions.shape[0] + h
    return -1


@dataclass(frozen=True, eq=False)
class RoomGrid:
    """A room seen with world settings: its cells, which are free and which reachable."""

    room: Room
    world: WorldSettings
    xmin: float
    ymin: float
    ncols: int
    nrows: int
    centre_x: np.ndarray  # per cell (flat index j * ncols + i)
    centre_y: np.ndarray
    wall_distance: np.ndarray  # centre to nearest wall
    free: np.ndarray
    reachable: np.ndarray
    start_cell: int
    _targets: dict = field(default_factory=dict, repr=False)

    @property
    def cells(self) -> int:
        return self.ncols * self.nrows

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        g = self.world.cell_size
        return math.floor((x - self.xmin) / g), math.floor((y - self.ymin) / g)

    def targets(self, behaviour: str) -> np.ndarray:
        """Boolean mask of target cells for a registered behaviour (cached)."""

        spec = get_behaviour(behaviour)
        if spec.name not in self._targets:
            mask = np.asarray(spec.mark_targets(self), dtype=np.bool_)
            if mask.shape != (self.cells,):
                raise ValueError(f"behaviour {spec.name} returned a mask of shape {mask.shape}")
            mask = mask & self.reachable
            if not mask.any():
                raise RoomError(self.room.source, f"no targets for behaviour {spec.name!r}")
            self._targets[spec.name] = mask
        return self._targets[spec.name]


GRID_CACHE = 64  # grids kept for the next caller (a generated room is gridded when drawn)
_grids: OrderedDict[tuple, RoomGrid] = OrderedDict()
_grids_lock = threading.Lock()


def build_grid(room: Room, world: WorldSettings | None = None) -> RoomGrid:
    """Lay the grid over a room and run the checks that depend on the world settings.

    The last `GRID_CACHE` grids are kept, keyed by the room's name, source and content
    and the world: the generator grids a floor to check it, and a run grids the same
    floor again when it draws it (grids are never changed once built)."""
    world = world or WorldSettings()
    key = (room.name, room.source, room.digest, world)
    with _grids_lock:
        grid = _grids.get(key)
        if grid is not None:
            _grids.move_to_end(key)
            return grid
    grid = _build_grid(room, world)
    with _grids_lock:
        _grids[key] = grid
        while len(_grids) > GRID_CACHE:
            _grids.popitem(last=False)
    return grid


def _build_grid(room: Room, world: WorldSettings) -> RoomGrid:
    r, g = world.radius, world.cell_size
    src = room.source
    xmin, ymin, xmax, ymax = room.bounds
    ncols = max(1, math.ceil((xmax - xmin) / g))
    nrows = max(1, math.ceil((ymax - ymin) / g))
    if ncols * nrows > MAX_GRID_CELLS:
        raise RoomError(
            src,
            f"a grid of {ncols} x {nrows} cells of {g} m, more than {MAX_GRID_CELLS} "
            "(a larger cell_size, or a smaller room)",
        )
    ii, jj = np.meshgrid(np.arange(ncols), np.arange(nrows))
    cx = (xmin + (ii.ravel() + 0.5) * g).astype(np.float64)
    cy = (ymin + (jj.ravel() + 0.5) * g).astype(np.float64)
    walls = np.ascontiguousarray(room.walls)
    near = wall_cells(segments(walls))
    x0, y0, side, nx, ny, margin, cstart, cwall = near
    dist = _cell_wall_distances(cx, cy, walls, *near)
    free = dist >= r
    sx, sy = room.start_x, room.start_y
    clearance = min_wall_distance(sx, sy, walls)
    if clearance < r:
        raise RoomError(
            src, f"start ({sx}, {sy}) is {clearance:.4g} m from a wall, less than r = {r}"
        )
    si, sj = math.floor((sx - xmin) / g), math.floor((sy - ymin) / g)
    if not (0 <= si < ncols and 0 <= sj < nrows):
        raise RoomError(src, f"start ({sx}, {sy}) lies outside the walls' bounding box")
    start_cell = sj * ncols + si
    if not free[start_cell]:
        raise RoomError(
            src, f"start cell ({si}, {sj}) is not free (its centre is within r of a wall)"
        )
    reachable = _reachable(start_cell, free, ncols, nrows, cx, cy, walls, r, *near)
    cells = np.flatnonzero(reachable).astype(np.int64)
    bad = _first_open_ray(cells, cx, cy, walls, DIRECTIONS, x0, y0, side, nx, ny, cstart, cwall)
    if bad >= 0:
        c = int(cells[bad // HEADINGS])
        raise RoomError(
            src,
            f"open room: from the centre of reachable cell ({c % ncols}, {c // ncols}) "
            f"the ray at heading {bad % HEADINGS} hits no wall",
        )
    return RoomGrid(
        room=room,
        world=world,
        xmin=xmin,
        ymin=ymin,
        ncols=ncols,
        nrows=nrows,
        centre_x=cx,
        centre_y=cy,
        wall_distance=dist,
        free=free,
        reachable=reachable,
        start_cell=start_cell,
    )
