"""The whole service on this machine: a coordinator and workers as local processes.

    with LocalService("runs/demo", workers=3) as service:
        job = service.client.submit(JobSpec(islands=3, population=40, generations=5))
        service.client.wait(job["id"])

`islandgp run` (and `make run`) is `run_service`: it starts a `LocalService`, submits a
job, shows live progress, and ends with the best program and the pictures of its path.
Ctrl-C (or any error) stops every process it started.
"""

from __future__ import annotations

import json
import os
import secrets
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from islandgp.common.errors import IslandGPError
from islandgp.coordinator.client import Client, ClientError
from islandgp.island.local_processes import free_ports, stop_processes
from islandgp.wire.trust import ENROL_ENV, enrol_key_from_token

Watch = Callable[[str, str, str | None], int]

# the default protocol (no rooms named): fresh building floors every generation
DEFAULT_JOB = {
    "name": "make run",
    "behaviour": "wall",
    "islands": 5,
    "population": 100,
    "generations": 40,
    "seed": 1,
}


class ServiceError(IslandGPError):
    """The local coordinator did not come up (its log says why)."""


class LocalService:
    """A coordinator on loopback (its SQLite file and logs in `out`, `token` or a fresh one) and
    one worker of `workers` slots (each slot a process running one island at a time,
    the cores shared among them); a context manager that stops them all."""

    def __init__(
        self,
        out: str | Path,
        workers: int = 2,
        start_timeout: float = 60.0,
        token: str | None = None,
    ):
        self.out = Path(out)
        self.n_workers = workers
        self.start_timeout = start_timeout
        self.token = token or secrets.token_urlsafe(18)
        self.enrol_key = enrol_key_from_token(self.token).hex()
        http_port, zenoh_port = free_ports(2)
        self.url = f"http://127.0.0.1:{http_port}"
        self.router = f"tcp/127.0.0.1:{zenoh_port}"
        self.http_port = http_port
        self.procs: list[subprocess.Popen] = []
        self.client = Client(self.url, self.token, timeout=60)

    def _spawn(
        self, args: list[str], name: str, env: dict[str, str] | None = None
    ) -> subprocess.Popen:
        logs = self.out / "logs"
        logs.mkdir(parents=True, exist_ok=True)
        with open(logs / f"{name}.log", "w") as fh:
            p = subprocess.Popen(
                [sys.executable, "-m", "islandgp", *args],
                stdout=fh,
                stderr=subprocess.STDOUT,
                env={**os.environ, **(env or {})},
            )
        self.procs.append(p)
        return p

    def start(self) -> LocalService:
        self.out.mkdir(parents=True, exist_ok=True)
        coord = self._spawn(
            [
                "coordinator",
                "--port",
                str(self.http_port),
                "--db",
                str(self.out / "islandgp.db"),
                "--zenoh-listen",
                self.router,
            ],
            "coordinator",
            # the token by the environment, not the command line: other users' `ps` does
            # not show it, and a token that starts with '-' (token_urlsafe draws one in
            # 64) is not taken for a flag
            # its workers' enrolment key: the one the token gives, said outright (a key in
            # the caller's environment would not be the workers')
            env={"ISLANDGP_TOKEN": self.token, ENROL_ENV: self.enrol_key},
        )
        deadline = time.monotonic() + self.start_timeout
        while True:
            try:
                self.client.health()
                break
            except ClientError:
                pass
            if coord.poll() is not None or time.monotonic() > deadline:
                log = (self.out / "logs" / "coordinator.log").read_text()
                self.close()
                raise ServiceError(f"the coordinator did not start: {log.strip()[-500:]}")
            time.sleep(0.1)
        # one worker, a slot per island; each island gets its share of the cores
        # (--threads' default, max(1, cores // slots): 1 here whenever there are at least
        # as many islands as cores) instead of all of them each
        # the workers enrol with the key the token gives (the coordinator requires it)
        self._spawn(
            ["worker", "--connect", self.router, "--slots", str(self.n_workers)],
            "worker",
            {ENROL_ENV: self.enrol_key},
        )
        return self

    def close(self) -> None:
        self.client.close()
        stop_processes(list(reversed(self.procs)))  # workers first, the coordinator last
        self.procs = []

    def __enter__(self) -> LocalService:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def run_service(out: Path, workers: int, job: dict, watch: Watch) -> int:
    """Run the coordinator, `workers` workers and `job`; `watch(job_id, url, token)`
    shows its progress and returns the exit status."""
    # Ctrl-C and SIGTERM both stop everything this started (even when started in the
    # background, where a shell may have set SIGINT to be ignored)
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    service = LocalService(out, workers)
    try:
        service.start()
        client = service.client
        job = {**job, "islands": min(job.get("islands", workers), workers)}
        job_id = client.submit(job)["id"]
        (out / "job.json").write_text(json.dumps(job, indent=2) + "\n")
        print(f"dashboard: {service.url}/   (token for submitting: {service.token})")
        print(
            f"job {job_id}: {job['islands']} islands x {job['population']}, "
            f"{job['generations']} generations; Ctrl-C stops everything"
        )
        rc = watch(job_id, service.url, service.token)
        print(
            "writing the run folder (scoring the best program, drawing its paths) ...",
            file=sys.stderr,
            flush=True,
        )
        client.fetch(job_id, out)  # the run folder: history, pictures, checkpoints, best
        pictures = sorted((out / "paths").glob("*.png"))
        print(f"the best program: {out / 'best.txt'}, its figures: {out / 'best.json'}")
        if pictures:
            where = f"{len(pictures)} rooms in {pictures[0].parent}"
            print(f"picture of its path: {pictures[0]} ({where})")
        print(f"history and convergence: {out / 'history.csv'}, {out / 'convergence.png'}")
        return rc
    except KeyboardInterrupt:
        print("\nstopping...", file=sys.stderr)
        return 130
    finally:
        service.close()
