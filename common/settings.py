"""Validated, frozen settings models of a run: GP, learning, migration, the run and the
job (the robot world's are `islandgp.common.world.world_settings`).

One model per concern. They are validated once, where they enter (a job, the command
line, a message), and written into every result so a run can be reproduced.
"""

from __future__ import annotations

import hashlib
import json
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeVar

from pydantic import (
    BaseModel,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from islandgp.common import migration
from islandgp.common.errors import ProgramError, SettingsError
from islandgp.common.frozen_model import FrozenModel, identity_document
from islandgp.common.learning_protocol import (
    DEFAULT_INITIAL_BY_BEHAVIOUR,
    DEFAULT_LEARNING,
    DEFAULT_POOL,
    DEFAULT_SELECTION_BY_BEHAVIOUR,
)
from islandgp.common.program import check_program, check_sensors_text, parse, to_text
from islandgp.common.world.behaviours import behaviour_names, canonical_behaviour
from islandgp.common.world.world_settings import WorldSettings

if TYPE_CHECKING:
    from islandgp.common.registry import Registry

FunctionSetName = Literal["MEM0", "MEM1", "MEM2", "MEM3"]
MAX_ROOM_ITEMS = 1000  # items of a room list (a set or a gen: item counts as one)


MAX_INIT_DEPTH = 8  # the deepest initial trees (see GPSettings._depth_range)
# defaults that a smaller population or a shorter job may keep (the bounds on these
# fields are the population and the generations, or these)
DEFAULT_TOURNAMENT = 7
DEFAULT_CHECKPOINT_EVERY = 5


class GPSettings(FrozenModel):
    """Genetic programming settings (spec: Evolution defaults)."""

    HASHED_WHEN_SET = {
        "point_mutation_rate": None,
        "point_node_rate": "point_mutation_rate",  # changes nothing while that is 0
        "initial": None,
    }

    functions: FunctionSetName = Field("MEM3", description="function set MEM0..MEM3")
    init_depth: tuple[int, int] = Field(
        (2, 4), description="ramped half-and-half depth range (inclusive)"
    )
    max_depth: int = Field(17, ge=0, le=64, description="maximum tree depth (edges)")
    tournament: int = Field(
        DEFAULT_TOURNAMENT,
        ge=1,
        le=1_000_000,
        description="tournament size (at most the population)",
    )
    crossover_rate: float = Field(0.9, ge=0, le=1, description="subtree crossover probability")
    internal_node_rate: float = Field(
        0.9, ge=0, le=1, description="crossover picks an internal node with this probability"
    )
    mutation_rate: float = Field(0.1, ge=0, le=1, description="subtree mutation probability")
    point_mutation_rate: float = Field(
        0.0,
        ge=0,
        le=1,
        description="point mutation probability: nodes change into others of the same arity",
    )
    point_node_rate: float = Field(
        0.05, gt=0, le=1, description="point mutation: the chance that each node changes"
    )
    mutation_depth: int = Field(4, ge=0, le=17, description="maximum depth of a mutation subtree")
    grow_function_rate: float = Field(
        0.5, ge=0, le=1, description="grow: chance of a function node above the depth limit"
    )
    elitism: int = Field(1, ge=0, description="best programs copied unchanged")
    selection: Literal["tournament", "lexicase"] = Field(
        "tournament",
        description="parent selection: tournament (of `tournament` programs, by score with "
        "parsimony) or lexicase (epsilon-lexicase: each learning room and start a case, "
        "less parsimony, taken in random order, keeping the programs within the case's "
        "median absolute deviation of its best)",
    )
    parsimony: float = Field(
        0.0,
        ge=0,
        le=10,
        description="bloat control: selection ranks programs by score minus this many "
        "points per node (then size, then steps); under lexicase each room's case loses "
        "as many points per node; elites and results keep the plain order",
    )
    initial: tuple[Annotated[str, Field(max_length=20_000)], ...] = Field(
        (),
        max_length=1000,
        description="programs (text form) that open the initial population, one copy each "
        "(as many as the population holds); ramped half-and-half trees fill the rest",
    )

    @field_validator("initial")
    @classmethod
    def _programs(cls, value: tuple[str, ...], info: ValidationInfo) -> tuple[str, ...]:
        """Each program parses, fits the function set and the depth limit (declared
        before it), and is kept in its printed form."""

        functions, max_depth = info.data.get("functions"), info.data.get("max_depth")
        out = []
        for k, text in enumerate(value):
            try:
                code = check_program(parse(text), functions=functions, max_depth=max_depth)
            except ProgramError as e:
                raise ValueError(f"initial program {k}: {e}") from None
            out.append(to_text(code))
        return tuple(out)

    @field_validator("init_depth")
    @classmethod
    def _depth_range(cls, value: tuple[int, int]) -> tuple[int, int]:
        low, high = value
        if low < 0 or high < low:
            raise ValueError(f"init_depth must be [low, high] with 0 <= low <= high, got {value}")
        if high > MAX_INIT_DEPTH:
            # a full tree of IFLTE (4 arguments) at depth d has (4^(d+1) - 1) / 3 nodes:
            # 87,381 at 8, 2.3e10 at 17 (an island that never finishes its first generation)
            # (the count is written out only for depths where it is cheap to compute: a
            # bound of 10^21 would make the message itself take forever)
            nodes = f"up to {(4 ** (high + 1) - 1) // 3:,}" if high <= 64 else "more than 10^38"
            raise ValueError(
                f"init_depth upper bound {high} is over {MAX_INIT_DEPTH}: its full trees "
                f"would have {nodes} nodes"
            )
        return value

    @model_validator(mode="after")
    def _consistent(self) -> GPSettings:
        if self.crossover_rate + self.mutation_rate + self.point_mutation_rate > 1 + 1e-12:
            raise ValueError(
                "crossover_rate + mutation_rate + point_mutation_rate must not exceed 1"
            )
        if self.init_depth[1] > self.max_depth:
            raise ValueError(
                f"init_depth upper bound {self.init_depth[1]} exceeds max_depth {self.max_depth}"
            )
        if self.mutation_depth > self.max_depth:
            raise ValueError("mutation_depth must not exceed max_depth")
        return self


class LearningSettings(FrozenModel):
    """How the rooms a population learns on are chosen (`islandgp.rooms.learning`)."""

    HASHED_WHEN_SET = {
        "pick_with": None,
        "validation_starts": None,
        "draw_stream": "resample",  # changes nothing while the rooms are not drawn
        "island_draws": "resample",
    }

    resample: int = Field(
        0,
        ge=0,
        le=1_000_000,
        description="0: learn on `rooms` every generation (the study's protocol); K: every "
        "K generations learn on `draw` rooms drawn afresh from `rooms`, a pool",
    )
    draw: int = Field(8, ge=1, le=200, description="rooms per draw (with resample)")
    starts: int = Field(
        1, ge=1, le=16, description="start poses per learning room: its own and starts - 1 more"
    )
    draw_stream: int = Field(
        0,
        ge=0,
        le=65_535,
        description="the stream the learning draws come from: 0 is the job's; another "
        "draws other rooms from the same pool (with resample)",
    )
    island_draws: bool = Field(
        False,
        description="each island of a job learns on draws of its own: island k's come "
        "from stream draw_stream + k (off: every island meets the same rooms)",
    )
    validation: str | list[Annotated[str, Field(max_length=1000)]] | None = Field(
        None,
        description="held-out rooms that pick the run's result: each generation's hall of "
        "fame is scored on them and the best so far (the champion) is reported",
    )
    validation_starts: int = Field(
        1,
        ge=1,
        le=16,
        description="start poses per validation room: its own and validation_starts - 1 "
        "more, fixed for the run (the pick's score is the mean over all of them)",
    )
    hall_of_fame: int = Field(
        10, ge=1, le=1000, description="programs per generation scored on the validation rooms"
    )
    test: str | list[Annotated[str, Field(max_length=1000)]] | None = Field(
        None, description="held-out rooms scored at the end only, never used to choose"
    )
    pick_with: str | list[Annotated[str, Field(max_length=1000)]] | None = Field(
        None,
        description="rooms scored beside the validation rooms when the champion is picked: "
        "its pick score is the mean of its scores on the two (for example real:learning; "
        "none by default)",
    )

    @property
    def champion_score_name(self) -> str:
        """What the champion's score is called: "pick" where `pick_with` adds rooms to
        the validation rooms (its score is then the mean of the two), else "validation"."""
        return "pick" if self.pick_with else "validation"


def default_selection(behaviour: object) -> str | None:
    """The default protocol's `gp.selection` for `behaviour` where it has its own
    (DEFAULT_SELECTION_BY_BEHAVIOUR); else None, the field's default."""
    try:
        return DEFAULT_SELECTION_BY_BEHAVIOUR.get(canonical_behaviour(behaviour))  # type: ignore[arg-type]
    except (KeyError, TypeError, AttributeError):
        return None  # the spec's own error is reported where it is validated


def default_initial(behaviour: object, gp: dict, world: object) -> list[str]:
    """The default protocol's `gp.initial` when a spec names none: the behaviour's
    followers (DEFAULT_INITIAL for the wall, DEFAULT_COVERAGE_INITIAL for coverage) that
    fit the spec's depth limit and robot (all of them for the spec's robot); for other
    behaviours, none."""

    try:
        programs = DEFAULT_INITIAL_BY_BEHAVIOUR.get(canonical_behaviour(behaviour), ())  # type: ignore[arg-type]
    except (KeyError, TypeError, AttributeError):
        return []  # the spec's own error is reported where it is validated
    if not programs:
        return []

    depth = gp.get("max_depth", GPSettings.model_fields["max_depth"].default)
    try:
        w = world if isinstance(world, WorldSettings) else WorldSettings.model_validate(world or {})
    except (ValidationError, TypeError):
        return []  # the spec's own error is reported where it is validated
    if not isinstance(depth, int):
        return []
    fit = []
    for text in programs:
        try:
            check_program(parse(text), max_depth=depth, sensors=w.sensor_count)
        except ProgramError:
            continue
        fit.append(text)
    return fit


class RunSettings(FrozenModel):
    """One population's run: what to evolve, on which rooms, for how long.

    A spec that names its `rooms` (and says nothing of `learning`) learns on exactly
    those rooms, from random trees, as in the source study; one that names neither gets
    the default protocol (`DEFAULT_POOL`, `DEFAULT_LEARNING`, and `DEFAULT_INITIAL` as
    `gp.initial` unless it gives its own): fresh building floors every generation, picked
    by a validation set, starting from wall followers."""

    behaviour: str = Field(
        "wall",
        max_length=100,
        description="a registered behaviour: wall, coverage or a plugin's",
        json_schema_extra={"examples": ["wall", "coverage"]},
    )
    rooms: str | list[Annotated[str, Field(max_length=1000)]] = Field(
        DEFAULT_POOL,
        description="a room set name, or a list of room names or room file paths, or "
        "generated sets (gen:indoor?count=20&seed=7); with learning.resample, the pool "
        "drawn from (generators without count and seed, comma-separated or a list, drawn in "
        "turn: gen:indoor?size=6-16,gen:indoor?size=6-16&rough=0.15)",
        json_schema_extra={"minLength": 1, "minItems": 1},
    )
    population: int = Field(1000, ge=2, le=1_000_000)
    generations: int = Field(500, ge=0, le=1_000_000)
    seed: int = Field(0, ge=0, lt=2**63)
    gp: GPSettings = Field(default_factory=GPSettings)
    world: WorldSettings = Field(default_factory=WorldSettings)
    learning: LearningSettings = Field(default_factory=LearningSettings)

    @model_validator(mode="before")
    @classmethod
    def _protocol(cls, data: object) -> object:
        """Named rooms without a word of `learning`: those rooms, every generation. No
        rooms: the default protocol, with whatever `learning` fields are given."""
        if isinstance(data, dict) and "rooms" not in data:
            given = data.get("learning") or {}
            if isinstance(given, dict):
                data = {**data, "learning": {**DEFAULT_LEARNING, **given}}
            gp = data.get("gp") or {}
            behaviour = data.get("behaviour", "wall")
            if isinstance(gp, dict) and "initial" not in gp:
                gp = {**gp, "initial": default_initial(behaviour, gp, data.get("world"))}
                data = {**data, "gp": gp}
            if isinstance(gp, dict) and "selection" not in gp:
                if selection := default_selection(behaviour):
                    data = {**data, "gp": {**gp, "selection": selection}}
        return data

    @field_validator("behaviour")
    @classmethod
    def _known_behaviour(cls, value: str) -> str:

        try:
            return canonical_behaviour(value)
        except KeyError:
            raise ValueError(
                f"unknown behaviour {value!r}; known: {', '.join(behaviour_names())}"
            ) from None

    @field_validator("rooms")
    @classmethod
    def _some_rooms(cls, value: str | list[str]) -> str | list[str]:
        if isinstance(value, list) and not value:
            raise ValueError("rooms must name at least one room")
        if isinstance(value, list) and len(value) > MAX_ROOM_ITEMS:
            raise ValueError(f"at most {MAX_ROOM_ITEMS} room items")
        if isinstance(value, str) and len(value) > 10_000:
            raise ValueError("the room list is longer than 10000 characters")
        if isinstance(value, str) and not value.strip():
            raise ValueError("rooms must not be empty")
        return value

    @model_validator(mode="after")
    def _elitism_fits(self) -> RunSettings:
        if self.gp.elitism >= self.population:
            raise ValueError("gp.elitism must be smaller than the population")
        if self.gp.tournament > max(self.population, DEFAULT_TOURNAMENT):
            raise ValueError(
                f"gp.tournament {self.gp.tournament} is over the population {self.population}"
            )
        if self.gp.initial:
            for k, text in enumerate(self.gp.initial):
                try:
                    check_sensors_text(text, self.world.sensor_count)
                except ProgramError as e:
                    raise ValueError(f"gp.initial program {k}: {e}") from None
        items = [self.rooms] if isinstance(self.rooms, str) else self.rooms
        pools = [i for i in items if i.startswith("gen:") and "count=" not in i]
        if pools and self.learning.resample == 0:
            raise ValueError(
                f"rooms {pools[0]!r} is a pool (a generator without count and seed): "
                "set learning.resample to draw from it, or give count= and seed="
            )
        return self


def evaluation_hash(
    behaviour: str, room_digests: list[str], world: WorldSettings, generation: int | None = None
) -> str:
    """A digest of everything a score depends on: equal digests give equal scores. With
    noise a score also depends on the generation (each meets its own noise)."""
    blob = json.dumps(
        {"behaviour": behaviour, "rooms": room_digests, "world": world.identity()}
        | ({"generation": generation} if world.noisy and generation is not None else {}),
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def settings_document(settings: BaseModel | dict) -> dict:
    """Settings of a run as JSON, each section by the one rule of identity
    (`FrozenModel.HASHED_WHEN_SET`): how checkpoints record and compare settings, so
    that those written before a later field still match."""
    doc = settings.model_dump(mode="json") if isinstance(settings, BaseModel) else dict(settings)
    for section, model in (
        ("gp", GPSettings),
        ("world", WorldSettings),
        ("learning", LearningSettings),
    ):
        if isinstance(doc.get(section), dict):
            doc[section] = identity_document(model, doc[section])
    return doc


def one_line(error: ValidationError, where: str = "") -> str:
    """Flatten a pydantic error into 'field.path: reason; ...' for a one-line message;
    `where` is the path of the model in a job spec ('world': world.robot.turn)."""
    parts = []
    for item in error.errors():
        loc = ".".join(str(p) for p in (where, *item["loc"]) if p != "") or "settings"
        msg = item["msg"].removeprefix("Value error, ")
        parts.append(f"{loc}: {msg}")
    return "; ".join(parts)


M = TypeVar("M", bound=BaseModel)


def parse_settings(model: type[M], data: dict, where: str = "") -> M:
    """Validate `data` as `model`, raising SettingsError with a one-line message whose
    fields are named from `where` (the model's place in a job spec, e.g. 'world')."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise SettingsError(one_line(exc, where)) from None


# --- islands and jobs -----------------------------------------------------------------------


def _registered(kind: str, value: str) -> str:
    """The canonical name of a migration policy (ValueError naming the known ones)."""

    by_kind: dict[str, Registry[Any]] = {
        "topology": migration.topologies,
        "selection": migration.selections,
        "replacement": migration.replacements,
    }
    registry = by_kind[kind]
    try:
        return registry.canonical(value)
    except KeyError as exc:
        raise ValueError(str(exc.args[0])) from None


class MigrationSettings(FrozenModel):
    """How islands exchange programs (spec: every 5 generations, 10%, fully connected)."""

    interval: int = Field(5, ge=1, description="generations between migration points")
    fraction: float = Field(0.1, gt=0, le=0.5, description="share of the island that emigrates")
    count: int | None = Field(
        None,
        ge=1,
        le=1_000_000,
        description="number of emigrants (overrides fraction when set; at most the population)",
    )
    topology: str = Field(
        "fully_connected",
        max_length=100,
        description="who accepts whose migrants: fully_connected, ring, random_k or a "
        "plugin's (see islandgp.common.registry)",
        json_schema_extra={"examples": ["fully_connected", "ring", "random_k"]},
    )
    k: int = Field(
        2, ge=1, le=256, description="random_k: senders each island accepts (at most the others)"
    )
    selection: str = Field(
        "best",
        max_length=100,
        description="which programs emigrate: best, tournament, random or a plugin's",
        json_schema_extra={"examples": ["best", "tournament", "random"]},
    )
    replacement: str = Field(
        "worst",
        max_length=100,
        description="which programs immigrants replace: worst, random, tournament_worst or "
        "a plugin's",
        json_schema_extra={"examples": ["worst", "random", "tournament_worst"]},
    )
    mode: Literal["async", "sync"] = Field(
        "sync",
        description="sync (the default: the same seed gives the same result) waits at "
        "every migration point for each neighbour's batch; async never waits, so what "
        "arrives, and the result, depend on timing",
    )
    sync_timeout: float = Field(
        600.0,
        gt=0,
        le=86_400,
        description="sync: seconds to wait per point; a neighbour that misses a whole "
        "wait is no longer waited for (and the run is no longer reproducible)",
    )
    start_timeout: float = Field(
        30.0,
        ge=0,
        le=86_400,
        description="seconds an island waits at start for the others to be present",
    )

    @field_validator("topology", "selection", "replacement")
    @classmethod
    def _policy(cls, value: str, info) -> str:
        return _registered(info.field_name, value)

    def emigrant_count(self, population: int) -> int:
        if self.count is not None:
            return min(self.count, population - 1)
        return max(1, round(self.fraction * population))


class IslandOverride(FrozenModel):
    """Settings of some islands that differ from the job's (heterogeneous islands: they
    may learn on other room families, with other GP settings, and share what works
    through migration; immigrants from another world are scored again on arrival)."""

    islands: list[int] = Field(min_length=1, max_length=256, description="island indexes")
    rooms: str | list[Annotated[str, Field(max_length=1000)]] | None = None
    learning: LearningSettings | None = None
    gp: GPSettings | None = None


class JobSpec(RunSettings):
    """A whole island-model job: what REST, `islandgp island --config` and experiments take.

    `population` is per island; `seed` is the job seed (island i draws from (seed, i)).
    """

    name: str | None = Field(None, max_length=100, description="optional label")
    islands: int = Field(5, ge=1, le=256, description="number of islands")
    population: int = Field(400, ge=2, le=1_000_000, description="programs per island")
    migration: MigrationSettings = Field(default_factory=MigrationSettings)
    checkpoint_every: int = Field(
        DEFAULT_CHECKPOINT_EVERY,
        ge=1,
        le=1_000_000,
        description="generations between checkpoints (at most the generations)",
    )
    overrides: list[IslandOverride] = Field(
        default_factory=list, max_length=256, description="per-island settings"
    )

    @model_validator(mode="after")
    def _overrides_fit(self) -> JobSpec:
        m = self.migration
        if m.count is not None and m.count > self.population:
            raise ValueError(f"migration.count {m.count} is over the population {self.population}")
        if m.topology == "random_k" and m.k > max(1, self.islands - 1):
            raise ValueError(
                f"migration.k {m.k} is over the other islands ({self.islands - 1}) of the job"
            )
        if self.checkpoint_every > max(DEFAULT_CHECKPOINT_EVERY, self.generations):
            raise ValueError(
                f"checkpoint_every {self.checkpoint_every} is over the generations "
                f"({self.generations})"
            )
        seen: set[int] = set()
        for k, o in enumerate(self.overrides):
            for i in o.islands:
                if not 0 <= i < self.islands:
                    raise ValueError(f"overrides[{k}]: island {i} is outside 0..{self.islands - 1}")
                if i in seen:
                    raise ValueError(f"overrides[{k}]: island {i} is overridden twice")
                seen.add(i)
        for i in seen:
            self.run_settings(i)  # each island's settings must hold together
        return self

    def run_settings(self, island: int | None = None) -> RunSettings:
        """The settings of one island's population (what its checkpoints record): the
        job's, with the island's override applied."""
        data = {k: getattr(self, k) for k in RunSettings.model_fields}
        for o in self.overrides:
            if island is not None and island in o.islands:
                data.update(
                    {
                        k: getattr(o, k)
                        for k in ("rooms", "learning", "gp")
                        if getattr(o, k) is not None
                    }
                )
        settings = RunSettings(**data)
        learning = settings.learning
        if learning.island_draws and island:
            stream = learning.draw_stream + island
            settings = settings.model_copy(
                update={"learning": learning.model_copy(update={"draw_stream": stream})}
            )
        return settings

    def job_id(self) -> str:
        """A stable id derived from the spec: islands started from one file agree on it."""
        data = self.model_dump(mode="json")
        data["world"] = self.world.identity()
        data["gp"] = self.gp.identity()
        data["learning"] = self.learning.identity()
        for o, dumped in zip(self.overrides, data.get("overrides", []), strict=True):
            if o.gp is not None:
                dumped["gp"] = o.gp.identity()
            if o.learning is not None:
                dumped["learning"] = o.learning.identity()
        blob = json.dumps(data, sort_keys=True)
        return "j" + hashlib.sha256(blob.encode()).hexdigest()[:12]
