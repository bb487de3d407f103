"""A deliberately simple, independent reading of /work/shared/spec/robot-world.md.

This module is the test oracle for the fast evaluator. It is written for clarity, not
speed, and shares no code with the project's `common/` package: only the standard
library's `math` and `json` are used. Everything is plain Python float64 arithmetic,
each formula evaluated in the order the spec writes it (Python never fuses a multiply
and an add), and no cos/sin: directions come from the spec's table.

Deliberately naive choices, so that the oracle is easy to trust:
- all 12 sensors are recomputed from scratch after every action;
- the wall memory is updated after every action from all 12 fresh readings;
- the program tree is evaluated recursively, node by node.

Readings of the spec that needed a choice are marked "READING:" below.

The robot as settings and its noise (docs/robot-world.md, "The robot as settings" and
"Noise") are read here from that text, again naively: every heading is an angle in
degrees, every direction comes from `direction_of` (the table on multiples of 30
degrees, the written-out polynomials elsewhere), every ray is cast against every wall,
and each noisy number is drawn from scratch from its (seed, generation, room, trial,
step, channel) counter with Python integers.

Public API
----------
parse_program(text) -> tree            (tree: nested tuples, see parse_program)
format_program(tree) -> str
OracleWorld(radius=0.2, step_length=0.3, cell_size=0.5, budget=600,
            no_hit_reading=100.0, memory_offset=1e-6, sensors=None, sensor_range=None,
            turn=30.0, sensor_relative=0, sensor_absolute=0, turn_noise=0,
            step_noise=0, slip=0, trials=1, seed=0, generation=0)
room_targets(room, behaviour, **world) -> dict
run_room(program_text, room, behaviour, **world) -> dict
run_rooms(program_text, rooms, behaviour, **world) -> dict
Lower level, for tests: load_room, Room, RoomRun, sensor_readings,
point_wall_distance, segment_wall_distance, DIRECTIONS.
"""

from __future__ import annotations

import json
import math

from oracle_program import (  # the program text form, re-exported for the tests
    FUNCTIONS as FUNCTIONS,
)
from oracle_program import MOTORS as MOTORS
from oracle_program import SENSORS as SENSORS
from oracle_program import TERMINALS as TERMINALS
from oracle_program import WHITESPACE as WHITESPACE
from oracle_program import OracleParseError as OracleParseError
from oracle_program import format_program as format_program
from oracle_program import parse_program as parse_program

# --------------------------------------------------------------------------------------
# Constants of the spec
# --------------------------------------------------------------------------------------

C = 0.8660254037844386  # the float64 nearest to sqrt(3)/2, as the spec gives it

# d(h) for h = 0..11, copied from the spec's table (never computed with cos/sin).
DIRECTIONS = (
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
)


BEHAVIOUR_ALIASES = {
    "wall": "wall",
    "wall-following": "wall",
    "wall_following": "wall",
    "coverage": "coverage",
    "cover": "coverage",
}


class OracleWorld:
    """The robot world's constants. Defaults are the spec's."""

    def __init__(
        self,
        radius=0.2,
        step_length=0.3,
        cell_size=0.5,
        budget=600,
        no_hit_reading=100.0,
        memory_offset=1e-6,
        sensors=None,
        sensor_range=None,
        turn=30.0,
        sensor_relative=0.0,
        sensor_absolute=0.0,
        turn_noise=0.0,
        step_noise=0.0,
        slip=0.0,
        trials=1,
        seed=0,
        generation=0,
    ):
        # the robot (defaults: the spec's 12 sensors 30 degrees apart, 30-degree turns)
        self.sensors = [30.0 * k for k in range(12)] if sensors is None else list(sensors)
        self.sensor_range = None if sensor_range is None else float(sensor_range)
        self.turn = float(turn)
        self.sensor_relative = float(sensor_relative)
        self.sensor_absolute = float(sensor_absolute)
        self.turn_noise = float(turn_noise)
        self.step_noise = float(step_noise)
        self.slip = float(slip)
        self.trials = int(trials)
        self.seed = int(seed)
        self.generation = int(generation)
        self.radius = float(radius)
        self.step_length = float(step_length)
        self.cell_size = float(cell_size)
        self.budget = int(budget)
        self.no_hit_reading = float(no_hit_reading)
        self.memory_offset = float(memory_offset)

    @property
    def near_wall(self):
        """r + g: the range of wall-memory marks and of wall-following targets."""
        return self.radius + self.cell_size

    @property
    def largest_reading(self):
        """M: the range when the robot has one, else the no-hit reading."""
        return self.no_hit_reading if self.sensor_range is None else self.sensor_range

    def __repr__(self):
        fields = ", ".join(f"{k}={v!r}" for k, v in sorted(vars(self).items()))
        return f"OracleWorld({fields})"


# --------------------------------------------------------------------------------------
# Geometry, exactly as the spec writes it
# --------------------------------------------------------------------------------------


def cross(vx, vy, wx, wy):
    """cross(v, w) = v.x*w.y - v.y*w.x"""
    return vx * wy - vy * wx


def dot(vx, vy, wx, wy):
    """dot(v, w) = v.x*w.x + v.y*w.y"""
    return vx * wx + vy * wy


def ray_wall(px, py, dx, dy, wall):
    """The t of the ray p + t*d hitting wall a + u*e, or None when it does not hit."""
    ax, ay, bx, by = wall
    ex = bx - ax
    ey = by - ay
    den = cross(dx, dy, ex, ey)
    if den == 0:
        return None
    apx = ax - px
    apy = ay - py
    t = cross(apx, apy, ex, ey) / den
    u = cross(apx, apy, dx, dy) / den
    if t >= 0 and 0 <= u <= 1:
        return t
    return None


def ray_reading(walls, px, py, dx, dy):
    """(hit, t): the smallest hit t over all walls, or (False, None) when none hits."""
    best = None
    for wall in walls:
        t = ray_wall(px, py, dx, dy, wall)
        if t is not None and (best is None or t < best):
            best = t
    return (best is not None, best)


def sensor_readings(walls, x, y, h, world=None):
    """The 12 readings S00..S11 at (x, y) with heading h: a list of 12 floats."""
    world = world or OracleWorld()
    readings = []
    for k in range(12):
        dx, dy = DIRECTIONS[(h + k) % 12]
        hit, t = ray_reading(walls, x, y, dx, dy)
        readings.append(t if hit else world.no_hit_reading)
    return readings


def point_wall_distance(qx, qy, wall):
    """Distance from q to wall a, b: clamped projection, then sqrt(dx*dx + dy*dy)."""
    ax, ay, bx, by = wall
    ex = bx - ax
    ey = by - ay
    s = dot(qx - ax, qy - ay, ex, ey) / dot(ex, ey, ex, ey)
    if s < 0:
        s = 0.0
    elif s > 1:
        s = 1.0
    cx = ax + s * ex
    cy = ay + s * ey
    dx = qx - cx
    dy = qy - cy
    return math.sqrt(dx * dx + dy * dy)


def _side(ax, ay, bx, by, qx, qy):
    """The sign-carrying value cross(b - a, q - a)."""
    return cross(bx - ax, by - ay, qx - ax, qy - ay)


def _strictly_opposite(s1, s2):
    return (s1 > 0 and s2 < 0) or (s1 < 0 and s2 > 0)


def segment_wall_distance(p1x, p1y, p2x, p2y, wall):
    """Distance between segment p1-p2 (a link) and a wall, by the spec's rule.

    0 when each segment's end points lie strictly on opposite sides of the other's
    line (by the sign of cross(b - a, q - a)); otherwise the smallest of the four
    end-point-to-segment distances, each by the point-to-wall formula.
    """
    ax, ay, bx, by = wall
    link_ends_split_by_wall = _strictly_opposite(
        _side(ax, ay, bx, by, p1x, p1y), _side(ax, ay, bx, by, p2x, p2y)
    )
    wall_ends_split_by_link = _strictly_opposite(
        _side(p1x, p1y, p2x, p2y, ax, ay), _side(p1x, p1y, p2x, p2y, bx, by)
    )
    if link_ends_split_by_wall and wall_ends_split_by_link:
        return 0.0
    link = (p1x, p1y, p2x, p2y)
    return min(
        point_wall_distance(p1x, p1y, wall),
        point_wall_distance(p2x, p2y, wall),
        point_wall_distance(ax, ay, link),
        point_wall_distance(bx, by, link),
    )


# --------------------------------------------------------------------------------------
# The robot as settings: angles, directions, and the noise's random numbers
# --------------------------------------------------------------------------------------


def normalised_angle(a):
    """a degrees in [0, 360): fmod, +360 below 0, 0 at 360 or more, and -0.0 -> 0.0."""
    a = math.fmod(a, 360.0)
    if a < 0.0:
        a = a + 360.0
    if a >= 360.0:
        a = 0.0
    return a + 0.0


def _inverse_factorial(n):
    return 1.0 / float(math.factorial(n))


def _poly_sin(x):
    """x + x*(x2*P): Horner over (-1)^k / (2k+1)! for k = 8 down to 1."""
    x2 = x * x
    p = _inverse_factorial(17)
    for k in range(7, 0, -1):
        p = p * x2 + (-1.0) ** k * _inverse_factorial(2 * k + 1)
    return x + x * (x2 * p)


def _poly_cos(x):
    """1 + x2*Q: Horner over (-1)^k / (2k)! for k = 8 down to 1."""
    x2 = x * x
    p = _inverse_factorial(16)
    for k in range(7, 0, -1):
        p = p * x2 + (-1.0) ** k * _inverse_factorial(2 * k)
    return 1.0 + x2 * p


def direction_of(angle):
    """The unit vector of an absolute angle in [0, 360) degrees: the spec's table on a
    multiple of 30, else the written-out polynomials of the quadrant's remainder."""
    if math.fmod(angle, 30.0) == 0.0:
        return DIRECTIONS[int(angle / 30.0)]
    rest = math.fmod(angle, 90.0)
    quadrant = int((angle - rest) / 90.0)
    if rest <= 45.0:
        x = rest * 0.017453292519943295
        c, s = _poly_cos(x), _poly_sin(x)
    else:
        x = (90.0 - rest) * 0.017453292519943295
        c, s = _poly_sin(x), _poly_cos(x)
    return [(c, s), (-s, c), (-c, -s), (s, -c)][quadrant]


def written_log(u):
    """ln u for 0 < u < 1: frexp, a mantissa in [sqrt(1/2), sqrt(2)), the atanh series."""
    m, e = math.frexp(u)
    if m < 0.7071067811865476:
        m = m * 2.0
        e = e - 1
    s = (m - 1.0) / (m + 1.0)
    s2 = s * s
    p = 1.0 / 23.0
    for k in range(10, 0, -1):
        p = p * s2 + 1.0 / (2 * k + 1)
    p = p * s2 + 1.0
    return float(e) * 0.6931471805599453 + (2.0 * s) * p


_M64 = (1 << 64) - 1


def _absorb(z, v):
    """SplitMix64's finaliser of z + (v + 1) * golden gamma, modulo 2**64."""
    z = (z + (v + 1) * 0x9E3779B97F4A7C15) & _M64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _M64
    return z ^ (z >> 31)


def run_key(seed, generation, room, trial):
    z = 0
    for v in (seed, generation, room, trial):
        z = _absorb(z, v)
    return z


def uniform_at(key, step, channel):
    """The odd 53-bit integer of the mixed counter, times 2**-53: in (0, 1)."""
    w = _absorb(_absorb(key, step), channel)
    return float((w >> 11) | 1) * 2.0**-53


def normal_at(key, step, channel):
    """Box-Muller's cosine branch over channels `channel` and `channel + 1`."""
    u1 = uniform_at(key, step, channel)
    u2 = uniform_at(key, step, channel + 1)
    cosine = direction_of(normalised_angle(360.0 * u2))[0]
    return math.sqrt(-2.0 * written_log(u1)) * cosine


# --------------------------------------------------------------------------------------
# Rooms: grid, free cells, links, reachability, targets
# --------------------------------------------------------------------------------------


class Room:
    """A room dict read into floats: name, walls (tuples of 4 floats), start."""

    def __init__(self, room):
        if isinstance(room, Room):
            room = room.as_dict()
        self.name = room.get("name", "")
        self.walls = [tuple(float(v) for v in wall) for wall in room["walls"]]
        for wall in self.walls:
            if len(wall) != 4:
                raise ValueError(f"a wall must be four numbers: {wall!r}")
        if not self.walls:
            raise ValueError("a room needs walls")
        start = room["start"]
        self.start_x = float(start["x"])
        self.start_y = float(start["y"])
        self.start_h = int(start["heading"])
        if not 0 <= self.start_h <= 11:
            raise ValueError(f"heading must be 0..11, got {self.start_h}")

    def as_dict(self):
        return {
            "name": self.name,
            "walls": [list(w) for w in self.walls],
            "start": {"x": self.start_x, "y": self.start_y, "heading": self.start_h},
        }


def load_room(path):
    """Read a room JSON file into a dict."""
    with open(path, encoding="utf-8") as handle:
        return json.load(handle)


def _canonical_behaviour(behaviour):
    try:
        return BEHAVIOUR_ALIASES[behaviour]
    except KeyError:
        raise ValueError(f"unknown behaviour {behaviour!r}") from None


class Grid:
    """The room's grid and its target cells for one behaviour."""

    def __init__(self, room, behaviour, world):
        self.room = room
        self.world = world
        g = world.cell_size
        r = world.radius
        xs = [w[0] for w in room.walls] + [w[2] for w in room.walls]
        ys = [w[1] for w in room.walls] + [w[3] for w in room.walls]
        self.xmin = min(xs)
        self.ymin = min(ys)
        width = max(xs) - self.xmin
        height = max(ys) - self.ymin
        self.ncols = math.ceil(width / g)
        self.nrows = math.ceil(height / g)

        # Free cells: centre at least r from every wall.
        self.free = set()
        for i in range(self.ncols):
            for j in range(self.nrows):
                cx, cy = self.centre(i, j)
                if all(point_wall_distance(cx, cy, wall) >= r for wall in room.walls):
                    self.free.add((i, j))

        # Links between free cells sharing a side.
        self.links = {cell: [] for cell in self.free}
        for i, j in self.free:
            for ni, nj in ((i + 1, j), (i, j + 1)):
                if (ni, nj) not in self.free:
                    continue
                ax, ay = self.centre(i, j)
                bx, by = self.centre(ni, nj)
                if all(segment_wall_distance(ax, ay, bx, by, wall) >= r for wall in room.walls):
                    self.links[(i, j)].append((ni, nj))
                    self.links[(ni, nj)].append((i, j))

        # Reachable: free cells linked, step by step, to the start's cell.
        self.start_cell = self.cell_of(room.start_x, room.start_y)
        if self.start_cell not in self.free:
            # READING: the spec calls this an invalid room; the oracle refuses it.
            raise ValueError(f"start cell {self.start_cell} is not free")
        self.reachable = {self.start_cell}
        frontier = [self.start_cell]
        while frontier:
            cell = frontier.pop(0)
            for other in sorted(self.links[cell]):
                if other not in self.reachable:
                    self.reachable.add(other)
                    frontier.append(other)

        kind = _canonical_behaviour(behaviour)
        if kind == "coverage":
            self.targets = set(self.reachable)
        else:
            self.targets = set()
            for i, j in self.reachable:
                cx, cy = self.centre(i, j)
                nearest = min(point_wall_distance(cx, cy, wall) for wall in room.walls)
                if nearest <= world.near_wall:
                    self.targets.add((i, j))

    def centre(self, i, j):
        g = self.world.cell_size
        return (self.xmin + (i + 0.5) * g, self.ymin + (j + 0.5) * g)

    def cell_of(self, x, y):
        g = self.world.cell_size
        return (math.floor((x - self.xmin) / g), math.floor((y - self.ymin) / g))

    def in_grid(self, cell):
        i, j = cell
        return 0 <= i < self.ncols and 0 <= j < self.nrows


def _world(world_kwargs):
    world = world_kwargs.pop("world", None)
    if world is not None:
        if world_kwargs:
            raise TypeError("give either world= or keyword overrides, not both")
        return world
    return OracleWorld(**world_kwargs)


def room_targets(room, behaviour, **world):
    """The grid and target cells of `room` for `behaviour` ("wall" or "coverage")."""
    w = _world(dict(world))
    grid = Grid(Room(room), behaviour, w)
    return {
        "xmin": grid.xmin,
        "ymin": grid.ymin,
        "ncols": grid.ncols,
        "nrows": grid.nrows,
        "free": set(grid.free),
        "reachable": set(grid.reachable),
        "targets": set(grid.targets),
    }


# --------------------------------------------------------------------------------------
# Running a program in one room
# --------------------------------------------------------------------------------------


class RoomRun:
    """One program in one room: the robot's state, both memories, and the evaluator.

    `room_index` and `trial` pick the run's noise (with the world's seed and generation)."""

    def __init__(self, tree, room, behaviour, world=None, room_index=0, trial=0):
        if isinstance(tree, str):
            tree = parse_program(tree)
        self.tree = tree
        self.world = world or OracleWorld()
        self.room = Room(room)
        self.grid = Grid(self.room, behaviour, self.world)
        self.key = run_key(self.world.seed, self.world.generation, room_index, trial)
        n = len(self.world.sensors)
        for name in _names(tree):
            if name in SENSORS and int(name[1:]) >= n:
                raise ValueError(f"{name}: the robot has only {n} sensors")
        self.x = self.room.start_x
        self.y = self.room.start_y
        self.angle = 30.0 * self.room.start_h  # the heading in degrees
        self.steps = 0
        self.nodes = 0
        self.wall_memory = set()  # known-wall cells (i, j), only cells inside the grid
        self.action_memory = {}  # cell (i, j) -> set of motor names performed from it
        self.trajectory = [self._pose_h()]
        self.poses = [(self.x, self.y, self.angle)]
        self.seen_readings = []  # before each action: the readings the program saw
        self.actions = []
        self.read_sensors()  # time 0: read the sensors, but do not mark the wall memory
        # The start cell is visited at time 0.
        self.visited = set()
        self.visit()
        self.ended = False
        self.check_end()

    @property
    def h(self):
        """The heading as the spec's index 0..11 (for the spec's robot)."""
        return int(self.angle / 30.0) % 12

    def _pose_h(self):
        """(x, y, heading): the spec's index when the angle is a multiple of 30 degrees,
        else the angle in units of 30 degrees."""
        h = self.angle / 30.0
        return (self.x, self.y, int(h) if h == int(h) else h)

    # -- state ----------------------------------------------------------------------

    def sensor_direction(self, k):
        return direction_of(normalised_angle(self.angle + self.world.sensors[k]))

    def read_sensors(self):
        """Recompute every reading as the program sees it (noise of this step included)
        and whether each sensor sees a wall."""
        w = self.world
        self.readings = []
        self.hits = []
        largest = w.largest_reading
        noisy = w.sensor_relative > 0 or w.sensor_absolute > 0
        for k in range(len(w.sensors)):
            dx, dy = self.sensor_direction(k)
            hit, t = ray_reading(self.room.walls, self.x, self.y, dx, dy)
            if not hit:
                self.hits.append(False)
                self.readings.append(largest)
                continue
            if noisy:
                sd = math.sqrt(
                    (w.sensor_relative * t) * (w.sensor_relative * t)
                    + w.sensor_absolute * w.sensor_absolute
                )
                t = t + sd * normal_at(self.key, self.steps, 2 * k)
                t = max(t, 0.0)
            if (w.sensor_range is not None or noisy) and t >= largest:
                self.hits.append(False)  # saturated: no wall seen
                self.readings.append(largest)
                continue
            self.hits.append(True)
            self.readings.append(t)

    def memory_point_cell(self, k):
        """The cell of p + (t - offset) * d for sensor k, or None if it sees no wall."""
        if not self.hits[k]:
            return None  # a ray that met no wall is unknown (whatever its reading)
        dx, dy = self.sensor_direction(k)
        s = self.readings[k] - self.world.memory_offset
        px = self.x + s * dx
        py = self.y + s * dy
        return self.grid.cell_of(px, py)

    def mark_wall_memory(self):
        """Each reading t <= r + g of a ray that hit marks its short-of-hit point's cell."""
        for k in range(len(self.world.sensors)):
            if self.hits[k] and self.readings[k] <= self.world.near_wall:
                cell = self.memory_point_cell(k)
                # READING: a point whose cell falls outside the grid is never marked.
                if self.grid.in_grid(cell):
                    self.wall_memory.add(cell)

    def current_cell(self):
        return self.grid.cell_of(self.x, self.y)

    def visit(self):
        cell = self.current_cell()
        if cell in self.grid.targets:
            self.visited.add(cell)

    def check_end(self):
        # READING: a budget of 0 (or less) counts as already spent at time 0.
        if len(self.visited) == len(self.grid.targets) or self.steps >= self.world.budget:
            self.ended = True

    def front_value(self):
        """What a motor terminal returns: the smallest of the last, first and second
        readings (S11, S00, S01 for the spec's robot; S00 alone for one sensor)."""
        r = self.readings
        return min(r[-1], r[0], r[1] if len(r) > 1 else r[0])

    # -- actions --------------------------------------------------------------------

    def act(self, motor):
        """Perform one action (if the room has not ended) and return the front value."""
        if self.ended:
            return self.front_value()
        w = self.world
        self.seen_readings.append(list(self.readings))
        self.actions.append(motor)
        start_cell = self.current_cell()
        # READING: like the wall memory, the action memory holds only cells inside the
        # grid (the robot's centre is always inside the grid of a valid, closed room).
        if self.grid.in_grid(start_cell):
            self.action_memory.setdefault(start_cell, set()).add(motor)
        number = self.steps + 1  # this action's step, which keys its noise
        if motor in ("TL", "TR"):
            turn = w.turn
            if w.turn_noise > 0:
                turn = turn * (1.0 + w.turn_noise * normal_at(self.key, number, 64))
            if motor == "TL":
                self.angle = normalised_angle(self.angle + turn)
            else:
                self.angle = normalised_angle(self.angle - turn)
        elif not (w.slip > 0 and uniform_at(self.key, number, 68) < w.slip):
            step = w.step_length
            if w.step_noise > 0:
                step = step * (1.0 + w.step_noise * normal_at(self.key, number, 66))
                step = min(max(step, 0.0), max(w.step_length, 0.9999 * (2.0 * w.radius)))
            dx, dy = direction_of(self.angle)
            if motor == "MF":
                nx = self.x + step * dx
                ny = self.y + step * dy
            else:  # MB
                nx = self.x - step * dx
                ny = self.y - step * dy
            blocked = any(
                point_wall_distance(nx, ny, wall) < self.world.radius for wall in self.room.walls
            )
            if not blocked:
                self.x = nx
                self.y = ny
        self.steps += 1
        self.trajectory.append(self._pose_h())
        self.poses.append((self.x, self.y, self.angle))
        # After every action, in this order: sensors, wall memory, visit, end check.
        self.read_sensors()
        self.mark_wall_memory()
        self.visit()
        self.check_end()
        return self.front_value()

    # -- program evaluation ---------------------------------------------------------

    def evaluate(self, node):
        """Evaluate one node recursively; every node entered counts once."""
        self.nodes += 1
        name = node[0]
        if name == "SS":
            return min(self.readings)
        if name in SENSORS:
            return self.readings[int(name[1:])]
        if name in MOTORS:
            return self.act(name)
        if name == "PROGN2":
            self.evaluate(node[1])
            return self.evaluate(node[2])
        if name == "IFLTE":
            a = self.evaluate(node[1])
            b = self.evaluate(node[2])
            if a <= b:
                return self.evaluate(node[3])
            return self.evaluate(node[4])
        if name == "IMEM1":
            # The S00 point of the current state; an unhit S00 ray is unknown -> b.
            cell = self.memory_point_cell(0)
            if cell is not None and cell in self.wall_memory:
                return self.evaluate(node[1])
            return self.evaluate(node[2])
        if name == "IMEM2":
            motor = node[1][0]  # not entered, not counted, not executed
            if motor in self.action_memory.get(self.current_cell(), ()):
                return self.evaluate(node[2])
            return self.evaluate(node[3])
        raise ValueError(f"unknown node {name!r}")

    def run(self):
        """Evaluate the tree from the root again and again until the room ends."""
        while not self.ended:
            steps_before = self.steps
            self.evaluate(self.tree)
            if self.steps == steps_before:
                self.ended = True  # a whole evaluation performed no action: inert
        return self.result()

    def result(self):
        return {
            "steps": self.steps,
            "visited": len(self.visited),
            "targets": len(self.grid.targets),
            "visited_cells": sorted([i, j] for i, j in self.visited),
            "nodes": self.nodes,
            "trajectory": list(self.trajectory),
            "poses": list(self.poses),
            "readings": list(self.seen_readings),
            "actions": list(self.actions),
        }


def _names(tree):
    yield tree[0]
    for child in tree[1:]:
        yield from _names(child)


def run_room(program_text, room, behaviour, room_index=0, trial=0, **world):
    """Run one program in one room; see the module docstring for the result's keys."""
    w = _world(dict(world))
    tree = parse_program(program_text) if isinstance(program_text, str) else program_text
    return RoomRun(tree, room, behaviour, w, room_index, trial).run()


def run_rooms(program_text, rooms, behaviour, **world):
    """Run one program in each room (memories start empty in each) and score it: with
    trials K, each room K times, each with its own noise; the score is then the mean
    trial score, and visited, targets, steps and nodes add up every trial."""
    w = _world(dict(world))
    tree = parse_program(program_text) if isinstance(program_text, str) else program_text
    results = [
        RoomRun(tree, room, behaviour, w, q, j).run()
        for j in range(w.trials)
        for q, room in enumerate(rooms)
    ]
    visited = sum(r["visited"] for r in results)
    targets = sum(r["targets"] for r in results)
    per_trial = [
        100
        * sum(r["visited"] for r in results[j * len(rooms) : (j + 1) * len(rooms)])
        / sum(r["targets"] for r in results[j * len(rooms) : (j + 1) * len(rooms)])
        for j in range(w.trials)
    ]
    return {
        "score": 100 * visited / targets,
        "score_min": min(per_trial),
        "trial_scores": per_trial,
        "steps": sum(r["steps"] for r in results),
        "visited": visited,
        "targets": targets,
        "nodes": sum(r["nodes"] for r in results),
        "rooms": results,
    }
