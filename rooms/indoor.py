"""A seeded generator of building interiors that look like imported floor maps.

Why: controllers evolved on the bundled rooms (small, axis-aligned, walls on the 0.5 m
cell lattice) fail in real buildings, whose maps come from occupancy grids: walls at
arbitrary offsets, thick partitions seen as two faces, furniture and pillars as closed
loops, doors of every width, corridors and dead ends. Evolution can draw fresh rooms
from here every generation, so each room is cheap (tens of milliseconds at 10-20 m)
and the rooms vary widely:

    indoor_room(7)                          # one room, the same for the same seed
    indoor_room(7, size=(20, 40))           # a large floor: hundreds of walls
    indoor_rooms(10, seed=3)                # indoor-s3-000 .. indoor-s3-009

How: a floor is drawn as an occupancy raster of 0.05 m pixels (`PIXEL`), like a map
converted from a scan, and turned into walls exactly as `islandgp.rooms.occupancy`
imports a map: the boundary of the free region, merged into maximal collinear segments.
So walls are axis-aligned and sit on the pixel raster, not on the cell lattice (only
the bounding box's minimum corner, where the spec lays the grid, is at (0, 0)).

A floor mixes, at random per room: a building outline (rectangle, L, U, T, courtyard);
a recursive split into rooms with walls 0.1-0.3 m thick, corridors (1.1-2.4 m) with
offices along them, and open-plan halls; merged neighbours (L, T and U shaped rooms);
doors of varied width; alcoves and dead-end stubs cut into solid blocks; closed rooms
left solid; nested rooms inside halls; free-standing walls (straight or L), furniture
against walls and free-standing (closed loops of 4 walls), shelves and pillars; and
optionally a few rasterised diagonal corners (staircase runs of short walls).

Connectivity: rooms are joined by a random spanning tree of doors (corridors first),
plus office doors onto corridors and a few loops. A door narrower than ~0.95 m is
nudged along its wall so that some row of cell centres passes it at least r + 0.05 m
from both jambs (otherwise the grid could not link through it and the room behind it
would have no targets); free-standing things keep 0.8-1.2 m from everything else and
nothing stands in front of a door. A draw is kept only when it passes `build_grid`
(closed, start valid), has `wall` and `coverage` targets, its bounding box has the
drawn size, and at least `MIN_REACHABLE` of the free cells inside it are reachable from
the start; otherwise the same stream draws again (deterministic).

The start: a random cell centre at least 0.3 m from every wall, in the largest grid
component (the accepted one holds most free cells), with a random heading 0..11.

Parameters (all optional): `size` (lo, hi) metres for each side of the bounding box
(default 5-20; 3..60 allowed), `doors` (lo, hi) door widths in metres (default 0.7-2.0;
0.6..3.0), `clutter` (0..3, default 1: scales furniture, pillars and free walls),
`diagonals` (0..1, default 0.3: the chance of each of up to 3 diagonal corners), `linked`
(0..1, default 1: the chance that a door is nudged so that the grid links through it; a
door left where it fell may be too narrow for the grid, as in a real map, and the room
behind it then holds no targets though the robot can enter it; below 1 a floor needs
only `MIN_REACHABLE_UNLINKED` of its free cells reachable), `rough` (0..0.5, default 0:
the floor drawn as a rough scan shows it, see `_roughen`: ragged wall faces, specks
and small blobs of clutter, so a wall is many short segments as in a scanned map); and two
filters on what a floor holds, `walls` (lo, hi) and `targets` (lo, hi: wall-following
targets under the room's world), which draw again from the same stream until a floor
falls inside them (up to `MAX_FILTERED_ATTEMPTS` draws), so that a set can match the
statistics of a user's buildings: `size=(7, 15), walls=(18, 84), targets=(118, 156)` are
floors like the 12 real layouts of 7-15 m that the project's generalisation goal names.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from islandgp.common.errors import RoomError
from islandgp.common.world.room import Room, build_grid
from islandgp.rooms.indoor_furniture import chamfer, furnish
from islandgp.rooms.indoor_layout import (
    SplitPlan,
    alcoves,
    apply_cuts,
    connect,
    outline_cuts,
    split_spaces,
    touches_every_side,
)
from islandgp.rooms.indoor_params import (
    LATER,
    MAX_FILTERED_ATTEMPTS,
    SHAPES,
    SOURCE,
    STYLES,
    IndoorParams,
    Style,
    indoor_params,
)
from islandgp.rooms.indoor_raster import (
    CELL,
    HALF,
    PAD,
    PAD_HI,
    PER_M,
    START_BOX,
    TMAX,
    Floor,
    Reject,
    between,
    to_px,
    uniform_px,
)
from islandgp.rooms.occupancy import boundary_walls, free_regions

MIN_REACHABLE = 0.8


MIN_REACHABLE_UNLINKED = 0.4  # linked < 1 or rough > 0: cut-off rooms count as unreachable


MAX_ATTEMPTS = 60


# --- one room -------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class IndoorPlan:
    """A generated room and how it was drawn (for tests, pictures and reports)."""

    room: Room
    style: str
    shape: str
    features: dict[str, int]
    region: np.ndarray  # the free region's pixels (rows are y, upwards), footprint at PAD
    attempts: int
    reachable: float  # share of the free cells inside the region that are reachable


def _floor(rng, params: IndoorParams) -> tuple[Floor, Style, str]:
    """Draw one floor's raster: size, style, split, outline, openings, fittings."""
    lo, hi = params.size
    a = rng.uniform(lo, hi)
    b = rng.uniform(max(lo, a / 2.5), min(hi, a * 2.5))
    if rng.random() < 0.5:
        a, b = b, a
    lo_px, hi_px = math.ceil(lo * PER_M - 1e-9), math.floor(hi * PER_M + 1e-9)
    w, h = (min(max(to_px(v), lo_px), hi_px) for v in (a, b))
    fp = (PAD, PAD, PAD + w, PAD + h)
    shape_occ = np.ones((PAD + h + PAD_HI, PAD + w + PAD_HI), dtype=bool)
    floor = Floor(shape_occ, np.zeros_like(shape_occ), fp)
    style = STYLES[int(rng.integers(len(STYLES)))]
    t_lo = between(rng, 2, 4)
    plan = SplitPlan(
        style=style,
        min_room=uniform_px(rng, *style.min_room),
        leaf_area=rng.uniform(*style.leaf_area),
        walls=(t_lo, min(TMAX, t_lo + between(rng, 0, 2))),
    )
    split_spaces(rng, fp, plan, floor.spaces, 0, None)
    small = min(a, b) < 8.0
    weights = np.array([0.45, 0.3, 0.05, 0.1, 0.1] if small else [0.3, 0.25, 0.15, 0.15, 0.15])
    shape = SHAPES[int(rng.choice(len(SHAPES), p=weights / weights.sum()))]
    if shape == "courtyard" and min(a, b) < 15.0:
        shape = "U"
    cuts = outline_cuts(rng, fp, shape)
    if len(floor.spaces) > 1:
        apply_cuts(floor, cuts)
        for s in floor.spaces:
            if s.live and s.kind != "corridor" and rng.random() < style.solid:
                s.live = False
                floor.count("closed room")
    if not any(s.live for s in floor.spaces) or not touches_every_side(floor.spaces, fp):
        raise Reject("the outline lost a side")
    connect(rng, floor, params, style)
    if not touches_every_side(floor.spaces, fp):
        raise Reject("the connected part lost a side")
    if len(floor.spaces) == 1:  # one room: its outline is the building's (L, U, T)
        for c in cuts:
            floor.block(c)
    alcoves(rng, floor, style)
    for _ in range(int(rng.binomial(3, params.diagonals))):
        rooms = [s for s in floor.spaces if s.live and s.kind != "corridor"]
        s = rooms[int(rng.integers(len(rooms)))]
        if min(s.width, s.height) >= to_px(2.5) and chamfer(rng, floor, s.rect):
            floor.count("diagonal")
    furnish(rng, floor, params, plan)
    return floor, style, shape


def _start(rng, floor: Floor, region: np.ndarray, walls: np.ndarray, name: str, least: float):
    """A random start in the largest grid component, which must hold at least `least` of
    the free cells; (room, grid, reachable share)."""
    x0, y0, x1, y1 = floor.footprint
    ncols, nrows = -(-(x1 - x0) // CELL), -(-(y1 - y0) // CELL)
    cx = x0 + HALF + CELL * np.arange(ncols)
    cy = y0 + HALF + CELL * np.arange(nrows)
    inside = region[np.ix_(cy, cx)].ravel()  # cell centre (a pixel corner) in the region
    sat = np.zeros((region.shape[0] + 1, region.shape[1] + 1), dtype=np.int64)
    sat[1:, 1:] = region.cumsum(0).cumsum(1)
    ya, yb = cy - START_BOX, cy + START_BOX
    xa, xb = cx - START_BOX, cx + START_BOX
    box = sat[np.ix_(yb, xb)] - sat[np.ix_(ya, xb)] - sat[np.ix_(yb, xa)] + sat[np.ix_(ya, xa)]
    candidates = np.flatnonzero(box.ravel() == (2 * START_BOX) ** 2)
    if candidates.size == 0:
        raise Reject("no place for the start")
    tried = np.zeros(ncols * nrows, dtype=bool)
    for _ in range(3):
        left = candidates[~tried[candidates]]
        if left.size == 0:
            break
        c = int(left[int(rng.integers(left.size))])
        room = Room(
            name=name,
            walls=walls,
            start_x=(c % ncols) * 0.5 + 0.25,
            start_y=(c // ncols) * 0.5 + 0.25,
            start_heading=int(rng.integers(12)),
            source=name,
        )
        try:
            grid = build_grid(room)
        except RoomError as exc:
            raise Reject(str(exc)) from None
        if (grid.ncols, grid.nrows) != (ncols, nrows):
            raise Reject("the grid does not match the footprint")
        share = int((grid.reachable & inside).sum()) / max(1, int((grid.free & inside).sum()))
        if share >= least:
            return room, grid, share
        tried |= grid.reachable
    raise Reject("too little of the floor is reachable")


def _roughen(rng, floor: Floor, rough: float) -> None:
    """Draw the floor as a rough scan shows it, inside its footprint: small blobs of
    clutter (2 * rough per m^2, 0.1-0.4 m across) in the open, then twice each pixel of a
    wall face flipped with chance `rough` (bitten off or added), and specks in the open
    (rough / 300 of the free pixels)."""
    x0, y0, x1, y1 = floor.footprint
    occ = floor.occ[y0:y1, x0:x1]  # a view: changes land in the floor
    h, w = occ.shape
    ys, xs = np.arange(h)[:, None], np.arange(w)[None, :]
    for _ in range(int(rng.poisson(2.0 * rough * w * h / (PER_M * PER_M)))):
        cx, cy, radius = rng.uniform(0, w), rng.uniform(0, h), rng.uniform(1.0, 4.0)
        r = math.ceil(radius)
        ya, yb = max(0, int(cy) - r), min(h, int(cy) + r + 1)
        xa, xb = max(0, int(cx) - r), min(w, int(cx) + r + 1)
        disc = (xs[:, xa:xb] - cx) ** 2 + (ys[ya:yb] - cy) ** 2 <= radius * radius
        occ[ya:yb, xa:xb] |= disc
    for _ in range(2):
        edge = np.zeros_like(occ)
        edge[1:, :] |= occ[1:, :] != occ[:-1, :]
        edge[:-1, :] |= occ[1:, :] != occ[:-1, :]
        edge[:, 1:] |= occ[:, 1:] != occ[:, :-1]
        edge[:, :-1] |= occ[:, 1:] != occ[:, :-1]
        occ ^= edge & (rng.random(occ.shape) < rough)
    occ |= ~occ & (rng.random(occ.shape) < rough / 300.0)


def _seed_words(seed: int | Sequence[int]) -> list[int]:
    words: list = list(seed) if isinstance(seed, (list, tuple)) else [seed]
    if not words or any(isinstance(s, bool) or not isinstance(s, (int, np.integer)) for s in words):
        raise RoomError(SOURCE, f"seed must be an integer or a list of integers, got {seed!r}")
    if any(s < 0 for s in words):
        raise RoomError(SOURCE, f"seed must not be negative, got {seed!r}")
    return [int(s) for s in words]


def indoor_plan(seed: int | Sequence[int], *, name: str | None = None, **params) -> IndoorPlan:
    """Draw one floor from stream `seed` (redrawing from the same stream until one passes
    every check) and describe it; `indoor_room` returns just its room."""
    words = _seed_words(seed)
    p = indoor_params(**params)
    name = name or "indoor-" + "-".join(map(str, words))
    rng = np.random.default_rng(words)
    last = "no attempt"
    filtered = p.walls is not None or p.targets is not None
    attempts = MAX_FILTERED_ATTEMPTS if filtered else MAX_ATTEMPTS
    for attempt in range(1, attempts + 1):
        try:
            floor, style, shape = _floor(rng, p)
            if p.rough > 0.0:  # no draw at all while rough is 0
                _roughen(rng, floor, p.rough)
            labels, sizes = free_regions(~floor.occ)
            region = labels == int(np.argmax(sizes))
            ys, xs = np.nonzero(region)
            x0, y0, x1, y1 = floor.footprint
            if (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1) != (x0, y0, x1, y1):
                raise Reject("the free region does not span the footprint")
            corners = boundary_walls(region)
            walls = (corners - PAD).astype(np.float64) / PER_M
            plain = p.linked == 1.0 and p.rough == 0.0
            least = MIN_REACHABLE if plain else MIN_REACHABLE_UNLINKED
            room, grid, share = _start(rng, floor, region, walls, name, least)
            try:
                targets = int(grid.targets("wall").sum())
                grid.targets("coverage")
            except RoomError as exc:
                raise Reject(str(exc)) from None
            for key, count in (("walls", len(walls)), ("targets", targets)):
                bounds = getattr(p, key)
                if bounds is not None and not bounds[0] <= count <= bounds[1]:
                    raise Reject(f"{count} {key}, outside {bounds[0]:g}-{bounds[1]:g}")
            return IndoorPlan(room, style.name, shape, dict(floor.features), region, attempt, share)
        except Reject as exc:
            last = str(exc)
    raise RoomError(name, f"no valid room in {attempts} draws (last: {last})")


def indoor_room(seed: int | Sequence[int], *, name: str | None = None, **params) -> Room:
    """One generated floor as a `Room`: the same seed and parameters give the same room."""
    return indoor_plan(seed, name=name, **params).room


def params_tag(params: IndoorParams) -> str:
    """'' for the default parameters, else 6 hex digits that tell parameter sets apart."""
    if params == IndoorParams():
        return ""
    kept = ((k, v) for k, v in vars(params).items() if v is not None and LATER.get(k) != v)
    text = repr(sorted(kept))
    return hashlib.sha256(text.encode()).hexdigest()[:6]


def indoor_rooms(count: int, seed: int, **params) -> list[Room]:
    """`count` rooms named indoor-s<seed>-<k> (k = 000, 001, ...; with parameters other
    than the defaults indoor-s<seed>-<tag>-<k>, so two sets never share a name), room k
    drawn from stream [seed, k]: a longer list starts with the rooms of a shorter one."""
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
        raise RoomError(SOURCE, f"count must be a non-negative integer, got {count!r}")
    (s,) = _seed_words(seed)
    tag = params_tag(indoor_params(**params))
    prefix = f"indoor-s{s}-{tag}-" if tag else f"indoor-s{s}-"
    return [indoor_room([s, k], name=f"{prefix}{k:03d}", **params) for k in range(count)]
