"""Behaviours: which cells of a room are targets. A registry, so adding one is one function.

A behaviour is a function `RoomGrid -> bool mask over cells`; the engine intersects it
with the reachable cells and never needs to change. Example of adding one:

    @register("goal", aliases=("reach-goal",))
    def goal_area(grid):
        return grid.centre_x > grid.centre_x.max() - 1.0
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from islandgp.common.room import RoomGrid


@dataclass(frozen=True)
class Behaviour:
    name: str
    mark_targets: Callable[[RoomGrid], np.ndarray]
    description: str


_REGISTRY: dict[str, Behaviour] = {}
_ALIASES: dict[str, str] = {}


def register(name: str, aliases: tuple[str, ...] = ()):
    """Decorator: register `fn(grid) -> mask` as behaviour `name` (and its aliases)."""

    def decorate(fn: Callable[[RoomGrid], np.ndarray]) -> Callable[[RoomGrid], np.ndarray]:
        if name in _ALIASES:
            raise ValueError(f"behaviour {name!r} is already registered")
        _REGISTRY[name] = Behaviour(name, fn, (fn.__doc__ or "").strip().splitlines()[0])
        for alias in (name, *aliases):
            _ALIASES[alias] = name
        return fn

    return decorate


def canonical_behaviour(name: str) -> str:
    """The registered name for `name` or one of its aliases; KeyError if unknown."""
    return _ALIASES[name]


def get_behaviour(name: str) -> Behaviour:
    try:
        return _REGISTRY[_ALIASES[name]]
    except KeyError:
        raise KeyError(
            f"unknown behaviour {name!r}; known: {', '.join(behaviour_names())}"
        ) from None


def behaviour_names() -> list[str]:
    return sorted(_REGISTRY)


@register("wall", aliases=("wall-following", "wall_following"))
def wall_following(grid: RoomGrid) -> np.ndarray:
    """Reachable cells whose centre is at most r + g from a wall."""
    return grid.reachable & (grid.wall_distance <= grid.world.near_wall)


@register("coverage", aliases=("cover",))
def coverage(grid: RoomGrid) -> np.ndarray:
    """Every reachable cell."""
    return grid.reachable.copy()
