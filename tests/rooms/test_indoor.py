"""Generated building floors: deterministic, valid for the world's checks, as varied and as
large as asked, and usable wherever rooms are named (`gen:indoor?count=...&seed=...`)."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from islandgp.common.errors import RoomError, RoomSetError
from islandgp.common.world.room import build_grid
from islandgp.rooms.catalog import expand, resolve_rooms
from islandgp.rooms.indoor import MIN_REACHABLE, indoor_plan, indoor_room, indoor_rooms
from islandgp.rooms.indoor_raster import CELL, HALF, PAD

R, G = 0.2, 0.5  # the world's robot radius and cell size


def same_room(a, b) -> bool:
    return np.array_equal(a.walls, b.walls) and (a.start_x, a.start_y, a.start_heading) == (
        b.start_x,
        b.start_y,
        b.start_heading,
    )


def test_same_seed_same_room_and_different_seeds_differ():
    """A seed (and parameters) fixes the room; other seeds or parameters give others."""
    a, b = indoor_room(5), indoor_room(5)
    assert same_room(a, b) and a.name == "indoor-5"
    assert not same_room(a, indoor_room(6))
    assert not same_room(a, indoor_room(5, size=(20, 25)))
    assert same_room(indoor_room([3, 1]), indoor_room([3, 1]))
    digests = {indoor_room(s).digest for s in range(12)}
    assert len(digests) == 12


@pytest.mark.parametrize("size", [(5, 8), (10, 15), (15, 20)])
def test_rooms_are_valid_with_targets_and_a_proper_start(size):
    """Every room passes build_grid, has wall and coverage targets, and its start is a
    free cell centre >= r from every wall, in the grid component holding most free cells."""
    for seed in range(8):
        plan = indoor_plan(seed, size=size)
        room = plan.room
        grid = build_grid(room)
        assert grid.targets("wall").sum() > 0 and grid.targets("coverage").sum() > 0
        i, j = grid.cell_of(room.start_x, room.start_y)
        c = j * grid.ncols + i
        assert (room.start_x, room.start_y) == (grid.centre_x[c], grid.centre_y[c])
        assert grid.wall_distance[c] >= R and grid.free[c]
        assert isinstance(room.start_heading, int) and 0 <= room.start_heading <= 11
        # free cells whose centre lies inside the floor (not in solid blocks or outside
        # the outline): most of them are reachable from the start
        cx = PAD + HALF + CELL * np.arange(grid.ncols)
        cy = PAD + HALF + CELL * np.arange(grid.nrows)
        inside = plan.region[np.ix_(cy, cx)].ravel()
        share = (grid.reachable & inside).sum() / (grid.free & inside).sum()
        assert share >= MIN_REACHABLE > 0.5 and not (grid.reachable & ~inside).any()


def test_sizes_span_the_requested_range():
    """Each side of the bounding box lies in the size range; the minimum corner is (0, 0)."""
    sides = []
    for seed in range(10):
        room = indoor_room(seed, size=(6, 9))
        x0, y0, x1, y1 = room.bounds
        assert (x0, y0) == (0.0, 0.0)
        assert 6.0 <= x1 <= 9.0 and 6.0 <= y1 <= 9.0
        sides += [x1, y1]
    assert min(sides) < 7.0 and max(sides) > 8.0  # spread over the range
    fixed = indoor_room(1, size=12.5)
    assert fixed.bounds[2:] == (12.5, 12.5)


def test_more_area_more_walls_and_large_floors_have_hundreds():
    """Small floors have tens of walls, large ones (30-40 m) several hundred."""
    small = [len(indoor_room(s, size=(5, 8)).walls) for s in range(8)]
    medium = [len(indoor_room(s, size=(12, 16)).walls) for s in range(8)]
    large = [len(indoor_room(s, size=(30, 40)).walls) for s in range(3)]
    assert 10 <= np.median(small) < np.median(medium) < np.median(large)
    assert min(large) >= 250 and max(small) <= 200


def test_walls_look_like_an_imported_map():
    """Axis-aligned walls on the 0.05 m raster, mostly not on the 0.5 m cell lattice;
    staircase diagonals appear when asked for and not when diagonals=0."""
    on_lattice, total = 0, 0
    for seed in range(10):
        w = indoor_room(seed, size=(8, 14)).walls
        assert np.all((w[:, 0] == w[:, 2]) | (w[:, 1] == w[:, 3]))  # axis-aligned
        assert np.allclose(w * 20, np.round(w * 20), atol=1e-9)  # on the 0.05 m raster
        inner = w[(w[:, 0] > 0) & (w[:, 1] > 0)]
        on_lattice += int(np.isclose((inner * 2) % 1, 0, atol=1e-9).all(axis=1).sum())
        total += len(inner)
    assert on_lattice < 0.1 * total
    assert all(indoor_plan(s, diagonals=0).features.get("diagonal", 0) == 0 for s in range(6))
    assert sum(indoor_plan(s, diagonals=1).features.get("diagonal", 0) for s in range(6)) >= 6


def test_floors_mix_the_features_of_real_buildings():
    """Over a few dozen floors every kind of feature, outline and style turns up."""
    features, styles, shapes = Counter(), Counter(), Counter()
    for seed in range(40):
        plan = indoor_plan(seed, size=(8, 25))
        features.update(plan.features)
        styles[plan.style] += 1
        shapes[plan.shape] += 1
    for feature in (
        "door",
        "merged rooms",
        "alcove",
        "dead end",
        "closed room",
        "nested room",
        "free-standing wall",
        "furniture",
        "table",
        "pillar",
        "diagonal",
    ):
        assert features[feature] > 0, feature
    assert len(styles) == 4 and set(shapes) >= {"rect", "L", "U", "T"}
    assert "courtyard" in {indoor_plan(s, size=(18, 24)).shape for s in range(12)}


def test_narrow_doors_still_connect_the_floor():
    """With every door 0.7 m wide most of a multi-room floor is still reachable: narrow
    doors are placed where a row of cell centres passes them."""
    for seed in range(6):
        plan = indoor_plan(seed, size=(12, 16), doors=0.7)
        assert plan.features.get("door", 0) >= 2
        assert plan.reachable >= MIN_REACHABLE


def test_unlinked_doors_stay_where_they_fell_as_in_a_real_map():
    """linked=0: narrow doors are not nudged, so some cut the grid (rooms behind them
    hold no targets, though the robot can pass); linked=1 (the default) is the old
    generator, room for room and name for name."""
    shares = [
        indoor_plan([9, k], size=(6, 16), doors=(0.6, 0.9), linked=0).reachable for k in range(16)
    ]
    assert min(shares) < 0.95 and min(shares) >= 0.4  # cut off, but most of a floor
    assert all(
        indoor_plan([9, k], size=(6, 16), doors=(0.6, 0.9)).reachable >= MIN_REACHABLE
        for k in range(4)
    )
    old = indoor_rooms(3, 5, size=(7, 15))
    same = indoor_rooms(3, 5, size=(7, 15), linked=1.0)
    assert [(r.name, r.digest) for r in old] == [(r.name, r.digest) for r in same]
    assert indoor_rooms(1, 5, size=(7, 15), linked=0.5)[0].name != old[0].name


def test_rough_floors_look_like_a_scanned_map():
    """rough: the same kind of floor drawn as a rough scan, ragged walls of many short
    segments on the 5 cm raster, specks and small blobs; rough=0 is the old generator."""
    smooth = indoor_plan([3, 1], size=(8, 12))
    rough = [indoor_plan([3, k], size=(8, 12), rough=0.15) for k in range(4)]
    assert min(len(p.room.walls) for p in rough) > 4 * len(smooth.room.walls)
    for p in rough:
        walls = p.room.walls
        assert np.allclose(walls * 20, np.round(walls * 20))  # pixel corners
        assert np.median(np.hypot(walls[:, 2] - walls[:, 0], walls[:, 3] - walls[:, 1])) <= 0.1
        assert p.reachable >= 0.4 and build_grid(p.room).targets("wall").sum() > 0
    old = indoor_rooms(2, 5, size=(7, 15))
    same = indoor_rooms(2, 5, size=(7, 15), rough=0.0)
    assert [(r.name, r.digest) for r in old] == [(r.name, r.digest) for r in same]


def test_indoor_rooms_names_and_streams():
    """Room k of a set comes from stream [seed, k]: a shorter set is a prefix of a longer."""
    rooms = indoor_rooms(3, seed=7, size=(5, 9))
    assert [r.name for r in rooms][0].startswith("indoor-s7-")
    assert [r.name[-4:] for r in rooms] == ["-000", "-001", "-002"]
    assert same_room(rooms[1], indoor_room([7, 1], size=(5, 9)))
    assert all(
        same_room(a, b) for a, b in zip(indoor_rooms(2, 7, size=(5, 9)), rooms[:2], strict=True)
    )
    assert [r.name for r in indoor_rooms(2, 7)] == ["indoor-s7-000", "indoor-s7-001"]
    assert rooms[0].name != "indoor-s7-000"  # other parameters, other names


@pytest.mark.parametrize(
    "params, fault",
    [
        ({"colour": 1}, "unknown parameter 'colour'"),
        ({"size": (1, 2)}, "size must satisfy"),
        ({"size": (20, 10)}, "size must satisfy"),
        ({"size": (5.01, 5.02)}, "holds no multiple"),
        ({"size": "big"}, "size must be a number or (lo, hi)"),
        ({"doors": (0.2, 0.4)}, "doors must satisfy"),
        ({"clutter": -1}, "clutter must be a number in 0.0..3.0"),
        ({"diagonals": math.nan}, "diagonals must be a number"),
        ({"linked": 2}, "linked must be a number in 0.0..1.0"),
        ({"rough": 0.6}, "rough must be a number in 0.0..0.5"),
        ({"walls": (0, 10)}, "walls must satisfy"),
        ({"targets": (150, 120)}, "targets must satisfy"),
        ({"targets": (10.2, 10.7)}, "holds no whole number"),
    ],
)
def test_bad_parameters_are_one_line_errors(params, fault):
    with pytest.raises(RoomError) as info:
        indoor_room(1, **params)
    assert fault in str(info.value) and "\n" not in str(info.value)


def test_filters_keep_floors_that_hold_what_was_asked():
    """`walls` and `targets` keep drawing from a room's own stream until the floor holds
    that many walls and wall-following targets: a set like a user's buildings."""
    rooms = indoor_rooms(6, seed=11, size=(7, 15), walls=(18, 84), targets=(118, 156))
    for r in rooms:
        assert 18 <= len(r.walls) <= 84
        assert 118 <= int(build_grid(r).targets("wall").sum()) <= 156
    again = indoor_rooms(6, seed=11, size=(7, 15), walls=(18, 84), targets=(118, 156))
    assert all(same_room(a, b) and a.name == b.name for a, b in zip(rooms, again, strict=True))
    # a filter every draw passes changes nothing but the name's tag
    plain = indoor_rooms(3, seed=11, size=(7, 15))
    loose = indoor_rooms(3, seed=11, size=(7, 15), walls=(1, 100_000))
    assert all(same_room(a, b) for a, b in zip(plain, loose, strict=True))
    assert plain[0].name != loose[0].name
    # and leaving the filters out names a set exactly as before they existed (76a27f is
    # the tag size=7-15 had then: the held-out sets of docs/results/*.md carry it)
    assert plain[0].name == "indoor-s11-76a27f-000"


def test_a_filter_no_floor_meets_is_a_one_line_error():
    with pytest.raises(RoomError) as info:
        indoor_room(3, size=(4, 5), walls=(5000, 6000))
    text = str(info.value)
    assert "no valid room in 300 draws" in text and "walls, outside 5000-6000" in text
    assert "\n" not in text


def test_bad_seeds_and_counts():
    for seed in (-1, 1.5, "7", True):
        with pytest.raises(RoomError, match="seed"):
            indoor_room(seed)
    with pytest.raises(RoomError, match="count"):
        indoor_rooms(-1, seed=1)


# --- gen: items in room specs ------------------------------------------------------------------


def test_gen_items_resolve_to_generated_rooms():
    """A gen item expands to one canonical item and resolves to the generator's rooms,
    where paths are refused too, mixed with bundled room names."""
    spec = "rect-01, gen:indoor?seed=7&count=3&size=5-9 ,doors-04"
    assert expand(spec, allow_paths=False) == [
        "rect-01",
        "gen:indoor?count=3&seed=7&size=5-9",
        "doors-04",
    ]
    rooms = resolve_rooms(spec, allow_paths=False)
    assert [r.name for r in rooms][:1] + [r.name for r in rooms][-1:] == ["rect-01", "doors-04"]
    want = indoor_rooms(3, 7, size=(5, 9))
    assert all(same_room(a, b) and a.name == b.name for a, b in zip(rooms[1:4], want, strict=True))
    plain = resolve_rooms(["gen:indoor?count=2&seed=7"], allow_paths=False)
    assert [r.name for r in plain] == ["indoor-s7-000", "indoor-s7-001"]
    assert expand("gen:indoor?count=2&seed=7&size=12&doors=0.8-1.5&clutter=0.5&diagonals=0") == [
        "gen:indoor?count=2&seed=7&size=12&doors=0.8-1.5&clutter=0.5&diagonals=0"
    ]
    assert expand("gen:indoor?targets=118-156&count=2&seed=7&walls=18-84&size=7-15") == [
        "gen:indoor?count=2&seed=7&size=7-15&walls=18-84&targets=118-156"
    ]


def test_gen_items_for_the_bundled_kinds():
    """gen:<kind> for rooms/generate.py's kinds gives rooms of that kind (0.5 m lattice)."""
    rooms = resolve_rooms("gen:doors?count=2&seed=3,gen:free-walls?count=1&seed=3")
    assert [r.name for r in rooms] == ["doors-s3-000", "doors-s3-001", "free-walls-s3-000"]
    for r in rooms:
        build_grid(r)
        assert np.array_equal(r.walls * 2, np.round(r.walls * 2))


def test_gen_items_in_a_set_file(tmp_path):
    """A set file may list gen items next to room names."""
    (tmp_path / "sets").mkdir()
    (tmp_path / "sets" / "mixed.txt").write_text("# a set\ngen:indoor?count=2&seed=1&size=6\n")
    assert expand("mixed", base=tmp_path) == ["gen:indoor?count=2&seed=1&size=6"]
    assert len(resolve_rooms("mixed", base=tmp_path)) == 2


@pytest.mark.parametrize(
    "item, fault",
    [
        ("gen:office?count=1&seed=1", "unknown generator 'office'"),
        ("gen:indoor", "needs count and seed"),
        ("gen:indoor?seed=1", "missing count"),
        ("gen:indoor?count=1", "missing seed"),
        ("gen:indoor?count=0&seed=1", "count must be 1..1000"),
        ("gen:indoor?count=1001&seed=1", "count must be 1..1000"),
        ("gen:indoor?count=ten&seed=1", "count must be a whole number"),
        ("gen:indoor?count=1&seed=-3", "seed must be a whole number"),
        ("gen:indoor?count=1&seed=9223372036854775808", "seed must be below 2**63"),
        ("gen:indoor?count=1&seed=1&size=1-2", "size must satisfy"),
        ("gen:indoor?count=1&seed=1&size=9-5", "size must satisfy"),
        ("gen:indoor?count=1&seed=1&size=big", "size must be <lo>-<hi>"),
        ("gen:indoor?count=1&seed=1&clutter=9", "clutter must be a number in"),
        ("gen:indoor?count=1&seed=1&clutter=1e3", "plain decimal"),
        ("gen:indoor?count=1&seed=1&walls=many", "walls must be <lo>-<hi> or one number,"),
        ("gen:indoor?count=1&seed=1&targets=0-10", "targets must satisfy"),
        ("gen:indoor?count=1&seed=1&colour=red", "unknown parameter 'colour'"),
        ("gen:indoor?count=1&seed=1&seed=2", "given twice"),
        ("gen:indoor?count=1&seed=1&", "is not key=value"),
        ("gen:rect?count=1&seed=1&size=5", "unknown parameter 'size' for rect"),
    ],
)
def test_bad_gen_items_are_one_line_errors(item, fault):
    with pytest.raises(RoomSetError) as info:
        resolve_rooms(item, allow_paths=False)
    assert fault in str(info.value) and item in str(info.value)
    assert "\n" not in str(info.value)


def test_generated_floor_agrees_with_the_oracle():
    """Walls off the cell lattice (inexact floats, pixel-sized steps) change nothing: the
    compiled evaluator and the plain-Python oracle agree on a generated floor."""
    import oracle

    from islandgp.common.evaluate.evaluator import Evaluator
    from islandgp.common.program import parse
    from islandgp.common.world.world_settings import WorldSettings

    room = indoor_room(11, size=(7, 9), diagonals=1)
    programs = [
        "(IFLTE S00 SS (PROGN2 MF TL) (IMEM2 MF TR MF))",
        "(IFLTE S09 S03 (IFLTE S00 S11 TL MF) (IFLTE S00 S01 TR MF))",
        "(IMEM1 (PROGN2 TL MF) (IFLTE S02 S10 (PROGN2 MF TR) (PROGN2 MF MF)))",
    ]
    world = WorldSettings(budget=150)
    res = Evaluator([build_grid(room, world)], "coverage", world).evaluate(
        [parse(t) for t in programs]
    )
    for k, text in enumerate(programs):
        want = oracle.run_room(text, room.to_json(), "coverage", budget=150)
        got = (int(res.visited[k, 0]), int(res.room_steps[k, 0]), int(res.nodes[k, 0]))
        assert got == (want["visited"], want["steps"], want["nodes"]), text
