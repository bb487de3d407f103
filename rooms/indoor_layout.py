"""The layout of an indoor floor: the footprint split into rooms, corridors and halls,
the building outline cut from it, and the doors, merges and alcoves that join its
spaces (a random spanning tree of doors, corridors first, plus a few loops)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from islandgp.rooms.indoor_params import IndoorParams, Style
from islandgp.rooms.indoor_raster import (
    APPROACH,
    CELL,
    HALF,
    JAMB,
    MARGIN,
    MIN_OVERLAP,
    PER_M,
    TMAX,
    Floor,
    Rect,
    Reject,
    Space,
    between,
    clipped,
    grown,
    to_px,
    uniform_px,
)

# --- splitting the footprint into spaces ----------------------------------------------------


@dataclass
class SplitPlan:
    style: Style
    min_room: int
    leaf_area: float
    walls: tuple[int, int]  # thinnest and thickest inner wall, pixels


def split_spaces(
    rng, rect: Rect, plan: SplitPlan, out: list[Space], depth: int, across: str | None
):
    """Recursive split: a wall (or a corridor between two walls) across the longer side.
    `across` is the axis a strip beside a corridor is cut along (offices in a row)."""
    x0, y0, x1, y1 = rect
    w, h = x1 - x0, y1 - y0
    st, mr = plan.style, plan.min_room
    t = between(rng, *plan.walls)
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
    cw = uniform_px(rng, 1.1, 2.4)
    chance = st.corridor[min(depth, 2)]
    row = max(mr, to_px(3.0))  # offices along a corridor are at least 3 m deep
    if across is None and rng.random() < chance and length >= 2 * row + 2 * t + cw:
        at = lo + between(rng, row, length - row - 2 * t - cw)
        cuts = [(lo, at), (at + t, at + t + cw), (at + 2 * t + cw, lo + length)]
        other = "y" if axis == "x" else "x"
        for k, (a, b) in enumerate(cuts):
            sub = (a, y0, b, y1) if axis == "x" else (x0, a, x1, b)
            if k == 1:
                out.append(Space(sub, "corridor"))
            else:
                split_spaces(rng, sub, plan, out, depth + 1, other)
        return
    at = lo + between(rng, mr, length - mr - t)
    for a, b in ((lo, at), (at + t, lo + length)):
        sub = (a, y0, b, y1) if axis == "x" else (x0, a, x1, b)
        split_spaces(rng, sub, plan, out, depth + 1, across)


# --- the outline: solid parts of the footprint ---------------------------------------------


def outline_cuts(rng, fp: Rect, shape: str) -> list[Rect]:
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


def apply_cuts(floor: Floor, cuts: list[Rect]) -> None:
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
            if max(x1 - x0, y1 - y0) < to_px(2.0):
                s.live = False
            else:
                s.rect = (x0, y0, x1, y1)
                floor.count("dead-end corridor")


def touches_every_side(spaces: list[Space], fp: Rect) -> bool:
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


def opening_at(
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
        d0 = between(rng, lo, hi - width)
        return d0, d0 + width
    for w in (width, hi - lo):
        d0 = between(rng, lo, hi - w)
        if passes(d0, w):
            return d0, d0 + w
        fits = [p for p in range(lo, hi - w + 1) if passes(p, w)]
        if fits:
            p = min(fits, key=lambda p: (abs(p - d0), p))
            return p, p + w
    raise Reject("no opening fits")


def door_width(rng, doors: tuple[float, float]) -> int:
    lo, hi = doors
    if rng.random() < 0.7:  # most doors are single doors
        hi = max(lo, min(hi, 1.1))
    return max(2 * JAMB + 2, uniform_px(rng, lo, hi))


def door_lattice(c: Contact, fp: Rect) -> int:
    """Where cell centres lie along the opening's axis (the grid starts at the footprint)."""
    return (fp[1] if c.axis == "x" else fp[0]) + HALF


def open_door(floor: Floor, c: Contact, d0: int, d1: int, depth: int = APPROACH) -> None:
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


def connect(rng, floor: Floor, params: IndoorParams, style: Style) -> None:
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
            stub = uniform_px(rng, 0.3, 1.0)
            if rng.random() < 0.5 and hi - lo - 2 * stub >= MIN_OVERLAP:
                lo, hi = lo + stub, hi - stub  # a wide opening between wall stubs
            else:
                lo, hi = c.o0, c.o1  # one room of two rectangles (L, T, U)
            open_door(floor, c, lo, hi)
            floor.count("merged rooms")
        else:
            width = door_width(rng, params.doors)
            d0, d1 = opening_at(rng, lo, hi, width, door_lattice(c, fp), params.linked)
            open_door(floor, c, d0, d1)
            floor.count("door")


def alcoves(rng, floor: Floor, style: Style) -> None:
    """Niches and dead-end stubs cut from a live space into a neighbouring solid block."""
    spaces, fp = floor.spaces, floor.footprint
    for c in _contacts(spaces, live=None):
        if rng.random() >= style.alcove:
            continue
        solid = spaces[c.b]
        width = uniform_px(rng, 0.8, 2.5)
        d0, d1 = opening_at(rng, c.o0 + MARGIN, c.o1 - MARGIN, width, door_lattice(c, fp))
        deep = uniform_px(rng, 0.5, 3.0 if d1 - d0 < to_px(1.5) else 1.5)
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
        if min(niche[2] - niche[0], niche[3] - niche[1]) < to_px(0.5):
            continue
        if not floor.occ[niche[1] : niche[3], niche[0] : niche[2]].all():
            continue
        around = clipped(grown(niche, 2), sr)
        if not floor.occ[around[1] : around[3], around[0] : around[2]].all():
            continue
        floor.carve(niche)
        open_door(floor, c, d0, d1)
        floor.count("dead end" if deep >= to_px(1.5) else "alcove")
