"""An example islandgp plugin: a behaviour and a topology, registered when imported.

islandgp imports it the first time a registry is asked for a name it does not know (it
is declared in the `islandgp.plugins` entry-point group of its pyproject.toml), so
every process, island subprocesses and workers included, sees both.
"""

from __future__ import annotations

import numpy as np

from islandgp.common.migration import topologies
from islandgp.common.world.behaviours import register


@register("corners")
def corners(grid) -> np.ndarray:
    """Reachable cells within 1.5 m of a corner of the room's bounding box."""
    xs = (grid.centre_x.min(), grid.centre_x.max())
    ys = (grid.centre_y.min(), grid.centre_y.max())
    near = np.zeros(grid.cells, dtype=np.bool_)
    for x in xs:
        for y in ys:
            near |= np.hypot(grid.centre_x - x, grid.centre_y - y) <= 1.5
    return near


@topologies.register("star")
def star(island: int, islands: int, k: int, seed: int) -> frozenset[int]:
    """Island 0 hears every other island; every other island hears island 0 only."""
    if island == 0:
        return frozenset(range(1, islands))
    return frozenset({0})
