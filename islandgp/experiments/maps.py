"""Occupancy-grid maps for held-out scoring: building floors drawn as a SLAM map would
show them, written in the ROS map_server format and imported back.

The floors come from the indoor generator with seeds no learning or validation set
uses; each is rasterised at 5 cm, walls drawn 10-20 cm thick, then roughened as real
maps are: a ragged wall face (pixels bitten off and added along the boundary), specks
of clutter in the open, and unknown (unmapped) grey outside. Importing the map gives
the room the robot is scored in, with walls on the pixel boundary: many short
segments, as a real map's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from islandgp.common.world.room import Room
from islandgp.rooms.indoor import indoor_rooms
from islandgp.rooms.occupancy import import_map

RESOLUTION = 0.05
FREE, UNKNOWN, OCCUPIED = 254, 205, 0


def _raster(room: Room, rng: np.random.Generator) -> np.ndarray:
    x0, y0, x1, y1 = room.bounds
    margin = 0.5
    w = int(np.ceil((x1 - x0 + 2 * margin) / RESOLUTION))
    h = int(np.ceil((y1 - y0 + 2 * margin) / RESOLUTION))
    image = Image.new("L", (w, h), FREE)
    draw = ImageDraw.Draw(image)

    def px(x: float, y: float) -> tuple[float, float]:
        return (x - x0 + margin) / RESOLUTION, h - 1 - (y - y0 + margin) / RESOLUTION

    for wall in room.walls:
        width = int(rng.integers(2, 5))  # 10-20 cm
        draw.line([px(wall[0], wall[1]), px(wall[2], wall[3])], fill=OCCUPIED, width=width)
    pixels = np.array(image)
    # a ragged wall face: flip some pixels next to the boundary
    wall = pixels == OCCUPIED
    edge = np.zeros_like(wall)
    edge[1:, :] |= wall[1:, :] != wall[:-1, :]
    edge[:, 1:] |= wall[:, 1:] != wall[:, :-1]
    flip = edge & (rng.random(wall.shape) < 0.03)
    pixels[flip] = np.where(wall[flip], FREE, OCCUPIED)
    # specks of clutter in the open
    specks = (pixels == FREE) & (rng.random(wall.shape) < 0.0001)
    pixels[specks] = OCCUPIED
    return pixels


def write_map(room: Room, out: Path, rng: np.random.Generator) -> Path:
    """`room` as a map_server map (PGM + YAML) in `out`; returns the YAML's path."""
    out.mkdir(parents=True, exist_ok=True)
    pixels = _raster(room, rng)
    pgm = out / f"{room.name}.pgm"
    Image.fromarray(pixels, mode="L").save(pgm)
    yaml = out / f"{room.name}.yaml"
    yaml.write_text(
        f"image: {pgm.name}\nresolution: {RESOLUTION}\norigin: [0.0, 0.0, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    return yaml


def noisy_maps(count: int, seed: int, out: Path, size: str = "7-15") -> list[Room]:
    """`count` floors drawn as rough occupancy maps in `out`, imported back as rooms."""
    lo, hi = (float(v) for v in size.split("-"))
    rng = np.random.default_rng([seed, 0x6D6170])
    rooms = []
    for k, floor in enumerate(indoor_rooms(count, seed, size=(lo, hi))):
        yaml = write_map(floor, out, rng)
        rooms.append(import_map(yaml, name=f"map-s{seed}-{k:03d}"))
    return rooms
