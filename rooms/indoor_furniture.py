"""What stands inside an indoor floor's spaces: tables and furniture against walls (closed
loops of 4 walls), free-standing walls, pillars, shelves, nested rooms in halls and
rasterised diagonal corners, each kept clear of doors and of one another."""

from __future__ import annotations

import numpy as np

from islandgp.rooms.indoor_layout import (
    Contact,
    SplitPlan,
    door_lattice,
    door_width,
    open_door,
    opening_at,
)
from islandgp.rooms.indoor_params import IndoorParams
from islandgp.rooms.indoor_raster import (
    MARGIN,
    PER_M,
    Floor,
    Rect,
    Space,
    between,
    clipped,
    grown,
    to_px,
    uniform_px,
    within,
)


def _fits_free(floor: Floor, r: Rect, space: Rect, clear: int) -> bool:
    """A free-standing block: `clear` pixels from the space's walls and from everything."""
    halo = grown(r, clear)
    return within(halo, space) and not floor.any_blocked(halo) and not floor.any_reserved(r)


def _fits_flush(floor: Floor, r: Rect, space: Rect, clear: int) -> bool:
    """A block against the space's walls: `clear` pixels from everything else."""
    halo = clipped(grown(r, clear), space)
    return within(r, space) and not floor.any_blocked(halo) and not floor.any_reserved(grown(r, 2))


def _poisson(rng, mean: float, cap: int) -> int:
    return min(cap, int(rng.poisson(max(mean, 0.0))))


def _table(rng, floor: Floor, space: Rect, tries: int = 12) -> bool:
    """A free-standing block (table, desk island): a closed loop of 4 walls in the map."""
    x0, y0, x1, y1 = space
    for _ in range(tries):
        w, h = uniform_px(rng, 0.6, 2.4), uniform_px(rng, 0.6, 1.6)
        if rng.random() < 0.5:
            w, h = h, w
        clear = uniform_px(rng, 0.8, 1.2)
        if x1 - x0 - w - 2 * clear < 0 or y1 - y0 - h - 2 * clear < 0:
            continue
        px = between(rng, x0 + clear, x1 - clear - w)
        py = between(rng, y0 + clear, y1 - clear - h)
        r = (px, py, px + w, py + h)
        if _fits_free(floor, r, space, clear):
            floor.block(r)
            return True
    return False


def _against_wall(rng, floor: Floor, space: Rect, tries: int = 8) -> bool:
    """A cupboard or desk against a wall: a notch in the wall, as scans show furniture."""
    x0, y0, x1, y1 = space
    for _ in range(tries):
        length, depth = uniform_px(rng, 0.6, 2.2), uniform_px(rng, 0.4, 0.8)
        clear = uniform_px(rng, 0.8, 1.2)
        side = int(rng.integers(4))
        across = (y1 - y0) if side in (0, 2) else (x1 - x0)
        along = (x1 - x0) if side in (0, 2) else (y1 - y0)
        if depth + clear > across - to_px(0.2) or length > along:
            continue
        p = between(rng, 0, along - length)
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
        thick = between(rng, 1, 4)
        length = uniform_px(rng, 1.0, 4.0)
        clear = uniform_px(rng, 0.8, 1.2)
        if min(x1 - x0, y1 - y0) < 2 * clear + length:
            continue
        px = between(rng, x0 + clear, x1 - clear - thick)
        py = between(rng, y0 + clear, y1 - clear - thick)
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
            arm = uniform_px(rng, 1.0, 2.5) if corner else length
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
    sx, sy = uniform_px(rng, 2.5, 6.0), uniform_px(rng, 2.5, 6.0)
    pw = uniform_px(rng, 0.2, 0.6)
    ph = pw if rng.random() < 0.7 else uniform_px(rng, 0.2, 0.6)
    clear = to_px(0.8)
    top, right = min(sy, y1 - y0 - clear - ph), min(sx, x1 - x0 - clear - pw)
    if top < clear or right < clear:
        return 0
    placed = 0
    for py in range(y0 + between(rng, clear, top), y1, sy):
        for px in range(x0 + between(rng, clear, right), x1, sx):
            r = (px, py, px + pw, py + ph)
            if _fits_free(floor, r, space, clear):
                floor.block(r)
                placed += 1
    return placed


def _shelves(rng, floor: Floor, space: Rect) -> int:
    """Parallel rows of shelves with aisles, as in a store room; returns how many."""
    x0, y0, x1, y1 = space
    along_x = (x1 - x0) >= (y1 - y0)
    depth, aisle = uniform_px(rng, 0.4, 0.8), uniform_px(rng, 1.1, 1.6)
    end = uniform_px(rng, 1.2, 2.0)
    placed = 0
    lo, hi = (y0, y1) if along_x else (x0, x1)
    p = lo + aisle
    while p + depth + aisle <= hi:
        r = (x0 + end, p, x1 - end, p + depth) if along_x else (p, y0 + end, p + depth, y1 - end)
        if (
            r[2] - r[0] >= to_px(1.5)
            and r[3] - r[1] >= 1
            and _fits_free(floor, r, space, aisle - 1)
        ):
            floor.block(r)
            placed += 1
        p += depth + aisle
    return placed


def _nested(rng, floor: Floor, params: IndoorParams, space: Space, t: int) -> Space | None:
    """A closed room inside a hall, with one door: a room-in-room."""
    x0, y0, x1, y1 = space.rect
    clear = to_px(1.0)
    for _ in range(8):
        w, h = uniform_px(rng, 2.5, 5.0), uniform_px(rng, 2.5, 5.0)
        if x1 - x0 - w - 2 * clear < 0 or y1 - y0 - h - 2 * clear < 0:
            continue
        px = between(rng, x0 + clear, x1 - clear - w)
        py = between(rng, y0 + clear, y1 - clear - h)
        box = (px, py, px + w, py + h)
        if not _fits_free(floor, box, space.rect, clear):
            continue
        inner = grown(box, -t)
        side = int(rng.integers(4))
        width = door_width(rng, params.doors)
        if side in (0, 2):  # door in the bottom or top wall, spanning x
            g0, g1 = (box[1], inner[1]) if side == 0 else (inner[3], box[3])
            c = Contact(0, 0, "y", g0, g1, inner[0], inner[2])
        else:
            g0, g1 = (box[0], inner[0]) if side == 1 else (inner[2], box[2])
            c = Contact(0, 0, "x", g0, g1, inner[1], inner[3])
        floor.block(box)
        floor.carve(inner)
        lattice = door_lattice(c, floor.footprint)
        d0, d1 = opening_at(rng, c.o0 + MARGIN, c.o1 - MARGIN, width, lattice, params.linked)
        open_door(floor, c, d0, d1, depth=to_px(0.9))
        return Space(inner, "room")
    return None


def chamfer(rng, floor: Floor, space: Rect) -> bool:
    """Block a corner triangle whose slanted side is a rasterised diagonal (a staircase)."""
    x0, y0, x1, y1 = space
    a = uniform_px(rng, 0.5, min(2.0, 0.4 * (x1 - x0) / PER_M))
    b = a if rng.random() < 0.6 else uniform_px(rng, 0.5, min(2.0, 0.4 * (y1 - y0) / PER_M))
    if a < to_px(0.5) or b < to_px(0.5):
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


def furnish(rng, floor: Floor, params: IndoorParams, plan: SplitPlan) -> None:
    """Fill the rooms and halls: halls get nested rooms, pillars or shelves, partitions and
    tables; every room gets furniture along its walls (`clutter` scales the counts)."""
    clutter = params.clutter
    todo = [s for s in floor.spaces if s.live and s.kind != "corridor"]
    for s in list(todo):
        if s.kind == "hall" and min(s.width, s.height) >= to_px(6.5) and rng.random() < 0.35:
            inner = _nested(rng, floor, params, s, between(rng, *plan.walls))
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
        elif min(s.width, s.height) >= to_px(3.2) and rng.random() < 0.35 * clutter:
            floor.count("table", int(_table(rng, floor, r)))
        for _ in range(_poisson(rng, clutter * area / 12.0, 20)):
            floor.count("furniture", int(_against_wall(rng, floor, r)))
