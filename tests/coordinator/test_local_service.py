"""`LocalService`, the coordinator and a worker as local processes (what `islandgp run`
and the README's Python API start)."""

from __future__ import annotations

import secrets
from pathlib import Path

import pytest
from cluster import small_job

from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.learning_protocol import DEFAULT_INITIAL
from islandgp.common.program import parse
from islandgp.common.world.room import build_grid
from islandgp.coordinator.client import Client, ClientError
from islandgp.coordinator.local import LocalService
from islandgp.rooms.catalog import resolve_rooms


def test_a_token_that_starts_with_a_dash_runs_a_job_and_stays_off_the_command_lines(tmp_path):
    """token_urlsafe draws a token that starts with '-' one time in 64; given on the
    command line, argparse took it for a flag and the coordinator did not start (CI,
    the README's Python block). The token goes by the environment: the job runs, a wrong
    token is refused, and no process the service started shows the token in its argv."""
    token = "-" + secrets.token_urlsafe(18)
    with LocalService(tmp_path / "svc", workers=1, token=token) as service:
        job = service.client.submit(small_job(islands=1, generations=2))
        assert service.client.wait(job["id"], timeout=180)["status"] == "finished"
        with Client(service.url, "-not-the-token") as wrong, pytest.raises(ClientError) as err:
            wrong.submit(small_job())
        assert err.value.status == 403
        for proc in service.procs:
            argv = Path(f"/proc/{proc.pid}/cmdline").read_bytes().split(b"\0")
            assert token.encode() not in argv, argv


def test_a_finished_job_reports_its_gain_over_the_best_initial_program(tmp_path):
    """The job's stored best (what the dashboard and `make run` show) carries the best
    initial program's score on the validation and held-out rooms, and the gain over it,
    computed by the coordinator."""
    spec = small_job(
        islands=1,
        generations=2,
        learning={"validation": "doors-01", "test": "u-shape-01,pillars-02"},
        gp={"initial": list(DEFAULT_INITIAL)},
    )
    with LocalService(tmp_path / "svc", workers=1) as service:
        job = service.client.submit(spec)
        done = service.client.wait(job["id"], timeout=180)
    assert done["status"] == "finished"
    best = done["best"]
    test = Evaluator([build_grid(r) for r in resolve_rooms(spec["learning"]["test"])], "wall")
    initial = test.fitness([parse(p) for p in DEFAULT_INITIAL])[0].max()
    assert best["initial"]["test"] == pytest.approx(initial)
    assert best["gain"]["test"] == pytest.approx(best["test_score"] - initial)
    assert best["gain"]["validation"] >= 0
