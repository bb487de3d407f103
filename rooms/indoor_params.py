"""What a draw of `islandgp.rooms.indoor` may be asked for (`IndoorParams`, checked by
`indoor_params`) and the building styles a floor is drawn in (`STYLES`, `SHAPES`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from islandgp.common.errors import RoomError
from islandgp.rooms.indoor_raster import PER_M, PIXEL

SOURCE = "gen:indoor"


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
