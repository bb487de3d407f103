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
from dataclasses import dataclass, field

import numpy as np

from islandgp.common.errors import RoomError
from islandgp.common.world.room import Room, build_grid
from islandgp.rooms.occupancy import boundary_walls, free_regions

PIXEL = 0.05  # metres per raster pixel (an occupancy-grid pixel)
PER_M = 20  # pixels per metre
CELL = 10  # pixels per spec grid cell (0.5 m)
HALF = 5  # pixels from a cell's edge to its centre
JAMB = 5  # a grid link through a door keeps this many pixels (r + 0.05 m) from the jambs
MARGIN = 2  # doors keep this many pixels from the ends of the wall they are cut into
PAD = 2  # blocked pixels around the footprint (below and left)
PAD_HI = CELL + PAD  # above and right: room for the start test's box
TMAX = 6  # thickest wall (pixels)
MIN_OVERLAP = 2 * MARGIN + 2 * JAMB + CELL - 1  # shortest shared wall that can hold a door
APPROACH = 24  # pixels in front of a door (each side) kept free of furniture
START_BOX = 6  # the start's cell centre has this many free pixels all around (0.3 m)
MIN_REACHABLE = 0.8
MIN_REACHABLE_UNLINKED = 0.4  # linked < 1 or rough > 0: cut-off rooms count as unreachable
MAX_ATTEMPTS = 60
SOURCE = "gen:indoor"

Rect = tuple[int, int, int, int]  # x0, y0, x1, y1 in raster pixels, half-open


class Reject(Exception):
    """This draw does not give a good room; draw again from the same stream."""


# --- parameters --------------------------------------------------------------------------


@dataclass(frozen=True)
class IndoorParams:
    """What a caller may choose; everything else is drawn per room."""

    size: tuple[float, float] = (5.0, 20.0)
    doors: tuple[float, float] = (0.7, 2.0)
    clutter: float = 1.0
    diagonals: float = 0.3
    walls: tuple[float, float] | None = None  # keep only floors of lo..hi walls
    targets: tuple[float, float] | None = None  # ... of lo..hi wall-following targets
    linked: float = 1.0  # chance that a door is nudged so that the grid links through it
    rough: float = 0.0  # drawn as a rough scan: ragged wall faces, specks, small blobs


# parameters added after sets were published: left out of a set's tag at their default,
# so that the rooms of every older set keep their names
LATER = {"linked": 1.0, "rough": 0.0}


PARAM_LIMITS = {"size": (3.0, 60.0), "doors": (0.6, 3.0), "clutter": (0.0, 3.0)}
PARAM_LIMITS["diagonals"] = (0.0, 1.0)
PARAM_LIMITS["linked"] = (0.0, 1.0)
PARAM_LIMITS["rough"] = (0.0, 0.5)
PARAM_LIMITS["walls"] = (1.0, 100_000.0)
PARAM_LIMITS["targets"] = (1.0, 100_000.0)
COUNTED = ("walls", "targets")  # filters on what a drawn floor holds, not on how it is drawn
RANGED = ("size", "doors", *COUNTED)  # the parameters given as a lo..hi range
MAX_FILTERED_ATTEMPTS = 300  # a draw that fails a filter is drawn again, this many times


def _finite(value: object) -> bool:
    return (
        isinstance(value, (int, float, np.integer, np.floating))
        and not isinstance(value, bool)
        and math.isfinite(value)
    )


def indoor_params(**params) -> IndoorParams:
    """Check and complete generator parameters (RoomError naming the bad one)."""
    known = IndoorParams.__dataclass_fields__
    values: dict[str, float | tuple[float, float]] = {}
    for key, value in params.items():
        if key not in known:
            raise RoomError(SOURCE, f"unknown parameter {key!r} (known: {', '.join(known)})")
        lo, hi = PARAM_LIMITS[key]
        if key in RANGED:
            pair = (value, value) if _finite(value) else value
            if not (isinstance(pair, (tuple, list)) and len(pair) == 2 and all(map(_finite, pair))):
                raise RoomError(SOURCE, f"{key} must be a number or (lo, hi), got {value!r}")
            a, b = float(pair[0]), float(pair[1])
            if not lo <= a <= b <= hi:
                raise RoomError(SOURCE, f"{key} must satisfy {lo} <= lo <= hi <= {hi}, got {a}-{b}")
            if key in COUNTED:
                if math.ceil(a) > math.floor(b):
                    raise RoomError(SOURCE, f"{key} {a}-{b} holds no whole number")
            elif math.ceil(a * PER_M - 1e-9) > math.floor(b * PER_M + 1e-9):
                raise RoomError(SOURCE, f"{key} {a}-{b} holds no multiple of {PIXEL} m")
            values[key] = (a, b)
        else:
            if not _finite(value) or not lo <= float(value) <= hi:
                raise RoomError(SOURCE, f"{key} must be a number in {lo}..{hi}, got {value!r}")
            values[key] = float(value)
    return IndoorParams(**values)  # type: ignore[arg-type]  # each key has its own kind


# --- styles ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Style:
    """How one kind of building is split and furnished."""

    name: str
    min_room: tuple[float, float]  # metres: no room narrower than this (drawn per building)
    leaf_area: tuple[float, float]  # m^2: a space this small is not split further
    corridor: tuple[float, float, float]  # chance of a corridor split at depth 0, 1, deeper
    hall: float  # chance a space of at most hall_area m^2 stays an open hall
    hall_area: float
    merge: float  # chance two neighbouring rooms are merged into one shape
    alcove: float  # chance a room cuts an alcove into a neighbouring solid block
    solid: float  # chance a room is left solid (a closed room, a shaft)


STYLES = (
    Style("offices", (2.2, 3.0), (9.0, 22.0), (0.9, 0.5, 0.15), 0.08, 80.0, 0.06, 0.3, 0.05),
    Style("apartment", (2.0, 2.8), (8.0, 24.0), (0.3, 0.2, 0.05), 0.1, 50.0, 0.15, 0.35, 0.05),
    Style("open-plan", (3.0, 4.0), (50.0, 250.0), (0.2, 0.05, 0.0), 0.6, 400.0, 0.1, 0.3, 0.03),
    Style("mixed", (2.2, 3.2), (12.0, 60.0), (0.5, 0.3, 0.1), 0.3, 150.0, 0.1, 0.3, 0.05),
)
SHAPES = ("rect", "L", "U", "T", "courtyard")


@dataclass
class Space:
    """A free rectangle of the floor: a room, a corridor or a hall."""

    rect: Rect
    kind: str  # room | corridor | hall
    live: bool = True

    @property
    def width(self) -> int:
        return self.rect[2] - self.rect[0]

    @property
    def height(self) -> int:
        return self.rect[3] - self.rect[1]

    @property
    def area_m2(self) -> float:
        return self.width * self.height / (PER_M * PER_M)


@dataclass
class Floor:
    """The raster being drawn and what is known about it."""

    occ: np.ndarray  # True: blocked (rows are y, upwards)
    reserved: np.ndarray  # True: keep free of furniture (in front of doors and openings)
    footprint: Rect
    spaces: list[Space] = field(default_factory=list)
    features: dict[str, int] = field(default_factory=dict)

    def count(self, feature: str, n: int = 1) -> None:
        self.features[feature] = self.features.get(feature, 0) + n

    def carve(self, r: Rect) -> None:
        self.occ[r[1] : r[3], r[0] : r[2]] = False

    def block(self, r: Rect) -> None:
        self.occ[r[1] : r[3], r[0] : r[2]] = True

    def reserve(self, r: Rect) -> None:
        x0, y0, x1, y1 = r
        self.reserved[max(y0, 0) : max(y1, 0), max(x0, 0) : max(x1, 0)] = True

    def any_blocked(self, r: Rect) -> bool:
        return bool(self.occ[r[1] : r[3], r[0] : r[2]].any())

    def any_reserved(self, r: Rect) -> bool:
        return bool(self.reserved[r[1] : r[3], r[0] : r[2]].any())


def _px(metres: float) -> int:
    return int(round(metres * PER_M))


def _uniform_px(rng, lo_m: float, hi_m: float) -> int:
    return _px(rng.uniform(lo_m, hi_m))


def _between(rng, lo: int, hi: int) -> int:
    if hi < lo:
        raise Reject(f"empty range {lo}..{hi}")
    return int(rng.integers(lo, hi + 1))


def _grow(r: Rect, d: int) -> Rect:
    return r[0] - d, r[1] - d, r[2] + d, r[3] + d


def _clip(r: Rect, to: Rect) -> Rect:
    return max(r[0], to[0]), max(r[1], to[1]), min(r[2], to[2]), min(r[3], to[3])


def _within(r: Rect, to: Rect) -> bool:
    return r[0] >= to[0] and r[1] >= to[1] and r[2] <= to[2] and r[3] <= to[3]


# --- splitting the footprint into spaces ----------------------------------------------------


@dataclass
class _Plan:
    style: Style
    min_room: int
    leaf_area: float
    walls: tuple[int, int]  # thinnest and thickest inner wall, pixels


def _split(rng, rect: Rect, plan: _Plan, out: list[Space], depth: int, across: str | None):
    """Recursive split: a wall (or a corridor between two walls) across the longer side.
    `across` is the axis a strip beside a corridor is cut along (offices in a row)."""
    x0, y0, x1, y1 = rect
    w, h = x1 - x0, y1 - y0
    st, mr = plan.style, plan.min_room
    t = _between(rng, *plan.walls)
    area = w * h / (PER_M * PER_M)
    can = {"x": w >= 2 * mr + t, "y": h >= 2 * mr + t}
    hall = "hall" if area >= 30.0 else "room"
    if not (can["x"] or can["y"]) or area <= plan.leaf_area * rng.uniform(0.5, 1.5):
        out.append(Space(rect, hall))
        return
    if depth > 0 and area <= st.hall_area and rng.random() < st.hall:
        out.append(Space(rect, "hall"))
        return
    if across is not None and can[across] and rng.random() < 0.9:
        axis = across
    elif can["x"] and can["y"]:
        longer = "x" if w >= h else "y"
        axis = longer if rng.random() < 0.8 else ("y" if longer == "x" else "x")
    else:
        axis = "x" if can["x"] else "y"
    lo, length = (x0, w) if axis == "x" else (y0, h)
    cw = _uniform_px(rng, 1.1, 2.4)
    chance = st.corridor[min(depth, 2)]
    row = max(mr, _px(3.0))  # offices along a corridor are at least 3 m deep
    if across is None and rng.random() < chance and length >= 2 * row + 2 * t + cw:
        at = lo + _between(rng, row, length - row - 2 * t - cw)
        cuts = [(lo, at), (at + t, at + t + cw), (at + 2 * t + cw, lo + length)]
        other = "y" if axis == "x" else "x"
        for k, (a, b) in enumerate(cuts):
            sub = (a, y0, b, y1) if axis == "x" else (x0, a, x1, b)
            if k == 1:
                out.append(Space(sub, "corridor"))
            else:
                _split(rng, sub, plan, out, depth + 1, other)
        return
    at = lo + _between(rng, mr, length - mr - t)
    for a, b in ((lo, at), (at + t, lo + length)):
        sub = (a, y0, b, y1) if axis == "x" else (x0, a, x1, b)
        _split(rng, sub, plan, out, depth + 1, across)


# --- the outline: solid parts of the footprint ---------------------------------------------


def _cuts(rng, fp: Rect, shape: str) -> list[Rect]:
    """Rectangles of the footprint left solid to give the outline its shape."""
    x0, y0, x1, y1 = fp
    w, h = x1 - x0, y1 - y0

    def part(n: int, lo: float, hi: float) -> int:
        return int(n * rng.uniform(lo, hi))

    if shape == "L":
        cw, ch = part(w, 0.3, 0.6), part(h, 0.3, 0.6)
        cx = x0 if rng.random() < 0.5 else x1 - cw
        cy = y0 if rng.random() < 0.5 else y1 - ch
        return [(cx, cy, cx + cw, cy + ch)]
    if shape == "U":
        if rng.random() < 0.5:  # notch in the bottom or top side
            cw, ch = part(w, 0.25, 0.45), part(h, 0.3, 0.55)
            cx = x0 + part(w - cw, 0.3, 0.7)
            cy = y0 if rng.random() < 0.5 else y1 - ch
        else:
            cw, ch = part(w, 0.3, 0.55), part(h, 0.25, 0.45)
            cy = y0 + part(h - ch, 0.3, 0.7)
            cx = x0 if rng.random() < 0.5 else x1 - cw
        return [(cx, cy, cx + cw, cy + ch)]
    if shape == "T":
        cw, ch = part(w, 0.25, 0.4), part(h, 0.3, 0.55)
        cy = y0 if rng.random() < 0.5 else y1 - ch
        return [(x0, cy, x0 + cw, cy + ch), (x1 - cw, cy, x1, cy + ch)]
    if shape == "courtyard":
        cw, ch = part(w, 0.25, 0.4), part(h, 0.25, 0.4)
        cx, cy = x0 + (w - cw) // 2, y0 + (h - ch) // 2
        return [(cx, cy, cx + cw, cy + ch)]
    return []


def _inside(px: float, py: float, r: Rect) -> bool:
    return r[0] <= px < r[2] and r[1] <= py < r[3]


def _apply_cuts(floor: Floor, cuts: list[Rect]) -> None:
    """Spaces whose centre lies in a cut become solid; a corridor reaching into one is
    shortened to end at the cut (a dead end), or left whole if the cut is mid-way."""
    for s in floor.spaces:
        x0, y0, x1, y1 = s.rect
        for c in cuts:
            if s.kind != "corridor":
                if _inside((x0 + x1) / 2, (y0 + y1) / 2, c):
                    s.live = False
                continue
            along_x = s.width >= s.height
            mid = (y0 + y1) / 2 if along_x else (x0 + x1) / 2
            lo_end = _inside(x0, mid, c) if along_x else _inside(mid, y0, c)
            hi_end = _inside(x1 - 1, mid, c) if along_x else _inside(mid, y1 - 1, c)
            if lo_end == hi_end:
                if lo_end:
                    s.live = False
                continue
            if along_x:
                x0, x1 = (c[2], x1) if lo_end else (x0, c[0])
            else:
                y0, y1 = (c[3], y1) if lo_end else (y0, c[1])
            if max(x1 - x0, y1 - y0) < _px(2.0):
                s.live = False
            else:
                s.rect = (x0, y0, x1, y1)
                floor.count("dead-end corridor")


def _touches_every_side(spaces: list[Space], fp: Rect) -> bool:
    live = [s.rect for s in spaces if s.live]
    return (
        any(r[0] == fp[0] for r in live)
        and any(r[1] == fp[1] for r in live)
        and any(r[2] == fp[2] for r in live)
        and any(r[3] == fp[3] for r in live)
    )


# --- doors, merges and alcoves ----------------------------------------------------------------


@dataclass(frozen=True)
class Contact:
    """Two spaces on either side of one wall: the wall's gap and their shared interval."""

    a: int
    b: int
    axis: str  # "x": the wall is vertical (a gap in x), the opening spans y; "y": the reverse
    g0: int
    g1: int
    o0: int
    o1: int

    def opening(self, d0: int, d1: int) -> Rect:
        if self.axis == "x":
            return self.g0, d0, self.g1, d1
        return d0, self.g0, d1, self.g1


def _contact(i: int, a: Rect, j: int, b: Rect) -> Contact | None:
    for axis, (lo_a, hi_a, lo_b, hi_b), (s_a0, s_a1, s_b0, s_b1) in (
        ("x", (a[0], a[2], b[0], b[2]), (a[1], a[3], b[1], b[3])),
        ("y", (a[1], a[3], b[1], b[3]), (a[0], a[2], b[0], b[2])),
    ):
        if hi_a < lo_b <= hi_a + TMAX:
            g0, g1 = hi_a, lo_b
        elif hi_b < lo_a <= hi_b + TMAX:
            g0, g1 = hi_b, lo_a
        else:
            continue
        o0, o1 = max(s_a0, s_b0), min(s_a1, s_b1)
        if o1 - o0 >= MIN_OVERLAP:
            return Contact(i, j, axis, g0, g1, o0, o1)
    return None


def _contacts(spaces: list[Space], live: bool | None) -> list[Contact]:
    """Contacts between live spaces (live=True), or live spaces and solid ones (None)."""
    out = []
    for i, a in enumerate(spaces):
        if not a.live:
            continue
        for j in range(i + 1 if live else 0, len(spaces)):
            b = spaces[j]
            if j == i or b.live != bool(live):
                continue
            c = _contact(i, a.rect, j, b.rect)
            if c is not None:
                out.append(c)
    return out


def _opening_at(
    rng, lo: int, hi: int, width: int, lattice: int, linked: float = 1.0
) -> tuple[int, int]:
    """An opening [d0, d0 + width) within [lo, hi], placed at random, then nudged (and if
    need be widened) until a row of cell centres (at `lattice` mod CELL) passes it at least
    JAMB pixels from both ends; with chance 1 - `linked` it stays where it fell, as a real
    map's door does (a narrow one may then not let the grid link through)."""

    def passes(d0: int, w: int) -> bool:
        c = d0 + JAMB + (lattice - d0 - JAMB) % CELL
        return c <= d0 + w - JAMB

    width = min(width, hi - lo)
    if linked < 1.0 and rng.random() >= linked:  # no draw at all while linked is 1
        d0 = _between(rng, lo, hi - width)
        return d0, d0 + width
    for w in (width, hi - lo):
        d0 = _between(rng, lo, hi - w)
        if passes(d0, w):
            return d0, d0 + w
        fits = [p for p in range(lo, hi - w + 1) if passes(p, w)]
        if fits:
            p = min(fits, key=lambda p: (abs(p - d0), p))
            return p, p + w
    raise Reject("no opening fits")


def _door_width(rng, doors: tuple[float, float]) -> int:
    lo, hi = doors
    if rng.random() < 0.7:  # most doors are single doors
        hi = max(lo, min(hi, 1.1))
    return max(2 * JAMB + 2, _uniform_px(rng, lo, hi))


def _lattice(c: Contact, fp: Rect) -> int:
    """Where cell centres lie along the opening's axis (the grid starts at the footprint)."""
    return (fp[1] if c.axis == "x" else fp[0]) + HALF


def _open(floor: Floor, c: Contact, d0: int, d1: int, depth: int = APPROACH) -> None:
    """Cut an opening through a wall and keep the floor in front of it free."""
    floor.carve(c.opening(d0, d1))
    if c.axis == "x":
        floor.reserve((c.g0 - depth, d0 - 6, c.g1 + depth, d1 + 6))
    else:
        floor.reserve((d0 - 6, c.g0 - depth, d1 + 6, c.g1 + depth))


class _Union:
    def __init__(self, n: int) -> None:
        self.parent = list(range(n))

    def find(self, a: int) -> int:
        while self.parent[a] != a:
            self.parent[a] = self.parent[self.parent[a]]
            a = self.parent[a]
        return a

    def join(self, a: int, b: int) -> bool:
        ra, rb = self.find(a), self.find(b)
        if ra == rb:
            return False
        self.parent[max(ra, rb)] = min(ra, rb)
        return True


def _corridor(spaces: list[Space], c: Contact) -> bool:
    return "corridor" in (spaces[c.a].kind, spaces[c.b].kind)


def _links(rng, spaces: list[Space], style: Style) -> tuple[list[tuple[Contact, str]], _Union]:
    """Which walls get an opening: merges, then a random spanning tree of doors (corridor
    doors first), then office doors onto corridors and a few loops."""
    contacts = _contacts(spaces, live=True)
    union = _Union(len(spaces))
    chosen: list[tuple[Contact, str]] = []
    for c in contacts:
        if not _corridor(spaces, c) and rng.random() < style.merge and union.join(c.a, c.b):
            chosen.append((c, "merge"))
    weights = rng.random(len(contacts)) * [0.3 if _corridor(spaces, c) else 1.0 for c in contacts]
    for k in np.argsort(weights, kind="stable"):
        c = contacts[int(k)]
        if union.join(c.a, c.b):
            chosen.append((c, "door"))
    tree = {(c.a, c.b) for c, _ in chosen}
    for c in contacts:
        extra = 0.85 if _corridor(spaces, c) else 0.12
        if (c.a, c.b) not in tree and rng.random() < extra:
            chosen.append((c, "door"))
    return chosen, union


def _keep_largest(floor: Floor, union: _Union) -> None:
    """Spaces outside the linked group with the most area stay solid (closed rooms)."""
    area: dict[int, float] = {}
    for i, s in enumerate(floor.spaces):
        if s.live:
            area[union.find(i)] = area.get(union.find(i), 0.0) + s.area_m2
    keep = max(sorted(area), key=lambda root: area[root])
    for i, s in enumerate(floor.spaces):
        if s.live and union.find(i) != keep:
            s.live = False
            floor.count("closed room")


def _connect(rng, floor: Floor, params: IndoorParams, style: Style) -> None:
    """Carve the live spaces and the openings between them."""
    spaces, fp = floor.spaces, floor.footprint
    chosen, union = _links(rng, spaces, style)
    _keep_largest(floor, union)
    for s in spaces:
        if s.live:
            floor.carve(s.rect)
    for c, what in chosen:
        if not (spaces[c.a].live and spaces[c.b].live):
            continue
        lo, hi = c.o0 + MARGIN, c.o1 - MARGIN
        if what == "merge":
            stub = _uniform_px(rng, 0.3, 1.0)
            if rng.random() < 0.5 and hi - lo - 2 * stub >= MIN_OVERLAP:
                lo, hi = lo + stub, hi - stub  # a wide opening between wall stubs
            else:
                lo, hi = c.o0, c.o1  # one room of two rectangles (L, T, U)
            _open(floor, c, lo, hi)
            floor.count("merged rooms")
        else:
            width = _door_width(rng, params.doors)
            d0, d1 = _opening_at(rng, lo, hi, width, _lattice(c, fp), params.linked)
            _open(floor, c, d0, d1)
            floor.count("door")


def _alcoves(rng, floor: Floor, style: Style) -> None:
    """Niches and dead-end stubs cut from a live space into a neighbouring solid block."""
    spaces, fp = floor.spaces, floor.footprint
    for c in _contacts(spaces, live=None):
        if rng.random() >= style.alcove:
            continue
        solid = spaces[c.b]
        width = _uniform_px(rng, 0.8, 2.5)
        d0, d1 = _opening_at(rng, c.o0 + MARGIN, c.o1 - MARGIN, width, _lattice(c, fp))
        deep = _uniform_px(rng, 0.5, 3.0 if d1 - d0 < _px(1.5) else 1.5)
        sr = solid.rect
        if c.axis == "x":
            if sr[0] >= c.g1:  # the solid block lies to the right
                niche = (c.g1, d0, min(c.g1 + deep, sr[2]), d1)
            else:
                niche = (max(c.g0 - deep, sr[0]), d0, c.g0, d1)
        else:
            if sr[1] >= c.g1:
                niche = (d0, c.g1, d1, min(c.g1 + deep, sr[3]))
            else:
                niche = (d0, max(c.g0 - deep, sr[1]), d1, c.g0)
        if min(niche[2] - niche[0], niche[3] - niche[1]) < _px(0.5):
            continue
        if not floor.occ[niche[1] : niche[3], niche[0] : niche[2]].all():
            continue
        around = _clip(_grow(niche, 2), sr)
        if not floor.occ[around[1] : around[3], around[0] : around[2]].all():
            continue
        floor.carve(niche)
        _open(floor, c, d0, d1)
        floor.count("dead end" if deep >= _px(1.5) else "alcove")


# --- furniture, pillars, free-standing walls, nested rooms, diagonals ----------------------


def _fits_free(floor: Floor, r: Rect, space: Rect, clear: int) -> bool:
    """A free-standing block: `clear` pixels from the space's walls and from everything."""
    halo = _grow(r, clear)
    return _within(halo, space) and not floor.any_blocked(halo) and not floor.any_reserved(r)


def _fits_flush(floor: Floor, r: Rect, space: Rect, clear: int) -> bool:
    """A block against the space's walls: `clear` pixels from everything else."""
    halo = _clip(_grow(r, clear), space)
    return _within(r, space) and not floor.any_blocked(halo) and not floor.any_reserved(_grow(r, 2))


def _poisson(rng, mean: float, cap: int) -> int:
    return min(cap, int(rng.poisson(max(mean, 0.0))))


def _table(rng, floor: Floor, space: Rect, tries: int = 12) -> bool:
    """A free-standing block (table, desk island): a closed loop of 4 walls in the map."""
    x0, y0, x1, y1 = space
    for _ in range(tries):
        w, h = _uniform_px(rng, 0.6, 2.4), _uniform_px(rng, 0.6, 1.6)
        if rng.random() < 0.5:
            w, h = h, w
        clear = _uniform_px(rng, 0.8, 1.2)
        if x1 - x0 - w - 2 * clear < 0 or y1 - y0 - h - 2 * clear < 0:
            continue
        px = _between(rng, x0 + clear, x1 - clear - w)
        py = _between(rng, y0 + clear, y1 - clear - h)
        r = (px, py, px + w, py + h)
        if _fits_free(floor, r, space, clear):
            floor.block(r)
            return True
    return False


def _against_wall(rng, floor: Floor, space: Rect, tries: int = 8) -> bool:
    """A cupboard or desk against a wall: a notch in the wall, as scans show furniture."""
    x0, y0, x1, y1 = space
    for _ in range(tries):
        length, depth = _uniform_px(rng, 0.6, 2.2), _uniform_px(rng, 0.4, 0.8)
        clear = _uniform_px(rng, 0.8, 1.2)
        side = int(rng.integers(4))
        across = (y1 - y0) if side in (0, 2) else (x1 - x0)
        along = (x1 - x0) if side in (0, 2) else (y1 - y0)
        if depth + clear > across - _px(0.2) or length > along:
            continue
        p = _between(rng, 0, along - length)
        if p < clear:  # into the corner rather than leave a slit beside the next wall
            p = 0
        elif along - length - p < clear:
            p = along - length
        if side == 0:  # bottom wall
            r = (x0 + p, y0, x0 + p + length, y0 + depth)
        elif side == 2:  # top wall
            r = (x0 + p, y1 - depth, x0 + p + length, y1)
        elif side == 1:  # left wall
            r = (x0, y0 + p, x0 + depth, y0 + p + length)
        else:  # right wall
            r = (x1 - depth, y0 + p, x1, y0 + p + length)
        if _fits_flush(floor, r, space, clear):
            floor.block(r)
            return True
    return False


def _free_wall(rng, floor: Floor, space: Rect, tries: int = 12) -> bool:
    """A thin free-standing partition, straight or L-shaped: the case that needs memory."""
    x0, y0, x1, y1 = space
    for _ in range(tries):
        thick = _between(rng, 1, 4)
        length = _uniform_px(rng, 1.0, 4.0)
        clear = _uniform_px(rng, 0.8, 1.2)
        if min(x1 - x0, y1 - y0) < 2 * clear + length:
            continue
        px = _between(rng, x0 + clear, x1 - clear - thick)
        py = _between(rng, y0 + clear, y1 - clear - thick)
        sx = 1 if rng.random() < 0.5 else -1
        sy = 1 if rng.random() < 0.5 else -1
        arms = []
        horizontal = rng.random() < 0.5
        corner = rng.random() < 0.3
        if horizontal or corner:
            a = (
                (px, py, px + length, py + thick)
                if sx > 0
                else (px - length + thick, py, px + thick, py + thick)
            )
            arms.append(a)
        if not horizontal or corner:
            arm = _uniform_px(rng, 1.0, 2.5) if corner else length
            a = (
                (px, py, px + thick, py + arm)
                if sy > 0
                else (px, py - arm + thick, px + thick, py + thick)
            )
            arms.append(a)
        if all(_fits_free(floor, a, space, clear) for a in arms):
            for a in arms:
                floor.block(a)
            return True
    return False


def _pillars(rng, floor: Floor, space: Rect) -> int:
    """A regular grid of pillars in a hall (those that fit); returns how many."""
    x0, y0, x1, y1 = space
    sx, sy = _uniform_px(rng, 2.5, 6.0), _uniform_px(rng, 2.5, 6.0)
    pw = _uniform_px(rng, 0.2, 0.6)
    ph = pw if rng.random() < 0.7 else _uniform_px(rng, 0.2, 0.6)
    clear = _px(0.8)
    top, right = min(sy, y1 - y0 - clear - ph), min(sx, x1 - x0 - clear - pw)
    if top < clear or right < clear:
        return 0
    placed = 0
    for py in range(y0 + _between(rng, clear, top), y1, sy):
        for px in range(x0 + _between(rng, clear, right), x1, sx):
            r = (px, py, px + pw, py + ph)
            if _fits_free(floor, r, space, clear):
                floor.block(r)
                placed += 1
    return placed


def _shelves(rng, floor: Floor, space: Rect) -> int:
    """Parallel rows of shelves with aisles, as in a store room; returns how many."""
    x0, y0, x1, y1 = space
    along_x = (x1 - x0) >= (y1 - y0)
    depth, aisle = _uniform_px(rng, 0.4, 0.8), _uniform_px(rng, 1.1, 1.6)
    end = _uniform_px(rng, 1.2, 2.0)
    placed = 0
    lo, hi = (y0, y1) if along_x else (x0, x1)
    p = lo + aisle
    while p + depth + aisle <= hi:
        r = (x0 + end, p, x1 - end, p + depth) if along_x else (p, y0 + end, p + depth, y1 - end)
        if r[2] - r[0] >= _px(1.5) and r[3] - r[1] >= 1 and _fits_free(floor, r, space, aisle - 1):
            floor.block(r)
            placed += 1
        p += depth + aisle
    return placed


def _nested(rng, floor: Floor, params: IndoorParams, space: Space, t: int) -> Space | None:
    """A closed room inside a hall, with one door: a room-in-room."""
    x0, y0, x1, y1 = space.rect
    clear = _px(1.0)
    for _ in range(8):
        w, h = _uniform_px(rng, 2.5, 5.0), _uniform_px(rng, 2.5, 5.0)
        if x1 - x0 - w - 2 * clear < 0 or y1 - y0 - h - 2 * clear < 0:
            continue
        px = _between(rng, x0 + clear, x1 - clear - w)
        py = _between(rng, y0 + clear, y1 - clear - h)
        box = (px, py, px + w, py + h)
        if not _fits_free(floor, box, space.rect, clear):
            continue
        inner = _grow(box, -t)
        side = int(rng.integers(4))
        width = _door_width(rng, params.doors)
        if side in (0, 2):  # door in the bottom or top wall, spanning x
            g0, g1 = (box[1], inner[1]) if side == 0 else (inner[3], box[3])
            c = Contact(0, 0, "y", g0, g1, inner[0], inner[2])
        else:
            g0, g1 = (box[0], inner[0]) if side == 1 else (inner[2], box[2])
            c = Contact(0, 0, "x", g0, g1, inner[1], inner[3])
        floor.block(box)
        floor.carve(inner)
        lattice = _lattice(c, floor.footprint)
        d0, d1 = _opening_at(rng, c.o0 + MARGIN, c.o1 - MARGIN, width, lattice, params.linked)
        _open(floor, c, d0, d1, depth=_px(0.9))
        return Space(inner, "room")
    return None


def _chamfer(rng, floor: Floor, space: Rect) -> bool:
    """Block a corner triangle whose slanted side is a rasterised diagonal (a staircase)."""
    x0, y0, x1, y1 = space
    a = _uniform_px(rng, 0.5, min(2.0, 0.4 * (x1 - x0) / PER_M))
    b = a if rng.random() < 0.6 else _uniform_px(rng, 0.5, min(2.0, 0.4 * (y1 - y0) / PER_M))
    if a < _px(0.5) or b < _px(0.5):
        return False
    step = int(rng.integers(1, 4))
    right, top = rng.random() < 0.5, rng.random() < 0.5
    box = (
        x1 - a if right else x0,
        y1 - b if top else y0,
        x1 if right else x0 + a,
        y1 if top else y0 + b,
    )
    if floor.any_blocked(box) or floor.any_reserved(box):
        return False
    u = (np.arange(a) // step * step + 0.5) / a  # 0 at the corner's side
    v = (np.arange(b) // step * step + 0.5) / b
    if right:
        u = u[::-1]
    if top:
        v = v[::-1]
    tri = (u[None, :] + v[:, None]) < 1.0
    floor.occ[box[1] : box[3], box[0] : box[2]] |= tri
    return True


def _furnish(rng, floor: Floor, params: IndoorParams, plan: _Plan) -> None:
    """Fill the rooms and halls: halls get nested rooms, pillars or shelves, partitions and
    tables; every room gets furniture along its walls (`clutter` scales the counts)."""
    clutter = params.clutter
    todo = [s for s in floor.spaces if s.live and s.kind != "corridor"]
    for s in list(todo):
        if s.kind == "hall" and min(s.width, s.height) >= _px(6.5) and rng.random() < 0.35:
            inner = _nested(rng, floor, params, s, _between(rng, *plan.walls))
            if inner is not None:
                todo.append(inner)
                floor.count("nested room")
    for s in todo:
        r, area = s.rect, s.area_m2
        if s.kind == "hall":
            if rng.random() < 0.45 * min(clutter, 1.0):
                floor.count("pillar", _pillars(rng, floor, r))
            elif rng.random() < 0.25 * min(clutter, 1.0):
                floor.count("shelf", _shelves(rng, floor, r))
            for _ in range(_poisson(rng, clutter * area / 35.0, 12)):
                floor.count("free-standing wall", int(_free_wall(rng, floor, r)))
            for _ in range(_poisson(rng, clutter * area / 18.0, 20)):
                floor.count("table", int(_table(rng, floor, r)))
        elif min(s.width, s.height) >= _px(3.2) and rng.random() < 0.35 * clutter:
            floor.count("table", int(_table(rng, floor, r)))
        for _ in range(_poisson(rng, clutter * area / 12.0, 20)):
            floor.count("furniture", int(_against_wall(rng, floor, r)))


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
    w, h = (min(max(_px(v), lo_px), hi_px) for v in (a, b))
    fp = (PAD, PAD, PAD + w, PAD + h)
    shape_occ = np.ones((PAD + h + PAD_HI, PAD + w + PAD_HI), dtype=bool)
    floor = Floor(shape_occ, np.zeros_like(shape_occ), fp)
    style = STYLES[int(rng.integers(len(STYLES)))]
    t_lo = _between(rng, 2, 4)
    plan = _Plan(
        style=style,
        min_room=_uniform_px(rng, *style.min_room),
        leaf_area=rng.uniform(*style.leaf_area),
        walls=(t_lo, min(TMAX, t_lo + _between(rng, 0, 2))),
    )
    _split(rng, fp, plan, floor.spaces, 0, None)
    small = min(a, b) < 8.0
    weights = np.array([0.45, 0.3, 0.05, 0.1, 0.1] if small else [0.3, 0.25, 0.15, 0.15, 0.15])
    shape = SHAPES[int(rng.choice(len(SHAPES), p=weights / weights.sum()))]
    if shape == "courtyard" and min(a, b) < 15.0:
        shape = "U"
    cuts = _cuts(rng, fp, shape)
    if len(floor.spaces) > 1:
        _apply_cuts(floor, cuts)
        for s in floor.spaces:
            if s.live and s.kind != "corridor" and rng.random() < style.solid:
                s.live = False
                floor.count("closed room")
    if not any(s.live for s in floor.spaces) or not _touches_every_side(floor.spaces, fp):
        raise Reject("the outline lost a side")
    _connect(rng, floor, params, style)
    if not _touches_every_side(floor.spaces, fp):
        raise Reject("the connected part lost a side")
    if len(floor.spaces) == 1:  # one room: its outline is the building's (L, U, T)
        for c in cuts:
            floor.block(c)
    _alcoves(rng, floor, style)
    for _ in range(int(rng.binomial(3, params.diagonals))):
        rooms = [s for s in floor.spaces if s.live and s.kind != "corridor"]
        s = rooms[int(rng.integers(len(rooms)))]
        if min(s.width, s.height) >= _px(2.5) and _chamfer(rng, floor, s.rect):
            floor.count("diagonal")
    _furnish(rng, floor, params, plan)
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
