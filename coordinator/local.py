"""`islandgp run`: the whole service on this machine, for `make run`.

Starts a coordinator on loopback (SQLite file in the run folder, a fresh token), N
local workers, submits a job, prints the dashboard URL, shows live progress from the
SSE stream and ends with the best program and the pictures of its path. Ctrl-C (or
any error) stops every process it started.
"""

from __future__ import annotations

import json
import secrets
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
from islandgp.island.archipelago import free_ports
from islandgp.island.process import stop_processes

DEFAULT_JOB = {
    "name": "make run",
    "behaviour": "wall",
    "rooms": "learning",
    "islands": 5,
    "population": 100,
    "generations": 40,
    "seed": 1,
}


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def run_service(out: Path, workers: int, job: dict, watch) -> int:
    # Ctrl-C and SIGTERM both stop everything this started (even when started in the
    # background, where a shell may have set SIGINT to be ignored)
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    out.mkdir(parents=True, exist_ok=True)
    token = secrets.token_urlsafe(18)
    http_port, zenoh_port = free_ports(2)
    url = f"http://127.0.0.1:{http_port}"
    router = f"tcp/127.0.0.1:{zenoh_port}"
    exe = [sys.executable, "-m", "islandgp"]
    procs: list[subprocess.Popen] = []
    logs = out / "logs"
    logs.mkdir(exist_ok=True)

    def spawn(args, name):
        fh = open(logs / f"{name}.log", "w")  # noqa: SIM115
        p = subprocess.Popen(exe + args, stdout=fh, stderr=subprocess.STDOUT)
        fh.close()
        procs.append(p)
        return p

    try:
        coord = spawn(
            [
                "coordinator",
                "--port",
                str(http_port),
                "--db",
                str(out / "islandgp.db"),
                "--token",
                token,
                "--zenoh-listen",
                router,
            ],
            "coordinator",
        )
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(url + "/health", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if coord.poll() is not None or time.monotonic() > deadline:
                print((logs / "coordinator.log").read_text(), file=sys.stderr)
                return 1
            time.sleep(0.1)
        for i in range(workers):
            spawn(["worker", "--connect", router], f"worker-{i}")
        job = {**job, "islands": min(job.get("islands", workers), workers)}
        r = httpx.post(
            url + "/api/v1/jobs", json=job, timeout=30, headers={"Authorization": f"Bearer {token}"}
        )
        r.raise_for_status()
        job_id = r.json()["id"]
        (out / "job.json").write_text(json.dumps(job, indent=2) + "\n")
        print(f"dashboard: {url}/   (token for submitting: {token})")
        print(
            f"job {job_id}: {job['islands']} islands x {job['population']}, "
            f"{job['generations']} generations; Ctrl-C stops everything"
        )
        rc = watch(job_id, url, token)
        best = httpx.get(f"{url}/api/v1/jobs/{job_id}/best", timeout=60).json()
        (out / "best.txt").write_text(best["program"] + "\n")
        (out / "best.json").write_text(json.dumps(best, indent=2) + "\n")
        pictures = []
        for room in [r["room"] for r in best["rooms"]]:
            png = httpx.get(
                f"{url}/api/v1/jobs/{job_id}/best/render", params={"room": room}, timeout=60
            )
            path = out / "paths" / f"{room}.png"
            path.parent.mkdir(exist_ok=True)
            path.write_bytes(png.content)
            pictures.append(path)
        print(
            f"best program (score {best['score']:.2f}, {best['steps']} steps, island "
            f"{best['island']}) in {out / 'best.txt'}"
        )
        print(f"picture of its path: {pictures[0]} ({len(pictures)} rooms in {pictures[0].parent})")
        return rc
    except KeyboardInterrupt:
        print("\nstopping...", file=sys.stderr)
        return 130
    finally:
        stop_processes(list(reversed(procs)))  # workers first, the coordinator last
