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
from typing import Any, Protocol, TypeVar

import numpy as np

from islandgp.common.registry import Registry


class RoomCells(Protocol):
    """What a behaviour reads of a room's grid (`islandgp.common.world.room.RoomGrid` has
    these and more: `centre_x`, `centre_y`, `blocked`, ...). Typed here by shape so
    that behaviours sit below the room that asks them for targets."""

    reachable: np.ndarray  # bool per cell
    wall_distance: np.ndarray  # metres from each cell's centre to the nearest wall
    world: Any  # the WorldSettings the grid was built for (`near_wall`: r + g)


@dataclass(frozen=True)
class Behaviour:
    name: str
    mark_targets: Callable[[Any], np.ndarray]  # a RoomGrid -> a bool mask over its cells
    description: str


MarkTargets = TypeVar("MarkTargets", bound=Callable[..., np.ndarray])

behaviours: Registry[Behaviour] = Registry("behaviour")


def register(name: str, aliases: tuple[str, ...] = ()):
    """Decorator: register `fn(grid) -> mask` as behaviour `name` (and its aliases)."""

    def decorate(fn: MarkTargets) -> MarkTargets:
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
def wall_following(grid: RoomCells) -> np.ndarray:
    """Reachable cells whose centre is at most r + g from a wall."""
    return grid.reachable & (grid.wall_distance <= grid.world.near_wall)


@register("coverage", aliases=("cover",))
def coverage(grid: RoomCells) -> np.ndarray:
    """Every reachable cell."""
    return grid.reachable.copy()
