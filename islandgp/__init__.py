"""islandgp: island-model genetic programming of robot controllers.

The Python API, in the spirit of DEAP and pygmo:

    import islandgp as ig

    settings = ig.RunSettings(population=100, generations=10, seed=1)  # default protocol
    result = ig.evolve(settings, out="runs/demo")          # one population
    print(result.best.program, result.best.score)
    ig.score(["(PROGN2 MF TL)"], rooms="learning")[0].score  # score programs
    ig.run_archipelago(ig.JobSpec(islands=3, population=40, generations=5), "runs/isl")
    with ig.LocalService("runs/svc", workers=2) as svc:      # coordinator + workers
        job = svc.client.submit(ig.JobSpec(islands=2, population=30, generations=3))
        for event in svc.client.events(job["id"]): ...
    ig.RunFolder("runs/demo").best                          # read a run folder

Names are imported on first use, so `import islandgp` stays cheap.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

from islandgp.common.version import __version__

# public name -> module that defines it
_EXPORTS = {
    # settings
    "RunSettings": "islandgp.common.settings",
    "JobSpec": "islandgp.common.settings",
    "GPSettings": "islandgp.common.settings",
    "WorldSettings": "islandgp.common.settings",
    "MigrationSettings": "islandgp.common.settings",
    "StudyProtocolWarning": "islandgp.common.learning_protocol",
    "DEFAULT_INITIAL": "islandgp.common.learning_protocol",
    "DEFAULT_COVERAGE_INITIAL": "islandgp.common.learning_protocol",
    # programs and rooms
    "parse": "islandgp.common.program",
    "to_text": "islandgp.common.program",
    "Room": "islandgp.common.world.room",
    "RoomGrid": "islandgp.common.world.room",
    "load_room": "islandgp.common.world.room",
    "build_grid": "islandgp.common.world.room",
    "resolve_rooms": "islandgp.rooms.catalog",
    "grids_for": "islandgp.rooms.learning",
    # scoring and evolution
    "Evaluator": "islandgp.common.evaluate.evaluator",
    "ProgramResult": "islandgp.common.evaluate.program_results",
    "RoomResult": "islandgp.common.evaluate.program_results",
    "Evolution": "islandgp.common.gp.evolution",
    "search_followers": "islandgp.experiments.followers",
    "own_building": "islandgp.experiments.own_building",
    "GenerationReport": "islandgp.common.gp.generation_report",
    "BestProgram": "islandgp.common.gp.generation_report",
    "evolve": "islandgp.island.population",
    "resume": "islandgp.island.population",
    "EvolveResult": "islandgp.island.population",
    "RunFolder": "islandgp.island.run_folder",
    # islands and the service
    "Archipelago": "islandgp.island.archipelago",
    "ArchipelagoResult": "islandgp.island.archipelago",
    "Client": "islandgp.coordinator.client",
    "LocalService": "islandgp.coordinator.local",
    # extension points (see islandgp.common.registry)
    "behaviours": "islandgp.common.world.behaviours",
    "register_behaviour": "islandgp.common.world.behaviours",
    "topologies": "islandgp.common.migration",
    "selections": "islandgp.common.migration",
    "replacements": "islandgp.common.migration",
    # errors
    "IslandGPError": "islandgp.common.errors",
    "IslandsFailed": "islandgp.common.errors",
    "ProgramError": "islandgp.common.errors",
    "RoomError": "islandgp.common.errors",
    "SettingsError": "islandgp.common.errors",
}
_RENAMED = {"register_behaviour": "register", "search_followers": "search"}

__all__ = [*_EXPORTS, "__version__", "run_archipelago", "score"]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(import_module(_EXPORTS[name]), _RENAMED.get(name, name))
        globals()[name] = value
        return value
    raise AttributeError(f"module 'islandgp' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)


def score(
    programs: list[Any],
    rooms: str | list[str] = "learning",
    behaviour: str = "wall",
    world: Any = None,
) -> list[Any]:
    """Score programs (texts or opcode arrays) on rooms: one `ProgramResult` each, with
    the overall and per-room figures, in one compiled batch."""
    from islandgp.common.evaluate.evaluator import Evaluator
    from islandgp.common.program import parse
    from islandgp.common.settings import RunSettings
    from islandgp.common.world.world_settings import WorldSettings
    from islandgp.rooms.learning import grids_for

    settings = RunSettings(rooms=rooms, behaviour=behaviour, world=world or WorldSettings())
    arrays = [parse(p) if isinstance(p, str) else p for p in programs]
    return Evaluator(grids_for(settings), settings.behaviour, settings.world).results(arrays)


def run_archipelago(spec: Any, out: str, quiet: bool = True) -> Any:
    """Run a job as local island processes over Zenoh; returns an `ArchipelagoResult`
    (its best program, each island's end and `errors`, the run folder). Raises
    `IslandsFailed`, naming each island's cause, when no island reported a generation
    (a behaviour registered only in this script, say: put it in a plugin). A spec that
    names rooms and no `learning` warns (`StudyProtocolWarning`) that it runs the
    study's protocol."""
    import warnings

    from islandgp.common.learning_protocol import StudyProtocolWarning, study_protocol_warning
    from islandgp.island.archipelago import run_local

    words = study_protocol_warning(spec)
    if words is not None:
        warnings.warn(words, StudyProtocolWarning, stacklevel=2)
    return run_local(spec, out, quiet=quiet)


if TYPE_CHECKING:  # for type checkers and IDEs: the lazy names, imported for real
    from islandgp.common.errors import (
        IslandGPError,
        IslandsFailed,
        ProgramError,
        RoomError,
        SettingsError,
    )
    from islandgp.common.evaluate.evaluator import Evaluator
    from islandgp.common.evaluate.program_results import ProgramResult, RoomResult
    from islandgp.common.gp.evolution import Evolution
    from islandgp.common.gp.generation_report import BestProgram, GenerationReport
    from islandgp.common.learning_protocol import (
        DEFAULT_COVERAGE_INITIAL,
        DEFAULT_INITIAL,
        StudyProtocolWarning,
    )
    from islandgp.common.migration import replacements, selections, topologies
    from islandgp.common.program import parse, to_text
    from islandgp.common.settings import GPSettings, JobSpec, MigrationSettings, RunSettings
    from islandgp.common.world.behaviours import behaviours
    from islandgp.common.world.behaviours import register as register_behaviour
    from islandgp.common.world.room import Room, RoomGrid, build_grid, load_room
    from islandgp.common.world.world_settings import WorldSettings
    from islandgp.coordinator.client import Client
    from islandgp.coordinator.local import LocalService
    from islandgp.island.archipelago import Archipelago, ArchipelagoResult
    from islandgp.island.population import EvolveResult, evolve, resume
    from islandgp.island.run_folder import RunFolder
    from islandgp.rooms.catalog import resolve_rooms
    from islandgp.rooms.learning import grids_for
