"""The real compose file, brought up with the Docker Engine of this machine.

Builds a local base image (mmdebstrap, no registry needed), installs wheels downloaded
on the host (no network inside the build), brings the stack up with 5 workers, runs a
job over REST while following its SSE stream, kills a worker container, cuts another
off the network for 10 seconds, restarts the coordinator container, and checks the job
still ends with every generation of every island; then brings it all down and checks
nothing of the test is left. Run by `make e2e` (and `.ci/run` after `make test`).
"""

from __future__ import annotations

import json
import os
import subprocess
import threading
import time
from pathlib import Path

import httpx
import pytest

from islandgp.coordinator.client import Client
from islandgp.island.local_processes import free_ports
from islandgp.wire.session import ZenohError, ZenohSettings, open_session

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.docker


def engine_answers() -> bool:
    try:
        return subprocess.run(["docker", "info"], capture_output=True, timeout=20).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


if not engine_answers():
    pytest.skip(
        "no Docker Engine answers here (`docker info` failed): the compose "
        "end-to-end test needs one",
        allow_module_level=True,
    )


def sh(*args, check=True, env=None, timeout=900) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        list(args), capture_output=True, text=True, env=env, timeout=timeout, cwd=ROOT
    )
    if check and proc.returncode != 0:
        raise AssertionError(
            f"{' '.join(args)} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
        )
    return proc


class Stack:
    def __init__(self, files: tuple[str, ...] = ()):
        self.files = [a for f in files for a in ("-f", f)]  # none: docker-compose.yml
        self.project = f"igpe2e{os.getpid()}"
        port, zport = free_ports(2)
        self.zenoh_port = zport
        self.url = f"http://127.0.0.1:{port}"
        self.token = "e2e-" + os.urandom(8).hex()
        self.env = {
            **os.environ,
            "ISLANDGP_TOKEN": self.token,
            "ISLANDGP_COORDINATOR_PASSWORD": "coord-" + os.urandom(8).hex(),
            "ISLANDGP_WORKER_PASSWORD": "worker-" + os.urandom(8).hex(),
            "ISLANDGP_PORT": str(port),
            "ISLANDGP_ZENOH_PORT": str(zport),
            "ISLANDGP_IMAGE": "islandgp:latest",
            "BASE_IMAGE": "islandgp-base:bookworm",
        }

    def compose(self, *args, **kw):
        return sh("docker-compose", "-p", self.project, *self.files, *args, env=self.env, **kw)

    def container(self, service: str, index: int = 1) -> str:
        return f"{self.project}_{service}_{index}"

    def wait_health(self, timeout=120):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                if httpx.get(self.url + "/health", timeout=2).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.5)
        raise AssertionError(
            "the coordinator never became healthy:\n"
            + self.compose("logs", "--tail=50", check=False).stdout
        )

    def job(self, job_id):
        return httpx.get(f"{self.url}/api/v1/jobs/{job_id}", timeout=30).json()

    def down(self, log_name: str) -> None:
        """Keep the last logs in test-artifacts/log_name, then bring everything down."""
        logs = self.compose("logs", "--tail=200", check=False).stdout
        (ROOT / "test-artifacts").mkdir(exist_ok=True)
        (ROOT / "test-artifacts" / log_name).write_text(logs)
        self.compose("down", "-v", "--remove-orphans", check=False)

    def submit(self, spec: dict) -> str:
        r = httpx.post(
            self.url + "/api/v1/jobs",
            json=spec,
            timeout=30,
            headers={"Authorization": f"Bearer {self.token}"},
        )
        assert r.status_code == 201, r.text
        return r.json()["id"]

    def wait_done(self, job_id: str, timeout: float) -> dict:
        deadline = time.monotonic() + timeout
        while (done := self.job(job_id))["status"] not in ("finished", "failed", "cancelled"):
            assert time.monotonic() < deadline, json.dumps(done["islands"])
            time.sleep(1)
        return done


def follow(stack: Stack, job_id: str, events: list, stop: threading.Event):
    """Follow the SSE stream; the client resumes with Last-Event-ID across coordinator
    restarts by itself."""
    with Client(stack.url, timeout=30) as client:
        for ev in client.events(job_id, reconnect=0.5):
            events.append({"event": ev.event, "data": json.dumps(ev.data), "id": ev.id})
            if stop.is_set() or (ev.event == "status" and ev.data.get("status") == "finished"):
                return


def test_compose_stack_survives_kill_partition_and_restart():
    """5 workers, a job over REST: a killed worker, a worker cut off for 10 s and a
    restarted coordinator still give every generation of every island; down leaves
    nothing behind."""
    t0 = time.monotonic()
    sh("make", "image", timeout=1800)
    build_s = time.monotonic() - t0
    print(f"images ready in {build_s:.0f} s")
    stack = Stack()
    events: list = []
    stop = threading.Event()
    try:
        stack.compose("up", "-d", "--scale", "island=5")
        stack.wait_health()
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            ws = httpx.get(stack.url + "/api/v1/workers", timeout=10).json()["data"]
            if sum(1 for w in ws if w["alive"] and w["state"] == "idle") >= 5:
                break
            time.sleep(0.5)
        spec = {
            "name": "e2e",
            "rooms": ["rect-01", "doors-04", "free-walls-02"],
            "islands": 3,
            "population": 60,
            "generations": 250,
            "seed": 3,
            "checkpoint_every": 5,
        }
        job_id = stack.submit(spec)
        follower = threading.Thread(target=follow, args=(stack, job_id, events, stop))
        follower.start()

        def island_at(gen):
            deadline = time.monotonic() + 180
            while time.monotonic() < deadline:
                j = stack.job(job_id)
                if all(i["generation"] >= gen for i in j["islands"]):
                    return j
                time.sleep(0.3)
            raise AssertionError(f"islands never reached generation {gen}: {j['islands']}")

        # 1. kill the worker container of island 0
        j = island_at(15)
        victim = j["islands"][0]["worker"]
        host = victim.split("-")[1]  # a worker id is w-<hostname>-<pid>-<rand>-<key print>
        sh("docker", "kill", host)
        deadline = time.monotonic() + 120
        while stack.job(job_id)["islands"][0]["worker"] == victim:
            assert time.monotonic() < deadline, "island 0 was never reassigned"
            time.sleep(0.3)

        # 2. cut island 1's worker off the network for 10 seconds
        host1 = stack.job(job_id)["islands"][1]["worker"].split("-")[1]
        network = f"{stack.project}_default"
        sh("docker", "network", "disconnect", network, host1)
        time.sleep(10)
        sh("docker", "network", "connect", network, host1)

        # 3. restart the coordinator container mid-job
        assert stack.job(job_id)["status"] == "running"
        sh("docker", "restart", stack.container("coordinator"))
        stack.wait_health()

        done = stack.wait_done(job_id, timeout=600)
        assert done["status"] == "finished", done
        gens = httpx.get(f"{stack.url}/api/v1/jobs/{job_id}/generations", timeout=60).json()
        for i in range(3):
            mine = sorted(g["generation"] for g in gens if g["island"] == i)
            assert mine == list(range(251)), (i, len(mine))
        stop.set()
        follower.join(timeout=60)
        kinds = {e.get("event") for e in events}
        assert {"generation", "status", "assignment"} <= kinds, kinds
        # Zenoh on the published port refuses a session without the stack's credentials
        plain = ZenohSettings(
            mode="client", connect=[f"tcp/127.0.0.1:{stack.zenoh_port}"], connect_timeout_ms=500
        )
        with pytest.raises(ZenohError):
            with open_session(plain):
                pass
        assert any(e.get("event") == "island" and '"lost"' in e.get("data", "") for e in events)
    finally:
        stop.set()
        stack.down("e2e-compose.log")
    label = f"label=com.docker.compose.project={stack.project}"
    assert sh("docker", "ps", "-aq", "--filter", label).stdout.strip() == ""
    assert sh("docker", "network", "ls", "-q", "--filter", label).stdout.strip() == ""
    assert sh("docker", "volume", "ls", "-q", "--filter", label).stdout.strip() == ""


def test_compose_stack_over_tls_runs_a_job(tmp_path):
    """`docker-compose.yml` with deploy/compose/tls.yml and certificates from
    make-certs.sh: the coordinator and a worker reach the router over TLS and a job
    finishes; plain tcp/ to the router's published port does not connect."""
    sh("make", "image", timeout=1800)
    certs = tmp_path / "tls"
    sh("deploy/compose/make-certs.sh", str(certs))
    stack = Stack(files=("docker-compose.yml", "deploy/compose/tls.yml"))
    stack.env.update(ISLANDGP_TLS_DIR=str(certs), ISLANDGP_TLS_USER=f"{os.getuid()}:{os.getgid()}")
    try:
        stack.compose("up", "-d", "--scale", "island=1")
        stack.wait_health()
        spec = {"rooms": ["rect-01"], "islands": 1, "population": 30, "generations": 15}
        done = stack.wait_done(stack.submit(spec), timeout=300)
        assert done["status"] == "finished", done
        assert done["islands"][0]["generation"] == 15
        plain = ZenohSettings(
            mode="client", connect=[f"tcp/127.0.0.1:{stack.zenoh_port}"], connect_timeout_ms=500
        )
        with pytest.raises(ZenohError):
            with open_session(plain):
                pass
    finally:
        stack.down("e2e-compose-tls.log")
    label = f"label=com.docker.compose.project={stack.project}"
    assert sh("docker", "ps", "-aq", "--filter", label).stdout.strip() == ""
