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
    2-island evolve after it load every kernel from that cache, writing nothing to it."""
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
        assert "compiling the evaluator" not in run.stderr
    assert cache_files(cache) == before
