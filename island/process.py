"""Run one island as a process: load the job's rooms, open Zenoh, run, close cleanly.

SIGTERM and SIGINT ask the island to stop after the generation in progress (it then
reports `cancelled`); the Zenoh session is always closed, so the process never hangs
on exit.
"""

from __future__ import annotations

import json
import signal
import threading
from pathlib import Path

from islandgp.common.room import build_grid
from islandgp.common.roomsets import resolve_rooms
from islandgp.common.settings import JobSpec, ZenohSettings
from islandgp.island.runner import IslandRunner
from islandgp.wire.session import open_session


def stop_processes(procs, timeout: float = 20.0) -> None:
    """SIGTERM every process still running (they stop cleanly), then SIGKILL any that
    has not exited within `timeout` seconds."""
    import subprocess

    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def load_grids(spec: JobSpec, allow_paths: bool = True):
    grids = [build_grid(r, spec.world) for r in resolve_rooms(spec.rooms, allow_paths=allow_paths)]
    for g in grids:
        g.targets(spec.behaviour)
    return grids


def install_stop_handlers(stop: threading.Event) -> None:
    def handler(signum, frame):
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


def run_island_process(
    spec: JobSpec,
    island: int,
    zenoh: ZenohSettings,
    job: str | None = None,
    resume: bytes | None = None,
    out: Path | None = None,
    worker: str | None = None,
) -> dict:
    stop = threading.Event()
    install_stop_handlers(stop)
    grids = load_grids(spec)
    job = job or spec.job_id()
    with open_session(zenoh) as session:
        runner = IslandRunner(
            spec, island, session, job, grids, resume=resume, worker=worker, stop=stop
        )
        summary = runner.run()
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / f"island-{island}.history.json").write_text(json.dumps(runner.history, indent=1))
        (out / f"island-{island}.checkpoint.bin").write_bytes(
            runner.engine.checkpoint(summary["final_state"])
        )
    return summary
