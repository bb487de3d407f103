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
trace's actions (tests/common/test_export.py), noise-free and noisy: the arithmetic is the
engine's, operation by operation (directions as docs/robot-world.md writes them, no
libm sine). One caveat: the controller knows a wall only by its reading, so a reading of
the maximum counts as no wall; the engine agrees except for a noise-free robot without a
range that sees a wall at the no-hit distance (100 m) or farther.
"""

from __future__ import annotations

import functools
import json
from importlib.resources import files
from pathlib import Path

import numpy as np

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
from islandgp.common.world import robot as exact
from islandgp.common.world.world_settings import WorldSettings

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


# The controllers' code is in controller_templates/: a Python module and a C header and
# source, each complete and valid as it stands (the constants of a program "MF" in the
# spec's world above its marker line), so that Python and C tools can read, check and
# lint them. An export writes its own program and world above the marker, and the
# template's code below it.
TEMPLATES = files("islandgp.common") / "controller_templates"
MARKER = "--- above: what each export writes; below: the controller ---"
MARKERS = {".py": f"# {MARKER}", ".h": f"/* {MARKER} */", ".c": f"/* {MARKER} */"}


@functools.cache
def _body(name: str) -> str:
    """The code of template `name` below its marker line (with the blank line before)."""
    text = (TEMPLATES / name).read_text(encoding="utf-8")
    _, found, code = text.partition(MARKERS[Path(name).suffix] + "\n")
    if not found:
        raise RuntimeError(f"{name}: the template has lost its marker line")
    return "\n" + code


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
    return "\n".join(lines) + "\n" + _body("controller.py")


# --- C ------------------------------------------------------------------------------------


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
    return {
        ".h": header + "\n" + _body("controller.h"),
        ".c": source + "\n" + _body("controller.c"),
    }
