"""The recommended protocol for a user's own rooms: what `islandgp evolve --rooms
my-building/` gets with no other flag (`--protocol study` turns it off).

    spec = own_building({"rooms": "my-building/", "population": 200}, out / "protocol")

From the rooms named (files, a folder, imported maps), in the order they resolve:
- **validation**: every 4th room (the 4th, 8th, ...; with 2 or 3 rooms, the last) is
  held out of learning and validates, each from its own start and 2 more start poses
  drawn from its reachable cells. With one room nothing can be held out: it validates
  from 4 other start poses, and learns from its own and 1 more each generation.
- **learning**: the other rooms, resampled every generation (up to 8 a draw), each from
  its own start and 1 fresh pose (`learning.starts = 2`).
- **initial programs**: the 8 programs of the follower template (`islandgp
  followers`) that score best on the learning rooms for the run's behaviour (wall or
  coverage); random trees for a plugin's behaviour.
- **held out**: the real buildings' test split (`real:test`), scored at the end.

The validation rooms are written as room files into `folder` (poses seeded from the
spec's seed), and the spec names them by path, so the job is fixed once made.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from islandgp.common.world.behaviours import canonical_behaviour
from islandgp.common.world.geometry import HEADINGS
from islandgp.common.world.room import Room, build_grid
from islandgp.experiments.followers import search
from islandgp.rooms.catalog import expand, resolve_item
from islandgp.rooms.learning import with_start
from islandgp.rooms.occupancy import write_room

EVERY = 4  # every 4th room validates
VALIDATION_POSES = 2  # more start poses per held-out room
SINGLE_ROOM_POSES = 4  # a lone room validates from this many other poses
FOLLOWERS = 8
FOLLOWER_BEHAVIOURS = ("wall", "coverage")  # the template's programs serve both
TEST = "real:test"
_POSES = 0x706F73


def _poses(room: Room, count: int, seed: int, k: int) -> list[Room]:
    """`count` other start poses of `room`: reachable cell centres, random headings."""
    grid = build_grid(room)
    cells = np.flatnonzero(grid.reachable)
    rng = np.random.default_rng([seed, _POSES, k])
    out = []
    for j in range(1, count + 1):
        c = int(cells[rng.integers(len(cells))])
        x, y = float(grid.centre_x[c]), float(grid.centre_y[c])
        out.append(with_start(grid, x, y, int(rng.integers(HEADINGS)), f"{room.name}@{j}").room)
    return out


def split(rooms: list[Room]) -> tuple[list[Room], list[Room]]:
    """(learning, held-out) rooms of a user's set, by the rule in the module docstring."""
    if len(rooms) == 1:
        return rooms, []
    if len(rooms) < EVERY:
        return rooms[:-1], rooms[-1:]
    held = [r for k, r in enumerate(rooms) if k % EVERY == EVERY - 1]
    return [r for k, r in enumerate(rooms) if k % EVERY != EVERY - 1], held


def own_building(data: dict, folder: Path) -> dict:
    """The job spec `data` (which names `rooms`) with the recommended protocol filled in
    where it says nothing: `learning` and, for the wall and coverage behaviours,
    `gp.initial`."""
    items = expand(data["rooms"])
    rooms = [r for item in items for r in resolve_item(item)]
    learning, held = split(rooms)
    seed = int(data.get("seed", 0))
    if held:
        validation = [
            p for k, r in enumerate(held) for p in [r, *_poses(r, VALIDATION_POSES, seed, k)]
        ]
    else:
        validation = _poses(rooms[0], SINGLE_ROOM_POSES, seed, 0)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "learning").mkdir(exist_ok=True)
    (folder / "validation").mkdir(exist_ok=True)
    learn_paths = [
        str(write_room(r, folder / "learning" / f"{k:03d}-{r.name}.json"))
        for k, r in enumerate(learning)
    ]
    valid_paths = [
        str(write_room(r, folder / "validation" / f"{k:03d}-{r.name}.json"))
        for k, r in enumerate(validation)
    ]
    out = {**data, "rooms": learn_paths}
    out["learning"] = {
        "resample": 1,
        "draw": 8,
        "starts": 2,
        "validation": valid_paths,
        "hall_of_fame": 10,
        "test": TEST,
    }
    gp = dict(data.get("gp") or {})
    world = data.get("world") or {}
    spec_robot = not (isinstance(world, dict) and ({"robot", "sensor_count"} & set(world)))
    behaviour = canonical_behaviour(data.get("behaviour", "wall"))
    if "initial" not in gp and spec_robot and behaviour in FOLLOWER_BEHAVIOURS:
        best = search(rooms=(learn_paths,), behaviour=behaviour)  # type: ignore[arg-type]
        gp["initial"] = [s.program for s in best[:FOLLOWERS]]
    out["gp"] = gp
    return out
