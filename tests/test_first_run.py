"""A first run: the kernels are compiled once, into numba's cache, and later processes
load them (a first `make run` used to compile in five island processes at once, for
minutes, with nothing on screen saying so)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ISLANDGP = shutil.which("islandgp", path=str(Path(sys.executable).parent))


def cache_files(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in folder.rglob("*.nb*")}


# slow: compiles every kernel from an empty cache (about a minute on 2 cores)
@pytest.mark.slow
def test_compile_fills_the_cache_and_a_run_then_compiles_nothing(tmp_path):
    """`islandgp compile` says what it does and fills an empty cache; an evolve and a
    2-island evolve after it load every kernel from that cache, writing nothing to it,
    and do not say they compile; cache_ready tells a filled cache from an empty one."""
    cache = tmp_path / "numba-cache"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    proc = subprocess.run(
        [ISLANDGP, "compile"], capture_output=True, text=True, env=env, timeout=900
    )
    assert proc.returncode == 0, proc.stderr
    assert "compiling the evaluator" in proc.stderr and "evaluator ready" in proc.stdout
    before = cache_files(cache)
    assert len(before) > 40
    for islands in ("1", "2"):
        run = subprocess.run(
            [ISLANDGP, "evolve", "--rooms", "rect-01", "--population", "10"]
            + ["--generations", "1", "--islands", islands, "--quiet"]
            + ["--out", str(tmp_path / f"run-{islands}")],
            capture_output=True,
            text=True,
            env=env,
            timeout=600,
        )
        assert run.returncode == 0, run.stderr[-3000:]
        assert "compiling the evaluator" not in run.stderr  # the cache holds them
    assert cache_files(cache) == before
    assert ready(cache) and not ready(tmp_path / "empty-cache")


def ready(cache: Path) -> bool:
    """island.kernel_warmup.cache_ready in a process whose numba cache is `cache`."""
    code = "from islandgp.island.kernel_warmup import cache_ready; print(cache_ready())"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    return out.stdout.strip() == "True"


def test_a_first_run_says_it_compiles(tmp_path):
    """Whether a run says "compiling the evaluator" is read from numba's cache index, not
    from how long it waits: an empty cache is not ready (the slow test above checks that
    a filled one is, and that a run on it says nothing)."""
    assert not ready(tmp_path / "empty-cache")


def test_a_long_program_is_printed_folded_as_a_tree():
    """A program of about 2,000 characters is printed as lines of at most 88, indented by
    depth, that read back as the program; a short one stays on one line."""
    from islandgp.cli.show import folded
    from islandgp.common.program import parse, to_text

    text = "(IFLTE S00 (PROGN2 MF S00) (PROGN2 TL MF) (IMEM2 MF SS TR))"
    assert folded(text) == text
    for _ in range(5):
        text = f"(IFLTE {text} (PROGN2 MF {text}) (IMEM1 S03 TL) (PROGN2 TR SS))"
    assert len(text) > 2000
    lines = folded(text).splitlines()
    assert len(lines) > 10 and all(len(line) <= 88 for line in lines)
    assert lines[0] == "(IFLTE" and lines[1].startswith("  (IFLTE")
    assert to_text(parse(" ".join(lines))) == to_text(parse(text))


def test_a_run_names_each_score_and_shows_the_validation_curve(tmp_path):
    """evolve's result names each score by what it is (learning, validation, held-out),
    and prints the program (folded when long) so that it reads back; the convergence
    figure shows the validation curve that picked the result."""
    import json

    from islandgp.common.program import parse, to_text
    from islandgp.common.render import convergence_figure

    out = tmp_path / "run"
    proc = subprocess.run(
        [ISLANDGP, "evolve", "--rooms", "gen:indoor?count=2&seed=3&size=6-8"]
        + ["--validation", "gen:indoor?count=2&seed=4&size=6-8"]
        + ["--test", "gen:indoor?count=2&seed=5&size=6-8", "--init-depth", "5,6"]
        + ["--population", "12", "--generations", "2", "--seed", "1", "--quiet"]
        + ["--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    text = proc.stdout
    for name in ("learning rooms", "validation rooms", "held-out rooms (2)"):
        assert name in text, text
    best = (out / "best.txt").read_text().strip()
    start = text.index("targets visited:")
    program_lines = text[start:].split("\n", 1)[1].split("\nrun folder:", 1)[0].splitlines()
    # the scores' own lines (the gain and the rank correlation) come before the program
    while program_lines[0].startswith(("gain over", "validation vs held-out")):
        program_lines.pop(0)
    assert all(len(line) <= 88 for line in program_lines)
    assert to_text(parse(" ".join(program_lines))) == best
    history = json.loads((out / "history.json").read_text())
    labels = convergence_figure(history).axes[0].get_legend_handles_labels()[1]
    assert "champion's validation score (the result)" in labels, labels
    assert "best score (learning rooms)" in labels
