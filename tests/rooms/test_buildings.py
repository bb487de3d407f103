"""Real buildings as rooms (`islandgp.rooms.buildings`): plans cut into floors the robot
can cover, split by building and kind, prepared once into the cache and named as
``real:<split>`` room items. Checked on plans drawn here, in the package's layout."""

from __future__ import annotations

import io
import json
import tarfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from islandgp.common.errors import RoomSetError
from islandgp.common.world.room import build_grid
from islandgp.rooms import buildings
from islandgp.rooms.buildings import (
    MIN_TARGETS,
    TILE,
    building_of,
    kind_of,
    prepare,
    splits,
)
from islandgp.rooms.catalog import expand, resolve_rooms

RES = 0.05  # metres per pixel


def plan_png(width_m: float, height_m: float, door: bool = False) -> bytes:
    """A plan drawn as the package draws them: a black outline on a white page, with
    a margin of page around it (the outside), and an inner wall across it."""
    margin = 20
    w, h = round(width_m / RES), round(height_m / RES)
    page = np.full((h + 2 * margin, w + 2 * margin), 255, dtype=np.uint8)
    page[margin : margin + 3, margin : margin + w] = 0
    page[margin + h - 3 : margin + h, margin : margin + w] = 0
    page[margin : margin + h, margin : margin + 3] = 0
    page[margin : margin + h, margin + w - 3 : margin + w] = 0
    inner = margin + w // 3
    page[margin : margin + h, inner : inner + 3] = 0
    page[margin + h // 2 - 20 : margin + h // 2 + 20, inner : inner + 3] = 255  # a door
    if door:  # a gap in the outer wall: the inside joins the page around it
        page[margin + h // 2 - 20 : margin + h // 2 + 20, margin : margin + 3] = 255
    out = io.BytesIO()
    Image.fromarray(page).save(out, format="PNG")
    return out.getvalue()


def archive(tmp_path: Path, plans: dict[str, bytes]) -> Path:
    path = tmp_path / buildings.SDIST
    top = f"{buildings.PACKAGE}-{buildings.VERSION}"
    with tarfile.open(path, "w:gz") as tar:
        for name, png in plans.items():
            for folder, data in (
                (buildings.MAPS, png),
                (buildings.METADATA, f"scale: {RES}\n".encode()),
            ):
                suffix = ".png" if folder == buildings.MAPS else ".yaml"
                info = tarfile.TarInfo(f"{top}/{folder}/{name}{suffix}")
                info.size = len(data)
                tar.addfile(info, io.BytesIO(data))
    return path


def test_buildings_and_kinds_are_read_from_the_plan_names():
    assert building_of("house13_floor_2") == "house13"
    assert building_of("area5_2_floor_0") == "area5"
    assert building_of("space7_floor_0") == "space7"
    assert kind_of("house13") == "home" and kind_of("area5") == "office"


def test_buildings_are_split_within_each_kind_by_their_names_hash():
    homes = [f"house{k}" for k in range(1, 21)]
    offices = ["area1", "area2", "area3", "area4", "area5", "space7"]
    split = splits(homes + offices)
    for kind in (homes, offices):
        held = round(0.2 * len(kind))
        assert sum(split[b] == "validation" for b in kind) == held
        assert sum(split[b] == "test" for b in kind) == held
        assert sum(split[b] == "learning" for b in kind) == len(kind) - 2 * held
    # the same name gets the same split, whatever else is listed with its kind's order
    assert splits(homes + offices) == split
    assert splits(list(reversed(homes + offices))) == split


def test_a_large_plan_is_cut_into_tiles_and_a_small_one_is_one_floor(tmp_path):
    plans = {
        "house1_floor_0": plan_png(12, 8),  # fits in 20 m: one floor
        "area1_floor_0": plan_png(40, 12),  # 40 m long: three tiles of at most 15 m
        "house2_floor_0": plan_png(10, 8, door=True),  # open to the outside: no floor
    }
    out = prepare(tmp_path / "cache", archive=archive(tmp_path, plans))
    listing = {f["name"]: f for f in json.loads((out / "floors.json").read_text())}
    assert listing["house1_floor_0"]["why"] == "kept"
    tiles = sorted(n for n in listing if n.startswith("area1_floor_0-t"))
    assert tiles == ["area1_floor_0-t00", "area1_floor_0-t01", "area1_floor_0-t02"]
    assert listing["house2_floor_0"]["why"] == "no free space inside the building"
    rooms = {p.stem: p for split in buildings.SPLITS for p in (out / split).glob("*.json")}
    assert set(rooms) == {n for n, f in listing.items() if f["why"] == "kept"}
    for name in tiles:
        if listing[name]["why"] == "kept":
            (room,) = resolve_rooms([str(rooms[name])])
            x0, y0, x1, y1 = room.bounds
            assert max(x1 - x0, y1 - y0) <= TILE + 2 * RES
            assert int(build_grid(room).targets("wall").sum()) >= MIN_TARGETS
    # every floor of a building lies in its building's split
    for f in listing.values():
        assert f["split"] == splits(["house1", "area1", "house2"])[f["building"]]


def test_prepared_rooms_are_named_as_real_items(tmp_path, monkeypatch):
    plans = {f"house{k}_floor_0": plan_png(9 + k % 4, 8) for k in range(1, 11)}
    prepare(tmp_path / "cache", archive=archive(tmp_path, plans))
    monkeypatch.setenv("ISLANDGP_CACHE", str(tmp_path / "cache"))
    split = splits(list({building_of(n) for n in plans}))
    for name in buildings.SPLITS:
        rooms = resolve_rooms(f"real:{name}")
        assert sorted(r.name for r in rooms) == sorted(
            n for n in plans if split[building_of(n)] == name
        )
    assert expand("real:test, rect-01") == ["real:test", "rect-01"]
    assert len(resolve_rooms("real:test", allow_paths=False)) == 2  # a REST job may name it
    with pytest.raises(RoomSetError, match="unknown split of the real buildings"):
        resolve_rooms("real:everything")
