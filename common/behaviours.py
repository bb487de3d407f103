"""Behaviours: which cells of a room are targets. A registry, so adding one is one function.

A behaviour is a function `RoomGrid -> bool mask over cells`; the engine intersects it
with the reachable cells and never needs to change. `behaviours` is a public registry
that plugins add to (see `islandgp.common.registry`). Example of adding one:

    @register("goal", aliases=("reach-goal",))
    def goal_area(grid):
        return grid.centre_x > grid.centre_x.max() - 1.0
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from islandgp.common.registry import Registry

if TYPE_CHECKING:
    from islandgp.common.room import RoomGrid


@dataclass(frozen=True)
class Behaviour:
    name: str
    mark_targets: Callable[[RoomGrid], np.ndarray]
    description: str


behaviours: Registry[Behaviour] = Registry("behaviour")


def register(name: str, aliases: tuple[str, ...] = ()):
    """Decorator: register `fn(grid) -> mask` as behaviour `name` (and its aliases)."""

    def decorate(fn: Callable[[RoomGrid], np.ndarray]) -> Callable[[RoomGrid], np.ndarray]:
        doc = (fn.__doc__ or "").strip().splitlines()
        behaviours.register(name, Behaviour(name, fn, doc[0] if doc else ""), aliases=aliases)
        return fn

    return decorate


def canonical_behaviour(name: str) -> str:
    """The registered name for `name` or one of its aliases; KeyError if unknown."""
    return behaviours.canonical(name)


def get_behaviour(name: str) -> Behaviour:
    return behaviours.get(name)


def behaviour_names() -> list[str]:
    return behaviours.names()


@register("wall", aliases=("wall-following", "wall_following"))
def wall_following(grid: RoomGrid) -> np.ndarray:
    """Reachable cells whose centre is at most r + g from a wall."""
    return grid.reachable & (grid.wall_distance <= grid.world.near_wall)


@register("coverage", aliases=("cover",))
def coverage(grid: RoomGrid) -> np.ndarray:
    """Every reachable cell."""
    return grid.reachable.copy()
