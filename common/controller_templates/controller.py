"""A robot controller exported by islandgp: the program

    MF

as a resumable stack machine. Call Controller().act(readings, x, y, heading) once
per action (readings in the order of the world's robot.sensors, pose in metres and
degrees). It assumes these world settings (islandgp's WorldSettings as JSON):

    {
      "budget": 600,
      "cell_size": 0.5,
      "memory_offset": 1e-06,
      "no_hit_reading": 100.0,
      "radius": 0.2,
      "robot": {
        "noise": {
          "sensor_absolute": 0.0,
          "sensor_relative": 0.0,
          "slip": 0.0,
          "step": 0.0,
          "turn": 0.0
        },
        "range": null,
        "sensors": [
          0.0,
          30.0,
          60.0,
          90.0,
          120.0,
          150.0,
          180.0,
          210.0,
          240.0,
          270.0,
          300.0,
          330.0
        ],
        "turn": 30.0
      },
      "sensor_count": 12,
      "step_length": 0.3,
      "trials": 1
    }
"""

import math

PROGRAM = 'MF'
CODE = (101,)
ENDS = (1,)
SENSORS = (0.0, 30.0, 60.0, 90.0, 120.0, 150.0, 180.0, 210.0, 240.0, 270.0, 300.0, 330.0)
CELL = 0.5
NEAR = 0.7
MEMORY_OFFSET = 1e-06
LARGEST = 100.0
RAD = 0.017453292519943295
SIN = (-0.16666666666666666, 0.008333333333333333, -0.0001984126984126984, 2.7557319223985893e-06, -2.505210838544172e-08, 1.6059043836821613e-10, -7.647163731819816e-13, 2.8114572543455206e-15)
COS = (-0.5, 0.041666666666666664, -0.001388888888888889, 2.48015873015873e-05, -2.755731922398589e-07, 2.08767569878681e-09, -1.1470745597729725e-11, 4.779477332387385e-14)
TABLE = ((1.0, 0.0), (0.8660254037844386, 0.5), (0.5, 0.8660254037844386), (0.0, 1.0), (-0.5, 0.8660254037844386), (-0.8660254037844386, 0.5), (-1.0, 0.0), (-0.8660254037844386, -0.5), (-0.5, -0.8660254037844386), (0.0, -1.0), (0.5, -0.8660254037844386), (0.8660254037844386, -0.5))
# --- above: what each export writes; below: the controller ---
SS, MF, MB, TL, TR = 100, 101, 102, 103, 104
PROGN2, IFLTE, IMEM1, IMEM2 = 110, 111, 112, 113
ACTION = {MF: "MF", MB: "MB", TL: "TL", TR: "TR"}
BIT = {MF: 1, MB: 2, TL: 4, TR: 8}


def norm_angle(a):
    """a degrees in [0, 360) (docs/robot-world.md: exact, fmod)."""
    a = math.fmod(a, 360.0)
    if a < 0.0:
        a = a + 360.0
    if a >= 360.0:
        a = 0.0
    return a + 0.0


def _sin(x):
    x2 = x * x
    p = SIN[7]
    for c in SIN[6::-1]:
        p = p * x2 + c
    return x + x * (x2 * p)


def _cos(x):
    x2 = x * x
    p = COS[7]
    for c in COS[6::-1]:
        p = p * x2 + c
    return 1.0 + x2 * p


def direction(phi):
    """The unit vector of an absolute angle phi in [0, 360) degrees."""
    if math.fmod(phi, 30.0) == 0.0:
        return TABLE[int(phi / 30.0)]
    r = math.fmod(phi, 90.0)
    q = int((phi - r) / 90.0)
    if r <= 45.0:
        x = r * RAD
        c, s = _cos(x), _sin(x)
    else:
        x = (90.0 - r) * RAD
        c, s = _sin(x), _cos(x)
    return ((c, s), (-s, c), (-c, -s), (s, -c))[q]


class Controller:
    """The program as a resumable controller: `act(readings, x, y, heading)` returns the
    next action ("MF", "MB", "TL", "TR"), or "STOP" once a whole pass of the tree
    performs none. The grid of the memories is laid from (xmin, ymin); with ncols and
    nrows, cells outside it are never marked (as in the engine)."""

    def __init__(self, xmin=0.0, ymin=0.0, ncols=None, nrows=None):
        self.xmin = float(xmin)
        self.ymin = float(ymin)
        self.ncols = ncols
        self.nrows = nrows
        self.reset()

    def reset(self):
        """Forget the memories and start the tree afresh (a new room)."""
        self.wall_memory = set()
        self.action_memory = {}
        self.stack = []  # [node, phase, first value] of each pending PROGN2 / IFLTE
        self.cur = 0
        self.started = False
        self.pending = False  # an action was returned: its value comes with the next call
        self.acted = False
        self.stopped = False

    def _cell(self, px, py):
        return (
            math.floor((px - self.xmin) / CELL),
            math.floor((py - self.ymin) / CELL),
        )

    def _in_grid(self, cell):
        if self.ncols is None or self.nrows is None:
            return True
        return 0 <= cell[0] < self.ncols and 0 <= cell[1] < self.nrows

    def _mark(self, k):
        """The IMEM1 cell of sensor k's reading, or None when it sees no wall."""
        t = self.readings[k]
        if not t < LARGEST:
            return None
        dx, dy = direction(norm_angle(self.heading + SENSORS[k]))
        s = t - MEMORY_OFFSET
        cell = self._cell(self.x + s * dx, self.y + s * dy)
        return cell if self._in_grid(cell) else None

    def act(self, readings, x, y, heading):
        """The next action, given the readings now and the pose now (before it)."""
        if len(readings) != len(SENSORS):
            raise ValueError(f"expected {len(SENSORS)} readings, got {len(readings)}")
        self.readings = [float(v) for v in readings]
        self.x, self.y, self.heading = float(x), float(y), float(heading)
        if self.stopped:
            return "STOP"
        if self.pending:  # the last action is done: mark the wall memory, then resume
            self.pending = False
            for k in range(len(SENSORS)):
                if self.readings[k] <= NEAR:
                    cell = self._mark(k)
                    if cell is not None:
                        self.wall_memory.add(cell)
            r = self.readings
            value = min(r[-1], r[0], r[1] if len(r) > 1 else r[0])
            return self._run(value, False)
        self.started = True
        return self._run(0.0, True)

    def _run(self, value, descend):
        code, ends, stack = CODE, ENDS, self.stack
        cur = self.cur
        while True:
            if descend:
                while True:
                    op = code[cur]
                    if op == PROGN2 or op == IFLTE:
                        stack.append([cur, 0, 0.0])
                        cur += 1
                    elif op == IMEM1:
                        cell = self._mark(0)
                        known = cell is not None and cell in self.wall_memory
                        cur = cur + 1 if known else ends[cur + 1]
                    elif op == IMEM2:
                        here = self.action_memory.get(self._cell(self.x, self.y), 0)
                        cur = cur + 2 if here & BIT[code[cur + 1]] else ends[cur + 2]
                    else:
                        break
                if op < SS:
                    value = self.readings[op]
                elif op == SS:
                    value = min(self.readings)
                else:
                    cell = self._cell(self.x, self.y)
                    self.action_memory[cell] = self.action_memory.get(cell, 0) | BIT[op]
                    self.acted = True
                    self.pending = True
                    self.cur = cur
                    return ACTION[op]
            descend = True
            if not stack:  # a whole pass is done
                if not self.acted:
                    self.stopped = True
                    return "STOP"
                self.acted = False
                cur = 0
                continue
            top = stack[-1]
            if code[top[0]] == PROGN2:
                stack.pop()
                cur = ends[top[0] + 1]
            elif top[1] == 0:
                top[1] = 1
                top[2] = value
                cur = ends[top[0] + 1]
            else:
                stack.pop()
                c = ends[ends[top[0] + 1]]
                cur = c if top[2] <= value else ends[c]
