"""The raster an indoor floor is drawn on: pixel constants (0.05 m pixels, 10 to a grid
cell), rectangles of pixels (`Rect`), the free spaces of a floor (`Space`), the floor
being drawn (`Floor`) and the pixel helpers the drawing steps share."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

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


Rect = tuple[int, int, int, int]  # x0, y0, x1, y1 in raster pixels, half-open


class Reject(Exception):
    """This draw does not give a good room; draw again from the same stream."""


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


def to_px(metres: float) -> int:
    return int(round(metres * PER_M))


def uniform_px(rng, lo_m: float, hi_m: float) -> int:
    return to_px(rng.uniform(lo_m, hi_m))


def between(rng, lo: int, hi: int) -> int:
    if hi < lo:
        raise Reject(f"empty range {lo}..{hi}")
    return int(rng.integers(lo, hi + 1))


def grown(r: Rect, d: int) -> Rect:
    return r[0] - d, r[1] - d, r[2] + d, r[3] + d


def clipped(r: Rect, to: Rect) -> Rect:
    return max(r[0], to[0]), max(r[1], to[1]), min(r[2], to[2]), min(r[3], to[3])


def within(r: Rect, to: Rect) -> bool:
    return r[0] >= to[0] and r[1] >= to[1] and r[2] <= to[2] and r[3] <= to[3]
