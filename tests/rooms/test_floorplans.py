"""Real floor plans for validation: the package's archive is read, each plan imported as
`rooms import --plan` does, and only floor-sized rooms are kept. The archive here is
built by the test in the package's layout (the real one is downloaded by
`islandgp rooms floorplans`; tests do not reach PyPI)."""

from __future__ import annotations

import hashlib
import io
import tarfile

import numpy as np
import pytest
import yaml
from PIL import Image

from islandgp.common.errors import RoomSetError
from islandgp.experiments import floorplans
from islandgp.rooms.catalog import resolve_rooms

TOP = f"{floorplans.PACKAGE}-{floorplans.VERSION}"


def png(pixels: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(pixels).save(buf, format="PNG")
    return buf.getvalue()


def plan(width_m: float, height_m: float, scale: float, gap: bool = False) -> np.ndarray:
    """A house drawn as a plan: black walls on a white page, a partition with a door."""
    w, h = round(width_m / scale), round(height_m / scale)
    img = np.full((h + 40, w + 40), 255, dtype=np.uint8)
    img[20 : 20 + h, 20 : 20 + w] = 0
    img[23 : 17 + h, 23 : 17 + w] = 255
    mid = 20 + w // 2
    img[23 : 17 + h, mid : mid + 3] = 0
    img[23 + h // 3 : 23 + h // 3 + round(1.0 / scale), mid : mid + 3] = 255  # a 1 m door
    if gap:
        img[20 + h // 2 : 20 + h // 2 + round(1.0 / scale), 20:23] = 255  # outer wall open
    return img


def archive(tmp_path, plans: dict[str, tuple[np.ndarray, float]]):
    path = tmp_path / floorplans.SDIST
    with tarfile.open(path, "w:gz") as tar:

        def add(name: str, data: bytes) -> None:
            info = tarfile.TarInfo(f"{TOP}/{name}")
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))

        add("README.md", b"not a plan")
        for name, (pixels, scale) in plans.items():
            add(f"{floorplans.MAPS}/{name}.png", png(pixels))
            meta = {"origin": {"x": 10, "y": 20}, "scale": scale}
            add(f"{floorplans.METADATA}/{name}.yaml", yaml.safe_dump(meta).encode())
        add(f"{floorplans.MAPS}/no_scale.png", png(plan(8, 8, 0.05)))
    return path


def test_plans_are_imported_and_only_floor_sized_ones_kept(tmp_path):
    path = archive(
        tmp_path,
        {
            "house_a": (plan(12, 8, 0.05), 0.05),  # kept
            "house_b": (plan(13, 7, 0.03), 0.03),  # kept, another scale
            "closet": (plan(3, 2, 0.05), 0.05),  # too small a side
            "hall": (plan(26, 8, 0.05), 0.05),  # too long a side
            "open": (plan(12, 8, 0.05, gap=True), 0.05),  # the outer wall has a gap
        },
    )
    plans = floorplans.read_plans(path)
    assert [p.name for p in plans] == ["closet", "hall", "house_a", "house_b", "open"]
    assert {p.name: p.scale for p in plans}["house_b"] == 0.03
    seen = []
    imported = floorplans.import_plans(plans, tmp_path / "work", lambda d, t: seen.append((d, t)))
    why = {i.name: i.why for i in imported}
    assert why["house_a"] == why["house_b"] == "kept"
    assert "sides 5..20 m kept" in why["closet"] and "sides" in why["hall"]
    assert "outer wall must be closed" in why["open"]
    assert seen[-1] == (5, 5)
    written = floorplans.write_floors(imported, tmp_path / "floors")
    assert [p.name for p in written] == ["house_a.json", "house_b.json"]
    rooms = resolve_rooms(f"{tmp_path / 'floors'}/")
    x0, y0, x1, y1 = rooms[0].bounds
    # the room is the house, not the page: 12 m x 8 m less its 3-pixel walls
    assert x1 - x0 == pytest.approx(12 - 2 * 0.15) and y1 - y0 == pytest.approx(8 - 2 * 0.15)
    assert not list((tmp_path / "work").iterdir())  # the images are not left behind


def test_an_archive_that_is_not_the_pinned_one_is_refused(tmp_path):
    path = archive(tmp_path, {"house_a": (plan(12, 8, 0.05), 0.05)})
    with pytest.raises(RoomSetError, match="is not the pinned"):
        floorplans.fetch(tmp_path)  # present, so not downloaded: but not the real archive
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    assert floorplans.fetch(tmp_path, sha256=digest) == path
