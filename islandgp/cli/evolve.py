"""`islandgp evolve`: one population, or local islands over Zenoh, on this machine."""

from __future__ import annotations

import argparse
import json
import sys
import threading
from pathlib import Path

from islandgp.cli.model_flags import flag_fields, section_flags, spec_sections
from islandgp.cli.options import SHARED, add, choice, count, programs_file, read_json_file
from islandgp.cli.show import best_lines
from islandgp.common.errors import SettingsError
from islandgp.common.settings import (
    GPSettings,
    JobSpec,
    LearningSettings,
    MigrationSettings,
    RunSettings,
    parse_settings,
)
from islandgp.common.world.world_settings import WorldSettings
from islandgp.experiments.own_building import own_building

# Every GP, learning, world and migration setting is a flag made from its model's Field
# (`islandgp.cli.model_flags`): the model is its one declaration. The command says only
# what the model cannot: flag names where two sections share a field name, and the
# parser of --initial, which reads a file.
GP_RENAME = {"selection": "parent_selection"}
GP_PARSERS = {"initial": programs_file}
MIGRATION_RENAME = {"count": "emigrants", "mode": "migration_mode"}
# dest -> field, per section of the job spec; a flag left unset keeps the spec's value
GP_FLAGS = flag_fields(GPSettings, GP_RENAME, GP_PARSERS)
LEARNING_FLAGS = flag_fields(LearningSettings)
WORLD_FLAGS = flag_fields(WorldSettings)
MIGRATION_FLAGS = flag_fields(MigrationSettings, MIGRATION_RENAME)
RUN_FLAGS = ("rooms", "behaviour", "population", "generations", "seed", "islands")


def add_rooms_args(
    p: argparse.ArgumentParser, default: str | None = "learning", required: bool = False
) -> None:
    add(
        p,
        "--rooms",
        default=default,
        required=required,
        help="room set name, comma-separated room names, room file paths, folders of room "
        "files (with a /), or a generated "
        "set such as gen:indoor?count=20&seed=7 (default: "
        + (default or "fresh indoor floors every generation, the default protocol")
        + ")",
    )
    add(
        p,
        "--behaviour",
        "--behavior",
        dest="behaviour",
        default="wall" if default else None,
        help="wall (wall-following) or coverage, or a behaviour a plugin adds (default: wall)",
    )


def add_world_args(p: argparse.ArgumentParser) -> None:
    add(
        p,
        "--world",
        metavar="FILE",
        help="world settings as JSON (the robot, its noise, trials...; a job spec's "
        '"world" is read too); the flags below win',
    )
    section_flags(p, WorldSettings)


def read_world_file(path: str) -> dict:
    """The world settings of a --world file: a world object, or a job spec's "world"."""
    data = read_json_file(path, "world settings")
    inner = data.get("world")
    return dict(inner) if isinstance(inner, dict) else data


def world_fields(args: argparse.Namespace) -> dict:
    data = read_world_file(args.world) if getattr(args, "world", None) else {}
    data.update(
        {
            field: getattr(args, flag)
            for flag, field in WORLD_FLAGS.items()
            if getattr(args, flag) is not None
        }
    )
    return data


def add_parser(sub) -> None:
    p = sub.add_parser(
        "evolve",
        help="evolve one population (or --islands N over Zenoh) on this machine",
        description="Evolve programs on this machine and write a run folder. Every flag left "
        "unset takes the value of --config (a job spec file) or the default.",
    )
    add(
        p, "--config", metavar="JOB.json", help="a job spec file (the JSON POST /api/v1/jobs takes)"
    )
    add(
        p,
        "--resume",
        metavar="RUN_DIR",
        help="continue an interrupted run from its folder's checkpoint (same settings)",
    )
    add_rooms_args(p, default=None)
    add(
        p,
        "--population",
        type=count(2),
        help="programs (per island) (default 1000; 400 with --islands)",
    )
    add(p, "--generations", type=count(0), help="generations bred after generation 0 (default 500)")
    add(p, "--seed", type=count(0), help="random seed (default 0)")
    add(p, "--islands", type=count(1, 256), help="island processes on this machine (default 1)")
    add(p, "--out", default="runs/evolve", help="run folder (default: runs/evolve)")
    add(p, "--threads", type=count(1), env=SHARED, help="evaluator threads (default: every core)")
    add(
        p,
        "--checkpoint-every",
        type=count(1),
        default=10,
        help="generations between checkpoints in the run folder (default 10)",
    )
    add(p, "--quiet", action="store_true", help="no progress display")
    add(
        p,
        "--json",
        action="store_true",
        help="no progress display: the result as one JSON document (best.json, the run folder)",
    )
    section_flags(
        p.add_argument_group("genetic programming"),
        GPSettings,
        rename=GP_RENAME,
        parsers=GP_PARSERS,
        metavars={"initial": "FILE"},
        helps={
            "initial": "programs (a file: one per line, # comments) that open the initial "
            "population, one copy each; ramped half-and-half trees fill the rest"
        },
    )
    lg = p.add_argument_group(
        "learning protocol (default without --rooms: fresh indoor floors every generation)"
    )
    add(
        lg,
        "--protocol",
        type=choice("recommended", "study"),
        help="with --rooms: recommended (the default: validation on held-out rooms or start "
        "poses of yours, followers searched on yours, the real buildings' test split held "
        "out) or study (those rooms every generation, random trees, as the source study)",
    )
    section_flags(lg, LearningSettings, metavars={"validation": "ROOMS", "test": "ROOMS"})
    w = p.add_argument_group("world")
    add_world_args(w)
    m = p.add_argument_group("migration (with --islands)")
    section_flags(m, MigrationSettings, rename=MIGRATION_RENAME)
    p.set_defaults(func=cmd_evolve)


def job_from_args(args: argparse.Namespace) -> JobSpec:
    """The job spec: --config (or the defaults), then every flag that was given."""
    data: dict = read_json_file(args.config, "a job spec") if args.config else {}
    for flag in RUN_FLAGS:
        value = getattr(args, flag)
        if value is not None:
            data[flag] = value
    if "islands" not in data:
        data["islands"] = 1
    if data["islands"] == 1 and "population" not in data:
        data["population"] = RunSettings.model_fields["population"].default
    if args.world:
        world = data.get("world")
        data["world"] = {
            **(world if isinstance(world, dict) else {}),
            **read_world_file(args.world),
        }
    given = spec_sections(
        args,
        {
            "gp": GP_FLAGS,
            "world": WORLD_FLAGS,
            "migration": MIGRATION_FLAGS,
            "learning": LEARNING_FLAGS,
        },
    )
    for section, values in given.items():
        data.setdefault(section, {}).update(values)
    own = (
        getattr(args, "rooms", None) is not None
        and "learning" not in data
        and (args.protocol or "recommended") == "recommended"
    )
    searched = own and "initial" not in (data.get("gp") or {})
    if own:  # the user's own rooms, named by --rooms: the recommended protocol
        data = own_building(data, Path(args.out) / "protocol")
    try:
        spec = parse_settings(JobSpec, data)
    except SettingsError as exc:
        raise SettingsError(f"{args.config}: {exc}" if args.config else str(exc)) from None
    if own:
        found = len(spec.gp.initial) if searched else 0
        print(
            f"recommended protocol for your rooms: {len(data['rooms'])} learning, "
            f"{len(data['learning']['validation'])} validation (held out), "
            + (f"{found} followers searched on yours, " if found else "")
            + "the real buildings' test split held out (--protocol study: the study's)",
            file=sys.stderr,
        )
    return spec


def cmd_evolve(args: argparse.Namespace) -> int:
    from islandgp.common.jit import set_threads
    from islandgp.island.local_processes import stop_on_signals

    if args.threads:
        set_threads(args.threads)
    stop = threading.Event()
    stop_on_signals(stop)
    if args.resume:
        return _resume(args, stop)
    spec = job_from_args(args)
    out = Path(args.out)
    from islandgp.cli.launch import compile_first

    compile_first(spec)  # before the first generation (and before the islands start)
    if spec.islands > 1:
        return _evolve_islands(args, spec, out)
    from islandgp.island.population import evolve

    with _progress(args.quiet or args.json, spec.generations) as on_generation:
        result = evolve(
            spec.run_settings(),
            out=out,
            checkpoint_every=args.checkpoint_every,
            stop=stop,
            on_generation=on_generation,
        )
    return _print_result(result, args.json)


def _resume(args: argparse.Namespace, stop: threading.Event) -> int:
    from islandgp.island.population import resume
    from islandgp.island.run_folder import RunFolder

    folder = RunFolder(args.resume)
    try:
        generations = int(folder.settings["settings"]["generations"])
    except (OSError, KeyError, ValueError) as exc:
        raise SettingsError(f"--resume {args.resume}: not a run folder ({exc})") from None
    with _progress(args.quiet or args.json, generations) as on_generation:
        result = resume(
            args.resume,
            checkpoint_every=args.checkpoint_every,
            stop=stop,
            on_generation=on_generation,
        )
    return _print_result(result, args.json)


class _progress:
    """A rich progress bar fed with generation reports (nothing when quiet)."""

    def __init__(self, quiet: bool, total: int):
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self.progress = Progress(
            TextColumn("gen {task.completed:>4.0f}/{task.total:.0f}"),
            BarColumn(),
            TextColumn("best {task.fields[best]:6.2f}  steps {task.fields[steps]:>6}"),
            TimeElapsedColumn(),
            disable=quiet,
        )
        self.task = self.progress.add_task("evolve", total=total, best=0.0, steps=0)

    def __enter__(self):
        self.progress.start()

        def update(report) -> None:
            self.progress.update(
                self.task,
                completed=report.generation,
                best=report.best_score,
                steps=report.best_steps,
            )

        return update

    def __exit__(self, *exc) -> None:
        self.progress.stop()


def _print_result(result, as_json: bool = False) -> int:
    best = result.best
    state = "interrupted" if result.interrupted else "finished"
    if as_json:
        doc = {**result.folder.best_results, "generation": best.generation}
        print(json.dumps({**doc, "state": state, "run_folder": str(result.folder.path)}))
        return 3 if result.interrupted else 0
    print(f"{state} at generation {result.history[-1].generation}")
    print(best_lines({**result.folder.best_results, "generation": best.generation}))
    folder = result.folder.path
    print(f"run folder: {folder}")
    if result.pictures:
        pics = result.pictures
        print(f"path pictures: {pics[0].parent}/ ({len(pics)} rooms, e.g. {pics[0]})")
    print(f"convergence plot: {folder / 'convergence.png'}")
    if result.interrupted:
        print(f"resume with: islandgp evolve --resume {folder}")
        return 3
    return 0


def _evolve_islands(args: argparse.Namespace, spec: JobSpec, out: Path) -> int:
    from islandgp.island.archipelago import run_local

    result = run_local(spec, out, quiet=args.quiet or args.json)  # IslandsFailed: causes
    best = result.best
    assert best is not None
    lost = [i for i, st in result.statuses.items() if st != "finished"]
    if args.json:
        doc = {**result.folder.best_results, "island": best.island}
        doc |= {"generation": best.generation, "run_folder": str(out), "job": result.job}
        doc["islands"] = [
            {"island": i, "state": str(st), "error": result.errors.get(i)}
            for i, st in sorted(result.statuses.items())
        ]
        print(json.dumps(doc))
        return 3 if lost else 0
    print(f"{spec.islands} islands ended")
    doc = result.folder.best_results
    print(best_lines({**doc, "island": best.island, "generation": best.generation}))
    print(f"run folder: {out}  (job {result.job})")
    if result.pictures:
        print(
            f"path pictures: {result.pictures[0].parent}/ ({len(result.pictures)} rooms,"
            f" e.g. {result.pictures[0]})"
        )
    print(f"migration log: {out / 'migrations.jsonl'}")
    if lost:
        print(f"islands that did not finish: {lost} (see {out / 'logs'})")
        for i in lost:
            print(f"  island {i}: {result.errors.get(i) or result.statuses[i]}")
        return 3
    return 0
