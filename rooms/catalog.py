"""Resolving what a user names as rooms: a set name, room names, room file paths, or
generated rooms.

    resolve_rooms("learning")                    # a set: rooms/sets/learning.txt
    resolve_rooms(["rect-01", "u-shape-02"])     # names of files in rooms/
    resolve_rooms("rect-01,u-shape-02")          # the same, comma-separated
    resolve_rooms(["/data/my-room.json"])        # any file, when paths are allowed
    resolve_rooms("/data/floors/")               # every room file in a folder, by name
    resolve_rooms("gen:indoor?count=20&seed=7")  # 20 generated rooms (no files)
    resolve_rooms("real:validation")             # real buildings' floors, one split

Real buildings are named by ``real:<split>`` (``real:learning``, ``real:validation``,
``real:test``): the floors of scanned buildings, split by building
(`islandgp.rooms.buildings`, prepared once per machine into its cache).

Names are checked so they cannot escape the rooms folder; paths are accepted only
where the caller allows them (the command line does, a REST job does not).

Generated rooms are named by one item, accepted everywhere (paths allowed or not, in a
list, a comma-separated string, or a line of a set file)::

    gen:<kind>?count=<n>&seed=<s>[&<param>=<value>...]

- ``kind``: ``indoor`` (`islandgp.rooms.indoor`: building floors 5-20 m by default), or
  one of the bundled rooms' kinds ``rect``, ``l-shape``, ``u-shape``, ``doors``,
  ``pillars``, ``free-walls`` (`islandgp.rooms.generate`, cycling through its plans).
- ``count`` (required): 1..1000 rooms; ``seed`` (required): an integer 0 <= s < 2**63.
  Room k (0-based) is drawn from its own stream, so ``count=5`` gives the first five
  rooms of ``count=20``; names are ``<kind>-s<seed>-<kkk>`` (``indoor-s7-003``; indoor
  rooms with other than default parameters get a tag: ``indoor-s7-<tag>-003``).
- ``indoor`` parameters: ``size=<lo>-<hi>`` or ``size=<m>`` (metres, each side of the
  bounding box, 3..60), ``doors=<lo>-<hi>`` (door widths, 0.6..3.0), ``clutter=<x>``
  (0..3) and ``diagonals=<p>`` (0..1); and two filters that keep drawing until a floor
  holds ``walls=<lo>-<hi>`` walls and ``targets=<lo>-<hi>`` wall-following targets
  (``gen:indoor?count=24&seed=5&size=7-15&walls=18-84&targets=118-156``: floors like
  real ones of 7-15 m). Numbers are plain decimals (``7``, ``0.75``).
- Keys and values are case-sensitive and written without spaces; no key twice. An
  unknown kind or parameter, a missing count or seed, a bad value or a count over 1000
  is a one-line `RoomSetError`. `expand` writes each item in one canonical form
  (``gen:indoor?count=20&seed=7&size=5-15``); `resolve_item` turns it into rooms.
"""

from __future__ import annotations

import functools
import json
import os
import re
from dataclasses import dataclass
from importlib.resources import files
from importlib.resources.abc import Traversable
from pathlib import Path

from islandgp.common.errors import RoomError, RoomSetError
from islandgp.common.world.room import Room, load_room, parse_room
from islandgp.common.world.world_settings import WorldSettings
from islandgp.rooms import generate
from islandgp.rooms.buildings import SPLITS, building_rooms, cache_dir
from islandgp.rooms.indoor import indoor_rooms
from islandgp.rooms.indoor_params import COUNTED, RANGED, IndoorParams, indoor_params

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


# --- generated rooms ------------------------------------------------------------------------

GEN_PREFIX = "gen:"
MAX_GENERATED = 1000
BUNDLED_KINDS = ("rect", "l-shape", "u-shape", "doors", "pillars", "free-walls")
GEN_KINDS = ("indoor", *BUNDLED_KINDS)
INDOOR_PARAMS = tuple(IndoorParams.__dataclass_fields__)  # the generator's, in its order
_INT = re.compile(r"^[0-9]{1,30}$")
_NUMBER = r"[0-9]{1,6}(?:\.[0-9]{1,6})?"
_FLOAT = re.compile(rf"^{_NUMBER}$")
_RANGE = re.compile(rf"^({_NUMBER})(?:-({_NUMBER}))?$")


REAL_PREFIX = "real:"


def is_real(item: str) -> bool:
    """Whether a room spec item names a split of the real buildings (``real:...``)."""
    return item.strip().startswith(REAL_PREFIX)


def real_split(item: str) -> str:
    """The split a ``real:`` item names (RoomSetError naming the known ones)."""
    split = item.strip()[len(REAL_PREFIX) :]
    if split not in SPLITS:
        raise RoomSetError(
            f"room {item.strip()!r}: unknown split of the real buildings; "
            f"known: {', '.join(REAL_PREFIX + s for s in SPLITS)}"
        )
    return split


def _real(split: str) -> tuple[Room, ...]:
    return _real_in(split, cache_dir())


@functools.lru_cache(maxsize=8)
def _real_in(split: str, cache: Path) -> tuple[Room, ...]:
    """A split's rooms, kept for the next caller (a process resolves them often)."""
    return tuple(building_rooms(split, cache))


def is_generated(item: str) -> bool:
    """Whether a room spec item names generated rooms (``gen:...``)."""
    return item.strip().startswith(GEN_PREFIX)


def _number_text(value: float) -> str:
    text = repr(float(value))
    return text[:-2] if text.endswith(".0") else text


@dataclass(frozen=True)
class GenSpec:
    """A parsed ``gen:`` item: which generator, how many rooms, from which seed."""

    kind: str
    count: int
    seed: int
    params: tuple[tuple[str, object], ...] = ()  # in INDOOR_PARAMS order

    @property
    def text(self) -> str:
        """The canonical form of the item."""
        out = f"{GEN_PREFIX}{self.kind}?count={self.count}&seed={self.seed}"
        for key, value in self.params:
            if isinstance(value, tuple):
                lo, hi = value
                shown = _number_text(lo) if lo == hi else f"{_number_text(lo)}-{_number_text(hi)}"
            else:
                shown = _number_text(float(value))  # type: ignore[arg-type]
            out += f"&{key}={shown}"
        return out


def _query(kind: str, query: str, fault) -> dict[str, str]:
    """key -> value text of an item's query, each key known for `kind` and given once."""
    allowed = ("count", "seed", *(INDOOR_PARAMS if kind == "indoor" else ()))
    raw: dict[str, str] = {}
    for pair in query.split("&"):
        key, eq, value = pair.partition("=")
        if not eq or not key or not value:
            raise fault(f"{pair!r} is not key=value")
        if key not in allowed:
            raise fault(f"unknown parameter {key!r} for {kind} (known: {', '.join(allowed)})")
        if key in raw:
            raise fault(f"parameter {key!r} given twice")
        raw[key] = value
    for key in ("count", "seed"):
        if key not in raw:
            raise fault(f"missing {key} (e.g. gen:{kind}?count=10&seed=1)")
        if not _INT.match(raw[key]):
            raise fault(f"{key} must be a whole number, got {raw[key]!r}")
    return raw


def _param(key: str, value: str, fault) -> object:
    """A generator parameter's value: a (lo, hi) range or a number."""
    if key in RANGED:
        m = _RANGE.match(value)
        if not m:
            unit = "" if key in COUNTED else " in metres"
            raise fault(f"{key} must be <lo>-<hi> or one number{unit}, got {value!r}")
        lo = float(m.group(1))
        return lo, float(m.group(2)) if m.group(2) else lo
    if not _FLOAT.match(value):
        raise fault(f"{key} must be a plain decimal number, got {value!r}")
    return float(value)


def parse_gen(item: str) -> GenSpec:
    """Parse and check a ``gen:`` item (see the module docstring); RoomSetError if bad."""
    text = item.strip()

    def fault(why: str) -> RoomSetError:
        return RoomSetError(f"generated rooms {text!r}: {why}")

    kind, sep, query = text[len(GEN_PREFIX) :].partition("?")
    if kind not in GEN_KINDS:
        raise fault(f"unknown generator {kind!r} (known: {', '.join(GEN_KINDS)})")
    if not sep or not query:
        raise fault(f"needs count and seed, e.g. gen:{kind}?count=10&seed=1")
    raw = _query(kind, query, fault)
    count, seed = int(raw["count"]), int(raw["seed"])
    if not 1 <= count <= MAX_GENERATED:
        raise fault(f"count must be 1..{MAX_GENERATED}, got {count}")
    if seed >= 2**63:
        raise fault(f"seed must be below 2**63 (9223372036854775808), got {seed}")
    params = tuple((k, _param(k, raw[k], fault)) for k in INDOOR_PARAMS if k in raw)
    if kind == "indoor":
        try:
            indoor_params(**dict(params))
        except RoomError as exc:
            raise fault(exc.fault) from None
    return GenSpec(kind, count, seed, params)


MAX_GENERATED_AREA = 40_000.0  # square metres of generated floor a spec may ask for
BUNDLED_KIND_SIDE = 12.0  # metres: the bundled kinds' rooms are at most this wide


def generated_area(spec: str | list[str] | None, draw: int = 1) -> tuple[int, float]:
    """(rooms, square metres) of the generated rooms a room spec asks for, from its
    items alone (no room is built): each item's count times its largest floor (side
    squared); a pool's draw is `draw` rooms. Named and bundled rooms cost nothing here.
    RoomSetError for an item that does not parse."""
    if spec is None:
        return 0, 0.0
    rooms, area = 0, 0.0
    for item in spec_items(spec):
        if not is_generated(item):
            continue
        if "count=" not in item:  # a pool: one draw of `draw` rooms at a time
            base, _, query = item.partition("?")
            item = f"{base}?count={draw}&seed=0" + (f"&{query}" if query else "")
        g = parse_gen(item)
        side = BUNDLED_KIND_SIDE
        if g.kind == "indoor":
            lo_hi = dict(g.params).get("size", IndoorParams.size)
            side = float(lo_hi[1])  # type: ignore[index]
        rooms += g.count
        area += g.count * side * side
    return rooms, area


@functools.lru_cache(maxsize=8)
def _generated(spec: GenSpec) -> tuple[Room, ...]:
    """The rooms of a gen item, kept for the next caller: a process resolves the same
    spec more than once (job checks, evaluators), and a large set takes seconds."""
    if spec.kind == "indoor":
        try:
            return tuple(indoor_rooms(spec.count, spec.seed, **dict(spec.params)))
        except RoomError as exc:
            raise RoomSetError(f"generated rooms {spec.text!r}: {exc}") from None
    return tuple(_bundled_kind(spec.kind, spec.count, spec.seed))


def _bundled_kind(kind: str, count: int, seed: int) -> list[Room]:
    """Rooms like the bundled ones of `kind`, room k with the kind's k-th plan (cycled)."""
    by_kind: dict[str, list] = {
        "rect": generate.RECT_PLAN,
        "l-shape": generate.L_PLAN,
        "u-shape": generate.U_PLAN,
        "doors": generate.DOORS_PLAN,
        "pillars": generate.PILLARS_PLAN,
        "free-walls": generate.FREE_PLAN,
    }
    plans = by_kind[kind]
    world, rooms = WorldSettings(), []
    seen: set = set()
    for k in range(count):
        name = f"{kind}-s{seed}-{k:03d}"
        if k % len(plans) == 0:
            seen = set()  # distinct within one pass over the plans (some plans are fixed)
        try:
            built = generate.build_room(name, kind, plans[k % len(plans)], world, seen)
        except RuntimeError as exc:
            raise RoomSetError(f"generated rooms {kind!r}: {exc}") from None
        rooms.append(parse_room(json.loads(built.text), name))
    return rooms


def spec_items(spec: str | list[str]) -> list[str]:
    """The items of a room spec, stripped: a list, or a comma-separated string."""
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    return [item.strip() for item in items]


def expand(
    spec: str | list[str], *, allow_paths: bool = True, base: Traversable | None = None
) -> list[str]:
    """Turn a room spec into a list of room names, (if allowed) paths and canonical
    ``gen:`` items, in order."""
    base = base or rooms_dir()
    sets = set(set_names(base))
    out: list[str] = []
    for item in spec_items(spec):
        if not item:
            raise RoomSetError("empty room name in the room list")
        if is_generated(item):
            out.append(parse_gen(item).text)
        elif is_real(item):
            out.append(REAL_PREFIX + real_split(item))
        elif _looks_like_path(item):
            if not allow_paths:
                raise RoomSetError(f"room {item!r}: paths are not accepted here, use a room name")
            out.append(item)
        elif not NAME_PATTERN.match(item) or ".." in item:
            raise RoomSetError(f"room {item!r}: not a valid room or set name")
        elif item in sets:
            members = read_set(item, base)
            out.extend(parse_gen(m).text if is_generated(m) else m for m in members)
        elif (base / f"{item}.json").is_file():
            out.append(item)
        else:
            raise RoomSetError(
                f"unknown room or room set {item!r} (sets: {', '.join(sorted(sets)) or 'none'}; "
                f"see `islandgp rooms list`)"
            )
    return out


def resolve_item(item: str, base: Traversable | None = None) -> list[Room]:
    """The rooms of one item that `expand` returned: a room name, a path or a gen item."""
    if is_generated(item):
        return list(_generated(parse_gen(item)))
    if is_real(item):
        return list(_real(real_split(item)))
    base = base or rooms_dir()
    path = Path(item) if _looks_like_path(item) else base / f"{item}.json"
    if isinstance(path, Path) and path.is_dir():  # a folder: its room files, by name
        files = sorted(path.glob("*.json"))
        if not files:
            raise RoomSetError(f"folder {item!r} holds no room files (*.json)")
        return [load_room(f) for f in files]
    return [load_room(path)]


def resolve_rooms(
    spec: str | list[str], *, allow_paths: bool = True, base: Traversable | None = None
) -> list[Room]:
    """Load (or generate) the rooms a spec names (RoomSetError or RoomError on any fault)."""
    base = base or rooms_dir()
    rooms = []
    for item in expand(spec, allow_paths=allow_paths, base=base):
        rooms.extend(resolve_item(item, base))
    return rooms
