"""Rooms from occupancy-grid maps: the ROS map_server format (YAML + PGM/PNG) to a `Room`.

Why: controllers are meant for real buildings, whose floors come as occupancy grids (a
SLAM map, or a plan drawn as pixels). Importing one gives a room in the robot world's
terms, so a program can be scored on it and the same geometry can be rasterised by
`islandgp.rooms.indoor` for fresh training rooms.

    import_map("maps/office.yaml")                       # map_server YAML, image next to it
    import_map("floor.png", resolution=0.05)             # a bare image, origin (0, 0)
    import_map("maps/office.yaml", start=(3.2, 1.7, 90))  # start at x, y (m), heading 90 deg

Pixels (ROS semantics): ``p = (255 - v) / 255`` for a grey value ``v`` (``v / 255`` when
``negate`` is 1; colour pixels use the mean of their colour channels, alpha ignored);
``p > occupied_thresh`` is occupied, ``p < free_thresh`` is free, anything between is
unknown, and unknown counts as an obstacle, as does everything outside the image (so
``occupied_thresh`` is checked but only ``free_thresh`` decides what is free).

Walls: the boundary edges of one free region (4-connected pixels), merged into maximal
collinear segments, in the map frame: image row 0 is the top, y points up, and the
lower-left corner of the image lies at ``origin`` (x, y; a non-zero yaw rotates the map
about that corner). Without a start the region is the largest free one, and the start
is the centre of its free cell (the spec's 0.5 m grid, laid from the walls' bounding-box
minimum corner) farthest from every wall (ties: the lowest cell index) among the cells
of the largest set the grid links together, heading along the longest free ray of the
12 (ties: the lowest heading). With a start, the region is the one holding it; its
heading is in degrees counter-clockwise from +x, one of the robot's 12 (a multiple of 30),
as `islandgp rooms import --start X,Y,HEADING` takes it (the room file keeps the index
0..11). Either way the room must then pass `build_grid` and have targets for both
behaviours.

Floor plans (`plan=True`, `islandgp rooms import --plan`): a plan draws walls on a free
background and marks no unknown space, so the largest free region is often the world
around the building. With `plan`, every free region that reaches the image's border is
outside: it is never the room, and a start in it is an error.

Every fault is one line naming the file: unreadable YAML or image, a missing key, a bad
value, no free region, a start outside free space, a region too narrow for the robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from decimal import Decimal
from pathlib import Path

import numpy as np

from islandgp.common.errors import RoomError
from islandgp.common.world.geometry import DIRECTIONS, HEADINGS, min_wall_distance
from islandgp.common.world.room import Room, build_grid, read_text
from islandgp.common.world.world_settings import WorldSettings
from islandgp.rooms.generate import room_text

YAML_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
MODES = ("trinary", "scale")
FREE_THRESH = 0.196  # map_server's default, used for a bare image (no YAML)
NO_HIT = 100.0
MAX_COMPONENTS = 64  # linked sets of cells tried when choosing a start
# 4-connectivity: pixels that share a side (diagonal neighbours are not joined)
FOUR = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=bool)


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """A classified map: which pixels are free, and where the image lies in the map frame."""

    free: np.ndarray  # bool (rows, cols); row 0 is the image's BOTTOM row (y up)
    resolution: float  # metres per pixel
    origin: tuple[float, float, float]  # x, y of the image's lower-left corner, yaw
    source: str

    def to_map(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel-corner coordinates (column, row counted from the bottom) to map x, y.

        Without yaw, `origin + i * resolution` is computed in exact decimal arithmetic on
        the numbers as the map file writes them, then rounded once to a float: a map of
        0.6 m cells has a wall at 1.8, not at 3 * 0.6 = 1.7999999999999998 (the spec's
        exact arithmetic then sees the same room as one built from the plan directly)."""
        ox, oy, yaw = self.origin
        if yaw == 0.0:
            return _exact_axis(ox, self.resolution, u), _exact_axis(oy, self.resolution, v)
        lx = u.astype(np.float64) * self.resolution
        ly = v.astype(np.float64) * self.resolution
        c, s = math.cos(yaw), math.sin(yaw)
        return ox + (c * lx - s * ly), oy + (s * lx + c * ly)

    def to_pixel(self, x: float, y: float) -> tuple[int, int]:
        """The (row from the bottom, column) of the pixel holding map point (x, y)."""
        ox, oy, yaw = self.origin
        dx, dy = x - ox, y - oy
        if yaw != 0.0:
            c, s = math.cos(yaw), math.sin(yaw)
            dx, dy = c * dx + s * dy, -s * dx + c * dy
        return math.floor(dy / self.resolution), math.floor(dx / self.resolution)


def _exact_axis(origin: float, resolution: float, index: np.ndarray) -> np.ndarray:
    """origin + index * resolution, each exact in decimal (a float's repr is the shortest
    decimal that reads back as it: what the map file wrote), rounded once to a float."""
    o, r = Decimal(repr(float(origin))), Decimal(repr(float(resolution)))
    values, inverse = np.unique(np.asarray(index, dtype=np.int64), return_inverse=True)
    exact = np.array([float(o + int(k) * r) for k in values], dtype=np.float64)
    return exact[inverse.reshape(np.shape(index))]


# --- pixels to walls --------------------------------------------------------------------


def _runs(edges: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(line, start, end) of every run of True along the rows of `edges`, end exclusive."""
    padded = np.zeros((edges.shape[0], edges.shape[1] + 2), dtype=np.int8)
    padded[:, 1:-1] = edges
    step = np.diff(padded, axis=1)
    line, start = np.nonzero(step == 1)
    _, end = np.nonzero(step == -1)
    return line, start, end


def boundary_walls(region: np.ndarray) -> np.ndarray:
    """Walls around a pixel region: every pixel side between the region and the rest
    (outside the array counts as the rest), merged into maximal collinear runs.

    `region` is indexed [row, column] with row 0 at the bottom; the result is int64
    (W, 4) in pixel-corner units, x1 < x2 or y1 < y2: horizontal walls first (by y,
    then x), then vertical ones (by x, then y).
    """
    padded = np.pad(np.asarray(region, dtype=bool), 1)
    # a side between rows k and k+1 of `padded` lies on corner line y = k (unpadded)
    y, s, e = _runs(padded[1:, :] != padded[:-1, :])
    horizontal = np.stack([s - 1, y, e - 1, y], axis=1)
    x, s, e = _runs((padded[:, 1:] != padded[:, :-1]).T)
    vertical = np.stack([x, s - 1, x, e - 1], axis=1)
    return np.concatenate([horizontal, vertical]).astype(np.int64)


def free_regions(free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Labels of the 4-connected free regions (0: not free) and each label's pixel count."""
    from scipy.ndimage import label  # noqa: PLC0415 (scipy costs 0.3 s to import)

    labels, count = label(free, structure=FOUR)
    sizes = np.bincount(labels.ravel(), minlength=count + 1)
    sizes[0] = 0
    return labels, sizes


def border_regions(labels: np.ndarray) -> np.ndarray:
    """The labels of the free regions that reach the image's border (0 left out)."""
    edge = np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    return np.setdiff1d(np.unique(edge), [0])


# --- reading map files -------------------------------------------------------------------


def _number(source: str, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise RoomError(source, f"{key} must be a finite number, got {value!r}")
    return float(value)


def _read_yaml(path: Path) -> dict:
    import yaml  # noqa: PLC0415 (only for ROS map files)

    source = str(path)
    text = read_text(path, "map")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" at line {where.line + 1}" if where is not None else ""
        raise RoomError(source, f"not valid YAML{at}") from None
    if not isinstance(data, dict):
        raise RoomError(source, "a map file must be a YAML mapping with image, resolution, ...")
    for key in YAML_KEYS:
        if key not in data:
            raise RoomError(source, f"missing key {key!r}")
    return data


def _thresholds(source: str, occupied: object, free: object) -> tuple[float, float]:
    occ = _number(source, "occupied_thresh", occupied)
    fre = _number(source, "free_thresh", free)
    for key, value in (("occupied_thresh", occ), ("free_thresh", fre)):
        if not 0.0 <= value <= 1.0:
            raise RoomError(source, f"{key} must be in 0..1, got {value}")
    if fre > occ:
        raise RoomError(source, f"free_thresh ({fre}) must not exceed occupied_thresh ({occ})")
    return occ, fre


def _pixels(source: str, image: Path) -> np.ndarray:
    """Grey values 0..255 (float64, rows top-down) of a PGM/PNG image."""
    from PIL import Image, UnidentifiedImageError  # noqa: PLC0415 (only for image maps)

    try:
        with Image.open(image) as opened:
            opened.load()
            img: Image.Image = opened
            mode = img.mode
            if mode in ("1", "L"):
                return np.asarray(img.convert("L"), dtype=np.float64)
            if mode == "P":
                img = img.convert("RGBA")
            elif mode not in ("LA", "RGB", "RGBA"):
                raise RoomError(source, f"image {str(image)!r}: unsupported pixel mode {mode}")
            arr = np.asarray(img, dtype=np.float64)
    except FileNotFoundError:
        raise RoomError(source, f"no such image file {str(image)!r}") from None
    except (UnidentifiedImageError, OSError, ValueError) as exc:
        raise RoomError(source, f"image {str(image)!r} cannot be read: {exc}") from None
    colour = 1 if arr.shape[2] == 2 else 3  # LA: grey + alpha; RGB(A): three colours
    return arr[:, :, :colour].mean(axis=2)


def read_map(path: str | Path, *, resolution: float | None = None) -> OccupancyMap:
    """Read a map_server YAML (and its image), or a bare PGM/PNG image with `resolution`.

    With a YAML file an explicit `resolution` replaces the file's.
    """
    path = Path(path)
    source = str(path)
    if path.suffix.lower() in (".yaml", ".yml"):
        data = _read_yaml(path)
        image = data["image"]
        if not isinstance(image, str) or not image.strip():
            raise RoomError(source, "image must be the image file's name")
        res = _number(source, "resolution", data["resolution"])
        origin = data["origin"]
        if not (isinstance(origin, list) and len(origin) == 3):
            raise RoomError(source, f"origin must be [x, y, yaw], got {origin!r}")
        ox, oy, yaw = (_number(source, "origin", v) for v in origin)
        negate = data["negate"]
        if isinstance(negate, bool):
            negate = int(negate)
        if negate not in (0, 1) or isinstance(negate, float):
            raise RoomError(source, f"negate must be 0 or 1, got {data['negate']!r}")
        _, fre = _thresholds(source, data["occupied_thresh"], data["free_thresh"])
        mode = data.get("mode", "trinary")
        if mode not in MODES:
            raise RoomError(source, f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        image_path = Path(image) if Path(image).is_absolute() else path.parent / image
    else:
        if resolution is None:
            raise RoomError(source, "a bare image needs a resolution (metres per pixel)")
        res, ox, oy, yaw, negate = 0.0, 0.0, 0.0, 0.0, 0
        fre = FREE_THRESH
        image_path = path
    if resolution is not None:
        res = _number(source, "resolution", resolution)
    if res <= 0.0:
        raise RoomError(source, f"resolution must be positive, got {res}")
    grey = _pixels(source, image_path)
    if grey.size == 0:
        raise RoomError(source, "the image has no pixels")
    p = grey / 255.0 if negate else (255.0 - grey) / 255.0
    free = p < fre  # p > occ is occupied; between is unknown: both are obstacles here
    return OccupancyMap(np.ascontiguousarray(free[::-1]), res, (ox, oy, yaw), source)


# --- the start and the room ----------------------------------------------------------------


def ray_readings(walls: np.ndarray, x: float, y: float) -> np.ndarray:
    """The 12 sensor readings from (x, y) for absolute headings 0..11 (the spec's formula)."""
    ax, ay, bx, by = walls[:, 0], walls[:, 1], walls[:, 2], walls[:, 3]
    ex, ey = bx - ax, by - ay
    apx, apy = ax - x, ay - y
    out = np.full(HEADINGS, NO_HIT)
    with np.errstate(divide="ignore", invalid="ignore"):
        for h in range(HEADINGS):
            dx, dy = DIRECTIONS[h]
            den = dx * ey - dy * ex
            t = (apx * ey - apy * ex) / den
            u = (apx * dy - apy * dx) / den
            hit = (den != 0.0) & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
            if hit.any():
                out[h] = t[hit].min()
    return out


def clearest_start(
    walls: np.ndarray, inside, world: WorldSettings | None = None
) -> tuple[float, float, int] | None:
    """A start for the walls: among the spec-grid cell centres that `inside(x, y)` accepts
    and that are at least r from every wall, the one farthest from the walls (ties: the
    lowest cell index) within the largest set of cells the grid links together; heading
    along its longest free ray (ties: the lowest heading). None when no centre qualifies.

    Why the largest linked set and not simply the clearest centre: a door narrower than
    about 0.9 m may not let any grid link through, and the clearest centre of a map can
    lie in a room that such doors cut off (a handful of targets instead of the floor's).
    """
    world = world or WorldSettings()
    g, r = world.cell_size, world.radius
    xmin = float(min(walls[:, 0].min(), walls[:, 2].min()))
    ymin = float(min(walls[:, 1].min(), walls[:, 3].min()))
    xmax = float(max(walls[:, 0].max(), walls[:, 2].max()))
    ymax = float(max(walls[:, 1].max(), walls[:, 3].max()))
    ncols = max(1, math.ceil((xmax - xmin) / g))
    nrows = max(1, math.ceil((ymax - ymin) / g))
    walls = np.ascontiguousarray(walls, dtype=np.float64)
    cells, clear = [], []
    for j in range(nrows):
        cy = ymin + (j + 0.5) * g
        for i in range(ncols):
            cx = xmin + (i + 0.5) * g
            if inside(cx, cy):
                d = min_wall_distance(cx, cy, walls)
                if d >= r:
                    cells.append(j * ncols + i)
                    clear.append(d)
    if not cells:
        return None
    order = sorted(range(len(cells)), key=lambda k: (-clear[k], cells[k]))
    linked = np.zeros(ncols * nrows, dtype=bool)
    best, best_size, left = None, 0, len(cells)
    for k in order[:MAX_COMPONENTS]:
        c = cells[k]
        if linked[c]:
            continue
        if left <= best_size:
            break  # no set still unseen can be larger
        x, y = xmin + (c % ncols + 0.5) * g, ymin + (c // ncols + 0.5) * g
        try:
            reach = build_grid(Room("start", walls, x, y, 0), world).reachable
        except RoomError:
            continue
        linked |= reach
        left -= int(reach[cells].sum())
        if int(reach.sum()) > best_size:
            best, best_size = (x, y), int(reach.sum())
    if best is None:
        return None
    readings = ray_readings(walls, *best)
    return best[0], best[1], int(np.argmax(readings))


def heading_index(degrees: float) -> int:
    """The room file's heading index (0..11) of a heading in degrees counter-clockwise
    from +x. A heading that is not one of the robot's 12 (a multiple of 30) is a
    ValueError of one line; 360 is 0 and -30 is 330, as everywhere headings turn.
    `islandgp rooms import --start` and `import_map(start=...)` both read it here."""
    step = 360.0 / HEADINGS
    steps = degrees / step
    if not math.isfinite(steps) or steps != round(steps):
        raise ValueError(
            f"the heading is in degrees, a multiple of {step:g} (0, {step:g}, ..., "
            f"{360 - step:g}), got {degrees:g}"
        )
    return int(round(steps)) % HEADINGS


def _checked_start(source: str, start: object) -> tuple[float, float, int]:
    """(x, y, heading index) of a given start (x, y in metres, the heading in degrees), or
    a RoomError naming what is wrong with it."""
    if not (isinstance(start, (tuple, list)) and len(start) == 3):
        raise RoomError(source, f"start must be (x, y, heading in degrees), got {start!r}")
    sx = _number(source, "start x", start[0])
    sy = _number(source, "start y", start[1])
    heading = start[2]
    if isinstance(heading, (bool, np.bool_)) or not isinstance(
        heading, (int, float, np.integer, np.floating)
    ):
        raise RoomError(source, f"start heading must be a number of degrees, got {heading!r}")
    try:
        return sx, sy, heading_index(float(heading))
    except ValueError as exc:
        raise RoomError(source, f"start: {exc}") from None


def _start_region(occupancy: OccupancyMap, labels: np.ndarray, start) -> int:
    """The label of the free region holding the start (RoomError when it is not free)."""
    source, free = occupancy.source, occupancy.free
    sx, sy, _ = start
    row, col = occupancy.to_pixel(sx, sy)
    if not (0 <= row < free.shape[0] and 0 <= col < free.shape[1]):
        raise RoomError(source, f"start ({sx}, {sy}) lies outside the map")
    if not free[row, col]:
        raise RoomError(
            source,
            f"start ({sx}, {sy}) is not in free space (its pixel, row "
            f"{free.shape[0] - 1 - row} of the image, column {col}, is occupied or unknown)",
        )
    return int(labels[row, col])


def map_room(
    occupancy: OccupancyMap,
    *,
    start: tuple[float, float, float] | None = None,
    name: str | None = None,
    plan: bool = False,
) -> Room:
    """The room of one free region of a classified map (see the module docstring);
    `start` is (x, y, heading in degrees).

    `plan`: the image is a floor plan, walls drawn on a free background, so the free
    space that reaches the image's border is outside the building and is left out."""
    source = occupancy.source
    free = occupancy.free
    labels, sizes = free_regions(free)
    if sizes.max(initial=0) == 0:
        raise RoomError(source, "the map has no free pixels (no free region)")
    outside = border_regions(labels) if plan else np.zeros(0, dtype=labels.dtype)
    if plan:
        sizes[outside] = 0
        if sizes.max(initial=0) == 0:
            raise RoomError(
                source,
                "every free region reaches the image's border: a floor plan's outer wall "
                "must be closed (is a door to the outside drawn open?)",
            )
    if start is None:
        region_label = int(np.argmax(sizes))
    else:
        start = _checked_start(source, start)
        region_label = _start_region(occupancy, labels, start)
        if region_label in outside:
            raise RoomError(
                source,
                f"start ({start[0]}, {start[1]}) is outside the building: with a floor "
                "plan, free space that reaches the image's border is outside",
            )
    region = labels == region_label
    corners = boundary_walls(region)
    x1, y1 = occupancy.to_map(corners[:, 0], corners[:, 1])
    x2, y2 = occupancy.to_map(corners[:, 2], corners[:, 3])
    walls = np.stack([x1, y1, x2, y2], axis=1)
    if start is None:

        def inside(x: float, y: float) -> bool:
            r, c = occupancy.to_pixel(x, y)
            return 0 <= r < region.shape[0] and 0 <= c < region.shape[1] and bool(region[r, c])

        pose = clearest_start(walls, inside)
        if pose is None:
            raise RoomError(
                source,
                f"the largest free region ({int(sizes[region_label])} pixels) has no cell "
                f"centre at least r = {WorldSettings().radius} m from its walls",
            )
    else:
        pose = start
    room = Room(
        name=name or Path(source).stem,
        walls=walls,
        start_x=float(pose[0]),
        start_y=float(pose[1]),
        start_heading=int(pose[2]),
        source=source,
    )
    grid = build_grid(room)  # RoomError naming the file when the room is not sound
    for behaviour in ("wall", "coverage"):
        grid.targets(behaviour)
    return room


def import_map(
    path: str | Path,
    *,
    start: tuple[float, float, float] | None = None,
    resolution: float | None = None,
    name: str | None = None,
    plan: bool = False,
) -> Room:
    """Read a map_server YAML or a bare PGM/PNG and return the room of its free region
    (`plan`: a floor plan, whose free space reaching the image's border is outside).

    `start` is (x, y, heading): metres in the map frame and degrees counter-clockwise
    from +x, a multiple of 30, as `islandgp rooms import --start X,Y,HEADING` takes it;
    the room keeps the heading as its index (90 degrees is `start_heading` 3)."""
    return map_room(read_map(path, resolution=resolution), start=start, name=name, plan=plan)


def write_room(room: Room, path: str | Path) -> Path:
    """Write `room` as a room file in the bundled files' layout (one wall per line)."""
    path = Path(path)
    path.write_text(room_text(room.to_json()), encoding="utf-8")
    return path
