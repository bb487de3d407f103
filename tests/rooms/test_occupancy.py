"""Occupancy-map import: ROS map_server YAML + PGM/PNG become rooms that pass the checks,
with walls where the map says, the map frame's y pointing up, and one-line errors."""

from __future__ import annotations

import json
import math

import numpy as np
import oracle
import pytest
import yaml
from PIL import Image

from islandgp.common.errors import RoomError
from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.program import parse
from islandgp.common.world.room import build_grid, load_room
from islandgp.common.world.world_settings import WorldSettings
from islandgp.rooms.indoor import indoor_plan
from islandgp.rooms.indoor_raster import PAD
from islandgp.rooms.occupancy import import_map, write_room

FREE, OCCUPIED, UNKNOWN = 254, 0, 205  # the grey values map_saver writes


def save_image(path, pixels):
    Image.fromarray(np.asarray(pixels, dtype=np.uint8)).save(path)
    return path


def save_map(tmp_path, pixels, image="map.pgm", **over):
    """Write an image and a map_server YAML for it; a key given as None is left out."""
    save_image(tmp_path / (image or "map.pgm"), pixels)
    meta = {
        "image": image,
        "resolution": 0.05,
        "origin": [0.0, 0.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    meta.update(over)
    meta = {k: v for k, v in meta.items() if v is not None}
    path = tmp_path / "map.yaml"
    path.write_text(yaml.safe_dump(meta))
    return path


def wall_set(room):
    return sorted(tuple(float(v) for v in w) for w in room.walls)


def rect_with_obstacle(fill=OCCUPIED):
    """40 x 60 pixels: free 30 x 50 inside an occupied frame, a 10 x 10 block inside."""
    img = np.full((40, 60), fill, dtype=np.uint8)
    img[5:35, 5:55] = FREE
    img[15:25, 25:35] = OCCUPIED
    return img


def test_rectangle_with_inner_obstacle(tmp_path):
    """The free area's outline and the obstacle's loop are the walls (8 maximal segments);
    the start is the clearest cell centre and the room passes the world's checks."""
    room = import_map(save_image(tmp_path / "r.pgm", rect_with_obstacle()), resolution=0.25)
    assert wall_set(room) == sorted(
        [
            (1.25, 1.25, 13.75, 1.25),  # outline: x 1.25..13.75, y 1.25..8.75
            (1.25, 8.75, 13.75, 8.75),
            (1.25, 1.25, 1.25, 8.75),
            (13.75, 1.25, 13.75, 8.75),
            (6.25, 3.75, 8.75, 3.75),  # the obstacle: x 6.25..8.75, y 3.75..6.25
            (6.25, 6.25, 8.75, 6.25),
            (6.25, 3.75, 6.25, 6.25),
            (8.75, 3.75, 8.75, 6.25),
        ]
    )
    grid = build_grid(room)
    # the start is the centre of a free cell, at least r from every wall, and no free cell
    # centre is farther from the walls
    i, j = grid.cell_of(room.start_x, room.start_y)
    c = j * grid.ncols + i
    assert (room.start_x, room.start_y) == (grid.centre_x[c], grid.centre_y[c])
    assert grid.wall_distance[c] == grid.wall_distance[grid.reachable].max() >= 0.2
    readings = oracle.sensor_readings(room.to_json()["walls"], room.start_x, room.start_y, 0)
    assert room.start_heading == int(np.argmax(readings))
    assert int(grid.targets("coverage").sum()) == grid.reachable.sum() > 0
    assert room.name == "r" and room.source.endswith("r.pgm")


def test_y_points_up_and_row_zero_is_the_top(tmp_path):
    """An asymmetric map: a bar along the image's top row and a leg hanging from its
    left end. In the map frame the bar is at the top (largest y)."""
    img = np.full((6, 8), OCCUPIED, dtype=np.uint8)
    img[1, 1:7] = FREE  # the bar: image row 1 (near the top), columns 1..6
    img[2:5, 1:4] = FREE  # the leg: rows 2..4, columns 1..3
    room = import_map(save_image(tmp_path / "gamma.png", img), resolution=0.5)
    assert wall_set(room) == sorted(
        [
            (0.5, 2.5, 3.5, 2.5),  # top of the bar (image row 1 is y 2.0..2.5)
            (2.0, 2.0, 3.5, 2.0),  # underside of the bar, right of the leg
            (0.5, 0.5, 2.0, 0.5),  # foot of the leg (image row 4 is y 0.5..1.0)
            (0.5, 0.5, 0.5, 2.5),  # left side
            (2.0, 0.5, 2.0, 2.0),  # right side of the leg
            (3.5, 2.0, 3.5, 2.5),  # right end of the bar
        ]
    )
    assert (room.start_x, room.start_y) == (1.25, 1.25)  # the clearest centre, in the leg
    build_grid(room)


def test_origin_and_negate(tmp_path):
    """origin shifts every wall; negate=1 reads dark pixels as free (a PNG here)."""
    plain = import_map(save_map(tmp_path, rect_with_obstacle(), resolution=0.25))
    inverted = 255 - rect_with_obstacle()
    moved = import_map(
        save_map(
            tmp_path, inverted, image="neg.png", resolution=0.25, origin=[-2.5, 3.0, 0], negate=1
        )
    )
    assert moved.name == "map"
    assert np.array_equal(moved.walls, plain.walls + [-2.5, 3.0, -2.5, 3.0])
    assert (moved.start_x, moved.start_y) == (plain.start_x - 2.5, plain.start_y + 3.0)
    assert moved.start_heading == plain.start_heading


def test_origin_yaw_rotates_the_map_about_its_lower_left_corner(tmp_path):
    """yaw = 90 degrees: the map's +x becomes +y (x' = ox - y, y' = oy + x)."""
    plain = import_map(save_map(tmp_path, rect_with_obstacle(), resolution=0.25))
    turned = import_map(
        save_map(tmp_path, rect_with_obstacle(), resolution=0.25, origin=[1.0, 2.0, math.pi / 2])
    )
    x1, y1, x2, y2 = plain.walls.T
    want = np.stack([1.0 - y1, 2.0 + x1, 1.0 - y2, 2.0 + x2], axis=1)
    assert np.allclose(turned.walls, want, rtol=0, atol=1e-12)
    build_grid(turned)


def test_unknown_cells_are_obstacles(tmp_path):
    """A map with no occupied pixel at all: the unknown border closes the room, and an
    unknown blob inside becomes a loop of 4 walls."""
    img = rect_with_obstacle(fill=UNKNOWN)
    img[15:25, 25:35] = UNKNOWN
    unknown = import_map(save_map(tmp_path, img, resolution=0.25))
    known = import_map(save_map(tmp_path, rect_with_obstacle(), resolution=0.25))
    assert wall_set(unknown) == wall_set(known)
    # grey values between the thresholds are unknown too: 0.196 <= p <= 0.65
    img[15:25, 25:35] = 160  # p = 0.37
    assert wall_set(import_map(save_map(tmp_path, img, resolution=0.25))) == wall_set(known)
    img[15:25, 25:35] = 210  # p = 0.176 < free_thresh: free, the blob is gone
    assert len(import_map(save_map(tmp_path, img, resolution=0.25)).walls) == 4


def test_given_start_picks_its_region(tmp_path):
    """With a start, the walls are those of the free region holding it, not the largest;
    its heading is in degrees (150 degrees is the room's heading index 5)."""
    img = np.full((40, 80), OCCUPIED, dtype=np.uint8)
    img[2:38, 2:60] = FREE  # the large room, x 0.1..3.0 (resolution 0.05)
    img[2:22, 62:78] = FREE  # a small room, x 3.1..3.9, y 0.9..1.9
    path = save_map(tmp_path, img)
    large = import_map(path)
    assert large.bounds == pytest.approx((0.1, 0.1, 3.0, 1.9))
    small = import_map(path, start=(3.5, 1.4, 150))
    assert small.bounds == pytest.approx((3.1, 0.9, 3.9, 1.9))
    assert (small.start_x, small.start_y, small.start_heading) == (3.5, 1.4, 5)
    assert len(small.walls) == 4


def test_rgb_and_rgba_images_use_the_mean_of_their_colours(tmp_path):
    grey = rect_with_obstacle()
    rgb = np.repeat(grey[:, :, None], 3, axis=2)
    rgba = np.concatenate([rgb, np.full(grey.shape + (1,), 255, np.uint8)], axis=2)
    want = wall_set(import_map(save_image(tmp_path / "g.png", grey), resolution=0.1))
    assert wall_set(import_map(save_image(tmp_path / "c.png", rgb), resolution=0.1)) == want
    assert wall_set(import_map(save_image(tmp_path / "a.png", rgba), resolution=0.1)) == want


def test_write_room_round_trip(tmp_path):
    """write_room writes a room file that loads back to the same walls and start."""
    room = import_map(save_image(tmp_path / "r.pgm", rect_with_obstacle()), resolution=0.05)
    path = write_room(room, tmp_path / "r.json")
    back = load_room(path)
    assert np.array_equal(back.walls, room.walls)
    assert (back.start_x, back.start_y, back.start_heading) == (
        room.start_x,
        room.start_y,
        room.start_heading,
    )
    assert json.loads(path.read_text())["name"] == "r"


def _yaml_case(key, value):
    return lambda tmp_path: save_map(tmp_path, rect_with_obstacle(), **{key: value})


def _write(text):
    def make(tmp_path):
        path = tmp_path / "map.yaml"
        path.write_text(text)
        return path

    return make


def _bytes_image(tmp_path):
    path = save_map(tmp_path, rect_with_obstacle())
    (tmp_path / "map.pgm").write_bytes(b"not an image at all")
    return path


def _missing_image(tmp_path):
    path = save_map(tmp_path, rect_with_obstacle())
    (tmp_path / "map.pgm").unlink()
    return path


@pytest.mark.parametrize(
    "make, fault",
    [
        (lambda p: p / "none.yaml", "no such map file"),
        (_write("image: [unclosed"), "not valid YAML"),
        (_write("- just\n- a list\n"), "must be a YAML mapping"),
        (_yaml_case("image", None), "missing key 'image'"),
        (_yaml_case("resolution", None), "missing key 'resolution'"),
        (_yaml_case("origin", None), "missing key 'origin'"),
        (_yaml_case("negate", None), "missing key 'negate'"),
        (_yaml_case("occupied_thresh", None), "missing key 'occupied_thresh'"),
        (_yaml_case("free_thresh", None), "missing key 'free_thresh'"),
        (_yaml_case("resolution", 0), "resolution must be positive"),
        (_yaml_case("resolution", "fine"), "resolution must be a finite number"),
        (_yaml_case("origin", [0, 0]), "origin must be [x, y, yaw]"),
        (_yaml_case("origin", [0, "a", 0]), "origin must be a finite number"),
        (_yaml_case("negate", 2), "negate must be 0 or 1"),
        (_yaml_case("occupied_thresh", 1.5), "occupied_thresh must be in 0..1"),
        (_yaml_case("free_thresh", 0.9), "free_thresh (0.9) must not exceed"),
        (_yaml_case("mode", "raw"), "mode must be one of trinary, scale"),
        (_missing_image, "no such image file"),
        (_bytes_image, "cannot be read"),
    ],
)
def test_bad_map_files_give_one_line_naming_the_file(tmp_path, make, fault):
    path = make(tmp_path)
    with pytest.raises(RoomError) as info:
        import_map(path)
    message = str(info.value)
    assert fault in message and str(path) in message and "\n" not in message


@pytest.mark.parametrize(
    "pixels, start, fault",
    [
        (np.full((20, 20), OCCUPIED), None, "no free pixels"),
        (np.full((20, 20), UNKNOWN), None, "no free pixels"),
        (rect_with_obstacle(), (1.5, 1.0, 0), "not in free space"),  # in the block
        (rect_with_obstacle(), (0.1, 0.1, 0), "not in free space"),  # in the frame
        (rect_with_obstacle(), (9.0, 1.0, 0), "outside the map"),
        (rect_with_obstacle(), (0.5, 0.5, 45), "in degrees, a multiple of 30"),
        (rect_with_obstacle(), (0.5, 0.5, 1.5), "in degrees, a multiple of 30"),
        (rect_with_obstacle(), (0.5, 0.5, math.nan), "in degrees, a multiple of 30"),
        (rect_with_obstacle(), (0.5, 0.5, "90"), "heading must be a number of degrees"),
        (rect_with_obstacle(), (0.3, 0.5, 0), "less than r"),  # free, but near a wall
    ],
)
def test_bad_maps_and_starts(tmp_path, pixels, start, fault):
    """No free region, a start outside free space or the map, a bad heading, a start
    too close to a wall: one line naming the image."""
    path = save_image(tmp_path / "m.pgm", pixels)
    with pytest.raises(RoomError) as info:
        import_map(path, resolution=0.05, start=start)
    assert fault in str(info.value) and str(path) in str(info.value)


def test_bare_image_needs_a_resolution_and_a_readable_mode(tmp_path):
    path = save_image(tmp_path / "m.png", rect_with_obstacle())
    with pytest.raises(RoomError, match="needs a resolution"):
        import_map(path)
    Image.fromarray(rect_with_obstacle().astype(np.uint16) * 257).save(tmp_path / "wide.png")
    with pytest.raises(RoomError, match="unsupported pixel mode"):
        import_map(tmp_path / "wide.png", resolution=0.05)


def test_region_too_narrow_for_the_robot(tmp_path):
    img = np.full((20, 20), OCCUPIED, dtype=np.uint8)
    img[5:15, 9:11] = FREE  # a 0.1 m wide slit
    with pytest.raises(RoomError, match="no cell centre at least r"):
        import_map(save_image(tmp_path / "slit.pgm", img), resolution=0.05)


def test_generated_floor_imports_to_the_same_walls(tmp_path):
    """A generated floor written as a map and imported again has exactly the generator's
    walls and start (the generator and the importer share one reading of pixels)."""
    plan = indoor_plan(4, size=(12, 15))
    pixels = np.where(plan.region[::-1], FREE, OCCUPIED)  # row 0 of the image is the top
    room = plan.room
    path = save_map(tmp_path, pixels, origin=[-PAD * 0.05, -PAD * 0.05, 0])
    back = import_map(path, start=(room.start_x, room.start_y, 30 * room.start_heading))
    assert np.allclose(back.walls, room.walls, rtol=0, atol=1e-9)
    assert len(back.walls) == len(room.walls) > 50


# --- agreement with the oracle on a large imported map --------------------------------------


def office_raster(seed: int) -> np.ndarray:
    """A 10 x 8 m office-like map (0.05 m pixels, image rows top-down): 4 x 3 rooms with
    thick walls and doors 1.1-1.5 m wide, pillars, boxes and two diagonal walls."""
    rng = np.random.default_rng([seed, 1])
    img = np.full((170, 210), OCCUPIED, dtype=np.uint8)
    img[5:165, 5:205] = FREE
    for k in range(1, 4):  # vertical walls with two doors each
        x = 5 + 50 * k + int(rng.integers(-5, 6))
        img[5:165, x : x + 3] = OCCUPIED
        for lo in (12, 90):
            d = lo + int(rng.integers(0, 40))
            img[d : d + int(rng.integers(22, 31)), x : x + 3] = FREE
    for k in range(1, 3):  # horizontal walls with a door in each room
        y = 5 + 53 * k + int(rng.integers(-5, 6))
        img[y : y + 2, 5:205] = OCCUPIED
        for lo in (12, 62, 112, 162):
            d = lo + int(rng.integers(0, 10))
            img[y : y + 2, d : d + int(rng.integers(22, 31))] = FREE
    for _ in range(24):  # pillars and boxes, 0.2-0.5 m
        w, h = int(rng.integers(4, 11)), int(rng.integers(4, 11))
        x, y = int(rng.integers(15, 195 - w)), int(rng.integers(15, 155 - h))
        img[y : y + h, x : x + w] = OCCUPIED
    for k in range(36):  # rasterised diagonal walls across two corners
        img[128 + k, 205 - 36 + k - 1 : 205 - 36 + k + 1] = OCCUPIED
        img[5 + k, 5 + 36 - k - 1 : 5 + 36 - k + 1] = OCCUPIED
    return img


PROGRAMS = [
    "(IFLTE S00 SS (PROGN2 MF TL) (IMEM2 MF TR MF))",
    "(IFLTE S09 S03 (IFLTE S00 S11 TL MF) (IFLTE S00 S01 TR MF))",
    "(IFLTE S00 S09 (PROGN2 TL MF) (IFLTE S09 S08 (PROGN2 TR MF) MF))",
    "(IMEM1 (PROGN2 TL (IMEM2 MF TL MF)) (IFLTE S02 S10 (PROGN2 MF TR) (PROGN2 MF TL)))",
]


def test_large_imported_map_agrees_with_the_oracle(tmp_path):
    """An office-like map of several hundred walls: the compiled evaluator and the
    plain-Python oracle give the same visited targets, steps and node count."""
    room = import_map(save_map(tmp_path, office_raster(1)))
    assert len(room.walls) >= 200
    world = WorldSettings(budget=150)
    grid = build_grid(room, world)
    assert int(grid.reachable.sum()) > 100
    res = Evaluator([grid], "wall", world).evaluate([parse(t) for t in PROGRAMS])
    data = room.to_json()
    for k, text in enumerate(PROGRAMS):
        want = oracle.run_room(text, data, "wall", budget=150)
        got = (int(res.visited[k, 0]), int(res.room_steps[k, 0]), int(res.nodes[k, 0]))
        assert got == (want["visited"], want["steps"], want["nodes"]), text
        assert int(res.targets[0]) == want["targets"]
    assert res.visited[:, 0].max() > 10  # the programs got somewhere


def house_plan():
    """A floor plan as drawn: black walls on a white page, nothing marked unknown. The
    house (inside x 0.5..2.5 m, y 0.8..2.6 m at 0.05 m a pixel) is smaller than the page
    around it, and a partition (x 1.45..1.55) with a door (y 1.5..2.3) splits it in two."""
    img = np.full((60, 100), FREE, dtype=np.uint8)
    img[6:46, 8:52] = OCCUPIED  # the outer wall; row 0 is the top, y = 3.0
    img[8:44, 10:50] = FREE
    img[8:44, 29:31] = OCCUPIED  # the partition ...
    img[14:30, 29:31] = FREE  # ... and its door
    return img


def test_floor_plan_leaves_out_the_page_around_the_building(tmp_path):
    """Without --plan the page around the house is the largest free region; with it the
    room is the house, and a start on the page is refused."""
    path = save_map(tmp_path, house_plan())
    page = import_map(path)
    assert page.bounds == pytest.approx((0.0, 0.0, 5.0, 3.0))  # the whole image
    house = import_map(path, plan=True)
    assert house.bounds == pytest.approx((0.5, 0.8, 2.5, 2.6))
    assert 0.5 < house.start_x < 2.5 and 0.8 < house.start_y < 2.6
    grid = build_grid(house)
    # both rooms are in it: the door joins them
    assert grid.centre_x[grid.reachable].min() < 1.45 < 1.55 < grid.centre_x[grid.reachable].max()
    with pytest.raises(RoomError, match="outside the building") as info:
        import_map(path, plan=True, start=(4.0, 0.5, 0))
    assert str(path) in str(info.value)


def test_floor_plan_with_an_open_outer_wall_is_one_line(tmp_path):
    img = house_plan()
    img[20:26, 8:10] = FREE  # a gap in the outer wall: the house joins the page
    with pytest.raises(RoomError, match="outer wall must be closed") as info:
        import_map(save_map(tmp_path, img), plan=True)
    assert "\n" not in str(info.value)
    assert len(import_map(save_map(tmp_path, img)).walls) > 4  # without --plan: the page


def test_rooms_import_plan_flag(tmp_path):
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    islandgp = shutil.which("islandgp", path=str(Path(sys.executable).parent))
    path = save_map(tmp_path, house_plan())
    out = tmp_path / "house.json"
    proc = subprocess.run(
        [islandgp, "rooms", "import", str(path), "--plan", "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert load_room(out).bounds == pytest.approx((0.5, 0.8, 2.5, 2.6))
    bad = subprocess.run(
        [islandgp, "rooms", "import", str(path), "--plan", "--start", "4,0.5,0"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "outside the building" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


def test_wall_coordinates_are_exact_in_the_map_files_decimals(tmp_path):
    """origin + i * resolution is exact: with 0.6 m cells a wall lies at 1.8 (the float
    nearest 1.8), not at 3 * 0.6 = 1.7999999999999998; with an origin y of -0.2 the bottom of
    row 3 is 1.6, not -0.2 + 3 * 0.6 = 1.5999999999999999."""
    img = np.full((12, 12), OCCUPIED, dtype=np.uint8)
    img[2:9, 3:10] = FREE  # columns 3..9: x from 3 * 0.6 to 10 * 0.6
    room = import_map(save_map(tmp_path, img, resolution=0.6, origin=[0.0, 0.0, 0.0]))
    xs = {v for w in room.walls for v in (float(w[0]), float(w[2]))}
    assert 1.8 in xs and 6.0 in xs, sorted(xs)
    for v in {float(c) for w in room.walls for c in w}:
        assert v == round(v, 9), v
    shifted = import_map(save_map(tmp_path, img, resolution=0.6, origin=[0.1, -0.2, 0.0]))
    for v in {float(c) for w in shifted.walls for c in w}:
        assert v == round(v, 9), v
    assert 1.6 in {float(w[1]) for w in shifted.walls} | {float(w[3]) for w in shifted.walls}
