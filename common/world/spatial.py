"""An exact spatial index of a room's walls, so that a step's cost hardly grows with them.

Without an index each of the 12 rays of a sensor reading and each blocked-move test
visits every wall. The index lays a uniform grid of square cells (`CELL`) over the room
and keeps, built once per room:

- per cell, the walls that come near it (`cstart`, `cwall`): a blocked-move test looks
  only at the cells that the square of half-side r + 1e-9 around the candidate position
  meets, then applies the old bounding-box filter and distance test to their walls;
- per direction k and cell c, the *ray candidates* (`lstart`, `lwall`, `llo`): a
  superset of the walls that a ray of direction k can hit first from some point of the
  cell, sorted by `llo`, a lower bound of x*dx + y*dy over the wall's part in the
  cell's band. A ray from p tests them in that order and stops once `llo - p.d` (a lower
  bound of any t of the rest) exceeds the best t found: usually after one to three;
- per direction and cell, the walls nearly parallel to the direction that a ray from
  the cell can meet (`hstart`, `hwall`), tested first with the plain loop.

Exactness: readings, blocked moves and wall-memory marks are bit-identical to testing
every wall, because the index only chooses a *superset* of the walls that can matter and
each one is tested with the unchanged per-wall formula; the reading is the smallest t
over them, as over all walls (equal t are equal readings, so the visiting order does not
matter). Why the candidates suffice, with `margin` = 1e-8 * (room diagonal + 1 m) (plus
1e-12 * the largest coordinate, for rooms far from the origin):

- Rounding. For wall a + u e and direction d, the computed (t, u) put the point p + t d
  within 10 eps |a - p| |e| / |den| of the wall (eps = 2**-53: both cross products are
  divided by the same rounded `den`, and cross(q, e) d - cross(q, d) e = cross(d, e) q).
  Where |den| >= COND |e| (the ray and the wall meet at an angle of at least ~1e-4 rad)
  that is below 1e-11 * diagonal, far below `margin`. den == 0 pairs never hit (the
  formula skips them) and are left out. Walls on the 0.5 m lattice and axis-aligned
  walls have no other pairs: their den is 0 or >= |e| / 2.
- Nearly parallel pairs (0 < |den| < COND |e|), where rounding can put a "hit" anywhere
  along the ray: a hit needs u = cross(a - p, d) / den in [0, 1], so the ray's offset
  across d is within |den| (plus rounding) of the end a's. Each cell lists the walls
  whose a lies so near its band (a thin line of cells in line with the wall).
- Candidates. A ray from p in cell c runs inside the band that cell c (grown by
  `margin`) sweeps along d, so a wall it hits (within rounding) meets that band and has
  some point ahead of the cell. Among those walls, taken in order of `lo` (smallest
  x*dx + y*dy over the wall's part in the band), a *blocker* lies wholly ahead of the
  cell (lo >= the cell's largest p.d + margin) and crosses part of the band: each ray
  whose offset across the band lies in that part (shrunk by `margin` at both ends, so
  rounding cannot miss it) hits it at t <= hi - p.d. The band's width is cut into BINS
  strips; once a strip is covered by blockers, a wall that lies only over covered strips
  and has lo > (smallest blocker hi of each of them) + margin cannot beat them, and is
  left out. A strip that two walls only touch (a corner, where rounding may let a ray
  through) is never covered by them, so the walls behind the corner stay candidates.
- The query's cell comes from floor((x - x0) / cell); a point within rounding of a cell
  boundary may get the neighbour, which the margin covers. A point outside the grid
  (never in a valid room) falls back to testing every wall.

A blocked-move test visits every cell that the square meets: a wall closer than r has a
point in that square, so it is in one of their lists; walls outside those cells fail the
old bounding-box filter anyway, so the decision is the old one.

Rooms with few walls (`BRUTE_WALLS`) or absurd extents get a one-cell grid, and the
evaluator then uses its plain loops over every wall, which are faster for them. The
build walks, per direction, strips of the room across d (`_strip_entries`) rather than
every wall for every cell: a few milliseconds for a few hundred walls.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from islandgp.common.jit import jit
from islandgp.common.world.geometry import DIRECTIONS, HEADINGS

COND = 1e-4  # a (wall, direction) pair with 0 < |den| < COND |e| is always tested
BRUTE_WALLS = 9  # rooms with at most this many walls use the plain loops (faster for them)
CELL = 0.5  # metres: the index's cell side (tuned on generated indoor floors)
MAX_CELLS = 1 << 16  # larger rooms get larger cells
BINS = 16  # strips across a ray band, for the blocker cover
MAX_EXTENT = 1e5  # metres: beyond this the rounding bounds above are not claimed


class WallIndex(NamedTuple):
    """The index of one room (wall numbers are the room's own, 0-based)."""

    x0: float  # the grid's minimum corner, cell side and size
    y0: float
    cell: float
    nx: int
    ny: int
    tol: float  # slack of the ray query's stopping test (the margin)
    cstart: np.ndarray  # (nx * ny + 1,) int64: cell c holds cwall[cstart[c]:cstart[c + 1]]
    cwall: np.ndarray  # int32 wall numbers, ascending within each cell
    lstart: np.ndarray  # (12 * nx * ny + 1,) int64: list k * nx * ny + c
    lwall: np.ndarray  # int32 wall numbers, by ascending llo within each list
    llo: np.ndarray  # float64: smallest x*dx + y*dy over the wall
    hstart: np.ndarray  # (12 * nx * ny + 1,) int64: nearly parallel walls, list k * nx * ny + c
    hwall: np.ndarray  # int32 wall numbers

    @property
    def cells(self) -> int:
        return self.nx * self.ny


def hard_pairs(seg: np.ndarray, dens: np.ndarray) -> np.ndarray:
    """(W, 12) bool: the walls nearly parallel to each direction (0 < |den| < COND |e|)."""
    length = np.hypot(seg[:, 2], seg[:, 3])[:, None]
    return (dens != 0.0) & ((np.abs(dens) < COND * length) | (length < 1e-150))


class WallCells(NamedTuple):
    """The walls that come near each cell of a uniform grid over a room: the first part
    of a `WallIndex`, and on its own what the room grid's build queries."""

    x0: float
    y0: float
    cell: float
    nx: int
    ny: int
    tol: float  # the margin by which each cell is grown before its walls are listed
    cstart: np.ndarray
    cwall: np.ndarray


def segments(walls: np.ndarray) -> np.ndarray:
    """(W, 4) a.x, a.y, e.x, e.y (e = b - a) of (W, 4) walls a.x, a.y, b.x, b.y: the form
    every query of this module takes."""
    walls = np.ascontiguousarray(walls, dtype=np.float64)
    return np.stack(
        [walls[:, 0], walls[:, 1], walls[:, 2] - walls[:, 0], walls[:, 3] - walls[:, 1]], axis=1
    )


def wall_cells(seg: np.ndarray, cell: float | None = None) -> WallCells:
    """Per cell, every wall with a point in the cell grown by the margin (a superset:
    bounding boxes, and for diagonal walls a conservative separating-axis test).

    `seg`: (W, 4) a.x, a.y, e.x, e.y of each wall (e = b - a); `cell` overrides the cell
    side; a room with few walls gets a single cell unless `cell` is given."""
    seg = np.ascontiguousarray(seg, dtype=np.float64)
    bx = seg[:, 0] + seg[:, 2]
    by = seg[:, 1] + seg[:, 3]
    lo_x, hi_x = float(min(seg[:, 0].min(), bx.min())), float(max(seg[:, 0].max(), bx.max()))
    lo_y, hi_y = float(min(seg[:, 1].min(), by.min())), float(max(seg[:, 1].max(), by.max()))
    extent = math.hypot(hi_x - lo_x, hi_y - lo_y) + 1.0
    # rounding in the build and the queries is relative to the coordinates, so far from
    # the origin (map frames, UTM) the margin grows with them
    scale = max(abs(lo_x), abs(hi_x), abs(lo_y), abs(hi_y))
    margin = 1e-8 * extent + 1e-12 * scale
    pad = 4.0 * margin
    side = _cell_side(seg.shape[0], hi_x - lo_x + 2.0 * pad, hi_y - lo_y + 2.0 * pad, extent, cell)
    x0, y0 = lo_x - pad, lo_y - pad
    nx = _cells_to_cover(x0, side, hi_x + pad)
    ny = _cells_to_cover(y0, side, hi_y + pad)
    cstart, cwall = _cell_lists(seg, x0, y0, side, nx, ny, margin)
    return WallCells(x0, y0, side, nx, ny, margin, cstart, cwall)


def build_index(seg: np.ndarray, dens: np.ndarray, cell: float | None = None) -> WallIndex:
    """The wall index of one room.

    `seg`: (W, 4) a.x, a.y, e.x, e.y of each wall (e = b - a); `dens`: (W, 12) cross(d, e).
    `cell` overrides the cell side (tests use it to put grid lines where they want); a
    room with few walls gets a single cell unless `cell` is given.
    """
    seg = np.ascontiguousarray(seg, dtype=np.float64)
    near = wall_cells(seg, cell)
    x0, y0, side, nx, ny, margin = near[:6]
    if nx * ny == 1:  # the plain loops run; the lists are not used
        empty = np.zeros(HEADINGS + 1, dtype=np.int64)
        lists = (empty, np.zeros(0, np.int32), np.zeros(0), empty, np.zeros(0, np.int32))
    else:
        lists = _ray_lists(seg, dens, hard_pairs(seg, dens), (x0, y0, side, nx, ny, margin))
    return WallIndex(*near, *lists)


def _cell_side(walls: int, width: float, height: float, extent: float, cell: float | None):
    """CELL, larger for huge rooms; the whole room for few walls or absurd extents."""
    if cell is not None:
        return float(cell)
    if walls <= BRUTE_WALLS or not extent < MAX_EXTENT:
        return 2.0 * max(width, height)
    return max(CELL, math.sqrt(width * height / MAX_CELLS))


def _cells_to_cover(origin: float, side: float, end: float) -> int:
    """The fewest cells from `origin` whose last boundary reaches `end`."""
    n = max(1, math.ceil((end - origin) / side))
    while origin + n * side < end:
        n += 1
    return n


def _cell_lists(seg, x0, y0, side, nx, ny, margin) -> tuple[np.ndarray, np.ndarray]:
    counts = np.zeros(nx * ny, dtype=np.int64)
    _insert(seg, x0, y0, side, nx, ny, margin, counts, counts, False)
    cstart = np.zeros(nx * ny + 1, dtype=np.int64)
    np.cumsum(counts, out=cstart[1:])
    cwall = np.empty(int(cstart[-1]), dtype=np.int32)
    fill = cstart[:-1].copy()
    _insert(seg, x0, y0, side, nx, ny, margin, fill, cwall, True)
    return cstart, cwall


def _ray_lists(seg, dens, hard, grid):
    """(lstart, lwall, llo, hstart, hwall): ray candidates and nearly parallel walls of
    every direction and cell, list k * cells + c."""
    parts = [_direction_lists(seg, dens[:, k], hard[:, k], k, grid) for k in range(HEADINGS)]
    return (
        *_join([(p[0], p[1]) for p in parts], [p[2] for p in parts]),
        *_join([(p[3], p[4]) for p in parts], None),
    )


def _join(parts, extra):
    """Concatenate per-direction CSR lists (starts, items) into one, direction-major."""
    cells = parts[0][0].shape[0] - 1
    starts = np.zeros(len(parts) * cells + 1, dtype=np.int64)
    base = 0
    for k, (st, items) in enumerate(parts):
        starts[k * cells + 1 : (k + 1) * cells + 1] = st[1:] + base
        base += items.shape[0]
    items = np.concatenate([p[1] for p in parts]).astype(np.int32)
    if extra is None:
        return starts, items
    return starts, items, np.concatenate(extra).astype(np.float64)


def _corners_extent(boxes: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """(N, 4) nlo, nhi, clo, chi: each box's extent across d (n = y dx - x dy) and along it."""
    corners = [(boxes[:, i], boxes[:, j]) for i in (0, 2) for j in (1, 3)]
    across = np.stack([cy * dx - cx * dy for cx, cy in corners])
    ahead = np.stack([cx * dx + cy * dy for cx, cy in corners])
    return np.stack([across.min(0), across.max(0), ahead.min(0), ahead.max(0)], axis=1)


def _strip_members(items, n_lo, n_hi, strips):
    """(member, strip) pairs: each of `items` in every strip s = [nmin + s*half,
    nmin + (s+2)*half] that [n_lo, n_hi] (grown by the margin) may touch."""
    nmin, half, count, margin = strips
    first = np.clip(np.floor((n_lo[items] - margin - nmin) / half) - 2, 0, count - 1)
    last = np.clip(np.floor((n_hi[items] + margin - nmin) / half) + 1, 0, count - 1)
    first = first.astype(np.int64)
    reps = last.astype(np.int64) - first + 1
    member = np.repeat(items, reps)
    offset = np.arange(member.shape[0]) - np.repeat(np.cumsum(reps) - reps, reps)
    return member, np.repeat(first, reps) + offset


def _clipped(ends, member, strip, strips):
    """(lo, hi) along d of each member's part whose offset across d lies in its strip,
    grown by the margin (lo = inf, hi = -inf when there is none)."""
    nmin, half, _, margin = strips
    na, nb, da, db = (v[member] for v in ends)
    s0 = nmin + strip * half - margin
    s1 = nmin + (strip + 2) * half + margin
    dn = nb - na
    safe = np.where(dn != 0.0, dn, 1.0)
    ua = np.where(dn != 0.0, (s0 - na) / safe, -np.inf)
    ub = np.where(dn != 0.0, (s1 - na) / safe, np.inf)
    u0 = np.maximum(0.0, np.minimum(ua, ub) - 1e-9)
    u1 = np.minimum(1.0, np.maximum(ua, ub) + 1e-9)
    p = da + u0 * (db - da)
    q = da + u1 * (db - da)
    some = u0 <= u1
    return (
        np.where(some, np.minimum(p, q) - margin, np.inf),
        np.where(some, np.maximum(p, q) + margin, -np.inf),
    )


def _csr(strip, count, key, *columns):
    """Entries sorted by strip, then by `key`, as CSR: (starts, *columns)."""
    order = np.lexsort((key, strip))
    starts = np.zeros(count + 1, dtype=np.int64)
    np.cumsum(np.bincount(strip, minlength=count), out=starts[1:])
    return (starts, *(c[order] for c in columns))


def _direction_lists(seg, dens_k, hard_k, k, grid):
    """(starts, walls, los, hstarts, hwalls) of direction k for every cell: the ray
    candidates (see the module docstring) and the nearly parallel walls."""
    x0, y0, side, nx, ny, margin = grid
    dx, dy = float(DIRECTIONS[k, 0]), float(DIRECTIONS[k, 1])
    ax, ay = seg[:, 0], seg[:, 1]
    bx, by = ax + seg[:, 2], ay + seg[:, 3]
    ends = (ay * dx - ax * dy, by * dx - bx * dy, ax * dx + ay * dy, bx * dx + by * dy)
    n0, n1 = np.minimum(ends[0], ends[1]), np.maximum(ends[0], ends[1])
    cell = np.arange(nx * ny)
    i, j = cell % nx, cell // nx
    boxes = np.stack([x0 + i * side, y0 + j * side, x0 + (i + 1) * side, y0 + (j + 1) * side], 1)
    bands = _corners_extent(boxes + np.array([-margin, -margin, margin, margin]), dx, dy)
    whole = _corners_extent(np.array([[x0, y0, x0 + nx * side, y0 + ny * side]]), dx, dy)[0]
    half = 1.01 * (side + 4.0 * margin) * (abs(dx) + abs(dy))
    count = int(math.floor((whole[1] - whole[0]) / half)) + 2
    strips = (whole[0] - margin, half, count, margin)
    # each cell's strip holds its band; strip `count` (every wall, unclipped) is the fallback
    s_cell = np.clip(np.floor((bands[:, 0] - strips[0]) / half), 0, count - 1).astype(np.int64)
    inner = (bands[:, 1] <= strips[0] + (s_cell + 2) * half) & (
        bands[:, 0] >= strips[0] + s_cell * half
    )
    s_cell[~inner] = count
    keep = np.flatnonzero((dens_k != 0.0) & ~hard_k)
    member, strip = _strip_members(keep, n0, n1, strips)
    lo, hi = _clipped(ends, member, strip, strips)
    member = np.concatenate([member, keep])
    strip = np.concatenate([strip, np.full(keep.shape[0], count)])
    lo = np.concatenate([lo, np.minimum(ends[2], ends[3])[keep]])
    hi = np.concatenate([hi, np.maximum(ends[2], ends[3])[keep]])
    sstart, swall, slo, shi = _csr(strip, count + 1, lo, member, lo, hi)
    starts, walls, los = _scan_cells(
        bands, s_cell, sstart, swall, slo, shi, _running_max(shi, sstart), n0, n1, margin
    )
    # a nearly parallel wall can give a (rounded) hit only to a ray that passes within
    # |den| of its end a: u = cross(a - p, d) / den in [0, 1] (see the module docstring)
    hws = np.flatnonzero(hard_k)
    wid = np.abs(dens_k) * (1.0 + 1e-6) + margin
    hmember, hstrip = _strip_members(hws, ends[0] - wid, ends[0] + wid, strips)
    hmember = np.concatenate([hmember, hws])
    hstrip = np.concatenate([hstrip, np.full(hws.shape[0], count)])
    hs_start, hs_wall = _csr(hstrip, count + 1, hmember, hmember)
    hstarts, hwalls = _hard_cells(bands, s_cell, hs_start, hs_wall, ends[0], wid)
    return starts, walls, los, hstarts, hwalls


@jit
def _running_max(values, starts):
    """The running maximum of `values` within each CSR group."""
    out = values.copy()
    for g in range(starts.shape[0] - 1):
        for e in range(starts[g] + 1, starts[g + 1]):
            out[e] = max(out[e], out[e - 1])
    return out


@jit
def _span(lo, hi, origin, side, n, margin):
    """Cells k (0..n-1) whose closed interval [origin + k*side, origin + (k+1)*side]
    meets [lo - margin, hi + margin]."""
    a = lo - margin
    b = hi + margin
    k0 = min(max(int(math.floor((a - origin) / side)), 0), n - 1)
    while k0 > 0 and origin + k0 * side >= a:
        k0 -= 1
    while k0 < n - 1 and origin + (k0 + 1) * side < a:
        k0 += 1
    k1 = min(max(int(math.floor((b - origin) / side)), 0), n - 1)
    while k1 < n - 1 and origin + (k1 + 1) * side <= b:
        k1 += 1
    while k1 > 0 and origin + k1 * side > b:
        k1 -= 1
    return k0, k1


@jit
def _meets(ax, ay, ex, ey, cx0, cy0, cx1, cy1, slack):
    """False only when the box [cx0, cx1] x [cy0, cy1] lies strictly on one side of the
    line through a along e, by more than `slack` (a conservative separating-axis test)."""
    pos = False
    neg = False
    for cx, cy in ((cx0, cy0), (cx1, cy0), (cx0, cy1), (cx1, cy1)):
        s = ex * (cy - ay) - ey * (cx - ax)
        if s > -slack:
            pos = True
        if s < slack:
            neg = True
    return pos and neg


@jit
def _insert(seg, x0, y0, side, nx, ny, margin, pos, out, write):
    """Count (write=False) or store (write=True) each wall in the cells it comes near."""
    for w in range(seg.shape[0]):
        ax = seg[w, 0]
        ay = seg[w, 1]
        ex = seg[w, 2]
        ey = seg[w, 3]
        i0, i1 = _span(min(ax, ax + ex), max(ax, ax + ex), x0, side, nx, margin)
        j0, j1 = _span(min(ay, ay + ey), max(ay, ay + ey), y0, side, ny, margin)
        diagonal = ex != 0.0 and ey != 0.0
        slack = 2.0 * margin * math.sqrt(ex * ex + ey * ey)
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                if diagonal and not _meets(
                    ax,
                    ay,
                    ex,
                    ey,
                    x0 + i * side - margin,
                    y0 + j * side - margin,
                    x0 + (i + 1) * side + margin,
                    y0 + (j + 1) * side + margin,
                    slack,
                ):
                    continue
                c = j * nx + i
                if write:
                    out[pos[c]] = w
                pos[c] += 1


@jit
def _bins_of(n0, n1, nlo, width, margin):
    """The strips (clamped to 0..BINS-1, one more each side) that [n0, n1] may touch."""
    b0 = min(max(int(math.floor((n0 - margin - nlo) / width)) - 1, 0), BINS - 1)
    b1 = min(max(int(math.floor((n1 + margin - nlo) / width)) + 1, 0), BINS - 1)
    return b0, b1


@jit
def _cover(cover, n0, n1, hi, nlo, width, margin, b0, b1):
    """Let a blocker spanning [n0, n1] across the band (reaching `hi` along it) cover
    the strips it wholly crosses (shrunk by the margin). Returns how many became covered."""
    s = n0 + margin
    e = n1 - margin
    newly = 0
    for b in range(b0, b1 + 1):
        if s <= nlo + b * width and e >= nlo + (b + 1) * width and hi < cover[b]:
            if cover[b] == math.inf:
                newly += 1
            cover[b] = hi
    return newly


@jit
def _relevant(cover, lo, margin, b0, b1):
    """Whether a wall starting at `lo` along d may beat the blockers of some strip."""
    for b in range(b0, b1 + 1):
        if lo <= cover[b] + margin:
            return True
    return False


@jit
def _first_ahead(run, e0, e1, value):
    """The first e in [e0, e1) with run[e] >= value (run ascending), or e1."""
    while e0 < e1:
        mid = (e0 + e1) // 2
        if run[mid] < value:
            e0 = mid + 1
        else:
            e1 = mid
    return e0


@jit
def _scan_cell(band, cw, clo_, chi_, first, last, n0, n1, margin, cover, out_w, out_lo, n):
    """Append to out_w/out_lo (from n) the ray candidates of one cell among cw[first:last]
    (by ascending lo, with their extent clo_, chi_ along d). Returns the new n."""
    nlo, nhi, clo, chi = band[0], band[1], band[2], band[3]
    width = (nhi - nlo) / BINS
    for b in range(BINS):
        cover[b] = math.inf
    open_bins = BINS
    top = -math.inf  # the largest cover once every strip is covered
    for o in range(first, last):
        w = cw[o]
        lo = clo_[o]
        if chi_[o] < clo - margin or n1[w] < nlo - margin or n0[w] > nhi + margin:
            continue
        if open_bins == 0 and lo > top + margin:
            break
        b0, b1 = _bins_of(n0[w], n1[w], nlo, width, margin)
        if not _relevant(cover, lo, margin, b0, b1):
            continue
        out_w[n] = w
        out_lo[n] = lo
        n += 1
        if lo >= chi + margin:
            open_bins -= _cover(cover, n0[w], n1[w], chi_[o], nlo, width, margin, b0, b1)
            if open_bins == 0:
                top = -math.inf
                for b in range(BINS):
                    top = max(top, cover[b])
    return n


@jit
def _scan_cells(bands, s_cell, sstart, swall, slo, shi, srun, n0, n1, margin):
    """The ray candidates of every cell, as CSR (starts, walls, los)."""
    cells = bands.shape[0]
    cap = 0
    for c in range(cells):
        cap += sstart[s_cell[c] + 1] - sstart[s_cell[c]]
    starts = np.zeros(cells + 1, dtype=np.int64)
    walls = np.empty(cap, dtype=np.int32)
    los = np.empty(cap)
    cover = np.empty(BINS)
    n = 0
    for c in range(cells):
        s = s_cell[c]
        # skip the walls wholly behind the cell: the running max of hi is below it
        e0 = _first_ahead(srun, sstart[s], sstart[s + 1], bands[c, 2] - margin)
        n = _scan_cell(
            bands[c], swall, slo, shi, e0, sstart[s + 1], n0, n1, margin, cover, walls, los, n
        )
        starts[c + 1] = n
    return starts, walls[:n].copy(), los[:n].copy()


@jit
def _hard_cells(bands, s_cell, hs_start, hs_wall, na, wid):
    """The nearly parallel walls of every cell whose band comes within wid of their na,
    as CSR (starts, walls)."""
    cells = bands.shape[0]
    cap = 0
    for c in range(cells):
        cap += hs_start[s_cell[c] + 1] - hs_start[s_cell[c]]
    starts = np.zeros(cells + 1, dtype=np.int64)
    walls = np.empty(cap, dtype=np.int32)
    n = 0
    for c in range(cells):
        s = s_cell[c]
        for e in range(hs_start[s], hs_start[s + 1]):
            w = hs_wall[e]
            if na[w] + wid[w] >= bands[c, 0] and na[w] - wid[w] <= bands[c, 1]:
                walls[n] = w
                n += 1
        starts[c + 1] = n
    return starts, walls[:n].copy()


# --- queries (compiled; the evaluator's kernel calls them) ---------------------------------
# Each query is one function with its loops written out: a call per ray (even inlined by
# numba) costs more than the ray itself.


@jit
def sense(x, y, mask, seg, dens, grid, lists, dist, hit, nohit):
    """The readings from (x, y) of the absolute directions in the bit mask `mask`
    (`dist`, `hit`), exactly as a loop over every wall gives them: `nohit` and False
    where no wall is hit.

    `grid`: (x0, y0, cell, nx, ny, tol) and `lists`: (lstart, lwall, llo, hstart, hwall)
    of a WallIndex.
    """
    x0, y0, side, nx, ny, tol = grid
    lstart, lwall, llo, hstart, hwall = lists
    ncells = nx * ny
    inside = x0 <= x <= x0 + nx * side and y0 <= y <= y0 + ny * side
    c0 = -1
    if inside:
        i = min(int(math.floor((x - x0) / side)), nx - 1)
        j = min(int(math.floor((y - y0) / side)), ny - 1)
        c0 = j * nx + i
    for k in range(HEADINGS):
        if not (mask >> k) & 1:
            continue
        dx = DIRECTIONS[k, 0]
        dy = DIRECTIONS[k, 1]
        best = math.inf
        found = False
        # the walls nearly parallel to d (or every wall, off the grid): the plain loop
        c = k * ncells + c0
        lo = hstart[c] if inside else 0
        hi = hstart[c + 1] if inside else seg.shape[0]
        pn = y * dx - x * dy  # the ray's offset across d
        for e in range(lo, hi):
            w = hwall[e] if inside else e
            den = dens[w, k]
            if den == 0.0:
                continue
            # a nearly parallel wall can hit only a ray within |den| of its end a
            if inside and abs(seg[w, 1] * dx - seg[w, 0] * dy - pn) > abs(den) * 1.000001 + tol:
                continue
            apx = seg[w, 0] - x
            apy = seg[w, 1] - y
            t = (apx * seg[w, 3] - apy * seg[w, 2]) / den
            if t >= 0.0 and (not found or t < best):
                u = (apx * dy - apy * dx) / den
                if 0.0 <= u <= 1.0:
                    best = t
                    found = True
        if inside:
            # the ray candidates, by ascending llo, without branches: a listed wall has
            # den != 0 and a finite t, so "t < best" also covers "nothing found yet"
            pd = x * dx + y * dy
            for e in range(lstart[c], lstart[c + 1]):
                if llo[e] - pd > best + tol:
                    break
                w = lwall[e]
                den = dens[w, k]
                apx = seg[w, 0] - x
                apy = seg[w, 1] - y
                t = (apx * seg[w, 3] - apy * seg[w, 2]) / den
                u = (apx * dy - apy * dx) / den
                better = (t >= 0.0) & (t < best) & (u >= 0.0) & (u <= 1.0)
                best = t if better else best
            found = found or best < math.inf
        hit[k] = found
        dist[k] = best if found else nohit


@jit
def cell_range(v, reach, origin, side, n):
    """The cells (lo, hi) along one axis that meet [v - reach, v + reach], clamped."""
    lo = min(max(int(math.floor((v - reach - origin) / side)), 0), n - 1)
    hi = min(max(int(math.floor((v + reach - origin) / side)), 0), n - 1)
    return lo, hi
