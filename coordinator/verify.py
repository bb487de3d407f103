"""Scores are computed, never claimed: the coordinator scores what an island reports.

An island's report names its best program (and, with validation rooms, its champion)
with a score and a step count. Before the gate admits a report, the coordinator runs
those programs itself, on the rooms the island's own engine scores them on (generation
g's learning draw of the island's settings, or the validation rooms, with the same
noise seed and generation; with `learning.pick_with`, a champion's score is the mean of
its scores on the validation and the pick_with rooms, as the island's pick computes it),
and the figures must be the ones claimed. A checkpoint's
champion is checked the same way, since a resume carries it on. A program costs
milliseconds; a best that stays the best is scored once (the evaluators' caches).

The evaluators are kept per (spec, island settings, draw) in a small LRU, so a job's
islands share them and a flood of jobs cannot grow them without bound.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

from islandgp.common.errors import IslandGPError
from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.gp.evolution import pick_score
from islandgp.common.program import check_program, parse, to_text
from islandgp.common.settings import JobSpec, RunSettings
from islandgp.rooms.learning import LearningRooms

TOLERANCE = 1e-9  # scores are computed the same way on both sides: equal but for rounding
KEEP_RUNS = 16  # run settings whose rooms are kept (each holds its latest draws)
KEEP_EVALUATORS = 32  # evaluators kept over all runs
KEEP_FIGURES = 20_000  # figures of (rooms, program) kept: a best met again costs nothing


class ClaimError(Exception):
    """A report's figures are not what its programs score (`reason`: a counter label)."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


@dataclass
class _Run:
    settings: RunSettings
    rooms: LearningRooms


class Verifier:
    """Scores the programs a report names, on that island's rooms; thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._runs: OrderedDict[str, _Run] = OrderedDict()
        self._evaluators: OrderedDict[tuple[str, str], Evaluator | None] = OrderedDict()
        # figures computed so far: (run, rooms, generation in a noisy world, program)
        self._figures: OrderedDict[tuple, tuple[float, int]] = OrderedDict()
        self._specs: OrderedDict[int, tuple[JobSpec, dict]] = OrderedDict()

    # --- rooms and evaluators -----------------------------------------------------------

    def _run(self, spec: JobSpec, island: int) -> tuple[str, _Run]:
        kept = self._specs.get(id(spec))
        if kept is None or kept[0] is not spec:
            kept = (spec, {})
            self._specs[id(spec)] = kept
            while len(self._specs) > KEEP_RUNS:
                self._specs.popitem(last=False)
        self._specs.move_to_end(id(spec))
        if island not in kept[1]:
            settings = spec.run_settings(island)
            kept[1][island] = (settings.model_dump_json(), settings)
        key, settings = kept[1][island]
        run = self._runs.get(key)
        if run is None:
            run = _Run(settings, LearningRooms(settings, allow_paths=False))
            self._runs[key] = run
            while len(self._runs) > KEEP_RUNS:
                self._runs.popitem(last=False)
        self._runs.move_to_end(key)
        return key, run

    def _evaluator(self, spec: JobSpec, island: int, what: str, generation: int) -> Evaluator:
        """The evaluator of the island's learning rooms at `generation` (`what` =
        "learning"), of its validation rooms ("validation") or of the rooms scored beside
        them in the pick ("pick_with")."""
        run_key, run = self._run(spec, island)
        k = f"draw {run.rooms.draw_index(generation)}" if what == "learning" else what
        key = (run_key, k)  # (the caller holds the lock)
        if key not in self._evaluators:
            s = run.settings
            fixed = {"validation": run.rooms.validation, "pick_with": run.rooms.pick_with}
            grids = run.rooms.at(generation) if what == "learning" else fixed[what]
            self._evaluators[key] = (
                Evaluator(grids, s.behaviour, s.world, cache_size=4096, seed=s.seed)
                if grids
                else None
            )
            while len(self._evaluators) > KEEP_EVALUATORS:
                self._evaluators.popitem(last=False)
        self._evaluators.move_to_end(key)
        ev = self._evaluators[key]
        if ev is None:
            raise ClaimError("bad_score", "a validation score, and the job has no validation rooms")
        return ev

    # --- checks ---------------------------------------------------------------------------

    def score(
        self, spec: JobSpec, island: int, what: str, generation: int, program: str
    ) -> tuple[float, int]:
        """(score, steps) of `program` as island `island` scores it at `generation`."""
        with self._lock:
            run_key, run = self._run(spec, island)
            rooms = f"draw {run.rooms.draw_index(generation)}" if what == "learning" else what
            memo = (run_key, rooms, generation if run.settings.world.noisy else None, program)
            if memo in self._figures:
                self._figures.move_to_end(memo)
                return self._figures[memo]
        settings = run.settings
        try:
            code = check_program(
                parse(program),
                functions=settings.gp.functions,
                max_depth=settings.gp.max_depth,
                sensors=settings.world.sensor_count,
            )
        except (IslandGPError, ValueError) as exc:
            raise ClaimError("bad_program", f"{program[:80]!r}: {exc}") from None
        with self._lock:
            ev = self._evaluator(spec, island, what, generation)
            scores, steps, _ = ev.fitness([code], generation=generation)
            if what == "validation" and run.rooms.pick_with:
                # the island's pick score (`Evolution.pick_scores`), the same arithmetic
                beside = self._evaluator(spec, island, "pick_with", generation)
                scores = pick_score(scores, beside.fitness([code], generation=generation)[0])
            self._figures[memo] = out = (float(scores[0]), int(steps[0]))
            while len(self._figures) > KEEP_FIGURES:
                self._figures.popitem(last=False)
        return out

    def claim(
        self,
        spec: JobSpec,
        island: int,
        what: str,
        generation: int,
        program: str | None,
        score: float | None,
        steps: int | None,
    ) -> None:
        """Raise ClaimError unless `program` scores `score` in `steps` (see `score`)."""
        if program is None or score is None or steps is None:
            raise ClaimError("bad_score", f"a {what} result without program, score or steps")
        got, got_steps = self.score(spec, island, what, generation, program)
        if not (math.isfinite(score) and abs(got - score) <= TOLERANCE and got_steps == steps):
            raise ClaimError(
                "bad_score",
                f"{program[:80]} claims {score!r} in {steps} steps on the {what} rooms of "
                f"generation {generation}; it scores {got!r} in {got_steps}",
            )

    def report(self, spec: JobSpec, island: int, r: dict) -> None:
        """Check a generation report's best and champion (ClaimError when they lie)."""
        g = r["generation"]
        self.claim(spec, island, "learning", g, r["best_program"], r["best_score"], r["best_steps"])
        if r.get("champion_program") is not None:
            cg = r.get("champion_generation")
            if cg is None or not 0 <= cg <= g:
                raise ClaimError("bad_score", f"a champion of generation {cg!r} at {g}")
            self.claim(
                spec,
                island,
                "validation",
                cg,
                r["champion_program"],
                r.get("champion_score"),
                r.get("champion_steps"),
            )

    def champion(self, spec: JobSpec, island: int, champion: dict | None, generation: int) -> None:
        """Check a checkpoint's champion (None: it has none)."""
        if champion is None:
            return
        cg = champion.get("generation")
        if not isinstance(cg, int) or not 0 <= cg <= generation:
            raise ClaimError("bad_score", f"a champion of generation {cg!r} at {generation}")
        program = champion["program"]
        text = program if isinstance(program, str) else to_text(program)
        self.claim(
            spec, island, "validation", cg, text, champion.get("score"), champion.get("steps")
        )
