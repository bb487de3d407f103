"""Rooms, programs and the world as the kernels read them: flat arrays.

`pack_rooms` flattens many gridded rooms (walls, per-direction wall terms, targets, the
start and the wall index of common/world/spatial.py) into one `PackedRooms`;
`pack_programs` concatenates opcode arrays; `world_constants` and `robot_arrays` turn
the world settings into plain numbers.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from islandgp.common.program import subtree_ends
from islandgp.common.world.geometry import DIRECTIONS
from islandgp.common.world.room import RoomGrid
from islandgp.common.world.spatial import build_index, segments
from islandgp.common.world.world_settings import WorldSettings


class RoomArrays(NamedTuple):
    """One room as the kernel reads it (numba takes a NamedTuple as one argument)."""

    walls: np.ndarray  # (W, 4) float64
    dens: np.ndarray  # (W, 12) cross(d(h), e) per wall and direction, in the spec's order
    wbox: np.ndarray  # (W, 4) xmin, xmax, ymin, ymax of each wall
    targets: np.ndarray  # (cells,) bool
    xmin: float
    ymin: float
    ncols: int
    nrows: int
    sx: float  # start
    sy: float
    sh: int
    ntargets: int
    seg: np.ndarray  # (W, 4) ax, ay, ex, ey with e = b - a, as the spec computes it
    # the wall index (common/world/spatial.py, WallIndex): grid corner, cell side, cells and
    # margin; per-cell walls (blocked tests), per direction and cell the ray candidates
    # (lstart/lwall/llo) and nearly parallel walls (hstart/hwall). One cell: no index.
    ix0: float
    iy0: float
    icell: float
    inx: int
    iny: int
    itol: float
    cstart: np.ndarray
    cwall: np.ndarray
    lstart: np.ndarray
    lwall: np.ndarray
    llo: np.ndarray
    hstart: np.ndarray
    hwall: np.ndarray


class PackedRooms(NamedTuple):
    """Many rooms flattened: room q owns walls woff[q]:woff[q+1] and cells coff[q]:coff[q+1]."""

    walls: np.ndarray
    dens: np.ndarray
    wbox: np.ndarray
    woff: np.ndarray
    targets: np.ndarray
    coff: np.ndarray
    xmin: np.ndarray
    ymin: np.ndarray
    ncols: np.ndarray
    nrows: np.ndarray
    sx: np.ndarray
    sy: np.ndarray
    sh: np.ndarray
    ntargets: np.ndarray
    seg: np.ndarray
    ix0: np.ndarray  # (R,) the wall index of each room
    iy0: np.ndarray
    icell: np.ndarray
    inx: np.ndarray
    iny: np.ndarray
    itol: np.ndarray
    cstart: np.ndarray  # room q: cstart[soff[q]:soff[q + 1]], into its cwall slice
    soff: np.ndarray
    cwall: np.ndarray  # room q: cwall[loff[q]:loff[q + 1]]
    loff: np.ndarray
    lstart: np.ndarray  # room q: lstart[roff[q]:roff[q + 1]], into its lwall/llo slice
    roff: np.ndarray
    lwall: np.ndarray  # room q: lwall[eoff[q]:eoff[q + 1]], and llo the same
    llo: np.ndarray
    eoff: np.ndarray
    hstart: np.ndarray  # room q: hstart[roff[q]:roff[q + 1]], into its hwall slice
    hwall: np.ndarray  # room q: hwall[hoff[q]:hoff[q + 1]]
    hoff: np.ndarray


class WorldConstants(NamedTuple):
    """The world settings as plain numbers, for the kernel."""

    r: float
    step: float
    g: float
    budget: int
    nohit: float
    near: float
    memoff: float


class RobotArrays(NamedTuple):
    """The robot settings as the general kernel reads them."""

    angles: np.ndarray  # (n,) sensor directions, degrees from the heading
    n: int
    turn: float  # degrees
    maxread: float  # M: the range, or the no-hit reading without one
    ranged: bool
    sensor_noise: bool  # any sensor noise (then readings of M or more saturate)
    sr: float  # sensor noise, relative
    sa: float  # sensor noise, absolute (m)
    st: float  # turn noise, relative
    sl: float  # step noise, relative
    slip: float  # probability
    lcap: float  # the longest noisy step: max(L, 0.9999 * (2 r))


def robot_arrays(world: WorldSettings) -> RobotArrays:
    robot = world.robot
    noise = robot.noise
    return RobotArrays(
        angles=np.array(robot.sensors, dtype=np.float64),
        n=len(robot.sensors),
        turn=float(robot.turn),
        maxread=float(robot.range if robot.range is not None else world.no_hit_reading),
        ranged=robot.range is not None,
        sensor_noise=noise.sensors,
        sr=float(noise.sensor_relative),
        sa=float(noise.sensor_absolute),
        st=float(noise.turn),
        sl=float(noise.step),
        slip=float(noise.slip),
        lcap=max(world.step_length, 0.9999 * (2.0 * world.radius)),
    )


def wall_arrays(walls: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(seg, dens, wbox) of (W, 4) walls: a.x, a.y, e.x, e.y with e = b - a; cross(d, e)
    for every direction, exactly as the spec orders it; and each wall's x/y extent."""
    walls = np.ascontiguousarray(walls, dtype=np.float64)
    seg = segments(walls)
    ex, ey = seg[:, 2], seg[:, 3]
    dens = DIRECTIONS[None, :, 0] * ey[:, None] - DIRECTIONS[None, :, 1] * ex[:, None]
    wbox = np.stack(
        [
            np.minimum(walls[:, 0], walls[:, 2]),
            np.maximum(walls[:, 0], walls[:, 2]),
            np.minimum(walls[:, 1], walls[:, 3]),
            np.maximum(walls[:, 1], walls[:, 3]),
        ],
        axis=1,
    )
    return np.ascontiguousarray(seg), np.ascontiguousarray(dens), np.ascontiguousarray(wbox)


def pack_rooms(grids: list[RoomGrid], behaviour: str, world: WorldSettings) -> PackedRooms:
    """Rooms flattened into the arrays the kernels take."""
    if not grids:
        raise ValueError("at least one room is needed")
    for grid in grids:
        if grid.world != world:
            raise ValueError(f"room {grid.room.name} was gridded with other world settings")
    walls_each = [np.ascontiguousarray(gr.room.walls, dtype=np.float64) for gr in grids]
    walls = np.concatenate(walls_each)
    seg, dens, wbox = wall_arrays(walls)
    masks = [gr.targets(behaviour) for gr in grids]
    starts = np.concatenate([[0], np.cumsum([w.shape[0] for w in walls_each])])
    indexes = [
        build_index(seg[starts[q] : starts[q + 1]], dens[starts[q] : starts[q + 1]])
        for q in range(len(grids))
    ]

    def offsets(sizes: list[int]) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)

    return PackedRooms(
        walls=walls,
        dens=dens,
        wbox=wbox,
        woff=offsets([w.shape[0] for w in walls_each]),
        targets=np.concatenate(masks).astype(np.bool_),
        coff=offsets([m.shape[0] for m in masks]),
        xmin=np.array([gr.xmin for gr in grids], dtype=np.float64),
        ymin=np.array([gr.ymin for gr in grids], dtype=np.float64),
        ncols=np.array([gr.ncols for gr in grids], dtype=np.int64),
        nrows=np.array([gr.nrows for gr in grids], dtype=np.int64),
        sx=np.array([gr.room.start_x for gr in grids], dtype=np.float64),
        sy=np.array([gr.room.start_y for gr in grids], dtype=np.float64),
        sh=np.array([gr.room.start_heading for gr in grids], dtype=np.int64),
        ntargets=np.array([int(m.sum()) for m in masks], dtype=np.int64),
        seg=seg,
        ix0=np.array([ix.x0 for ix in indexes], dtype=np.float64),
        iy0=np.array([ix.y0 for ix in indexes], dtype=np.float64),
        icell=np.array([ix.cell for ix in indexes], dtype=np.float64),
        inx=np.array([ix.nx for ix in indexes], dtype=np.int64),
        iny=np.array([ix.ny for ix in indexes], dtype=np.int64),
        itol=np.array([ix.tol for ix in indexes], dtype=np.float64),
        cstart=np.concatenate([ix.cstart for ix in indexes]),
        soff=offsets([ix.cstart.shape[0] for ix in indexes]),
        cwall=np.concatenate([ix.cwall for ix in indexes]).astype(np.int32),
        loff=offsets([ix.cwall.shape[0] for ix in indexes]),
        lstart=np.concatenate([ix.lstart for ix in indexes]),
        roff=offsets([ix.lstart.shape[0] for ix in indexes]),
        lwall=np.concatenate([ix.lwall for ix in indexes]).astype(np.int32),
        llo=np.concatenate([ix.llo for ix in indexes]).astype(np.float64),
        eoff=offsets([ix.lwall.shape[0] for ix in indexes]),
        hstart=np.concatenate([ix.hstart for ix in indexes]),
        hwall=np.concatenate([ix.hwall for ix in indexes]).astype(np.int32),
        hoff=offsets([ix.hwall.shape[0] for ix in indexes]),
    )


def world_constants(world: WorldSettings) -> WorldConstants:
    return WorldConstants(
        r=world.radius,
        step=world.step_length,
        g=world.cell_size,
        budget=world.budget,
        nohit=world.no_hit_reading,
        near=world.near_wall,
        memoff=world.memory_offset,
    )


def pack_programs(programs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Concatenate opcode arrays; ends hold global indexes (one past each subtree)."""
    sizes = np.fromiter((p.shape[0] for p in programs), dtype=np.int64, count=len(programs))
    offs = np.zeros(len(programs) + 1, dtype=np.int64)
    np.cumsum(sizes, out=offs[1:])
    code = np.concatenate(programs).astype(np.int8) if programs else np.zeros(0, np.int8)
    ends = np.empty(code.shape[0], dtype=np.int64)
    for k, prog in enumerate(programs):
        ends[offs[k] : offs[k + 1]] = subtree_ends(prog) + offs[k]
    return code, ends, offs
