"""`LocalService`, the coordinator and a worker as local processes (what `islandgp run`
and the README's Python API start)."""

from __future__ import annotations

import secrets
from pathlib import Path

import pytest
from cluster import small_job

from islandgp.coordinator.client import Client, ClientError
from islandgp.coordinator.local import LocalService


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
