"""One population evolved on this machine, with a run folder that survives interruption.

    result = evolve(RunSettings(population=200, generations=50))
    result.best.program, result.best.score

With `out`, the run folder (see `islandgp.island.run_folder`) is kept up to date: a
checkpoint every `checkpoint_every` generations, and when `stop` is set (SIGTERM or
Ctrl-C in the CLI) the generation in progress ends, then the checkpoint and a complete
run folder for the generations done are written. `resume(folder)` continues such a run
bit-identically: it ends with the same best program, score and history as a run that
was never interrupted (only the `evaluations` and `seconds` of each report, which are
speed figures, differ).
"""

from __future__ import annotations

import json
import threading
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from islandgp.common.errors import SettingsError
from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.gp.evolution import Evolution, IslandState, distinct_best
from islandgp.common.gp.generation_report import BestProgram, GenerationReport
from islandgp.common.learning_protocol import StudyProtocolWarning, study_protocol_warning
from islandgp.common.program import parse
from islandgp.common.settings import RunSettings
from islandgp.common.world.room import RoomGrid
from islandgp.island.run_folder import RunFolder
from islandgp.rooms.held_out import held_out_report
from islandgp.rooms.learning import LearningRooms

OnGeneration = Callable[[GenerationReport], None]


@dataclass
class EvolveResult:
    """How a run ended: its best program, every generation's report, the final state."""

    best: BestProgram
    history: list[GenerationReport]
    state: IslandState = field(repr=False)
    settings: RunSettings
    folder: RunFolder | None = None
    interrupted: bool = False  # stopped before its last generation (resumable)
    pictures: list[Path] = field(default_factory=list)

    @property
    def finished(self) -> bool:
        return not self.interrupted


def evolve(
    settings: RunSettings,
    *,
    out: str | Path | None = None,
    grids: list[RoomGrid] | None = None,
    checkpoint_every: int = 10,
    stop: threading.Event | None = None,
    on_generation: OnGeneration | None = None,
    pictures: bool = True,
) -> EvolveResult:
    """Evolve one population from generation 0 (see the module docstring). Settings
    that name rooms and no `learning` warn (`StudyProtocolWarning`) that they run the
    study's protocol."""
    words = study_protocol_warning(settings)
    if words is not None:
        warnings.warn(words, StudyProtocolWarning, stacklevel=2)
    learning = None if grids is not None else LearningRooms(settings)
    engine = Evolution(settings, grids, learning=learning)
    folder = RunFolder(out) if out is not None else None
    if folder is not None:
        folder.path.mkdir(parents=True, exist_ok=True)
        folder.write_settings(settings, shown_grids(engine), {"command": "evolve"})
    state, report = engine.init()
    return _continue(
        engine, state, [report], folder, checkpoint_every, stop, on_generation, pictures
    )


def resume(
    out: str | Path,
    *,
    checkpoint_every: int = 10,
    stop: threading.Event | None = None,
    on_generation: OnGeneration | None = None,
    pictures: bool = True,
) -> EvolveResult:
    """Continue the run in folder `out` from its checkpoint, to its last generation."""
    folder = RunFolder(out)
    try:
        settings = RunSettings.model_validate(folder.settings["settings"])
        blob = folder.checkpoint
        history = [GenerationReport.model_validate(h) for h in folder.history]
    except FileNotFoundError as exc:
        raise SettingsError(
            f"{out}: not a resumable run folder ({exc.filename} is missing)"
        ) from None
    except (KeyError, ValueError, json.JSONDecodeError) as exc:
        raise SettingsError(f"{out}: unreadable run folder: {exc}") from None
    engine = Evolution(settings, learning=LearningRooms(settings))
    state = engine.restore(blob)
    history = [h for h in history if h.generation <= state.generation]
    if [h.generation for h in history] != list(range(state.generation + 1)):
        raise SettingsError(f"{out}: history.json does not cover generations 0..{state.generation}")
    return _continue(
        engine, state, history, folder, checkpoint_every, stop, on_generation, pictures
    )


def _continue(
    engine: Evolution,
    state: IslandState,
    history: list[GenerationReport],
    folder: RunFolder | None,
    checkpoint_every: int,
    stop: threading.Event | None,
    on_generation: OnGeneration | None,
    pictures: bool,
) -> EvolveResult:
    settings = engine.settings
    if on_generation is not None:
        for report in history:
            on_generation(report)
    while state.generation < settings.generations and not (stop and stop.is_set()):
        state, report = engine.step(state)
        history.append(report)
        if on_generation is not None:
            on_generation(report)
        if folder is not None and checkpoint_every and state.generation % checkpoint_every == 0:
            # history first: a checkpoint is never on disk without the history that
            # covers it, whenever the run is killed (resume drops what is ahead)
            folder.write_history(history)
            folder.write_checkpoint(engine.checkpoint(state))
    result = EvolveResult(
        best=state.result(),
        history=history,
        state=state,
        settings=settings,
        folder=folder,
        interrupted=state.generation < settings.generations,
    )
    if folder is not None:
        folder.write_history(history)
        folder.write_checkpoint(engine.checkpoint(state))
        folder.write_convergence(history, _title(engine), settings)
        best = parse(result.best.program)
        result.pictures = folder.write_best(
            Evaluator(shown_grids(engine), settings.behaviour, settings.world, seed=settings.seed),
            best,
            settings,
            {
                "generation": result.best.generation,
                "interrupted": result.interrupted,
                **held_out_scores(
                    settings, best, result.best, _protocol(engine), final_hall(engine, state)
                ),
            },
            pictures=pictures,
            generation=result.best.generation,
        )
    return result


def shown_grids(engine: Evolution) -> list[RoomGrid]:
    """Where a run's result is shown: its learning rooms, or its validation rooms."""
    rooms = _protocol(engine)
    return rooms.shown() if rooms is not None else engine.grids


def _protocol(engine: Evolution) -> LearningRooms | None:
    """The learning protocol's rooms of an engine (None: it learns on fixed rooms, or on
    a source of its own)."""
    return engine.rooms if isinstance(engine.rooms, LearningRooms) else None


def held_out_scores(
    settings: RunSettings,
    program,
    best: BestProgram,
    rooms: LearningRooms | None = None,
    candidates: list | None = None,
) -> dict:
    """The result's scores beside each other: learning, validation, the held-out test
    rooms (scored here, at the end, and never used to choose anything), and the gain
    over the best initial program on each (`islandgp.rooms.held_out`)."""
    return held_out_report(settings, program, best, rooms, candidates or [])


def final_hall(engine: Evolution, state: IslandState) -> list:
    """The final generation's `hall_of_fame` best distinct programs (by learning score)."""
    return [
        state.population[i] for i in distinct_best(state, engine.settings.learning.hall_of_fame)
    ]


def _title(engine: Evolution) -> str:
    s = engine.settings
    rooms = _protocol(engine)
    if rooms is not None and rooms.resampled:
        where = f"{s.learning.draw} rooms drawn every {s.learning.resample} generation(s)"
    else:
        where = f"{len(engine.grids)} rooms"
    return f"{s.behaviour} on {where}, population {s.population}"
