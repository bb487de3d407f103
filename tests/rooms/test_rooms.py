"""Rooms: file validation names the file and fault; the bundled rooms and sets are sound."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from islandgp.common.errors import RoomError, RoomSetError
from islandgp.common.world.room import build_grid, load_room, parse_room
from islandgp.rooms.catalog import expand, read_set, resolve_rooms, room_names, rooms_dir

SQUARE = [[0, 0, 4, 0], [4, 0, 4, 4], [4, 4, 0, 4], [0, 4, 0, 0]]


def room(**over):
    data = {"name": "sq", "walls": SQUARE, "start": {"x": 1.25, "y": 1.25, "heading": 0}}
    data.update(over)
    return data


def write(tmp_path, data, name="bad.json"):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


@pytest.mark.parametrize(
    "data, fault",
    [
        ({"walls": SQUARE, "start": {"x": 1.25, "y": 1.25, "heading": 0}}, "missing key 'name'"),
        (room(colour="red"), "unknown key 'colour'"),
        (room(name=3), "name must be a string"),
        (room(walls=[]), "no walls"),
        (room(walls=[[0, 0, 4]] + SQUARE[1:]), "wall 0 must be four numbers"),
        (room(walls=[[0, 0, "4", 0]] + SQUARE[1:]), "wall 0 must be four numbers"),
        (room(walls=SQUARE + [[1, 1, 1, 1]]), "wall 4 is degenerate"),
        (room(start={"x": 1.25, "y": 1.25}), "start: missing key 'heading'"),
        (room(start={"x": 1.25, "y": 1.25, "heading": 0, "z": 1}), "start: unknown key 'z'"),
        (room(start={"x": 1.25, "y": 1.25, "heading": 1.0}), "integer 0..11"),
        (room(start={"x": 1.25, "y": 1.25, "heading": 12}), "in 0..11"),
        (room(start={"x": 1.25, "y": 1.25, "heading": True}), "integer"),
        (room(start={"x": "a", "y": 1.25, "heading": 0}), "start.x must be a finite number"),
    ],
)
def test_structural_errors_name_file_and_fault(tmp_path, data, fault):
    """Each structural fault is reported with the file's path and what is wrong."""
    path = write(tmp_path, data)
    with pytest.raises(RoomError) as info:
        load_room(path)
    assert str(path) in str(info.value) and fault in str(info.value)


def test_heading_with_exponent_or_fraction_is_refused(tmp_path):
    """The heading must be written as a JSON integer: 1e0 and 1.0 are refused."""
    for text in ("1e0", "1.0"):
        raw = json.dumps(room()).replace('"heading": 0', f'"heading": {text}')
        with pytest.raises(RoomError, match="heading"):
            load_room(write(tmp_path, raw))


def test_not_json_and_missing_file(tmp_path):
    """Invalid JSON and a missing file are clear errors naming the file."""
    with pytest.raises(RoomError, match="not valid JSON"):
        load_room(write(tmp_path, "{nope"))
    with pytest.raises(RoomError, match="no such room file"):
        load_room(tmp_path / "none.json")


@pytest.mark.parametrize(
    "data, fault",
    [
        (room(start={"x": 0.1, "y": 1.25, "heading": 0}), "less than r"),
        (
            room(walls=SQUARE + [[1.4, 0.5, 1.4, 3.5]], start={"x": 1.0, "y": 1.25, "heading": 0}),
            "not free",
        ),
        (room(start={"x": 9.0, "y": 9.0, "heading": 0}), "outside"),
        (room(walls=SQUARE[:3] + [[0, 4, 0, 2.2], [0, 1.8, 0, 0]]), "open room"),
    ],
)
def test_world_errors(data, fault):
    """Start too close, start cell not free, start outside, and open rooms are refused."""
    with pytest.raises(RoomError, match=fault):
        build_grid(parse_room(data, "r.json"))


def test_room_without_targets_is_refused(monkeypatch):
    """A room with no targets for the behaviour asked for is an error naming the room."""
    from islandgp.common.world import behaviours

    behaviours.behaviours.register(
        "nothing", behaviours.Behaviour("nothing", lambda g: g.reachable & False, "none")
    )
    try:
        grid = build_grid(parse_room(room(), "r.json"))
        with pytest.raises(RoomError, match="r.json: no targets for behaviour 'nothing'"):
            grid.targets("nothing")
    finally:
        behaviours.behaviours.unregister("nothing")


def test_a_new_behaviour_is_one_function_and_a_registry_entry(monkeypatch):
    """Registering a behaviour function is enough for the evaluator to score it."""
    from islandgp.common.evaluate.evaluator import Evaluator
    from islandgp.common.program import parse
    from islandgp.common.world import behaviours

    @behaviours.register("east-goal")
    def east_goal(grid):
        """Cells in the eastmost metre."""
        return grid.centre_x > grid.centre_x.max() - 1.0

    try:
        grid = build_grid(parse_room(room()))
        assert int(grid.targets("east-goal").sum()) == 16
        res = Evaluator([grid], "east-goal").evaluate([parse("MF")])
        assert res.targets.tolist() == [16] and 0 < res.visited[0, 0] < 16
    finally:
        behaviours.behaviours.unregister("east-goal")


def test_square_room_grid_and_targets():
    """A 4 m square has 8x8 cells: 64 coverage targets and 28 wall-following targets."""
    grid = build_grid(parse_room(room()))
    assert (grid.ncols, grid.nrows) == (8, 8)
    assert int(grid.targets("coverage").sum()) == 64
    assert int(grid.targets("wall").sum()) == 28


def test_grids_are_kept_for_the_next_caller_by_room_content_and_world():
    """The same room (name, source, walls, start) and world give the grid already built;
    another name, start or world builds a fresh one."""
    import dataclasses

    from islandgp.common.world.world_settings import WorldSettings

    a = parse_room(room(), "square")
    grid = build_grid(a)
    assert build_grid(parse_room(room(), "square")) is grid
    assert build_grid(a, WorldSettings()) is grid
    assert build_grid(dataclasses.replace(a, name="other")) is not grid
    moved = build_grid(dataclasses.replace(a, start_x=a.start_x + 0.5))
    assert moved is not grid and moved.start_cell != grid.start_cell
    wide = build_grid(a, WorldSettings(cell_size=1.0))
    assert wide is not grid and wide.ncols < grid.ncols


def test_thin_wall_blocks_links():
    """Cells on both sides of a thin inner wall are free but not linked through it."""
    walls = SQUARE + [[0, 2, 4, 2]]  # splits the square in two closed halves
    grid = build_grid(parse_room(room(walls=walls)))
    assert int(grid.reachable.sum()) == 32 and int(grid.free.sum()) >= 48


def test_bundled_rooms_are_valid_and_varied():
    """At least 60 bundled rooms, all valid for both behaviours, 15+ with free-standing walls."""
    names = room_names()
    assert len(names) >= 60
    kinds = {n.rsplit("-", 1)[0] for n in names}
    assert {"rect", "l-shape", "u-shape", "doors", "pillars", "free-walls"} <= kinds
    free_standing = 0
    for name in names:
        r = load_room(rooms_dir() / f"{name}.json")
        assert r.name == name
        grid = build_grid(r)
        assert grid.targets("wall").any() and grid.targets("coverage").any()
        xmin, ymin, xmax, ymax = r.bounds
        edge_x, edge_y = (xmin, xmax), (ymin, ymax)
        endpoints = {}
        for x1, y1, x2, y2 in r.walls.tolist():
            endpoints.setdefault((x1, y1), []).append((x2, y2))
            endpoints.setdefault((x2, y2), []).append((x1, y1))
        # a wall component that touches no boundary point is free-standing
        seen, comps = set(), []
        for start in endpoints:
            if start in seen:
                continue
            stack, comp = [start], []
            while stack:
                p = stack.pop()
                if p in seen:
                    continue
                seen.add(p)
                comp.append(p)
                stack.extend(endpoints[p])
            comps.append(comp)
        if any(not any(x in edge_x or y in edge_y for x, y in comp) for comp in comps):
            free_standing += 1
    assert free_standing >= 15


def test_room_sets():
    """learning holds 10 rooms and pool the rest (50+), disjoint, all bundled."""
    learning, pool = read_set("learning"), read_set("pool")
    assert len(learning) == 10 and len(pool) >= 50
    assert not set(learning) & set(pool)
    assert set(learning) | set(pool) == set(room_names())


def test_generator_reproduces_the_bundled_files():
    """Regenerating the rooms gives byte-identical files (`make rooms`, `--check`)."""
    proc = subprocess.run(
        [sys.executable, "-m", "islandgp.rooms.generate", "--check", "--quiet"],
        capture_output=True,
        text=True,
        cwd=rooms_dir().parent,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_room_specs_resolve_sets_names_and_paths(tmp_path):
    """A set name, room names (list or comma-separated) and file paths all resolve."""
    assert [r.name for r in resolve_rooms("learning")] == read_set("learning")
    assert [r.name for r in resolve_rooms("rect-01,doors-04")] == ["rect-01", "doors-04"]
    path = write(tmp_path, room(name="mine"), "mine.json")
    assert [r.name for r in resolve_rooms(["rect-01", str(path)])] == ["rect-01", "mine"]
    assert np.array_equal(resolve_rooms([str(path)])[0].walls, np.array(SQUARE, float))


def test_a_folder_names_its_room_files_in_name_order(tmp_path):
    """A folder (a path with a /) stands for every room file in it, sorted by file name;
    other files are ignored, and a folder without room files is one line."""
    floors = tmp_path / "floors"
    floors.mkdir()
    write(floors, room(name="second"), "b.json")
    write(floors, room(name="first"), "a.json")
    (floors / "notes.txt").write_text("not a room")
    assert [r.name for r in resolve_rooms(f"{floors}/")] == ["first", "second"]
    assert [r.name for r in resolve_rooms([str(floors), "rect-01"])] == [
        "first",
        "second",
        "rect-01",
    ]
    (tmp_path / "empty").mkdir()
    with pytest.raises(RoomSetError, match="holds no room files"):
        resolve_rooms(f"{tmp_path}/empty/")
    with pytest.raises(RoomSetError, match="paths are not accepted"):
        expand(f"{floors}/", allow_paths=False)


@pytest.mark.parametrize("spec", ["../etc/passwd", "nosuch-room", "..", "a b", ""])
def test_room_specs_cannot_escape_or_be_unknown(spec):
    """Unknown names and path-like names are refused where paths are not allowed."""
    with pytest.raises(RoomSetError):
        expand(spec, allow_paths=False)
