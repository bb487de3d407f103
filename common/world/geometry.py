"""Exact geometry of the robot world, written once as scalar float64 code.

These functions are plain Python that numba also compiles (see `common.jit`); the
operation order is the spec's, with no fused multiply-add, so the compiled evaluator
and the room checks agree bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from islandgp.common.jit import jit

# Direction table d(h) for h = 0..11 (30 degrees each, counter-clockwise from +x).
# Never computed with cos/sin: c is the float64 nearest to sqrt(3)/2.
C = 0.8660254037844386
DIRECTIONS = np.array(
    [
        (1.0, 0.0),
        (C, 0.5),
        (0.5, C),
        (0.0, 1.0),
        (-0.5, C),
        (-C, 0.5),
        (-1.0, 0.0),
        (-C, -0.5),
        (-0.5, -C),
        (0.0, -1.0),
        (0.5, -C),
        (C, -0.5),
    ],
    dtype=np.float64,
)
HEADINGS = 12


@jit
def ray_wall(
    px: float, py: float, dx: float, dy: float, ax: float, ay: float, bx: float, by: float
) -> float:
    """Distance t along ray p + t*d to wall a-b, or -1.0 when the ray misses it."""
    ex = bx - ax
    ey = by - ay
    den = dx * ey - dy * ex
    if den == 0.0:
        return -1.0
    apx = ax - px
    apy = ay - py
    t = (apx * ey - apy * ex) / den
    u = (apx * dy - apy * dx) / den
    if t >= 0.0 and 0.0 <= u <= 1.0:
        return t
    return -1.0


@jit
def point_wall_distance(qx: float, qy: float, ax: float, ay: float, bx: float, by: float) -> float:
    """Distance from point q to wall a-b (clamped projection, then sqrt)."""
    ex = bx - ax
    ey = by - ay
    s = ((qx - ax) * ex + (qy - ay) * ey) / (ex * ex + ey * ey)
    if s < 0.0:
        s = 0.0
    elif s > 1.0:
        s = 1.0
    dx = qx - (ax + s * ex)
    dy = qy - (ay + s * ey)
    return math.sqrt(dx * dx + dy * dy)


@jit
def _side(ax: float, ay: float, bx: float, by: float, qx: float, qy: float) -> float:
    """cross(b - a, q - a): >0 left of a->b, <0 right, 0 on the line."""
    return (bx - ax) * (qy - ay) - (by - ay) * (qx - ax)


@jit
def segment_wall_distance(
    px: float, py: float, qx: float, qy: float, ax: float, ay: float, bx: float, by: float
) -> float:
    """Distance between segment p-q and wall a-b, as the spec defines it for links."""
    s1 = _side(ax, ay, bx, by, px, py)
    s2 = _side(ax, ay, bx, by, qx, qy)
    w1 = _side(px, py, qx, qy, ax, ay)
    w2 = _side(px, py, qx, qy, bx, by)
    if ((s1 > 0.0 and s2 < 0.0) or (s1 < 0.0 and s2 > 0.0)) and (
        (w1 > 0.0 and w2 < 0.0) or (w1 < 0.0 and w2 > 0.0)
    ):
        return 0.0
    d = point_wall_distance(px, py, ax, ay, bx, by)
    d = min(d, point_wall_distance(qx, qy, ax, ay, bx, by))
    d = min(d, point_wall_distance(ax, ay, px, py, qx, qy))
    d = min(d, point_wall_distance(bx, by, px, py, qx, qy))
    return d


@jit
def min_wall_distance(qx: float, qy: float, walls: np.ndarray) -> float:
    """Smallest distance from q to any wall (walls: float64 array of shape (W, 4))."""
    best = math.inf
    for w in range(walls.shape[0]):
        d = point_wall_distance(qx, qy, walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3])
        if d < best:
            best = d
    return best
