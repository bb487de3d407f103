"""Resolving what a user names as rooms: a set name, room names, or room file paths.

    resolve_rooms("learning")                    # a set: rooms/sets/learning.txt
    resolve_rooms(["rect-01", "u-shape-02"])     # names of files in rooms/
    resolve_rooms("rect-01,u-shape-02")          # the same, comma-separated
    resolve_rooms(["/data/my-room.json"])        # any file, when paths are allowed

Names are checked so they cannot escape the rooms folder; paths are accepted only
where the caller allows them (the command line does, a REST job does not).
"""

from __future__ import annotations

import os
import re
from importlib.resources import files
from importlib.resources.abc import Traversable
from pathlib import Path

from islandgp.common.errors import RoomSetError
from islandgp.common.room import Room, RoomGrid, build_grid, load_room
from islandgp.common.settings import RunSettings

NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")


def rooms_dir() -> Traversable:
    """The bundled rooms (package data of `islandgp.rooms`), or $ISLANDGP_ROOMS when set."""
    env = os.environ.get("ISLANDGP_ROOMS")
    if env:
        return Path(env)
    return files("islandgp.rooms")


def _stems(folder: Traversable, suffix: str) -> list[str]:
    if not folder.is_dir():
        return []
    return sorted(p.name[: -len(suffix)] for p in folder.iterdir() if p.name.endswith(suffix))


def set_names(base: Traversable | None = None) -> list[str]:
    base = base or rooms_dir()
    return _stems(base / "sets", ".txt")


def room_names(base: Traversable | None = None) -> list[str]:
    base = base or rooms_dir()
    return _stems(base, ".json")


def read_set(name: str, base: Traversable | None = None) -> list[str]:
    base = base or rooms_dir()
    lines = (base / "sets" / f"{name}.txt").read_text(encoding="utf-8").splitlines()
    return [ln.strip() for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]


def _looks_like_path(item: str) -> bool:
    return "/" in item or os.sep in item or item.endswith(".json")


def expand(
    spec: str | list[str], *, allow_paths: bool = True, base: Traversable | None = None
) -> list[str]:
    """Turn a room spec into a list of room names and (if allowed) paths, in order."""
    base = base or rooms_dir()
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    sets = set(set_names(base))
    out: list[str] = []
    for raw in items:
        item = raw.strip()
        if not item:
            raise RoomSetError("empty room name in the room list")
        if _looks_like_path(item):
            if not allow_paths:
                raise RoomSetError(f"room {item!r}: paths are not accepted here, use a room name")
            out.append(item)
        elif not NAME_PATTERN.match(item) or ".." in item:
            raise RoomSetError(f"room {item!r}: not a valid room or set name")
        elif item in sets:
            out.extend(read_set(item, base))
        elif (base / f"{item}.json").is_file():
            out.append(item)
        else:
            raise RoomSetError(
                f"unknown room or room set {item!r} (sets: {', '.join(sorted(sets)) or 'none'}; "
                f"see `islandgp rooms list`)"
            )
    return out


def resolve_item(item: str, base: Traversable | None = None) -> list[Room]:
    """The rooms of one item that `expand` returned: a room name or a path."""
    base = base or rooms_dir()
    path = Path(item) if _looks_like_path(item) else base / f"{item}.json"
    return [load_room(path)]


def resolve_rooms(
    spec: str | list[str], *, allow_paths: bool = True, base: Traversable | None = None
) -> list[Room]:
    """Load the rooms a spec names (RoomSetError or RoomError on any fault)."""
    base = base or rooms_dir()
    rooms = []
    for item in expand(spec, allow_paths=allow_paths, base=base):
        rooms.extend(resolve_item(item, base))
    return rooms


def grids_for(settings: RunSettings, *, allow_paths: bool = True) -> list[RoomGrid]:
    """The rooms a run names, gridded with its world settings and checked to have
    targets for its behaviour (RoomSetError or RoomError on any fault)."""
    grids = [
        build_grid(r, settings.world)
        for r in resolve_rooms(settings.rooms, allow_paths=allow_paths)
    ]
    for g in grids:
        g.targets(settings.behaviour)
    return grids
