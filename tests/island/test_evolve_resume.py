"""`islandgp evolve` survives interruption: SIGTERM leaves a complete run folder, and
`--resume` continues it to exactly the run that was never interrupted."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ISLANDGP = str(Path(sys.executable).parent / "islandgp")
ARGS = [
    "evolve",
    "--rooms",
    "rect-01,doors-04",
    "--protocol",
    "study",
    "--population",
    "60",
    "--generations",
    "24",
    "--functions",
    "MEM2",
    "--seed",
    "11",
    "--checkpoint-every",
    "3",
    "--quiet",
]
SPEED_FIGURES = ("seconds", "evaluations")  # speed, not results: they may differ


def comparable(history: list[dict]) -> list[dict]:
    return [{k: v for k, v in h.items() if k not in SPEED_FIGURES} for h in history]


def folder_result(out: Path) -> tuple:
    best = json.loads((out / "best.json").read_text())
    history = json.loads((out / "history.json").read_text())
    return best["program"], best["score"], best["steps"], comparable(history)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "run"
    proc = subprocess.run([ISLANDGP, *ARGS, "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return folder_result(out)


def start_and_stop(out: Path, sig: int) -> subprocess.Popen:
    """Start a run and send `sig` once its first checkpoint is on disk."""
    proc = subprocess.Popen(
        [ISLANDGP, *ARGS, "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    deadline = time.monotonic() + 120
    while not (out / "checkpoint.bin").is_file():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no checkpoint within 120 s"
        time.sleep(0.02)
    os.kill(proc.pid, sig)
    proc.wait(timeout=120)
    return proc


def test_sigterm_leaves_a_complete_folder_and_resume_is_bit_identical(tmp_path, uninterrupted):
    out = tmp_path / "run"
    proc = start_and_stop(out, signal.SIGTERM)
    assert proc.returncode == 3, proc.stderr.read()  # interrupted, resumable
    assert f"islandgp evolve --resume {out}" in proc.stdout.read().decode()
    history = json.loads((out / "history.json").read_text())
    done = history[-1]["generation"]
    assert 3 <= done < 24 and [h["generation"] for h in history] == list(range(done + 1))
    for name in ("best.txt", "best.json", "settings.json", "convergence.png", "checkpoint.bin"):
        assert (out / name).stat().st_size > 0, name
    best = json.loads((out / "best.json").read_text())
    assert best["interrupted"] is True and best["generation"] == done
    assert best["score"] == history[-1]["best_score"]

    resumed = subprocess.run(
        [ISLANDGP, "evolve", "--resume", str(out), "--quiet"], capture_output=True, text=True
    )
    assert resumed.returncode == 0, resumed.stderr
    assert folder_result(out) == uninterrupted


def test_a_killed_run_resumes_from_its_last_checkpoint(tmp_path, uninterrupted):
    """SIGKILL leaves no chance to write anything: the run resumes from the periodic
    checkpoint and still ends exactly as the uninterrupted one."""
    out = tmp_path / "run"
    proc = start_and_stop(out, signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    resumed = subprocess.run(
        [ISLANDGP, "evolve", "--resume", str(out), "--quiet"], capture_output=True, text=True
    )
    assert resumed.returncode == 0, resumed.stderr
    assert folder_result(out) == uninterrupted


def test_config_file_and_flags_make_one_spec(tmp_path):
    """--config reads a job spec; flags given on the command line override it."""
    job = tmp_path / "job.json"
    job.write_text(
        json.dumps(
            {
                "rooms": ["rect-01"],
                "population": 20,
                "generations": 1,
                "seed": 4,
                "gp": {"functions": "MEM1", "tournament": 3, "mutation_rate": 0.05},
            }
        )
    )
    out = tmp_path / "run"
    proc = subprocess.run(
        [ISLANDGP, "evolve", "--config", str(job), "--tournament", "4", "--elitism", "2"]
        + ["--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    settings = json.loads((out / "settings.json").read_text())["settings"]
    assert settings["population"] == 20 and settings["rooms"] == ["rect-01"]
    assert settings["gp"]["functions"] == "MEM1" and settings["gp"]["mutation_rate"] == 0.05
    assert settings["gp"]["tournament"] == 4 and settings["gp"]["elitism"] == 2
