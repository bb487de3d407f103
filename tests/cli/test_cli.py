"""The `islandgp` console script, run for real as a user would."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from islandgp.rooms.catalog import read_set

ISLANDGP = shutil.which("islandgp", path=str(Path(sys.executable).parent))


def run(*args, check=True, timeout=300):
    assert ISLANDGP, "the islandgp console script is not installed"
    proc = subprocess.run([ISLANDGP, *args], capture_output=True, text=True, timeout=timeout)
    if check:
        assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


def test_evolve_writes_a_complete_run_folder(tmp_path):
    """evolve leaves the best program, history (CSV, JSON), settings, plots and path PNGs."""
    out = tmp_path / "run"
    proc = run(
        "evolve",
        "--rooms",
        "rect-01,doors-04",
        "--protocol",
        "study",  # the rooms as named: the pictures are of them
        "--behaviour",
        "wall",
        "--population",
        "40",
        "--generations",
        "3",
        "--functions",
        "MEM2",
        "--seed",
        "5",
        "--out",
        str(out),
    )
    assert "best program" in proc.stdout and str(out) in proc.stdout
    for name in (
        "best.txt",
        "best.json",
        "history.csv",
        "history.json",
        "settings.json",
        "convergence.png",
        "paths/rect-01.png",
        "paths/doors-04.png",
        "checkpoint.bin",
    ):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    history = json.loads((out / "history.json").read_text())
    assert [h["generation"] for h in history] == [0, 1, 2, 3]
    assert (out / "history.csv").read_text().count("\n") == 5
    settings = json.loads((out / "settings.json").read_text())
    assert settings["settings"]["gp"]["functions"] == "MEM2"
    assert (
        settings["settings"]["world"]["budget"] == 600
        and settings["settings"]["world"]["radius"] == 0.2
    )
    best = json.loads((out / "best.json").read_text())
    assert best["program"] == (out / "best.txt").read_text().strip()
    assert best["score"] == history[-1]["best_score"]
    assert best["world"]["step_length"] == 0.3
    assert (out / "paths/rect-01.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_evolve_is_reproducible(tmp_path):
    """The same seed gives the same best program and history."""
    outs = []
    for k in range(2):
        out = tmp_path / f"r{k}"
        run(
            "evolve",
            "--rooms",
            "rect-01",
            "--population",
            "30",
            "--generations",
            "2",
            "--seed",
            "9",
            "--out",
            str(out),
            "--quiet",
        )
        hist = json.loads((out / "history.json").read_text())
        outs.append(
            (
                [{k: v for k, v in h.items() if k != "seconds"} for h in hist],
                (out / "best.txt").read_text(),
            )
        )
    assert outs[0] == outs[1]


def test_eval_json_lines_in_input_order(tmp_path):
    """eval --json prints one line per program, in input order, with per-room figures."""
    progs = tmp_path / "progs.txt"
    texts = ["MF", "(PROGN2 MF TL)", "# a comment", "", "(IFLTE S00 SS (PROGN2 MF TL) TR)"]
    progs.write_text("\n".join(texts) + "\n")
    proc = run(
        "eval", "--programs", str(progs), "--rooms", "learning", "--behaviour", "coverage", "--json"
    )
    lines = [json.loads(ln) for ln in proc.stdout.splitlines()]
    assert [d["program"] for d in lines] == [
        "MF",
        "(PROGN2 MF TL)",
        "(IFLTE S00 SS (PROGN2 MF TL) TR)",
    ]
    for d in lines:
        assert set(d) >= {
            "program",
            "score",
            "steps",
            "visited",
            "targets",
            "node_evaluations",
            "rooms",
        }
        assert [r["room"] for r in d["rooms"]] == read_set("learning")
        assert d["visited"] == sum(r["visited"] for r in d["rooms"])
        assert d["steps"] == sum(r["steps"] for r in d["rooms"])
        assert d["node_evaluations"] == sum(r["node_evaluations"] for r in d["rooms"])
        assert abs(d["score"] - 100 * d["visited"] / d["targets"]) < 1e-9
    assert lines[0]["steps"] == 6000  # MF until the budget in each of 10 rooms


def test_eval_agrees_with_the_oracle():
    """The command's figures equal the plain-Python oracle's for a program on a room."""
    import oracle

    from islandgp.rooms.catalog import rooms_dir

    text = "(IFLTE S00 S03 (PROGN2 MF TL) (IMEM2 MF TR MF))"
    proc = run("eval", "--program", text, "--rooms", "u-shape-02", "--json")
    got = json.loads(proc.stdout)
    exp = oracle.run_room(text, json.loads((rooms_dir() / "u-shape-02.json").read_text()), "wall")
    assert (got["visited"], got["steps"], got["node_evaluations"], got["targets"]) == (
        exp["visited"],
        exp["steps"],
        exp["nodes"],
        exp["targets"],
    )


@pytest.mark.parametrize("suffix", ["png", "svg"])
def test_render_writes_a_picture(tmp_path, suffix):
    """render draws the program's path in a room as PNG or SVG."""
    out = tmp_path / f"path.{suffix}"
    proc = run(
        "render",
        "--program",
        "(PROGN2 MF (IFLTE S00 S03 TL TR))",
        "--room",
        "rect-01",
        "--out",
        str(out),
    )
    assert out.is_file() and "targets visited" in proc.stdout
    head = out.read_bytes()[:200]
    assert head.startswith(b"\x89PNG") if suffix == "png" else b"<svg" in out.read_bytes()[:2000]


def test_rooms_list_check_show(tmp_path):
    """rooms list shows every room and set; check validates; show writes a PNG."""
    proc = run("rooms", "list")
    assert "rect-01" in proc.stdout and "learning (10)" in proc.stdout
    proc = run("rooms", "check")
    assert "0 failed" in proc.stdout
    out = tmp_path / "room.png"
    run("rooms", "show", "free-walls-07", "--behaviour", "coverage", "--out", str(out))
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_rooms_check_reports_a_bad_file(tmp_path):
    """rooms check on a broken room file fails, naming the file and fault."""
    bad = tmp_path / "broken.json"
    bad.write_text(json.dumps({"name": "b", "walls": [], "start": {"x": 1, "y": 1, "heading": 0}}))
    proc = run("rooms", "check", str(bad), check=False)
    assert proc.returncode == 1 and str(bad) in proc.stdout and "no walls" in proc.stdout


@pytest.mark.parametrize(
    "args, fault",
    [
        (["eval", "--program", "(MF)", "--rooms", "rect-01"], "offset 1"),
        (["eval", "--program", "MF", "--rooms", "no-such-room"], "unknown room"),
        (
            ["eval", "--program", "MF", "--rooms", "rect-01", "--behaviour", "dance"],
            "unknown behaviour",
        ),
        (["eval", "--program", "MF", "--rooms", "rect-01", "--budget", "0"], "budget"),
        (["evolve", "--population", "-5", "--rooms", "rect-01"], "population"),
        (["evolve", "--functions", "MEM9", "--rooms", "rect-01"], "functions"),
        (["render", "--program", "MF", "--room", "rect-01", "--out", "x.gif"], ".png or .svg"),
    ],
)
def test_user_mistakes_give_one_clear_line(args, fault, tmp_path):
    """A user mistake prints one line naming the fault, exits 2, and shows no traceback."""
    proc = run(*args, check=False)
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert fault in err
