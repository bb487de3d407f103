"""Seeded, deterministic generator of the bundled room files and room sets.

Run from the repository root (``make rooms`` does exactly this)::

    python -m islandgp.rooms.generate          # (re)write rooms/*.json, rooms/sets/*.txt
    python -m islandgp.rooms.generate --check  # in memory; exit 1 if anything on disk differs

The output depends only on this file and on ``SEED``: every run writes the same bytes.
Each room draws from its own stream, ``numpy.random.default_rng([SEED, crc32(name)])``,
so changing one room's plan leaves the others as they were. Stale ``rooms/*.json`` files
that are not in the new set are deleted.

Kinds (70 rooms; the ``learning`` set holds 10 of them, ``pool`` the other 60):

- ``rect-NN``: plain rectangles of varied size (small, medium, large, corridors).
- ``l-shape-NN``: L-shaped outlines (a rectangle less one corner), any orientation.
- ``u-shape-NN``: U-shaped outlines (a rectangle with a notch in one side).
- ``doors-NN``: 2 to 4 sub-rooms. Partition walls run from the outer boundary (ending
  exactly on it, or on another partition) and have door gaps at least 1.0 m wide, kept
  at least 0.5 m from the ends and junctions of the partition.
- ``pillars-NN``: free-standing small square or rectangular obstacles, each a closed
  loop of 4 wall segments.
- ``free-walls-NN``: free-standing inner walls (single segments, or two segments
  joined at a corner) that touch neither the boundary nor anything else: the case
  that needs memory functions. Some also have a pillar or a door partition.

Geometry: every coordinate is a multiple of 0.5 m and the walls' minimum corner is
(0, 0), so walls lie on cell edges and never pass through a cell centre; all walls are
axis-aligned; outer sizes are 3 m to 9 m a side (grids of at most 18 x 18 cells);
pillars and free-standing walls keep at least 1.0 m from every other wall so the
robot can pass around them. The start is a free cell centre inside the room with a
random heading 0..11.

Every room is checked before it is written: it must parse (``parse_room``), pass
``build_grid`` with the default ``WorldSettings`` (closed, start clear, no open rays),
have targets for both the ``wall`` and ``coverage`` behaviours, and its reachable
cells must be at least 80% of the free cells inside the outer boundary (not counting
the insides of pillars), which checks that the doors really connect the sub-rooms.
A room that fails, or whose walls repeat an earlier room's up to a rotation or
reflection, is drawn again from its own stream (deterministically).
"""

from __future__ import annotations

import argparse
import json
import sys
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from islandgp.common.errors import RoomError
from islandgp.common.world.room import build_grid, parse_room
from islandgp.common.world.world_settings import WorldSettings

SEED = 20240613
ROOMS_DIR = Path(__file__).resolve().parent
SETS_DIR = ROOMS_DIR / "sets"

UNIT = 0.5  # lattice step in metres; all geometry below is in integer units of UNIT
MIN_SIDE, MAX_SIDE = 6, 18  # outer sides: 3 m .. 9 m
CLEAR = 2  # free-standing things keep 1.0 m from every other wall
DOOR_MARGIN = 1  # doors keep 0.5 m from the ends and junctions of their partition
MIN_REACHABLE = 0.8
MAX_WALLS = 40
MAX_ATTEMPTS = 200

Seg = tuple[int, int, int, int]
Pt = tuple[int, int]


class Reject(Exception):
    """This draw does not give a good room; draw again."""


# --- the plan: every room, its kind, its set and its options --------------------------

# fmt: off
LEARNING = {
    "rect-01", "rect-06", "l-shape-03", "u-shape-02", "doors-04", "doors-09",
    "pillars-05", "free-walls-02", "free-walls-07", "free-walls-13",
}

# Sizes are in lattice units (0.5 m). Each list has one entry per room, in name order.
RECT_PLAN = [  # (width range, height range)
    ((10, 10), (8, 8)),    # 01 learning: 5 x 4 m
    ((6, 8), (6, 8)),      # 02 small
    ((8, 14), (8, 14)),    # 03 medium
    ((14, 18), (6, 7)),    # 04 corridor
    ((8, 14), (8, 14)),    # 05 medium
    ((14, 14), (7, 7)),    # 06 learning: 7 x 3.5 m
    ((14, 18), (14, 18)),  # 07 large
    ((8, 14), (8, 14)),    # 08 medium
    ((6, 8), (6, 8)),      # 09 small
    ((6, 7), (12, 16)),    # 10 corridor
]
L_PLAN = [  # side range (03, learning, is 6 x 6 m)
    (8, 14), (10, 14), (12, 12), (8, 12), (12, 16), (10, 14), (8, 14), (14, 18),
    (10, 14), (10, 14),
]
U_PLAN = [  # side range
    (10, 14), (12, 12), (12, 16), (10, 14), (14, 18), (10, 14), (12, 14), (10, 14),
]
DOORS_PLAN = [  # layout: split2 (04 learning), tee3 (09 learning), ...
    "split2", "parallel3", "cross4", "split2", "tee3", "l-door", "comb4", "split2",
    "tee3", "parallel4", "u-door", "parallel3",
]
PILLARS_PLAN = [  # (outline, number of pillars)
    ("rect", 2), ("rect", 1), ("rect", 3), ("l", 2), ("rect", 2), ("rect", 3),
    ("rect", 1), ("l", 3), ("rect", 4), ("rect", 2),
]
FREE_PLAN = [  # (outline, free-standing walls, extra: None | "pillar" | "door")
    ("rect", 1, None), ("rect", 2, None), ("l", 1, None), ("rect", 3, None),
    ("u", 1, None), ("rect", 1, None), ("l", 2, None), ("rect", 2, "pillar"),
    ("rect", 2, None), ("rect", 1, "door"), ("l", 1, None), ("rect", 3, None),
    ("rect", 1, None), ("u", 2, None), ("rect", 2, None), ("l", 2, None),
    ("rect", 1, "door"), ("rect", 1, "pillar"), ("rect", 2, None), ("l", 3, None),
]
# fmt: on


def plan() -> list[tuple[str, str, object]]:
    """(name, kind, options) for every room, in name order within each kind."""
    rooms: list[tuple[str, str, object]] = []
    rooms += [(f"rect-{k:02d}", "rect", o) for k, o in enumerate(RECT_PLAN, 1)]
    rooms += [(f"l-shape-{k:02d}", "l-shape", o) for k, o in enumerate(L_PLAN, 1)]
    rooms += [(f"u-shape-{k:02d}", "u-shape", o) for k, o in enumerate(U_PLAN, 1)]
    rooms += [(f"doors-{k:02d}", "doors", o) for k, o in enumerate(DOORS_PLAN, 1)]
    rooms += [(f"pillars-{k:02d}", "pillars", o) for k, o in enumerate(PILLARS_PLAN, 1)]
    rooms += [(f"free-walls-{k:02d}", "free-walls", o) for k, o in enumerate(FREE_PLAN, 1)]
    return rooms


# --- layouts ----------------------------------------------------------------------------


@dataclass
class Layout:
    """A room in lattice units before it becomes a file."""

    outline: list[Pt]  # outer boundary polygon, closed implicitly
    partitions: list[Seg] = field(default_factory=list)  # touch the boundary
    pillars: list[tuple[int, int, int, int]] = field(default_factory=list)  # x0, y0, x1, y1
    free: list[list[Seg]] = field(default_factory=list)  # free-standing structures

    def boundary(self) -> list[Seg]:
        pts = self.outline
        return [(*pts[k], *pts[(k + 1) % len(pts)]) for k in range(len(pts))]

    def walls(self) -> list[Seg]:
        out = self.boundary() + sorted(self.partitions)
        for x0, y0, x1, y1 in sorted(self.pillars, key=lambda p: (p[1], p[0], p[3], p[2])):
            out += [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]
        out += sorted(s for struct in self.free for s in struct)
        return out


def _norm(s: Seg) -> Seg:
    x1, y1, x2, y2 = s
    return s if (x1, y1) <= (x2, y2) else (x2, y2, x1, y1)


def _between(rng, lo: int, hi: int) -> int:
    if hi < lo:
        raise Reject(f"empty range {lo}..{hi}")
    return int(rng.integers(lo, hi + 1))


def _rect(w: int, h: int) -> list[Pt]:
    return [(0, 0), (w, 0), (w, h), (0, h)]


def _l_outline(rng, w: int, h: int) -> tuple[list[Pt], int, int]:
    """Rectangle w x h less its top-right corner; legs at least 1.5 m wide, and the
    missing corner at least a third of each side (so it reads as an L)."""
    a = _between(rng, 3, w - max(3, -(-w // 3)))  # width of the vertical leg
    b = _between(rng, 3, h - max(3, -(-h // 3)))  # height of the horizontal leg
    return [(0, 0), (w, 0), (w, b), (a, b), (a, h), (0, h)], a, b


def _u_outline(rng, w: int, h: int) -> tuple[list[Pt], int, int, int]:
    """Rectangle w x h with a notch in its top side; legs and base at least 1.5 m, the
    notch at least a quarter of the width and a third of the height deep."""
    notch = max(3, -(-w // 4))
    left = _between(rng, 3, w - 3 - notch)
    right = _between(rng, 3, w - left - notch)
    base = _between(rng, 3, h - max(3, -(-h // 3)))
    pts = [
        (0, 0),
        (w, 0),
        (w, h),
        (w - right, h),
        (w - right, base),
        (left, base),
        (left, h),
        (0, h),
    ]
    return pts, left, right, base


def _door(rng, lo: int, hi: int, junctions: tuple[int, ...] = ()) -> tuple[int, int]:
    """A door interval [d0, d1] on a partition from lo to hi, clear of its junctions."""
    width = 2 if rng.random() < 0.7 else 3
    if hi - lo >= 12 and rng.random() < 0.3:
        width = 4
    options = []
    for d0 in range(lo + DOOR_MARGIN, hi - DOOR_MARGIN - width + 1):
        d1 = d0 + width
        if all(d1 + DOOR_MARGIN <= j or d0 - DOOR_MARGIN >= j for j in junctions):
            options.append(d0)
    if not options:
        raise Reject("no room for a door")
    d0 = options[int(rng.integers(len(options)))]
    return d0, d0 + width


def _partition(
    rng, axis: str, at: int, lo: int, hi: int, junctions: tuple[int, ...] = ()
) -> list[Seg]:
    """A wall x = at (axis 'v') or y = at (axis 'h') from lo to hi with one door."""
    d0, d1 = _door(rng, lo, hi, junctions)
    pieces = [(lo, d0), (d1, hi)]
    if axis == "v":
        return [(at, p, at, q) for p, q in pieces if q > p]
    return [(p, at, q, at) for p, q in pieces if q > p]


def _split_positions(rng, length: int, parts: int, min_part: int = 3) -> list[int]:
    """parts - 1 cut positions along 0..length leaving every part >= min_part."""
    if length < parts * min_part:
        raise Reject("too short to split")
    for _ in range(100):
        cuts = sorted(
            int(c)
            for c in rng.choice(
                np.arange(min_part, length - min_part + 1), size=parts - 1, replace=False
            )
        )
        edges = [0, *cuts, length]
        if all(b - a >= min_part for a, b in zip(edges, edges[1:], strict=False)):
            return cuts
    raise Reject("no split found")


def doors_layout(rng, layout_name: str) -> Layout:
    if layout_name in ("split2", "parallel3", "parallel4"):
        parts = {"split2": 2, "parallel3": 3, "parallel4": 4}[layout_name]
        w = _between(rng, max(8, 4 * parts), MAX_SIDE if parts > 2 else 14)
        h = _between(rng, 7, 12)
        out = Layout(_rect(w, h))
        for x in _split_positions(rng, w, parts):
            out.partitions += _partition(rng, "v", x, 0, h)
        return out
    if layout_name == "tee3":
        w, h = _between(rng, 9, 14), _between(rng, 8, 13)
        a = _between(rng, 3, w - 5)
        b = _between(rng, 3, h - 3)
        out = Layout(_rect(w, h))
        out.partitions += _partition(rng, "v", a, 0, h, (b,))
        out.partitions += _partition(rng, "h", b, a, w)
        return out
    if layout_name == "comb4":
        w, h = _between(rng, 10, 16), _between(rng, 9, 14)
        a = _between(rng, 4, w - 4)
        b1 = _between(rng, 3, h - 3)
        b2 = _between(rng, 3, h - 3)
        if abs(b1 - b2) < 2:
            raise Reject("tees too close")
        out = Layout(_rect(w, h))
        out.partitions += _partition(rng, "v", a, 0, h, (b1, b2))
        out.partitions += _partition(rng, "h", b1, 0, a)
        out.partitions += _partition(rng, "h", b2, a, w)
        return out
    if layout_name == "cross4":
        w, h = _between(rng, 10, 16), _between(rng, 10, 16)
        a, b = _between(rng, 4, w - 4), _between(rng, 4, h - 4)
        out = Layout(_rect(w, h))
        arms = [("v", a, 0, b), ("v", a, b, h), ("h", b, 0, a), ("h", b, a, w)]
        solid = int(rng.integers(4)) if rng.random() < 0.7 else -1  # one arm without a door
        for k, (axis, at, lo, hi) in enumerate(arms):
            if k == solid:
                out.partitions.append((at, lo, at, hi) if axis == "v" else (lo, at, hi, at))
            else:
                out.partitions += _partition(rng, axis, at, lo, hi)
        return out
    if layout_name == "l-door":
        w, h = _between(rng, 10, 16), _between(rng, 10, 16)
        pts, a, b = _l_outline(rng, w, h)
        out = Layout(pts)
        if rng.random() < 0.5:
            out.partitions += _partition(rng, "v", a, 0, b)
        else:
            out.partitions += _partition(rng, "h", b, 0, a)
        return out
    if layout_name == "u-door":
        w, h = _between(rng, 12, 18), _between(rng, 10, 16)
        pts, left, right, base = _u_outline(rng, w, h)
        out = Layout(pts)
        out.partitions += _partition(rng, "h", base, 0, left)
        out.partitions += _partition(rng, "h", base, w - right, w)
        return out
    raise ValueError(f"unknown doors layout {layout_name!r}")


def _outline(rng, kind: str, lo: int, hi: int) -> list[Pt]:
    w, h = _between(rng, lo, hi), _between(rng, lo, hi)
    if kind == "rect":
        return _rect(w, h)
    if kind == "l":
        return _l_outline(rng, w, h)[0]
    if kind == "u":
        return _u_outline(rng, max(w, 10), h)[0]
    raise ValueError(kind)


# --- free-standing things ----------------------------------------------------------------


def _point_seg_d2(px: int, py: int, s: Seg) -> int:
    """Squared distance from a lattice point to an axis-aligned lattice segment (exact)."""
    x1, y1, x2, y2 = s
    if x1 != x2 and y1 != y2:
        raise ValueError("walls here are axis-aligned")
    qx = min(max(px, min(x1, x2)), max(x1, x2))
    qy = min(max(py, min(y1, y2)), max(y1, y2))
    return (px - qx) ** 2 + (py - qy) ** 2


def _segments_meet(s: Seg, t: Seg) -> bool:
    def orient(ax, ay, bx, by, cx, cy):
        v = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        return (v > 0) - (v < 0)

    def on(ax, ay, bx, by, cx, cy):
        return min(ax, bx) <= cx <= max(ax, bx) and min(ay, by) <= cy <= max(ay, by)

    a, b, c, d = s[:2], s[2:], t[:2], t[2:]
    o1, o2 = orient(*a, *b, *c), orient(*a, *b, *d)
    o3, o4 = orient(*c, *d, *a), orient(*c, *d, *b)
    if o1 != o2 and o3 != o4:
        return True
    return (
        (o1 == 0 and on(*a, *b, *c))
        or (o2 == 0 and on(*a, *b, *d))
        or (o3 == 0 and on(*c, *d, *a))
        or (o4 == 0 and on(*c, *d, *b))
    )


def seg_d2(s: Seg, t: Seg) -> int:
    """Squared distance between two axis-aligned lattice segments (exact)."""
    if _segments_meet(s, t):
        return 0
    return min(
        _point_seg_d2(s[0], s[1], t),
        _point_seg_d2(s[2], s[3], t),
        _point_seg_d2(t[0], t[1], s),
        _point_seg_d2(t[2], t[3], s),
    )


def inside_polygon(x: float, y: float, pts: list[Pt]) -> bool:
    """Crossing-number test; used only at points that lie on no edge (cell centres)."""
    inside = False
    n = len(pts)
    for k in range(n):
        (x1, y1), (x2, y2) = pts[k], pts[(k + 1) % n]
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


def _fits(candidate: list[Seg], layout: Layout) -> bool:
    """Inside the outline and at least CLEAR from every wall already there."""
    if not all(seg_d2(c, w) >= CLEAR * CLEAR for c in candidate for w in layout.walls()):
        return False
    # Nothing of the boundary lies within CLEAR of the candidate, so a point this close
    # to it (and off the lattice, hence on no edge) is on the same side of the boundary.
    x, y = candidate[0][:2]
    return inside_polygon(x + 0.25, y + 0.25, layout.outline)


def _bbox(pts: list[Pt]) -> tuple[int, int, int, int]:
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    return min(xs), min(ys), max(xs), max(ys)


def add_pillar(rng, layout: Layout) -> None:
    x0, y0, x1, y1 = _bbox(layout.outline)
    sizes = [(1, 1), (2, 2), (1, 2), (2, 1), (1, 3), (3, 1), (2, 3), (3, 2)]
    for _ in range(200):
        pw, ph = sizes[int(rng.integers(len(sizes)))]
        if x1 - x0 - 2 * CLEAR - pw < 0 or y1 - y0 - 2 * CLEAR - ph < 0:
            continue
        px = _between(rng, x0 + CLEAR, x1 - CLEAR - pw)
        py = _between(rng, y0 + CLEAR, y1 - CLEAR - ph)
        loop = [
            (px, py, px + pw, py),
            (px + pw, py, px + pw, py + ph),
            (px, py + ph, px + pw, py + ph),
            (px, py, px, py + ph),
        ]
        if _fits(loop, layout):
            layout.pillars.append((px, py, px + pw, py + ph))
            return
    raise Reject("no place for a pillar")


def add_free_wall(rng, layout: Layout) -> None:
    x0, y0, x1, y1 = _bbox(layout.outline)
    for _ in range(300):
        if rng.random() < 0.6:  # a single straight wall, 1.0 .. 3.0 m
            length = _between(rng, 2, 6)
            if rng.random() < 0.5:
                if x1 - x0 - 2 * CLEAR - length < 0:
                    continue
                px = _between(rng, x0 + CLEAR, x1 - CLEAR - length)
                py = _between(rng, y0 + CLEAR, y1 - CLEAR)
                struct = [(px, py, px + length, py)]
            else:
                if y1 - y0 - 2 * CLEAR - length < 0:
                    continue
                px = _between(rng, x0 + CLEAR, x1 - CLEAR)
                py = _between(rng, y0 + CLEAR, y1 - CLEAR - length)
                struct = [(px, py, px, py + length)]
        else:  # a corner: two walls of 1.0 .. 2.0 m meeting at a right angle
            a, b = _between(rng, 2, 4), _between(rng, 2, 4)
            sx, sy = (1 if rng.random() < 0.5 else -1), (1 if rng.random() < 0.5 else -1)
            px = _between(rng, x0 + CLEAR, x1 - CLEAR)
            py = _between(rng, y0 + CLEAR, y1 - CLEAR)
            if not (
                x0 + CLEAR <= px + sx * a <= x1 - CLEAR and y0 + CLEAR <= py + sy * b <= y1 - CLEAR
            ):
                continue
            struct = [_norm((px, py, px + sx * a, py)), _norm((px, py, px, py + sy * b))]
        if _fits(struct, layout):
            layout.free.append(struct)
            return
    raise Reject("no place for a free-standing wall")


# --- symmetry, start, file text ------------------------------------------------------------


def _transform(layout: Layout, op: int) -> Layout:
    """One of the 8 symmetries of the square, then shifted so the minimum corner is (0, 0)."""

    def f(x: int, y: int) -> Pt:
        for _ in range(op % 4):
            x, y = -y, x
        return (-x, y) if op >= 4 else (x, y)

    pts = [f(*p) for p in layout.outline]
    mx, my = min(p[0] for p in pts), min(p[1] for p in pts)

    def g(x: int, y: int) -> Pt:
        u, v = f(x, y)
        return u - mx, v - my

    pts = [g(*p) for p in layout.outline]
    area2 = sum(
        pts[k][0] * pts[(k + 1) % len(pts)][1] - pts[(k + 1) % len(pts)][0] * pts[k][1]
        for k in range(len(pts))
    )
    if area2 < 0:
        pts.reverse()  # keep the boundary counter-clockwise
    first = min(range(len(pts)), key=lambda k: (pts[k][1], pts[k][0]))
    pts = pts[first:] + pts[:first]

    def seg(s: Seg) -> Seg:
        return _norm((*g(s[0], s[1]), *g(s[2], s[3])))

    def box(b: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
        (ax, ay), (bx, by) = g(b[0], b[1]), g(b[2], b[3])
        return min(ax, bx), min(ay, by), max(ax, bx), max(ay, by)

    return Layout(
        outline=pts,
        partitions=[seg(s) for s in layout.partitions],
        pillars=[box(b) for b in layout.pillars],
        free=[[seg(s) for s in struct] for struct in layout.free],
    )


def _inside_mask(layout: Layout, ncols: int, nrows: int) -> np.ndarray:
    """Cells whose centre lies inside the outline and outside every pillar (flat j*ncols+i)."""
    mask = np.zeros(ncols * nrows, dtype=bool)
    for j in range(nrows):
        for i in range(ncols):
            cx, cy = i + 0.5, j + 0.5
            if not inside_polygon(cx, cy, layout.outline):
                continue
            if any(x0 < cx < x1 and y0 < cy < y1 for x0, y0, x1, y1 in layout.pillars):
                continue
            mask[j * ncols + i] = True
    return mask


def _m(v: int) -> float:
    return v * UNIT


def room_data(name: str, layout: Layout, start: tuple[int, int, int]) -> dict:
    i, j, heading = start
    return {
        "name": name,
        "walls": [[_m(v) for v in w] for w in layout.walls()],
        "start": {"x": _m(i) + UNIT / 2, "y": _m(j) + UNIT / 2, "heading": heading},
    }


def room_text(data: dict) -> str:
    """Fixed formatting: one wall per line, keys in spec order, trailing newline."""
    walls = ",\n".join("    " + json.dumps(w) for w in data["walls"])
    return (
        "{\n"
        f'  "name": {json.dumps(data["name"])},\n'
        f'  "walls": [\n{walls}\n  ],\n'
        f'  "start": {json.dumps(data["start"])}\n'
        "}\n"
    )


@dataclass
class Built:
    name: str
    kind: str
    text: str
    layout: Layout
    ncols: int
    nrows: int
    walls: int
    reachable: int
    wall_targets: int
    coverage_targets: int
    ratio: float
    attempts: int


def _draw(rng, kind: str, options) -> Layout:
    if kind == "rect":
        (wlo, whi), (hlo, hhi) = options
        return Layout(_rect(_between(rng, wlo, whi), _between(rng, hlo, hhi)))
    if kind == "l-shape":
        return Layout(_outline(rng, "l", *options))
    if kind == "u-shape":
        return Layout(_outline(rng, "u", *options))
    if kind == "doors":
        return doors_layout(rng, options)
    if kind == "pillars":
        outline, count = options
        layout = Layout(_outline(rng, outline, 9 if count <= 2 else 11, 14 if count <= 2 else 16))
        for _ in range(count):
            add_pillar(rng, layout)
        return layout
    if kind == "free-walls":
        outline, count, extra = options
        if extra == "door":
            layout = doors_layout(rng, "split2")
            if min(_bbox(layout.outline)[2:]) < 10:
                raise Reject("too small for a door and a free-standing wall")
        else:
            lo = {1: 8, 2: 10, 3: 12}[count] + (2 if outline != "rect" else 0)
            hi = {1: 14, 2: 15, 3: 16}[count] + (1 if outline != "rect" else 0)
            layout = Layout(_outline(rng, outline, lo, hi))
        for _ in range(count):
            add_free_wall(rng, layout)
        if extra == "pillar":
            add_pillar(rng, layout)
        return layout
    raise ValueError(f"unknown kind {kind!r}")


def _shape_key(layout: Layout) -> tuple:
    """The same for two layouts whose walls are equal up to a rotation or reflection."""
    return min(tuple(sorted(_norm(w) for w in _transform(layout, op).walls())) for op in range(8))


def build_room(
    name: str, kind: str, options, world: WorldSettings, seen: set | None = None
) -> Built:
    """Draw `name` from its own stream until a draw passes every check and its walls are
    not those of a room in `seen` (which is updated)."""
    rng = np.random.default_rng([SEED, zlib.crc32(name.encode())])
    seen = set() if seen is None else seen
    last = "no attempt"
    for attempt in range(1, MAX_ATTEMPTS + 1):
        try:
            layout = _transform(_draw(rng, kind, options), int(rng.integers(8)))
            key = _shape_key(layout)
            if key in seen:
                raise Reject("same walls as another room")
            built = _check(name, kind, layout, rng, world, attempt)
            seen.add(key)
            return built
        except Reject as exc:
            last = str(exc)
    raise RuntimeError(f"{name}: no valid room in {MAX_ATTEMPTS} draws (last: {last})")


def _check(name, kind, layout: Layout, rng, world: WorldSettings, attempt: int) -> Built:
    walls = layout.walls()
    if len(walls) > MAX_WALLS:
        raise Reject(f"{len(walls)} walls")
    x0, y0, x1, y1 = _bbox(layout.outline)
    if (x0, y0) != (0, 0) or not (MIN_SIDE <= x1 <= MAX_SIDE and MIN_SIDE <= y1 <= MAX_SIDE):
        raise Reject(f"outline bounds {x0, y0, x1, y1}")
    if any(
        min(w[0], w[2]) < 0 or max(w[0], w[2]) > x1 or min(w[1], w[3]) < 0 or max(w[1], w[3]) > y1
        for w in walls
    ):
        raise Reject("a wall outside the outline's box")
    inside = _inside_mask(layout, x1, y1)
    cells = np.flatnonzero(inside)
    c = int(cells[int(rng.integers(len(cells)))])
    start = (c % x1, c // x1, int(rng.integers(12)))
    data = room_data(name, layout, start)
    text = room_text(data)
    try:
        room = parse_room(json.loads(text), name)
        grid = build_grid(room, world)
        wall_t = grid.targets("wall")
        cov_t = grid.targets("coverage")
    except RoomError as exc:
        raise Reject(str(exc)) from None
    if (grid.ncols, grid.nrows) != (x1, y1):
        raise Reject("grid does not match the outline")
    if (grid.reachable & ~inside).any():
        raise Reject("reachable cells outside the room")
    free_inside = int((grid.free & inside).sum())
    ratio = int((grid.reachable & inside).sum()) / free_inside
    if ratio < MIN_REACHABLE:
        raise Reject(f"only {ratio:.0%} of the free cells reachable")
    return Built(
        name=name,
        kind=kind,
        text=text,
        layout=layout,
        ncols=grid.ncols,
        nrows=grid.nrows,
        walls=len(walls),
        reachable=int(grid.reachable.sum()),
        wall_targets=int(wall_t.sum()),
        coverage_targets=int(cov_t.sum()),
        ratio=ratio,
        attempts=attempt,
    )


LEARNING_HEADER = """\
# learning: the 10 rooms that evolution trains on (`--rooms learning`).
# Picked for variety: two rectangles, an L, a U, two rooms with doors (one of two
# sub-rooms, one of three), a pillar room and three rooms with free-standing walls.
# Written by `python -m islandgp.rooms.generate` (make rooms); do not edit by hand.
"""
POOL_HEADER = """\
# pool: the other 60 generated rooms (rectangles, L and U shapes, rooms joined by
# doors, pillars and free-standing walls), for testing how programs generalise.
# Written by `python -m islandgp.rooms.generate` (make rooms); do not edit by hand.
"""


def generate_all(world: WorldSettings | None = None) -> tuple[dict[Path, str], list[Built]]:
    """Every generated file (path -> text) and the room summaries, without writing."""
    world = world or WorldSettings()
    seen: set = set()
    built = [build_room(name, kind, opts, world, seen) for name, kind, opts in plan()]
    names = [b.name for b in built]
    if len(set(names)) != len(names) or not LEARNING <= set(names):
        raise RuntimeError("the plan's names are not unique or miss a learning room")
    files = {ROOMS_DIR / f"{b.name}.json": b.text for b in built}
    learning = sorted(LEARNING)
    pool = sorted(set(names) - LEARNING)
    files[SETS_DIR / "learning.txt"] = LEARNING_HEADER + "".join(f"{n}\n" for n in learning)
    files[SETS_DIR / "pool.txt"] = POOL_HEADER + "".join(f"{n}\n" for n in pool)
    return files, built


def _summary(b: Built) -> str:
    which = "learning" if b.name in LEARNING else "pool"
    w, h = b.ncols * UNIT, b.nrows * UNIT
    counts = [
        (len(b.layout.partitions), "partition segment"),
        (len(b.layout.pillars), "pillar"),
        (len(b.layout.free), "free-standing wall"),
    ]
    extra = [f"{n} {what}{'s' if n > 1 else ''}" for n, what in counts if n]
    return (
        f"{b.name:<14} {which:<8} {w:>4.1f} x {h:<4.1f} m  grid {b.ncols:>2}x{b.nrows:<2}  "
        f"walls {b.walls:>2}  reachable {b.reachable:>3}  wall targets {b.wall_targets:>3}  "
        f"draws {b.attempts:>2}  {', '.join(extra)}"
    ).rstrip()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m islandgp.rooms.generate", description=__doc__.split("\n")[0]
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="regenerate in memory; exit 1 if any file on disk differs",
    )
    parser.add_argument("--quiet", action="store_true", help="print only the total")
    args = parser.parse_args(argv)

    files, built = generate_all()
    stale = sorted(p for p in ROOMS_DIR.glob("*.json") if p not in files)
    if not args.quiet:
        for b in built:
            print(_summary(b))
    learning = sum(b.name in LEARNING for b in built)
    total = (
        f"{len(built)} rooms (learning {learning}, pool {len(built) - learning}), "
        f"{sum(b.walls for b in built)} walls, {sum(b.reachable for b in built)} reachable cells, "
        f"{sum(bool(b.layout.free) for b in built)} with free-standing walls"
    )

    if args.check:
        differ = [
            p
            for p, text in files.items()
            if not p.is_file() or p.read_bytes() != text.encode("utf-8")
        ]
        for p in differ + stale:
            print(
                f"differs: {p.relative_to(ROOMS_DIR.parent)}" + (" (stale)" if p in stale else ""),
                file=sys.stderr,
            )
        print(
            total
            + (
                f"; {len(differ) + len(stale)} files differ"
                if differ or stale
                else "; files on disk are up to date"
            )
        )
        return 1 if differ or stale else 0

    SETS_DIR.mkdir(parents=True, exist_ok=True)
    written = 0
    for p, text in files.items():
        data = text.encode("utf-8")
        if not p.is_file() or p.read_bytes() != data:
            p.write_bytes(data)
            written += 1
    for p in stale:
        p.unlink()
        print(f"deleted stale {p.relative_to(ROOMS_DIR.parent)}")
    print(f"{total}; wrote {written} of {len(files)} files, deleted {len(stale)} stale")
    return 0


if __name__ == "__main__":
    sys.exit(main())
