"""A real coordinator and real workers as processes on loopback, for the tests."""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx

from islandgp.island.local_processes import free_ports, stop_processes
from islandgp.wire.trust import ENROL_ENV, enrol_key_from_token

ISLANDGP = shutil.which("islandgp", path=str(Path(sys.executable).parent))
TOKEN = "test-token-0123456789"


class Cluster:
    def __init__(
        self,
        tmp: Path,
        token: str | None = TOKEN,
        extra: list[str] | None = None,
        worker_extra: list[str] | None = None,
        coordinator_files: int | None = None,
    ):
        self.tmp = Path(tmp)
        self.db = self.tmp / "coordinator.db"
        self.http_port, self.zenoh_port = free_ports(2)
        self.url = f"http://127.0.0.1:{self.http_port}"
        self.router = f"tcp/127.0.0.1:{self.zenoh_port}"
        self.token = token
        self.extra = extra or []
        self.worker_extra = worker_extra or []
        self.coordinator_files = coordinator_files  # its limit on open files, if given
        self.coordinator: subprocess.Popen | None = None
        self.workers: list[subprocess.Popen] = []
        self.logs: list = []

    def _log(self, name: str):
        fh = open(self.tmp / f"{name}.log", "a")  # noqa: SIM115
        self.logs.append(fh)
        return fh

    def start_coordinator(self) -> None:
        args = [
            ISLANDGP,
            "coordinator",
            "--port",
            str(self.http_port),
            "--db",
            str(self.db),
            "--zenoh-listen",
            self.router,
            *self.extra,
        ]
        if self.token:
            args += ["--token", self.token]
        log = self._log("coordinator")
        n = self.coordinator_files
        self.coordinator = subprocess.Popen(
            args,
            stdout=log,
            stderr=subprocess.STDOUT,
            preexec_fn=(lambda: resource.setrlimit(resource.RLIMIT_NOFILE, (n, n))) if n else None,
        )
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(f"{self.url}/health", timeout=1).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            assert self.coordinator.poll() is None, (self.tmp / "coordinator.log").read_text()
            time.sleep(0.1)
        raise AssertionError("the coordinator did not come up")

    def start_workers(
        self, n: int, env: dict | None = None, nice: int = 0, slots: int = 1, extra=()
    ) -> list[subprocess.Popen]:
        """`n` worker processes of `slots` slots each (one: the worker runs its island
        itself, as every worker did before slots)."""
        new = []
        for _ in range(n):
            log = self._log(f"worker-{len(self.workers)}")
            prefix = ["nice", "-n", str(nice)] if nice else []
            args = ["worker", "--connect", self.router, "--slots", str(slots), *extra]
            p = subprocess.Popen(
                [*prefix, ISLANDGP, *args, *self.worker_extra],
                stdout=log,
                stderr=subprocess.STDOUT,
                env={**(os.environ if env is None else env), ENROL_ENV: self.enrol_key()},
            )
            self.workers.append(p)
            new.append(p)
        return new

    def enrol_key(self) -> str:
        """The key the coordinator's workers enrol with (hex): the one its token gives, or
        the one it wrote next to its store."""
        if self.token:
            return enrol_key_from_token(self.token).hex()
        path = Path(f"{self.db}.enrol-key")
        return path.read_text().strip() if path.exists() else ""  # none: Zenoh users enrol

    def wait_workers(self, n: int, timeout: float = 60) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            data = self.get("/api/v1/workers", headers=self.headers()).json()["data"]
            if sum(1 for w in data if w["alive"] and w["state"] == "idle") >= n:
                return
            time.sleep(0.1)
        raise AssertionError(f"fewer than {n} idle workers after {timeout} s")

    def headers(self) -> dict:
        return {"Authorization": f"Bearer {self.token}"} if self.token else {}

    def get(self, path: str, **kw) -> httpx.Response:
        return httpx.get(self.url + path, timeout=30, **kw)

    def post(self, path: str, body=None, auth: bool = True, **kw) -> httpx.Response:
        headers = {**(self.headers() if auth else {}), **kw.pop("headers", {})}
        return httpx.post(self.url + path, json=body, headers=headers, timeout=30, **kw)

    def submit(self, spec: dict) -> str:
        r = self.post("/api/v1/jobs", spec)
        assert r.status_code == 201, r.text
        return r.json()["id"]

    def wait_job(
        self, job: str, states=("finished", "failed", "cancelled"), timeout: float = 240
    ) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            j = self.get(f"/api/v1/jobs/{job}", headers=self.headers()).json()
            if j["status"] in states:
                return j
            time.sleep(0.2)
        raise AssertionError(
            f"job {job} still {j['status']} after {timeout} s: " + json.dumps(j["islands"])
        )

    def kill_coordinator(self) -> None:
        self.coordinator.send_signal(signal.SIGKILL)
        self.coordinator.wait()

    def close(self) -> None:
        stop_processes([*self.workers, *([self.coordinator] if self.coordinator else [])])
        for fh in self.logs:
            fh.close()


def refused(c: Cluster) -> dict[tuple[str, str], float]:
    """The coordinator's refusal counters by (channel, reason), from /metrics."""
    out = {}
    for line in c.get("/metrics").text.splitlines():
        if line.startswith("islandgp_refused_messages_total{"):
            labels, value = line.split("} ")
            parts = dict(p.split("=") for p in labels.split("{", 1)[1].split(","))
            out[(parts["channel"].strip('"'), parts["reason"].strip('"'))] = float(value)
    return out


def small_job(**over) -> dict:
    spec = {
        "name": "t",
        "behaviour": "wall",
        "rooms": ["rect-01", "doors-04"],
        "islands": 2,
        "population": 30,
        "generations": 6,
        "seed": 1,
        "checkpoint_every": 2,
        "migration": {"interval": 2, "fraction": 0.1},
    }
    spec.update(over)
    return spec


def environ_ok() -> bool:
    return ISLANDGP is not None and os.path.exists(ISLANDGP)
