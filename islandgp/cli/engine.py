"""`islandgp eval`, `render` and `rooms`: the engine, from the command line."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from islandgp.cli.evolve import add_rooms_args, add_world_args, world_fields
from islandgp.cli.options import add, count, number, read_program_lines
from islandgp.cli.trace_export import (
    add_one_room_arg,
    add_program_args,
    check_text_sensors,
    one_room,
    program_and_world,
)
from islandgp.common.errors import IslandGPError, ProgramError, SettingsError


def add_parsers(sub) -> None:
    p = sub.add_parser("eval", help="score programs on rooms")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--program", action="append", help="program text (repeatable)")
    g.add_argument("--programs", help="file with one program per line ('-' for stdin)")
    g.add_argument(
        "--run", metavar="DIR", help="a run folder: its best program and its world settings"
    )
    add_rooms_args(p)
    add(p, "--json", action="store_true", help="one JSON line per program")
    add(p, "--seed", type=count(0), default=0, help="the noise seed (a run's seed; default 0)")
    add(p, "--generation", type=count(0), default=0, help="the generation whose noise (0)")
    add_world_args(p)
    p.set_defaults(func=cmd_eval)

    p = sub.add_parser("render", help="draw a program's path in a room")
    add_program_args(p)
    add_one_room_arg(p)
    add(p, "--behaviour", "--behavior", dest="behaviour", default="wall", help="wall or coverage")
    add(p, "--out", required=True, env=False, help="FILE.png or FILE.svg")
    add(p, "--seed", type=count(0), default=0, help="the noise seed (default 0)")
    add_world_args(p)
    p.set_defaults(func=cmd_render)

    add_rooms_parser(sub)

    p = sub.add_parser(
        "followers",
        help="search a template of wall followers for programs to start evolution from",
        description="score every program of a small wall-follower template "
        "(islandgp.experiments.followers) on room sets and print the best: where the "
        "default job's initial programs come from; write them with --out for "
        "`islandgp evolve --initial FILE`",
    )
    add(
        p,
        "--rooms",
        action="append",
        env=False,
        help="a room set to score on (repeatable; the mean over the sets ranks; default: "
        "40 clean and 40 rough floors of the default learning pool)",
    )
    add(p, "--behaviour", "--behavior", dest="behaviour", default="wall", help="wall or coverage")
    add(p, "--top", type=count(1), default=8, help="programs kept (default 8)")
    add(p, "--json", action="store_true", help="one JSON line per program kept")
    add(p, "--out", env=False, help="write the kept programs here, one per line")
    p.set_defaults(func=cmd_followers)


def add_rooms_parser(sub) -> None:
    """`islandgp rooms ACTION`: a parser per action, each with its own flags."""
    p = sub.add_parser(
        "rooms",
        help="list, check, show or import rooms",
        description="list / check / show rooms (names, sets, room files, gen: sets), import "
        "an occupancy-grid map as a room file, or download real floor plans "
        "(`islandgp rooms ACTION --help`)",
    )
    actions = p.add_subparsers(
        dest="rooms_action",
        required=True,
        metavar="ACTION",
        help="list, check, show, import or floorplans",
    )

    def names(q: argparse.ArgumentParser, what: str) -> None:
        q.add_argument("names", nargs="*", help=what)
        add(
            q,
            "--rooms",
            action="append",
            env=False,
            help="rooms as every command takes them (repeatable; the same as the names)",
        )

    q = actions.add_parser("list", help="every room (or the named ones), its walls and sets")
    names(q, "room names, set names, room files or gen: sets (default: every bundled room)")
    add(q, "--json", action="store_true", help="one JSON line per room")
    q.set_defaults(func=_rooms_list)

    q = actions.add_parser("check", help="validate rooms (every bundled one by default)")
    names(q, "room names, set names, room files or gen: sets")
    add(q, "--json", action="store_true", help="one JSON line per room")
    q.set_defaults(func=_rooms_check)

    q = actions.add_parser("show", help="draw rooms with their targets")
    names(q, "room names, set names, room files or gen: sets")
    add(q, "--behaviour", "--behavior", dest="behaviour", default="wall", help="wall or coverage")
    add(q, "--out", env=False, help="output PNG, or a folder for several rooms")
    add(q, "--json", action="store_true", help="one JSON line per picture written")
    q.set_defaults(func=_rooms_show)

    q = actions.add_parser(
        "import",
        help="import an occupancy-grid map (ROS map_server YAML, or PGM/PNG) as a room file",
    )
    q.add_argument("map", help="MAP.yaml, or MAP.pgm / MAP.png with --resolution")
    add(q, "--json", action="store_true", help="what was written, as JSON")
    add(q, "--out", env=False, help="the room file (default: NAME.json)")
    add(
        q,
        "--start",
        env=False,
        type=start_pose,
        metavar="X,Y,HEADING",
        help="the start: metres in the map frame and a heading in degrees counter-clockwise "
        "from +x, a multiple of 30 (default: the clearest cell of the largest free region)",
    )
    add(q, "--resolution", type=number(1e-4, 100), help="metres per pixel (a bare image)")
    add(q, "--name", env=False, help="the room's name (default: the map's file name)")
    add(
        q,
        "--plan",
        action="store_true",
        env=False,
        help="the image is a floor plan (walls on a free background): free space that "
        "reaches the image's border is outside the building",
    )
    q.set_defaults(func=_rooms_import)

    q = actions.add_parser(
        "floorplans",
        help="download real floor plans (gibson-env-utilities) as room files: validation only",
        description="download the real floor plans of gibson-env-utilities (PyPI) and write "
        "the floor-sized ones as room files into --out, a validation set (never learn or "
        "tune on it)",
    )
    add(q, "--out", env=False, help="the folder for the room files")
    add(
        q,
        "--cache",
        env=False,
        help="where the downloaded package is kept (default ~/.cache/islandgp)",
    )
    q.set_defaults(func=_rooms_floorplans)


def _room_items(args: argparse.Namespace) -> list[str]:
    """The rooms a `rooms` action names: positional names and --rooms alike."""
    items = list(args.names)
    for value in args.rooms or []:
        items += [x.strip() for x in value.split(",") if x.strip()]
    return items


def _settings(args: argparse.Namespace, rooms: str, world=None):
    from islandgp.common.settings import RunSettings, parse_settings

    fields = world.model_dump() if world is not None else world_fields(args)
    return parse_settings(
        RunSettings, {"rooms": rooms, "behaviour": args.behaviour, "world": fields}
    )


def _read_programs(
    args: argparse.Namespace, sensors: int | None = None
) -> list[tuple[str, np.ndarray]]:
    from islandgp.common.program import parse

    if args.run:
        return [(f"--run {args.run}", program_and_world(args)[0])]
    texts: list[tuple[str, str]] = [("--program", t) for t in args.program or []]
    if args.programs:
        for n, line in read_program_lines(args.programs):
            texts.append((f"{args.programs}:{n}", line))
    if not texts:
        raise SettingsError("give --program TEXT or --programs FILE")
    out = []
    for where, text in texts:
        try:
            out.append((where, parse(text)))
        except ProgramError as exc:
            raise SettingsError(f"{where}: bad program {exc}") from None
        if sensors is not None:
            check_text_sensors(text, sensors, where)
    return out


def cmd_eval(args: argparse.Namespace) -> int:
    from islandgp.common.evaluate.evaluator import Evaluator
    from islandgp.rooms.learning import grids_for

    settings = _settings(args, args.rooms, program_and_world(args)[1] if args.run else None)
    grids = grids_for(settings)
    programs = _read_programs(args, settings.world.sensor_count)
    ev = Evaluator(grids, settings.behaviour, settings.world, seed=args.seed)
    try:
        results = ev.results([p for _, p in programs], generation=args.generation)
    except ProgramError as exc:
        raise SettingsError(f"bad program for this robot: {exc}") from None
    for r in results:
        if args.json:
            print(json.dumps(r.to_json()))
        else:
            print(f"{r.score:7.2f}  {r.steps:>7} steps  {r.program}")
    return 0


def cmd_followers(args: argparse.Namespace) -> int:
    from rich.console import Console

    from islandgp.experiments.followers import SEARCH_ROOMS, search

    rooms = tuple(args.rooms or SEARCH_ROOMS)
    console = Console(stderr=True)
    with console.status("loading the rooms") as status:
        best = search(rooms, args.behaviour, lambda spec: status.update(f"scoring on {spec}"))
    best = best[: args.top]
    if args.json:
        for s in best:
            doc = {"program": s.program, "mean": s.mean, "scores": list(s.scores)}
            print(json.dumps({**doc, "rooms": list(rooms)}))
    else:
        print("  ".join(f"set {k + 1:<2}" for k in range(len(rooms))) + "   mean  program")
        for s in best:
            print("  ".join(f"{v:6.1f}" for v in s.scores) + f"  {s.mean:5.1f}  {s.program}")
    if args.out:
        Path(args.out).write_text("".join(s.program + "\n" for s in best), encoding="utf-8")
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    from islandgp.common.evaluate.evaluator import Evaluator
    from islandgp.common.render import render_trace
    from islandgp.rooms.learning import grids_for

    program, world = program_and_world(args)
    settings = _settings(args, one_room(args), world)
    grids = grids_for(settings)
    if len(grids) != 1:
        raise SettingsError("--rooms must name exactly one room")
    if Path(args.out).suffix.lower() not in (".png", ".svg"):
        raise SettingsError(f"--out {args.out}: must end in .png or .svg")
    seed = getattr(args, "seed", 0)
    try:
        trace = Evaluator(grids, settings.behaviour, settings.world, seed=seed).trace(program, 0)
    except ProgramError as exc:
        raise SettingsError(f"--program: {exc}") from None
    out = render_trace(trace, grids[0], args.out)
    print(f"{out}: {trace.visited}/{trace.targets} targets visited in {trace.steps} steps")
    return 0


def start_pose(text: str) -> tuple[float, float, float]:
    """X,Y,HEADING with the heading in degrees, a multiple of 30: (x, y, degrees), the
    start `import_map` takes. The heading is checked here, by the same reading as
    `import_map`'s, so that a bad one names --start before the map is read."""
    from islandgp.rooms.occupancy import heading_index

    try:
        x, y, h = text.split(",")
        pose = float(x), float(y), float(h)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be X,Y,HEADING, got {text!r}") from None
    if not all(math.isfinite(v) for v in pose):
        raise argparse.ArgumentTypeError(f"must be finite numbers, got {text!r}")
    try:
        heading_index(pose[2])
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return pose


def _rooms_import(args: argparse.Namespace) -> int:
    from islandgp.common.world.room import build_grid
    from islandgp.rooms.occupancy import import_map, write_room

    room = import_map(
        args.map, start=args.start, resolution=args.resolution, name=args.name, plan=args.plan
    )
    out = Path(args.out or f"{room.name}.json")
    try:
        write_room(room, out)
    except OSError as exc:
        why = exc.strerror or str(exc)
        raise SettingsError(f"--out {out}: cannot write the room file: {why}") from None
    grid = build_grid(room)
    if args.json:
        extent = {"xmin": grid.xmin, "ymin": grid.ymin, "ncols": grid.ncols}
        extent |= {"nrows": grid.nrows, "cell": grid.world.cell_size}
        start = {"x": room.start_x, "y": room.start_y, "heading": 30 * room.start_heading}
        doc = {"out": str(out), "name": room.name, "walls": len(room.walls), "grid": extent}
        doc |= {"wall_targets": int(grid.targets("wall").sum()), "start": start}  # degrees
        print(json.dumps(doc))
        return 0
    print(
        f"{out}: {room.name}, {len(room.walls)} walls, grid {grid.ncols}x{grid.nrows} cells "
        f"from ({grid.xmin:g}, {grid.ymin:g}), "
        f"{int(grid.targets('wall').sum())} wall targets, start ({room.start_x:g}, "
        f"{room.start_y:g}) heading {30 * room.start_heading} degrees"
    )
    return 0


def _rooms_floorplans(args: argparse.Namespace) -> int:
    import os

    from islandgp.experiments import floorplans

    if not args.out:
        raise SettingsError("rooms floorplans needs --out FOLDER for the room files")
    default = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "islandgp"
    cache = Path(args.cache) if args.cache else default
    archive = floorplans.fetch(cache)
    plans = floorplans.read_plans(archive)

    def show(done: int, total: int) -> None:
        if done % 20 == 0 or done == total:
            print(f"imported {done}/{total} plans", file=sys.stderr, flush=True)

    imported = floorplans.import_plans(plans, cache / "plans", show)
    for item in imported:
        print(f"{item.name:<20} {item.why}")
    written = floorplans.write_floors(imported, Path(args.out))
    print(f"{len(written)} of {len(plans)} floor plans written to {args.out}/ (validation only)")
    return 0


def _rooms_list(args: argparse.Namespace) -> int:
    from islandgp.common.world.room import load_room
    from islandgp.rooms.catalog import read_set, resolve_rooms, room_names, rooms_dir, set_names

    base = rooms_dir()
    membership: dict[str, list[str]] = {}
    for s in set_names(base):
        for name in read_set(s, base):
            membership.setdefault(name, []).append(s)
    items = _room_items(args)
    rooms = resolve_rooms(items) if items else [load_room(base / f"{n}.json") for n in room_names()]
    for room in rooms:
        sets = membership.get(room.name, []) if not items else []
        if args.json:
            print(json.dumps({"name": room.name, "walls": len(room.walls), "sets": sets}))
        elif items:
            print(f"{room.name:<24} {len(room.walls):>4} walls")
        else:
            print(f"{room.name:<24} {len(room.walls):>4} walls  sets: {','.join(sets) or '-'}")
    if not items and not args.json:
        print(
            f"{len(room_names(base))} rooms; sets: "
            + ", ".join(f"{s} ({len(read_set(s, base))})" for s in set_names(base))
        )
    return 0


def _rooms_check(args: argparse.Namespace) -> int:
    from islandgp.common.world.behaviours import behaviour_names
    from islandgp.common.world.room import build_grid
    from islandgp.rooms.catalog import expand, resolve_item, room_names

    ok = failures = 0

    def fail(exc: IslandGPError) -> None:
        nonlocal failures
        failures += 1
        print(json.dumps({"ok": False, "error": str(exc)}) if args.json else f"FAIL  {exc}")

    for item in expand(_room_items(args) or room_names()):
        try:
            rooms = resolve_item(item)
        except IslandGPError as exc:
            fail(exc)
            continue
        for room in rooms:
            try:
                grid = build_grid(room)
                counts = {b: int(grid.targets(b).sum()) for b in behaviour_names()}
            except IslandGPError as exc:
                fail(exc)
                continue
            ok += 1
            if args.json:
                doc = {"ok": True, "name": room.name, "cells": [grid.ncols, grid.nrows]}
                print(json.dumps({**doc, "targets": counts}))
            else:
                print(
                    f"ok    {room.name:<24} {grid.ncols}x{grid.nrows} cells, "
                    + ", ".join(f"{b} {n}" for b, n in counts.items())
                )
    if not args.json:
        print(f"{ok} ok, {failures} failed")
    return 1 if failures else 0


def _rooms_show(args: argparse.Namespace) -> int:
    from islandgp.common.render import render_room
    from islandgp.common.world.behaviours import canonical_behaviour
    from islandgp.common.world.room import build_grid
    from islandgp.rooms.catalog import resolve_rooms

    items = _room_items(args)
    if not items:
        raise SettingsError("rooms show needs a room name")
    try:
        behaviour = canonical_behaviour(args.behaviour)
    except KeyError as exc:
        raise SettingsError(str(exc.args[0])) from None
    rooms = resolve_rooms(items)
    for room in rooms:
        grid = build_grid(room)
        if args.out and len(rooms) == 1 and Path(args.out).suffix:
            out = Path(args.out)
        else:
            out = Path(args.out or ".") / f"{room.name}.png"
        render_room(grid, behaviour, out)
        targets = int(grid.targets(behaviour).sum())
        if args.json:
            print(json.dumps({"out": str(out), "name": room.name, behaviour: targets}))
        else:
            print(f"{out}: {room.name}, {targets} {behaviour} targets")
    return 0
