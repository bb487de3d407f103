"""The seeded evolution loop of one population, usable alone or as an island.

    engine = Evolution(settings, grids)      # fixed learning rooms, or
    engine = Evolution(settings, learning=LearningRooms(settings))  # the settings' protocol
    state, report = engine.init(seed)        # generation 0, evaluated
    state, report = engine.step(state)       # the next generation
    blob = engine.checkpoint(state); state = engine.restore(blob)

`step` returns a new state and leaves its argument untouched. The engine holds only
frozen settings, the rooms and a fitness cache, which changes speed, never results:
the same seed gives the same run, and a run restored from a checkpoint continues
bit-identically. `generations = G` means generation 0 (the initial population) and
G bred generations after it, so G + 1 reports.

Each generation is scored on the rooms the learning protocol gives it
(`islandgp.rooms.learning`, built above the engine and passed in as a `LearningSource`);
with validation rooms, the generation's hall of fame is
scored on them too, and the best so far is the state's *champion*: the run's result.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, TypeVar

import numpy as np

from islandgp.common.codec import MessageError
from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.evaluate.packing import PackedRooms, pack_rooms
from islandgp.common.gp import operators
from islandgp.common.gp.checkpoint import decode_checkpoint, encode_checkpoint
from islandgp.common.gp.generation_report import BestProgram, GenerationReport
from islandgp.common.migration import migration_rng, replacements, selections
from islandgp.common.program import check_program, parse, terminals_for, to_text
from islandgp.common.ranking import rank_order
from islandgp.common.settings import RunSettings, evaluation_hash, settings_document
from islandgp.common.world.room import RoomGrid


def distinct_best(state: IslandState, count: int) -> list[int]:
    """Indexes of the population's `count` best distinct programs (by learning rank)."""
    chosen: list[int] = []
    seen: set[bytes] = set()
    for i in rank_order(state.scores, state.steps):
        key = state.population[i].tobytes()
        if key not in seen:
            seen.add(key)
            chosen.append(int(i))
            if len(chosen) == count:
                break
    return chosen


def make_rng(seed: int, island: int = 0) -> np.random.Generator:
    """The generator for (job seed, island index): independent streams per island."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, island])))


def _copy_rng(rng: np.random.Generator) -> np.random.Generator:
    new = np.random.Generator(np.random.PCG64())
    new.bit_generator.state = rng.bit_generator.state
    return new


@dataclass(frozen=True)
class Champion:
    """The best program on the validation rooms so far, and where it came from."""

    program: np.ndarray = field(repr=False)
    score: float  # its pick score: on the validation rooms (see `Evolution.pick_scores`)
    steps: int
    learning_score: float  # on the learning rooms of its generation
    generation: int

    def beats(self, other: Champion | None) -> bool:
        if other is None:
            return True
        return (self.score, -self.steps) > (other.score, -other.steps)


@dataclass(frozen=True)
class IslandState:
    """Everything that evolves: population, fitness, generation and the RNG state."""

    generation: int
    population: list[np.ndarray]
    scores: np.ndarray
    steps: np.ndarray
    rng: np.random.Generator = field(repr=False)
    evaluations: int = 0  # programs actually run, over the whole run
    seed: int = 0
    island: int = 0
    champion: Champion | None = None

    def best_index(self) -> int:
        return int(rank_order(self.scores, self.steps)[0])

    def result(self) -> BestProgram:
        """The population's result: its champion (the best on the validation rooms so
        far) when it has validation rooms, else the best of its generation."""
        c = self.champion
        if c is not None:
            return BestProgram(
                program=to_text(c.program),
                score=c.score,
                steps=c.steps,
                island=self.island,
                generation=c.generation,
                learning_score=c.learning_score,
                validated=True,
            )
        i = self.best_index()
        return BestProgram(
            program=to_text(self.population[i]),
            score=float(self.scores[i]),
            steps=int(self.steps[i]),
            island=self.island,
            generation=self.generation,
            learning_score=float(self.scores[i]),
        )


T = TypeVar("T")
Draw = tuple[list[RoomGrid], PackedRooms]  # a draw's rooms, gridded, and packed for the kernels


class DrawShare(Protocol):
    """Where populations of one run that learn on the same draws share them, so that
    each draw is made once (`islandgp.island.draw_share`: island processes of one host)."""

    def get_or_build(self, index: int, key: str, build: Callable[[], T]) -> T:
        """Draw `index`'s value stored under `key`, or `build()`, stored for the others."""
        ...


class LearningSource(Protocol):
    """Where a population's learning rooms come from, generation by generation, and the
    validation rooms that pick its result: the settings' learning protocol
    (`islandgp.rooms.learning.LearningRooms`), resolved above the engine and passed in."""

    validation: list[RoomGrid] | None
    pick_with: list[RoomGrid] | None  # scored beside the validation rooms in the pick

    def draw_index(self, generation: int) -> int:
        """Which draw of rooms generation `generation` learns on."""
        ...

    def at(self, generation: int) -> list[RoomGrid]:
        """Generation `generation`'s learning rooms."""
        ...

    def draw_key(self, index: int) -> str:
        """A digest naming draw `index` (where draws are shared)."""
        ...

    def adopt(self, index: int, grids: list[RoomGrid]) -> None:
        """Take draw `index` as built elsewhere (by another population of the run)."""
        ...

    def hash_at(self, generation: int) -> str:
        """A digest of what generation `generation`'s scores depend on."""
        ...


def pick_score(validation: np.ndarray, beside: np.ndarray) -> np.ndarray:
    """Pick scores with `learning.pick_with`: the mean of the validation scores and the
    scores on the pick_with rooms (the one arithmetic of the island and the verifier)."""
    return (validation + beside) / 2.0


class Evolution:
    """A population's evolution with fixed settings.

    Give either `grids` (fixed learning rooms, no validation) or `learning` (the rooms
    of the settings' learning protocol: `LearningRooms(settings)`). `share`: where the
    learning draws are shared with other populations of the run (speed only: a draw is
    the same either way)."""

    def __init__(
        self,
        settings: RunSettings,
        grids: list[RoomGrid] | None = None,
        *,
        learning: LearningSource | None = None,
        share: DrawShare | None = None,
    ):
        if (grids is None) == (learning is None):
            raise TypeError("Evolution takes either grids or learning, not both or neither")
        self.settings = settings
        self.share = share
        self.rooms = learning
        self.grids: list[RoomGrid] = grids if grids is not None else []
        self._evaluators: dict[int, Evaluator] = {}
        self.evaluator = self.evaluator_at(0)
        if grids is None:
            self.grids = self.evaluator.grids  # draw 0's
        valid = self.rooms.validation if self.rooms is not None else None
        self.validator = (
            Evaluator(valid, settings.behaviour, settings.world, seed=settings.seed)
            if valid
            else None
        )
        beside = self.rooms.pick_with if self.rooms is not None and valid else None
        self.pick_with = (
            Evaluator(beside, settings.behaviour, settings.world, seed=settings.seed)
            if beside
            else None
        )
        # the robot's terminals (None: the spec's robot, the operators' default)
        n = settings.world.sensor_count
        self.sensors = n
        self.terminals = None if n == 12 else terminals_for(n)

    def evaluator_at(self, generation: int) -> Evaluator:
        """The evaluator of generation `generation`'s learning rooms."""
        k = self.rooms.draw_index(generation) if self.rooms is not None else 0
        if k not in self._evaluators:
            s = self.settings
            if self.rooms is None:
                grids, packed = self.grids, None
            elif self.share is None:
                grids, packed = self.rooms.at(generation), None
            else:
                grids, packed = self.share.get_or_build(
                    k, self.rooms.draw_key(k), lambda: self._draw(generation)
                )
                self.rooms.adopt(k, grids)
            self._evaluators = {
                k: Evaluator(grids, s.behaviour, s.world, seed=s.seed, packed=packed)
            }
        return self._evaluators[k]

    def _draw(self, generation: int) -> Draw:
        grids = self.rooms.at(generation)  # type: ignore[union-attr]
        return grids, pack_rooms(grids, self.settings.behaviour, self.settings.world)

    def rooms_hash(self, generation: int) -> str:
        """A digest of what generation `generation`'s scores depend on."""
        if self.rooms is not None:
            return self.rooms.hash_at(generation)
        s = self.settings
        return evaluation_hash(
            s.behaviour, [g.room.digest for g in self.grids], s.world, generation
        )

    # --- the loop --------------------------------------------------------------------------

    def init(
        self, seed: int | None = None, island: int = 0
    ) -> tuple[IslandState, GenerationReport]:
        t0 = time.perf_counter()
        seed = self.settings.seed if seed is None else seed
        rng = make_rng(seed, island)
        gp = self.settings.gp
        given = [parse(text) for text in gp.initial[: self.settings.population]]
        population = given + operators.init_ramped(
            rng, gp, self.settings.population - len(given), self.terminals
        )
        scores, steps, counts = self.evaluator_at(0).fitness(population, generation=0)
        state = IslandState(0, population, scores, steps, rng, counts["evaluated"], seed, island)
        return self._finish(state, counts, t0)

    def step(self, state: IslandState) -> tuple[IslandState, GenerationReport]:
        t0 = time.perf_counter()
        gp = self.settings.gp
        rng = _copy_rng(state.rng)
        n = len(state.population)
        order = rank_order(state.scores, state.steps)
        rank = np.empty(n, dtype=np.int64)
        rank[selection_order(state, gp.parsimony)] = np.arange(n)
        pop = state.population
        if gp.selection == "lexicase":
            cases = lexicase_cases(
                self.evaluator_at(state.generation).cases(pop, generation=state.generation),
                pop,
                gp.parsimony,
            )

            def select(count: int) -> np.ndarray:
                return operators.sel_lexicase(rng, cases, count)

        else:

            def select(count: int) -> np.ndarray:
                return operators.sel_tournament(rng, rank, gp.tournament, count)

        children = [pop[i].copy() for i in order[: gp.elitism]]
        while len(children) < n:
            u = rng.random()
            if u < gp.crossover_rate:
                a, b = select(2)
                children.append(operators.cx_subtree(rng, pop[a], pop[b], gp))
            elif u < gp.crossover_rate + gp.mutation_rate:
                (a,) = select(1)
                children.append(operators.mut_subtree(rng, pop[a], gp, self.terminals))
            elif u < gp.crossover_rate + gp.mutation_rate + gp.point_mutation_rate:
                (a,) = select(1)
                children.append(operators.mut_point(rng, pop[a], gp, self.terminals))
            else:
                (a,) = select(1)
                children.append(pop[a].copy())
        scores, steps, counts = self.evaluator_at(state.generation + 1).fitness(
            children, generation=state.generation + 1
        )
        new = IslandState(
            state.generation + 1,
            children,
            scores,
            steps,
            rng,
            state.evaluations + counts["evaluated"],
            state.seed,
            state.island,
            state.champion,
        )
        return self._finish(new, counts, t0)

    def _finish(
        self, state: IslandState, counts: dict, t0: float
    ) -> tuple[IslandState, GenerationReport]:
        """Crown the generation's champion (with validation rooms), then report."""
        found = self._hall_of_fame(state)
        if found is not None and found.beats(state.champion):
            state = dataclasses.replace(state, champion=found)
        return state, self._report(state, counts, time.perf_counter() - t0, found)

    def _hall_of_fame(self, state: IslandState) -> Champion | None:
        """The best of this generation's `hall_of_fame` best distinct programs on the
        validation rooms (ties: fewer steps, then the better learning rank). Generation
        0's hall of fame also holds every initial program (`gp.initial`), so the run's
        result is never worse on the validation rooms than the best program it started
        from."""
        if self.validator is None:
            return None
        chosen = distinct_best(state, self.settings.learning.hall_of_fame)
        if state.generation == 0:
            seen = {state.population[i].tobytes() for i in chosen}
            for i in range(min(len(self.settings.gp.initial), len(state.population))):
                key = state.population[i].tobytes()
                if key not in seen:
                    seen.add(key)
                    chosen.append(i)
        vs, vsteps = self.pick_scores(
            [state.population[i] for i in chosen], generation=state.generation
        )
        j = int(rank_order(vs, vsteps)[0])
        i = chosen[j]
        return Champion(
            program=state.population[i].copy(),
            score=float(vs[j]),
            steps=int(vsteps[j]),
            learning_score=float(state.scores[i]),
            generation=state.generation,
        )

    def pick_scores(
        self, programs: list[np.ndarray], generation: int = 0
    ) -> tuple[np.ndarray, np.ndarray]:
        """(pick scores, validation steps) of `programs`: their scores on the validation
        rooms or, with `learning.pick_with`, the mean of those and their scores on the
        pick_with rooms (each the share of its rooms' targets, in percent)."""
        assert self.validator is not None
        vs, vsteps, _ = self.validator.fitness(programs, generation=generation)
        if self.pick_with is not None:
            vs = pick_score(vs, self.pick_with.fitness(programs, generation=generation)[0])
        return vs, vsteps

    def _report(
        self, state: IslandState, counts: dict, seconds: float, found: Champion | None = None
    ) -> GenerationReport:
        sizes = np.fromiter((p.shape[0] for p in state.population), dtype=np.int64)
        best = state.best_index()
        champion = state.champion
        return GenerationReport(
            generation=state.generation,
            best_score=float(state.scores[best]),
            mean_score=float(state.scores.mean()),
            median_score=float(np.median(state.scores)),
            best_steps=int(state.steps[best]),
            mean_size=float(sizes.mean()),
            max_size=int(sizes.max()),
            distinct=counts["distinct"],
            evaluations=counts["evaluated"],
            seconds=seconds,
            best_program=to_text(state.population[best]),
            validation_score=found.score if found else None,
            validation_steps=found.steps if found else None,
            champion_score=champion.score if champion else None,
            champion_steps=champion.steps if champion else None,
            champion_program=to_text(champion.program) if champion else None,
            champion_generation=champion.generation if champion else None,
            champion_learning_score=champion.learning_score if champion else None,
        )

    # --- migration hooks ------------------------------------------------------------------

    def emigrants(
        self, state: IslandState, k: int, selection: str = "best"
    ) -> list[tuple[np.ndarray, float, int]]:
        """k programs chosen by an emigrant selection policy, with their scores and steps."""
        k = max(0, min(k, len(state.population)))
        rng = migration_rng(state.seed, state.island, state.generation, 1)
        policy = selections.get(selection)
        idx = _checked_indexes(
            f"emigrant selection {selection!r}",
            policy(rng, state.scores, state.steps, k, self.settings.gp.tournament),
            k,
            len(state.population),
        )
        return [
            (state.population[i].copy(), float(state.scores[i]), int(state.steps[i])) for i in idx
        ]

    def immigrate(
        self,
        state: IslandState,
        programs: list[np.ndarray],
        scores: list[float] | None = None,
        steps: list[int] | None = None,
        replacement: str = "worst",
    ) -> IslandState:
        """Put programs in, replacing programs chosen by a replacement policy (never the
        elites). Programs are validated; without trusted scores they are evaluated here."""
        if not programs:
            return state
        gp = self.settings.gp
        programs = [
            check_program(p, functions=gp.functions, max_depth=gp.max_depth, sensors=self.sensors)
            for p in programs
        ]
        n = len(state.population)
        k = min(len(programs), n - gp.elitism)
        if k <= 0:
            return state
        evaluated = 0
        if scores is None or steps is None:
            s_arr, st_arr, counts = self.evaluator_at(state.generation).fitness(
                programs[:k], generation=state.generation
            )
            scores_in, steps_in = s_arr.tolist(), st_arr.tolist()
            evaluated = counts["evaluated"]
        else:
            scores_in, steps_in = list(scores[:k]), list(steps[:k])
        rng = migration_rng(state.seed, state.island, state.generation, 2)
        slots = _checked_indexes(
            f"immigrant replacement {replacement!r}",
            replacements.get(replacement)(
                rng, state.scores, state.steps, k, gp.elitism, gp.tournament
            ),
            k,
            n,
        )
        elites = set(rank_order(state.scores, state.steps)[: gp.elitism].tolist())
        if elites & set(slots.tolist()):
            raise ValueError(f"immigrant replacement {replacement!r} chose an elite to replace")
        population = list(state.population)
        new_scores = state.scores.copy()
        new_steps = state.steps.copy()
        for j, i in enumerate(slots):
            population[i] = programs[j]
            new_scores[i] = scores_in[j]
            new_steps[i] = steps_in[j]
        return IslandState(
            state.generation,
            population,
            new_scores,
            new_steps,
            _copy_rng(state.rng),
            state.evaluations + evaluated,
            state.seed,
            state.island,
            state.champion,
        )

    # --- checkpoints ----------------------------------------------------------------------

    def checkpoint(self, state: IslandState) -> bytes:
        return encode_checkpoint(
            generation=state.generation,
            population=state.population,
            scores=state.scores,
            steps=state.steps,
            rng_state=dict(state.rng.bit_generator.state),
            evaluations=state.evaluations,
            settings=settings_document(self.settings),
            seed=state.seed,
            island=state.island,
            champion=_champion_record(state.champion),
        )

    def restore(self, blob: bytes) -> IslandState:
        data = decode_checkpoint(blob)
        if settings_document(data["settings"]) != settings_document(self.settings):
            raise MessageError("checkpoint was made with other settings")
        gp = self.settings.gp
        population = [
            check_program(p, functions=gp.functions, max_depth=gp.max_depth, sensors=self.sensors)
            for p in data["population"]
        ]
        rng = np.random.Generator(np.random.PCG64())
        try:
            rng.bit_generator.state = data["rng"]
        except (TypeError, ValueError, KeyError) as exc:
            raise MessageError(f"bad RNG state in checkpoint: {exc}") from None
        champion = None
        if data["champion"] is not None:
            c = data["champion"]
            champion = Champion(
                program=check_program(c["program"], functions=gp.functions, sensors=self.sensors),
                score=c["score"],
                steps=c["steps"],
                learning_score=c["learning_score"],
                generation=c["generation"],
            )
        return IslandState(
            data["generation"],
            population,
            data["scores"],
            data["steps"],
            rng,
            data["evaluations"],
            data["seed"],
            data["island"],
            champion,
        )


def selection_order(state: IslandState, parsimony: float) -> np.ndarray:
    """Best first, as selection sees it: the plain order, or with parsimony pressure the
    score less `parsimony` points per node, then fewer nodes, then fewer steps."""
    if parsimony == 0:
        return rank_order(state.scores, state.steps)
    sizes = np.fromiter((p.shape[0] for p in state.population), dtype=np.int64)
    return np.lexsort((state.steps, sizes, -(state.scores - parsimony * sizes)))


def lexicase_cases(shares: np.ndarray, population: list, parsimony: float) -> np.ndarray:
    """The cases lexicase selection sees: each program's share of each learning room's
    targets, less `parsimony` points (hundredths of a share) per node of the program."""
    if parsimony == 0:
        return shares
    sizes = np.fromiter((p.shape[0] for p in population), dtype=np.int64)
    return shares - (parsimony / 100) * sizes[:, None]


def _checked_indexes(policy: str, indexes: object, k: int, n: int) -> np.ndarray:
    """A policy's answer, checked: k distinct indexes of the population (the error names
    the policy, which may come from a plugin)."""
    idx = np.asarray(indexes)
    if idx.ndim != 1 or idx.shape[0] != k or not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"{policy} must return {k} integer indexes, got {idx!r:.80}")
    if k and (idx.min() < 0 or idx.max() >= n or len(set(idx.tolist())) != k):
        raise ValueError(f"{policy} must return {k} distinct indexes in 0..{n - 1}")
    return idx.astype(np.int64)


def _champion_record(champion: Champion | None) -> dict | None:
    if champion is None:
        return None
    return {
        "program": champion.program,
        "score": champion.score,
        "steps": champion.steps,
        "learning_score": champion.learning_score,
        "generation": champion.generation,
    }
