"""Which rooms a population learns on, generation by generation (the learning protocol).

- `resample = 0` (the study's protocol): every generation learns on `rooms`, as named.
- `resample = K`: every K generations the population learns on `draw` rooms drawn
  afresh from `rooms`, which is then a *pool*: a generator without count and seed
  (`gen:indoor?size=6-16`: draw k is `gen:indoor?count=<draw>&seed=<s_k>&size=6-16`),
  or a room set or list, sampled without replacement. Every program of a generation
  meets the same rooms, elites and immigrants included (they are scored again).
- `starts`: each learning room is run from its own start and `starts - 1` more poses
  drawn among its reachable cell centres (a random heading each).
- `validation`: held-out rooms that pick the run's result: each generation the
  `hall_of_fame` best distinct programs are scored on them, and the best so far (the
  *champion*) is what the run reports. `validation_starts`: each validation room is
  run from its own start and `validation_starts - 1` more poses, drawn as for
  `starts` from a stream of their own (fixed for the run, as the rooms are). `test`:
  rooms scored only at the end, never used to choose anything. Rooms of either are never
  drawn for learning.

Everything is seeded from (job seed, draw index) and, where `draw_stream` is not 0,
that stream, never from the island itself: every island, resume and rerun of a job
draws the same rooms. `island_draws` gives island k the stream `draw_stream + k`
(`JobSpec.run_settings`), so the islands of a job learn on different rooms.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np

from islandgp.common.errors import RoomSetError
from islandgp.common.settings import RunSettings, evaluation_hash
from islandgp.common.world.geometry import HEADINGS
from islandgp.common.world.room import Room, RoomGrid, build_grid
from islandgp.rooms.catalog import (
    MAX_GENERATED_AREA,
    expand,
    generated_area,
    is_generated,
    parse_gen,
    resolve_item,
    resolve_rooms,
    spec_items,
)

_DRAW = 0x647261  # purposes of the seed streams
_STARTS = 0x737461
_VALIDATION_STARTS = 0x767374


def _stream(settings: RunSettings, purpose: int, *more: int) -> np.random.Generator:
    return np.random.default_rng([settings.seed, purpose, *more])


def pool_item(pool: str, count: int, seed: int) -> str:
    """The gen item of one draw from a generator pool (`gen:kind?params`)."""
    base, _, query = pool.strip().partition("?")
    return f"{base}?count={count}&seed={seed}" + (f"&{query}" if query else "")


def generators(rooms: str | list[str]) -> list[str]:
    """The generator items of a pool (gen: items without count and seed); a pool is
    either all generators or all named rooms."""
    return [i for i in spec_items(rooms) if is_generated(i) and "count=" not in i]


def is_generator_pool(rooms: str | list[str]) -> bool:
    items = spec_items(rooms)
    return bool(items) and len(generators(rooms)) == len(items)


def check_pool(settings: RunSettings) -> None:
    """The pool of a resampling run can be drawn from (RoomSetError naming the fault)."""
    gens = generators(settings.rooms)
    for g in gens:
        parse_gen(pool_item(g, settings.learning.draw, 0))
    named = [i for i in spec_items(settings.rooms) if i not in set(gens)]
    if named:
        expand(named)


def check_generated_area(settings: RunSettings) -> None:
    """The generated rooms a spec asks for (learning, validation, test) fit
    MAX_GENERATED_AREA, checked from its `gen:` items before any room is built
    (RoomSetError naming the total)."""
    rooms, area = 0, 0.0
    lr = settings.learning
    for what in (settings.rooms, lr.validation, lr.test, lr.pick_with):
        try:
            n, a = generated_area(what, settings.learning.draw)
        except RoomSetError:
            continue  # named where the rooms are resolved, with their own message
        rooms, area = rooms + n, area + a
    if area > MAX_GENERATED_AREA:
        raise RoomSetError(
            f"the rooms ask for {rooms} generated rooms of {area:,.0f} m2 of floor in all, "
            f"over the limit of {MAX_GENERATED_AREA:,.0f} m2 (fewer or smaller rooms)"
        )


class LearningRooms:
    """The rooms of a run: learning rooms by generation, validation and test rooms."""

    def __init__(self, settings: RunSettings, *, allow_paths: bool = True):
        check_generated_area(settings)
        self.settings = settings
        self.learning = settings.learning
        self.allow_paths = allow_paths
        validation = self._fixed(self.learning.validation)
        self.test = self._fixed(self.learning.test)
        self._held_out = {g.room.digest for g in (validation or []) + (self.test or [])}
        self.validation = (
            [
                pose
                for k, g in enumerate(validation)
                for pose in self._more_poses(
                    g, self.learning.validation_starts, _VALIDATION_STARTS, k
                )
            ]
            if validation is not None
            else None
        )
        # rooms scored beside the validation rooms when the champion is picked; a pick
        # never looks at the test rooms
        self.pick_with = self._fixed(self.learning.pick_with)
        tested = {g.room.digest for g in self.test or []}
        for g in self.pick_with or []:
            if g.room.digest in tested:
                raise RoomSetError(
                    f"learning.pick_with holds {g.room.name!r}, a room of learning.test: "
                    "nothing may pick on the test rooms"
                )
        self._pool: list[Room] | None = None
        self._draws: dict[int, list[RoomGrid]] = {}  # the latest draws (a run moves on)

    # --- fixed sets -----------------------------------------------------------------------

    def _grids(self, rooms: list[Room]) -> list[RoomGrid]:
        grids = [build_grid(r, self.settings.world) for r in rooms]
        for g in grids:
            g.targets(self.settings.behaviour)  # checks the room has targets
        return grids

    def _fixed(self, spec: str | list[str] | None) -> list[RoomGrid] | None:
        if spec is None:
            return None
        return self._grids(resolve_rooms(spec, allow_paths=self.allow_paths))

    # --- learning -------------------------------------------------------------------------

    @property
    def resampled(self) -> bool:
        return self.learning.resample > 0

    def draw_index(self, generation: int) -> int:
        return generation // self.learning.resample if self.resampled else 0

    def at(self, generation: int) -> list[RoomGrid]:
        """The rooms generation `generation` learns on (start poses included)."""
        return self._draw(self.draw_index(generation))

    def _draw(self, k: int) -> list[RoomGrid]:
        if k not in self._draws:
            self.adopt(k, self._make_draw(k))
        return self._draws[k]

    def adopt(self, k: int, grids: list[RoomGrid]) -> None:
        """Take draw k as made elsewhere from the same `draw_key(k)` (another island
        process of the same run: equal keys give equal draws)."""
        if k not in self._draws:
            while len(self._draws) >= 2:
                self._draws.pop(next(iter(self._draws)))
        self._draws[k] = grids

    def draw_key(self, k: int) -> str:
        """A digest of everything draw k is made from: the settings that choose, generate,
        pose and grid its rooms, and k."""
        s = self.settings
        blob = json.dumps(
            {
                "rooms": s.rooms,
                "learning": self.learning.identity(),
                "seed": s.seed,
                "behaviour": s.behaviour,
                "world": s.world.identity(),
                "draw": k,
            },
            sort_keys=True,
        )
        return hashlib.sha256(blob.encode()).hexdigest()[:32]

    def _make_draw(self, k: int) -> list[RoomGrid]:
        if not self.resampled:
            rooms = resolve_rooms(self.settings.rooms, allow_paths=self.allow_paths)
        elif is_generator_pool(self.settings.rooms):
            rooms = self._generate(k)
        elif generators(self.settings.rooms):
            rooms = self._mix(k)
        else:
            rooms = self._sample(k)
        grids = self._grids(rooms)
        return [pose for q, g in enumerate(grids) for pose in self._poses(g, k, q)]

    def _draw_rng(self, k: int) -> np.random.Generator:
        """Draw k's stream: (seed, draw purpose, k), and the draw stream if not 0."""
        stream = self.learning.draw_stream
        return _stream(self.settings, _DRAW, k, *((stream,) if stream else ()))

    def _generate(self, k: int) -> list[Room]:
        """Draw k from generators: `draw` rooms shared among them in turn (a mixture)."""
        gens = generators(self.settings.rooms)
        rng = self._draw_rng(k)
        rooms: list[Room] = []
        for j, gen in enumerate(gens):
            count = len(range(j, self.learning.draw, len(gens)))
            seed = int(rng.integers(0, 2**63 - 1))
            if count:
                rooms += resolve_item(pool_item(gen, count, seed))
        return [r for r in rooms if r.digest not in self._held_out]

    def _named_pool(self) -> list[Room]:
        """The pool's named rooms (every item but its generators), less held-out ones."""
        if self._pool is None:
            gens = set(generators(self.settings.rooms))
            named = [i for i in spec_items(self.settings.rooms) if i not in gens]
            items = expand(named, allow_paths=self.allow_paths)
            rooms = [r for item in items for r in resolve_item(item)]
            self._pool = [r for r in rooms if r.digest not in self._held_out]
        if not self._pool:
            raise RoomSetError("the learning pool holds no room that is not held out")
        return self._pool

    def _pick(self, rng: np.random.Generator, count: int) -> list[Room]:
        pool = self._named_pool()
        pick = rng.choice(len(pool), size=min(count, len(pool)), replace=False)
        return [pool[int(i)] for i in sorted(pick)]

    def _sample(self, k: int) -> list[Room]:
        return self._pick(self._draw_rng(k), self.learning.draw)

    def _mix(self, k: int) -> list[Room]:
        """Draw k from a pool of named rooms and generators: the named rooms are one
        source and each generator another, and the `draw` rooms are shared among them
        in turn, the named rooms first (`real:learning,gen:indoor?size=6-16`: 4 + 4)."""
        gens = generators(self.settings.rooms)
        sources = 1 + len(gens)
        rng = self._draw_rng(k)
        seeds = [int(rng.integers(0, 2**63 - 1)) for _ in gens]
        rooms = self._pick(rng, len(range(0, self.learning.draw, sources)))
        for j, (gen, seed) in enumerate(zip(gens, seeds, strict=True), start=1):
            count = len(range(j, self.learning.draw, sources))
            if count:
                rooms += resolve_item(pool_item(gen, count, seed))
        return [r for r in rooms if r.digest not in self._held_out]

    def _poses(self, grid: RoomGrid, k: int, q: int) -> list[RoomGrid]:
        """The learning room from its own start, and `starts - 1` more poses."""
        return self._more_poses(grid, self.learning.starts, _STARTS, k, q)

    def _more_poses(self, grid: RoomGrid, starts: int, purpose: int, *at: int) -> list[RoomGrid]:
        """The room from its own start, and `starts - 1` more poses: reachable cell
        centres and headings drawn from the stream (seed, purpose, *at)."""
        out = [grid]
        if starts > 1:
            rng = _stream(self.settings, purpose, *at)
            cells = np.flatnonzero(grid.reachable)
            for s in range(1, starts):
                c = int(cells[rng.integers(len(cells))])
                out.append(
                    with_start(
                        grid,
                        float(grid.centre_x[c]),
                        float(grid.centre_y[c]),
                        int(rng.integers(HEADINGS)),
                        f"{grid.room.name}@{s}",
                    )
                )
        return out

    def hash_at(self, generation: int) -> str:
        """What the scores of generation `generation` depend on (see evaluation_hash)."""
        s = self.settings
        digests = [g.room.digest for g in self.at(generation)]
        return evaluation_hash(s.behaviour, digests, s.world, generation)

    def shown(self) -> list[RoomGrid]:
        """The rooms a run's result is shown on: its rooms when it learns on fixed rooms,
        else its validation rooms (or its first draw)."""
        if self.resampled:
            return self.validation or self.at(0)
        return self.at(0)


def with_start(grid: RoomGrid, x: float, y: float, heading: int, name: str) -> RoomGrid:
    """The room from another start in a cell it reaches: the same cells and targets."""
    cell = grid.cell_of(x, y)
    index = cell[1] * grid.ncols + cell[0]
    if not grid.reachable[index]:
        raise ValueError(f"({x}, {y}) is not in a reachable cell of {grid.room.name}")
    room = dataclasses.replace(grid.room, name=name, start_x=x, start_y=y, start_heading=heading)
    return dataclasses.replace(grid, room=room, start_cell=index, _targets=grid._targets)


def grids_for(settings: RunSettings, *, allow_paths: bool = True) -> list[RoomGrid]:
    """The rooms a run is shown on, gridded with its world settings and checked to have
    targets for its behaviour (RoomSetError or RoomError on any fault)."""
    return LearningRooms(settings, allow_paths=allow_paths).shown()
