"""The one order of programs: higher score first, then fewer steps.

`rank_order` sorts a population; `best_of` picks the best of several candidates (the
islands' bests, say), ties broken by fewer steps and then by the lower island, so every
part of islandgp names the same winner.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Protocol, TypeVar

import numpy as np


def rank_order(scores: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Indexes from best to worst: higher score first, then fewer steps (stable)."""
    return np.lexsort((steps, -scores))


class Ranked(Protocol):
    @property
    def score(self) -> float: ...

    @property
    def steps(self) -> int: ...

    @property
    def island(self) -> int: ...


R = TypeVar("R", bound=Ranked)


def rank_key(score: float, steps: int, island: int = 0) -> tuple[float, int, int]:
    """Sort key of a candidate: smaller is better."""
    return (-score, steps, island)


def best_of(candidates: Iterable[R]) -> R | None:
    """The best candidate (score, then fewer steps, then lower island); None if none."""
    return min(candidates, key=lambda c: rank_key(c.score, c.steps, c.island), default=None)
