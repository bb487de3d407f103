"""Controllers for a real robot: an evolved program as dependency-free Python or C.

The exported controller is the kernel's walk of the tree, made resumable between
actions: one pass of a program may perform several actions, each of which must see
fresh readings, so the controller keeps where it is in the tree (an explicit stack of
pending functions, as in the kernel) and returns at every motor terminal. The robot's
control loop then calls, once per action,

    action = controller.act(readings, x, y, heading)      # Python: "MF" "MB" "TL" "TR"
    a = islandgp_controller_act(&c, readings, x, y, heading);   /* C: ISLANDGP_MF... */

with the readings of its sensors (metres, in the order of the world's robot.sensors;
a reading of the maximum, the range or the no-hit reading, means no wall seen) and its
pose (metres in the room's frame, heading in degrees counter-clockwise from +x). The
controller keeps the IMEM1 wall memory and the IMEM2 action memory itself, updated from
the readings and poses it is given, on the world's grid of cells laid from (xmin, ymin);
"STOP" (ISLANDGP_STOP) means a whole pass of the tree performed no action (an inert
program: the engine ends the room there).

Fed the readings and poses of an `islandgp trace`, the controller returns exactly the
trace's actions (tests/test_export.py), noise-free and noisy: the arithmetic is the
engine's, operation by operation (directions as docs/robot-world.md writes them, no
libm sine). One caveat: the controller knows a wall only by its reading, so a reading of
the maximum counts as no wall; the engine agrees except for a noise-free robot without a
range that sees a wall at the no-hit distance (100 m) or farther.
"""

from __future__ import annotations

import json

import numpy as np

from islandgp.common import robot as exact
from islandgp.common.program import (
    IFLTE,
    IMEM1,
    IMEM2,
    MB,
    MF,
    PROGN2,
    SS,
    TL,
    TR,
    check_program,
    sensor_of,
    subtree_ends,
    to_text,
)
from islandgp.common.settings import WorldSettings

LANGUAGES = ("python", "c")

# the exported opcodes: sensor k is k; the rest are these
_LOCAL = {SS: 100, MF: 101, MB: 102, TL: 103, TR: 104, PROGN2: 110, IFLTE: 111, IMEM1: 112}
_LOCAL[IMEM2] = 113


def _local_code(program: np.ndarray) -> list[int]:
    out = []
    for op in program.tolist():
        k = sensor_of(op)
        out.append(k if k >= 0 else _LOCAL[op])
    return out


def _world_lines(world: WorldSettings) -> list[str]:
    return json.dumps(world.model_dump(mode="json"), sort_keys=True, indent=2).splitlines()


def _constants(world: WorldSettings) -> dict[str, float]:
    largest = world.robot.range if world.robot.range is not None else world.no_hit_reading
    return {
        "CELL": world.cell_size,
        "NEAR": world.near_wall,
        "MEMORY_OFFSET": world.memory_offset,
        "LARGEST": float(largest),
    }


def _poly(name: str, n: int) -> list[float]:
    return [float(getattr(exact, f"{name}{k}")) for k in range(1, n + 1)]


def export_controller(
    program: np.ndarray, world: WorldSettings, lang: str, name: str = "controller"
) -> dict[str, str]:
    """The controller's files as {suffix: text}: Python {".py": ...}, C {".h": ..., ".c": ...}
    (the C source includes `<name>.h`)."""
    program = check_program(program, sensors=world.sensor_count)
    if lang == "python":
        return {".py": python_controller(program, world)}
    if lang == "c":
        return c_controller(program, world, name)
    raise ValueError(f"unknown language {lang!r}; known: {', '.join(LANGUAGES)}")


# --- Python -------------------------------------------------------------------------------

_PY_BODY = '''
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
'''


def python_controller(program: np.ndarray, world: WorldSettings) -> str:
    """The controller as one dependency-free Python module (class `Controller`)."""
    code = _local_code(program)
    ends = subtree_ends(program).tolist()
    lines = [
        '"""A robot controller exported by islandgp: the program',
        "",
        f"    {to_text(program)}",
        "",
        "as a resumable stack machine. Call Controller().act(readings, x, y, heading) once",
        "per action (readings in the order of the world's robot.sensors, pose in metres and",
        "degrees). It assumes these world settings (islandgp's WorldSettings as JSON):",
        "",
        *(f"    {line}" for line in _world_lines(world)),
        '"""',
        "",
        "import math",
        "",
        f"PROGRAM = {to_text(program)!r}",
        f"CODE = {tuple(code)!r}",
        f"ENDS = {tuple(int(e) for e in ends)!r}",
        f"SENSORS = {tuple(float(a) for a in world.robot.sensors)!r}",
    ]
    lines += [f"{k} = {v!r}" for k, v in _constants(world).items()]
    table = tuple((float(dx), float(dy)) for dx, dy in exact.DIRECTIONS.tolist())
    lines += [
        f"RAD = {exact.RAD!r}",
        f"SIN = {tuple(_poly('S', 8))!r}",
        f"COS = {tuple(_poly('C', 8))!r}",
        f"TABLE = {table!r}",
    ]
    return "\n".join(lines) + "\n" + _PY_BODY


# --- C ------------------------------------------------------------------------------------

_H_BODY = """
#define ISLANDGP_MF 0
#define ISLANDGP_MB 1
#define ISLANDGP_TL 2
#define ISLANDGP_TR 3
#define ISLANDGP_STOP (-1)

typedef struct {
    double xmin, ymin;
    int ncols, nrows;
    unsigned char *wallmem; /* ncols * nrows cells, the caller's: the IMEM1 wall memory */
    unsigned char *actmem;  /* ncols * nrows cells, the caller's: the IMEM2 action memory */
    const double *readings;
    double x, y, heading;
    int cur, sp, started, pending, acted, stopped;
    int st_node[ISLANDGP_NODES + 1];
    signed char st_phase[ISLANDGP_NODES + 1];
    double st_val[ISLANDGP_NODES + 1];
} islandgp_controller;

/* Start afresh (a new room): the grid of the memories is laid from (xmin, ymin), ncols
   by nrows cells of ISLANDGP_CELL metres; wallmem and actmem are zeroed. */
void islandgp_controller_init(islandgp_controller *c, double xmin, double ymin, int ncols,
                              int nrows, unsigned char *wallmem, unsigned char *actmem);

/* The next action (ISLANDGP_MF, _MB, _TL, _TR), given ISLANDGP_SENSORS readings now (in
   the order of robot.sensors; the array must stay valid until the next call) and the
   pose now; ISLANDGP_STOP once a whole pass of the tree performs no action. */
int islandgp_controller_act(islandgp_controller *c, const double *readings, double x,
                            double y, double heading);

/* "MF", "MB", "TL", "TR" or "STOP" */
const char *islandgp_action_name(int action);

#endif
"""

_C_BODY = r"""
#define SS 100
#define MF 101
#define MB 102
#define TL 103
#define TR 104
#define PROGN2 110
#define IFLTE 111
#define IMEM1 112
#define IMEM2 113

static double norm_angle(double a) {
    a = fmod(a, 360.0);
    if (a < 0.0) a = a + 360.0;
    if (a >= 360.0) a = 0.0;
    return a + 0.0;
}

static double poly_sin(double x) {
    double x2 = x * x, p = SIN[7];
    int k;
    for (k = 6; k >= 0; k--) p = p * x2 + SIN[k];
    return x + x * (x2 * p);
}

static double poly_cos(double x) {
    double x2 = x * x, p = COS[7];
    int k;
    for (k = 6; k >= 0; k--) p = p * x2 + COS[k];
    return 1.0 + x2 * p;
}

static void direction(double phi, double *dx, double *dy) {
    double r, x, c, s;
    int q;
    if (fmod(phi, 30.0) == 0.0) {
        int k = (int)(phi / 30.0);
        *dx = TABLE[k][0];
        *dy = TABLE[k][1];
        return;
    }
    r = fmod(phi, 90.0);
    q = (int)((phi - r) / 90.0);
    if (r <= 45.0) {
        x = r * RAD;
        c = poly_cos(x);
        s = poly_sin(x);
    } else {
        x = (90.0 - r) * RAD;
        c = poly_sin(x);
        s = poly_cos(x);
    }
    if (q == 0) { *dx = c; *dy = s; }
    else if (q == 1) { *dx = -s; *dy = c; }
    else if (q == 2) { *dx = -c; *dy = -s; }
    else { *dx = s; *dy = -c; }
}

static int cell_of(const islandgp_controller *c, double px, double py) {
    double i = floor((px - c->xmin) / ISLANDGP_CELL);
    double j = floor((py - c->ymin) / ISLANDGP_CELL);
    if (i < 0 || j < 0 || i >= c->ncols || j >= c->nrows) return -1;
    return (int)j * c->ncols + (int)i;
}

/* the IMEM1 cell of sensor k's reading, or -1 (no wall seen, or outside the grid) */
static int mark_of(const islandgp_controller *c, int k) {
    double t = c->readings[k], dx, dy, s;
    if (!(t < LARGEST)) return -1;
    direction(norm_angle(c->heading + SENSOR_ANGLES[k]), &dx, &dy);
    s = t - MEMORY_OFFSET;
    return cell_of(c, c->x + s * dx, c->y + s * dy);
}

void islandgp_controller_init(islandgp_controller *c, double xmin, double ymin, int ncols,
                              int nrows, unsigned char *wallmem, unsigned char *actmem) {
    int n;
    c->xmin = xmin;
    c->ymin = ymin;
    c->ncols = ncols;
    c->nrows = nrows;
    c->wallmem = wallmem;
    c->actmem = actmem;
    for (n = 0; n < ncols * nrows; n++) wallmem[n] = actmem[n] = 0;
    c->cur = c->sp = c->started = c->pending = c->acted = c->stopped = 0;
}

static int bit_of(int op) { return op == MF ? 1 : op == MB ? 2 : op == TL ? 4 : 8; }

static int run(islandgp_controller *c, double value, int descend) {
    int cur = c->cur, op = 0;
    for (;;) {
        if (descend) {
            for (;;) {
                op = CODE[cur];
                if (op == PROGN2 || op == IFLTE) {
                    c->st_node[c->sp] = cur;
                    c->st_phase[c->sp] = 0;
                    c->sp++;
                    cur++;
                } else if (op == IMEM1) {
                    int m = mark_of(c, 0);
                    cur = (m >= 0 && c->wallmem[m]) ? cur + 1 : ENDS[cur + 1];
                } else if (op == IMEM2) {
                    int h = cell_of(c, c->x, c->y);
                    int here = h >= 0 ? c->actmem[h] : 0;
                    cur = (here & bit_of(CODE[cur + 1])) ? cur + 2 : ENDS[cur + 2];
                } else {
                    break;
                }
            }
            if (op < SS) {
                value = c->readings[op];
            } else if (op == SS) {
                int k;
                value = c->readings[0];
                for (k = 1; k < ISLANDGP_SENSORS; k++)
                    if (c->readings[k] < value) value = c->readings[k];
            } else {
                int h = cell_of(c, c->x, c->y);
                if (h >= 0) c->actmem[h] |= (unsigned char)bit_of(op);
                c->acted = 1;
                c->pending = 1;
                c->cur = cur;
                return op - MF;
            }
        }
        descend = 1;
        if (c->sp == 0) {
            if (!c->acted) {
                c->stopped = 1;
                return ISLANDGP_STOP;
            }
            c->acted = 0;
            cur = 0;
            continue;
        }
        {
            int top = c->sp - 1, node = c->st_node[top];
            if (CODE[node] == PROGN2) {
                c->sp--;
                cur = ENDS[node + 1];
            } else if (c->st_phase[top] == 0) {
                c->st_phase[top] = 1;
                c->st_val[top] = value;
                cur = ENDS[node + 1];
            } else {
                int b = ENDS[ENDS[node + 1]];
                c->sp--;
                cur = c->st_val[top] <= value ? b : ENDS[b];
            }
        }
    }
}

int islandgp_controller_act(islandgp_controller *c, const double *readings, double x,
                            double y, double heading) {
    c->readings = readings;
    c->x = x;
    c->y = y;
    c->heading = heading;
    if (c->stopped) return ISLANDGP_STOP;
    if (c->pending) {
        int k;
        double value, a, b, f;
        c->pending = 0;
        for (k = 0; k < ISLANDGP_SENSORS; k++) {
            if (readings[k] <= NEAR) {
                int m = mark_of(c, k);
                if (m >= 0) c->wallmem[m] = 1;
            }
        }
        a = readings[ISLANDGP_SENSORS - 1];
        b = readings[0];
        f = readings[ISLANDGP_SENSORS > 1 ? 1 : 0];
        value = a;
        if (b < value) value = b;
        if (f < value) value = f;
        return run(c, value, 0);
    }
    c->started = 1;
    return run(c, 0.0, 1);
}

const char *islandgp_action_name(int action) {
    static const char *names[] = {"MF", "MB", "TL", "TR"};
    return action >= 0 && action < 4 ? names[action] : "STOP";
}
"""


def _c_doubles(values) -> str:
    return ", ".join(repr(float(v)) for v in values)


def c_controller(program: np.ndarray, world: WorldSettings, name: str = "controller") -> dict:
    """The controller as a C99 header and source ({".h": ..., ".c": ...}); the source
    includes `<name>.h`. Compile without contracting multiplies and adds into FMA
    (gcc/clang: -ffp-contract=off), so that the arithmetic is the engine's."""
    code = _local_code(program)
    ends = subtree_ends(program).tolist()
    world_doc = "\n".join(f"   {line}" for line in _world_lines(world))
    guard = "ISLANDGP_CONTROLLER_H"
    header = "\n".join(
        [
            "/* A robot controller exported by islandgp: the program",
            "",
            f"   {to_text(program)}",
            "",
            "   as a resumable stack machine. It assumes these world settings (islandgp's",
            "   WorldSettings as JSON):",
            "",
            world_doc,
            "*/",
            f"#ifndef {guard}",
            f"#define {guard}",
            "",
            f"#define ISLANDGP_NODES {len(code)}",
            f"#define ISLANDGP_SENSORS {world.sensor_count}",
            f"#define ISLANDGP_CELL {world.cell_size!r}",
        ]
    )
    consts = _constants(world)
    table = ", ".join(f"{{{dx!r}, {dy!r}}}" for dx, dy in exact.DIRECTIONS.tolist())
    source = "\n".join(
        [
            f"/* islandgp controller for {to_text(program)[:200]} */",
            "/* compile without FMA contraction (-ffp-contract=off): the engine's arithmetic */",
            "#ifdef __clang__",
            "#pragma STDC FP_CONTRACT OFF",
            "#endif",
            "#include <math.h>",
            f'#include "{name}.h"',
            "",
            f"static const int CODE[{len(code)}] = {{{', '.join(map(str, code))}}};",
            f"static const int ENDS[{len(ends)}] = {{{', '.join(str(int(e)) for e in ends)}}};",
            f"static const double SENSOR_ANGLES[{world.sensor_count}] = "
            f"{{{_c_doubles(world.robot.sensors)}}};",
            f"static const double NEAR = {consts['NEAR']!r};",
            f"static const double MEMORY_OFFSET = {consts['MEMORY_OFFSET']!r};",
            f"static const double LARGEST = {consts['LARGEST']!r};",
            f"static const double RAD = {exact.RAD!r};",
            f"static const double SIN[8] = {{{_c_doubles(_poly('S', 8))}}};",
            f"static const double COS[8] = {{{_c_doubles(_poly('C', 8))}}};",
            f"static const double TABLE[12][2] = {{{table}}};",
        ]
    )
    return {".h": header + "\n" + _H_BODY, ".c": source + "\n" + _C_BODY}
