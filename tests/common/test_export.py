"""Exported controllers (islandgp.common.controller_export, `islandgp export`): fed the readings and
poses of an engine trace, the Python and the C controller (compiled here with the
system's cc) return exactly the trace's actions, noise-free and noisy, for programs of
every function set, including programs that act several times in one pass of the tree."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from robots import bundled, generated_room, programs_for, world_of

from islandgp.common.controller_export import c_controller, export_controller, python_controller
from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.program import NAMES, parse
from islandgp.common.world.room import build_grid
from islandgp.common.world.world_settings import WorldSettings

ISLANDGP = str(Path(sys.executable).parent / "islandgp")
CC = shutil.which("cc")
SEED = 11

WORLDS = {
    "spec": lambda budget: WorldSettings(budget=budget),
    "spec-noisy": lambda budget: world_of("noisy", budget),
    "odd": lambda budget: world_of("odd", budget),
    "noisy-odd": lambda budget: world_of("noisy-odd", budget),
    "sixteen": lambda budget: world_of("sixteen", budget),
}


def load_python(text: str):
    module = types.ModuleType("exported_controller")
    exec(compile(text, "<exported>", "exec"), module.__dict__)
    return module


def traces(world: WorldSettings, texts: list[str], rooms=None):
    """(program text, grid, trace with readings) for every program, room and trial."""
    rooms = rooms or [bundled("rect-01"), bundled("free-walls-07"), generated_room()]
    grids = [build_grid(r, world) for r in rooms]
    ev = Evaluator(grids, "wall", world, seed=SEED)
    out = []
    for text in texts:
        for q, grid in enumerate(grids):
            for j in range(world.trials):
                tr = ev.trace(parse(text), q, generation=2, trial=j, readings=True)
                out.append((text, grid, tr))
    return out


def python_actions(module, grid, trace) -> list[str]:
    c = module.Controller(grid.xmin, grid.ymin, grid.ncols, grid.nrows)
    return [
        c.act(trace.readings[s].tolist(), trace.x[s], trace.y[s], trace.angle[s])
        for s in range(trace.steps)
    ]


@pytest.mark.parametrize("name", sorted(WORLDS))
def test_python_controller_replays_the_trace(name):
    """Programs of every function set and several-actions-per-pass movers: the Python
    controller returns each trace's actions, action by action, in every room and trial."""
    world = WORLDS[name](300)
    texts = programs_for(world, 8, seed=21)
    checked = 0
    for text, grid, tr in traces(world, texts):
        module = load_python(python_controller(parse(text), world))
        want = [NAMES[int(a)] for a in tr.actions]
        assert python_actions(module, grid, tr) == want, (name, text, grid.room.name)
        checked += tr.steps
    assert checked > 2000


def test_an_inert_program_stops():
    """A pass of the tree that performs no action is the end: "STOP" from then on."""
    world = WorldSettings()
    module = load_python(python_controller(parse("(IFLTE S00 S01 S02 (PROGN2 S03 SS))"), world))
    c = module.Controller()
    assert c.act([1.0] * 12, 1.0, 1.0, 0.0) == "STOP"
    assert c.act([1.0] * 12, 1.0, 1.0, 0.0) == "STOP"
    # acts only while S00 <= S01, then a pass without an action stops it
    module = load_python(python_controller(parse("(IFLTE S00 S01 MF S02)"), world))
    c = module.Controller()
    assert c.act([1.0, 2.0] + [3.0] * 10, 1.0, 1.0, 0.0) == "MF"
    assert c.act([2.0, 1.0] + [3.0] * 10, 1.3, 1.0, 0.0) == "STOP"


HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include "controller.h"

int main(void) {
    double xmin, ymin, x, y, heading, readings[ISLANDGP_SENSORS];
    int ncols, nrows, steps, s, k;
    while (scanf("%lf %lf %d %d %d", &xmin, &ymin, &ncols, &nrows, &steps) == 5) {
        islandgp_controller c;
        unsigned char *wall = malloc((size_t)(ncols * nrows));
        unsigned char *act = malloc((size_t)(ncols * nrows));
        islandgp_controller_init(&c, xmin, ymin, ncols, nrows, wall, act);
        for (s = 0; s < steps; s++) {
            if (scanf("%lf %lf %lf", &x, &y, &heading) != 3) return 2;
            for (k = 0; k < ISLANDGP_SENSORS; k++)
                if (scanf("%lf", &readings[k]) != 1) return 2;
            int a = islandgp_controller_act(&c, readings, x, y, heading);
            printf("%s\n", islandgp_action_name(a));
        }
        printf("END\n");
        free(wall);
        free(act);
    }
    return 0;
}
"""


def compile_c(world, text, folder: Path) -> Path:
    for suffix, code in c_controller(parse(text), world, "controller").items():
        (folder / f"controller{suffix}").write_text(code)
    (folder / "main.c").write_text(HARNESS)
    exe = folder / "ctrl"
    subprocess.run(
        [CC, "-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Werror", "-o", str(exe)]
        + [str(folder / "main.c"), str(folder / "controller.c"), "-lm"],
        check=True,
        capture_output=True,
    )
    return exe


@pytest.mark.skipif(CC is None, reason="no C compiler (cc)")
@pytest.mark.parametrize("name", ["spec", "noisy-odd", "sixteen"])
def test_c_controller_replays_the_trace(name, tmp_path):
    """The same check with the C controller, compiled with cc -ffp-contract=off; every
    double goes to it as its shortest round-trip decimal."""
    world = WORLDS[name](250)
    texts = programs_for(world, 4, seed=5)
    by_program: dict[str, list] = {}
    for text, grid, tr in traces(world, texts):
        by_program.setdefault(text, []).append((grid, tr))
    for n, (text, runs) in enumerate(by_program.items()):
        folder = tmp_path / f"p{n}"
        folder.mkdir()
        exe = compile_c(world, text, folder)
        lines = []
        for grid, tr in runs:
            lines.append(f"{grid.xmin!r} {grid.ymin!r} {grid.ncols} {grid.nrows} {tr.steps}")
            for s in range(tr.steps):
                values = " ".join(repr(float(v)) for v in tr.readings[s])
                pose = (float(tr.x[s]), float(tr.y[s]), float(tr.angle[s]))
                lines.append(" ".join(repr(v) for v in pose) + f" {values}")
        out = subprocess.run(
            [str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True
        ).stdout.split("END\n")
        for (grid, tr), got in zip(runs, out, strict=False):
            want = [NAMES[int(a)] for a in tr.actions]
            assert got.split() == want, (name, text, grid.room.name)


def test_export_and_trace_commands(tmp_path):
    """`islandgp trace --json` prints one line per action (step, x, y, heading before it,
    the readings seen, the action); `islandgp export --run DIR` writes a controller with
    the run's world that replays it; errors are one line."""
    world = world_of("noisy-odd", 120)
    wfile = tmp_path / "world.json"
    wfile.write_text(json.dumps(world.model_dump(mode="json")))
    run = tmp_path / "run"
    subprocess.run(
        [ISLANDGP, "evolve", "--rooms", "rect-01", "--population", "12", "--generations", "1"]
        + ["--seed", "3", "--world", str(wfile), "--out", str(run), "--quiet"],
        check=True,
        capture_output=True,
    )
    program = (run / "best.txt").read_text().strip()
    lines = subprocess.run(
        [ISLANDGP, "trace", "--program", program, "--room", "rect-01", "--world", str(wfile)]
        + ["--seed", "3", "--json"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.splitlines()
    records = [json.loads(line) for line in lines]
    assert records and set(records[0]) == {"step", "x", "y", "heading", "readings", "action"}
    assert [r["step"] for r in records] == list(range(len(records)))
    assert all(len(r["readings"]) == 6 for r in records)
    out = tmp_path / "ctrl.py"
    subprocess.run(
        [ISLANDGP, "export", "--run", str(run), "--lang", "python", "--out", str(out)],
        check=True,
        capture_output=True,
    )
    text = out.read_text()
    assert '"range": 2.5' in text and program in text
    module = load_python(text)
    grid = build_grid(bundled("rect-01"), world)
    c = module.Controller(grid.xmin, grid.ymin, grid.ncols, grid.nrows)
    got = [c.act(r["readings"], r["x"], r["y"], r["heading"]) for r in records]
    assert got == [r["action"] for r in records]
    subprocess.run(
        [ISLANDGP, "export", "--program", program, "--world", str(wfile), "--lang", "c"]
        + ["--out", str(tmp_path / "c" / "robot.c")],
        check=True,
        capture_output=True,
    )
    assert (tmp_path / "c" / "robot.h").is_file()
    assert '#include "robot.h"' in (tmp_path / "c" / "robot.c").read_text()
    bad = subprocess.run(
        [ISLANDGP, "export", "--program", "(PROGN2 S07 MF)", "--world", str(wfile)]
        + ["--out", str(tmp_path / "x.py")],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "S07" in bad.stderr and bad.stderr.count("\n") == 1


def test_export_refuses_what_the_robot_lacks():
    with pytest.raises(ValueError, match="unknown language"):
        export_controller(parse("MF"), WorldSettings(), "rust")
    with pytest.raises(ValueError, match="S12"):
        export_controller(parse("(PROGN2 S12 MF)"), WorldSettings(), "python")
    assert np.array_equal(parse("MF"), parse(" MF "))


def test_what_a_controller_needs_depends_on_its_memory_functions():
    """As docs/robot.md says: a program without IMEM1 or IMEM2 needs the readings only
    (any pose, no grid: the same actions); with IMEM2 it needs the position, not the
    heading; with IMEM1 the whole pose."""
    world = WorldSettings(budget=300)
    rng = np.random.default_rng(4)
    for text, needs in (
        ("(IFLTE S00 (PROGN2 MF S00) (PROGN2 TL MF) (PROGN2 MF TR))", ()),
        ("(IFLTE S00 (PROGN2 MF S00) (IMEM2 MF TL MF) (PROGN2 MF TR))", ("x", "y")),
        ("(IFLTE S00 (PROGN2 MF S00) (IMEM1 TL MF) (PROGN2 MF TR))", ("x", "y", "heading")),
    ):
        module = load_python(python_controller(parse(text), world))
        for _, grid, tr in traces(world, [text]):
            want = [NAMES[int(a)] for a in tr.actions]
            assert python_actions(module, grid, tr) == want
            c = module.Controller(0.0, 0.0, None, None) if not needs else None
            pose = {
                "x": tr.x if "x" in needs else rng.uniform(-50, 50, tr.steps),
                "y": tr.y if "y" in needs else rng.uniform(-50, 50, tr.steps),
                "heading": tr.angle if "heading" in needs else rng.uniform(0, 360, tr.steps),
            }
            c = module.Controller(grid.xmin, grid.ymin, grid.ncols, grid.nrows) if needs else c
            got = [
                c.act(tr.readings[s].tolist(), pose["x"][s], pose["y"][s], pose["heading"][s])
                for s in range(tr.steps)
            ]
            assert got == want, (text, grid.room.name)


TEMPLATES = Path(__file__).resolve().parents[2] / "common" / "controller_templates"


def test_the_controller_templates_are_code_as_they_stand():
    """Issue 28: the controllers' code lived in Python strings (430 of export.py's 587
    lines) that no tool could read. The templates are a complete Python module and C
    header and source for the program "MF" in the spec's world: the module runs (its
    controller steps forward), and an export is its own constants above the marker and
    the template's code, byte for byte, below it."""
    from islandgp.common.controller_export import MARKERS

    module = load_python((TEMPLATES / "controller.py").read_text())
    robot = module.Controller(0.0, 0.0, 10, 10)
    assert robot.act([1.0] * 12, 2.25, 2.25, 0.0) == "MF"
    exported = {**export_controller(parse("MF"), WorldSettings(), "python")}
    exported.update(export_controller(parse("MF"), WorldSettings(), "c"))
    for suffix, text in exported.items():
        template = (TEMPLATES / f"controller{suffix}").read_text()
        assert text == template.replace(MARKERS[suffix] + "\n", "\n"), suffix
        # an export of another program differs only above the marker
        other = export_controller(
            parse("(PROGN2 TL MF)"), WorldSettings(), "c" if suffix != ".py" else "python"
        )
        below = template.split(MARKERS[suffix] + "\n", 1)[1]
        assert other[suffix].endswith(below)


@pytest.mark.skipif(CC is None, reason="no C compiler (cc)")
def test_the_c_template_compiles_as_it_stands(tmp_path):
    proc = subprocess.run(
        [CC, "-std=c99", "-Wall", "-Werror", "-ffp-contract=off", "-fsyntax-only"]
        + ["-I", str(TEMPLATES), str(TEMPLATES / "controller.c")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
