"""`islandgp trace` and `islandgp export`: a program's actions step by step, and the
program as a controller for a real robot (the code generation is
islandgp.common.controller_export)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from islandgp.cli.evolve import add_world_args, world_fields
from islandgp.cli.options import add, choice, count
from islandgp.common.errors import ProgramError, SettingsError


def add_parsers(sub) -> None:
    p = sub.add_parser(
        "trace",
        help="a program's actions in one room, with the readings it saw",
        description="Run a program in one room and print, per action, the step, the pose "
        "before it (x, y, heading in degrees), the sensor readings the program saw (noise "
        "included) and the action.",
    )
    add_program_args(p)
    add_one_room_arg(p)
    add(p, "--behaviour", "--behavior", dest="behaviour", default="wall", help="wall or coverage")
    add(p, "--seed", type=count(0), default=0, help="the noise seed (a run's seed; default 0)")
    add(p, "--generation", type=count(0), default=0, help="the generation whose noise (0)")
    add(p, "--trial", type=count(0), default=0, help="the trial whose noise (default 0)")
    add(p, "--json", action="store_true", help="one JSON line per action")
    add_world_args(p)
    p.set_defaults(func=cmd_trace)

    p = sub.add_parser(
        "export",
        help="write a program as a controller for a real robot (Python or C)",
        description="Write dependency-free code of a program's controller loop: Python (a "
        "Controller class with act(readings, x, y, heading) -> action) or C (a header and "
        "a source: a state struct and islandgp_controller_act). The file records the world "
        "settings it assumes.",
    )
    add_program_args(p)
    add(p, "--lang", type=choice("python", "c"), default="python", help="python or c")
    add(p, "--out", required=True, env=False, help="FILE.py, or FILE.c (FILE.h beside it)")
    add_world_args(p)
    p.set_defaults(func=cmd_export)


def add_program_args(p: argparse.ArgumentParser, required: bool = True) -> None:
    """--program TEXT or --run DIR (a run folder's best program, with its world)."""
    g = p.add_mutually_exclusive_group(required=required)
    g.add_argument("--program", help="program text")
    g.add_argument(
        "--run", metavar="DIR", help="a run folder: its best program and its world settings"
    )


def add_one_room_arg(p: argparse.ArgumentParser) -> None:
    """--rooms naming exactly one room (--room, the old spelling, still works)."""
    add(p, "--rooms", env=False, help="the room: a name, a room file path or a gen: item")
    p.add_argument("--room", dest="rooms", help=argparse.SUPPRESS)


def one_room(args: argparse.Namespace) -> str:
    if not args.rooms:
        raise SettingsError("give the room: --rooms ROOM")
    return args.rooms


def program_and_world(args: argparse.Namespace) -> tuple:
    """The program of --program or --run, and the world: the run's, then --world and the
    world flags on top."""
    from islandgp.common.settings import parse_settings
    from islandgp.common.world.world_settings import WorldSettings

    if getattr(args, "run", None):
        program, world_doc = _from_run(args.run)
    else:
        program, world_doc = _program(args.program), {}
    world = parse_settings(WorldSettings, {**world_doc, **world_fields(args)}, "world")
    if getattr(args, "program", None):
        check_text_sensors(args.program, world.sensor_count, "--program")
    return program, world


def check_text_sensors(text: str, sensors: int, where: str) -> None:
    """SettingsError at the character offset of the first sensor terminal of a program
    text that a robot of `sensors` sensors lacks."""
    from islandgp.common.program import check_sensors_text

    try:
        check_sensors_text(text, sensors)
    except ProgramError as exc:
        raise SettingsError(f"{where}: bad program for this robot: {exc}") from None


def _program(text: str, flag: str = "--program"):
    from islandgp.common.program import parse

    try:
        return parse(text)
    except ProgramError as exc:
        raise SettingsError(f"{flag}: bad program {exc}") from None


def cmd_trace(args: argparse.Namespace) -> int:
    from islandgp.common.evaluate.evaluator import Evaluator
    from islandgp.common.settings import RunSettings, parse_settings
    from islandgp.rooms.learning import grids_for

    program, world = program_and_world(args)
    settings = parse_settings(
        RunSettings,
        {"rooms": one_room(args), "behaviour": args.behaviour, "world": world.model_dump()},
    )
    if args.trial >= settings.world.trials:
        raise SettingsError(
            f"--trial {args.trial}: this world runs {settings.world.trials} "
            f"trial{'s' if settings.world.trials > 1 else ''} per room (0.."
            f"{settings.world.trials - 1}); set --trials for more"
        )
    grids = grids_for(settings)
    if len(grids) != 1:
        raise SettingsError("--rooms must name exactly one room")
    ev = Evaluator(grids, settings.behaviour, settings.world, seed=args.seed)
    try:
        trace = ev.trace(program, 0, generation=args.generation, trial=args.trial, readings=True)
    except ProgramError as exc:
        raise SettingsError(f"--program: {exc}") from None
    for record in trace.action_records():
        if args.json:
            print(json.dumps(record))
        else:
            readings = " ".join(f"{v:.3f}" for v in record["readings"])
            print(
                f"{record['step']:>5} {record['action']}  x {record['x']:.4f} "
                f"y {record['y']:.4f} heading {record['heading']:.2f}  [{readings}]"
            )
    if not args.json:
        print(f"{trace.visited}/{trace.targets} targets visited in {trace.steps} steps")
    return 0


def _from_run(path: str):
    from islandgp.common.settings import parse_settings
    from islandgp.common.world.world_settings import WorldSettings
    from islandgp.island.run_folder import RunFolder

    folder = RunFolder(path)
    try:
        text = (Path(path) / "best.txt").read_text(encoding="utf-8").strip()
        world = folder.settings["settings"].get("world", {})
    except (OSError, KeyError, ValueError, AttributeError) as exc:
        raise SettingsError(f"--run {path}: not a finished run folder ({exc})") from None
    return _program(text, "--run"), parse_settings(WorldSettings, world, "world").model_dump()


def cmd_export(args: argparse.Namespace) -> int:
    from islandgp.common.controller_export import export_controller

    program, world = program_and_world(args)
    out = Path(args.out)
    try:
        files = export_controller(program, world, args.lang, name=out.stem)
    except ProgramError as exc:
        raise SettingsError(f"program: {exc}") from None
    written = []
    for suffix, text in files.items():
        path = out.with_suffix(suffix)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
        except OSError as exc:
            raise SettingsError(f"--out {path}: cannot write: {exc.strerror}") from None
        written.append(str(path))
    print(f"{', '.join(written)}: controller for {world.sensor_count} sensors")
    return 0
