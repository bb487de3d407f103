"""Run one island as a process: load the job's rooms, open Zenoh, run, close cleanly.

SIGTERM and SIGINT ask the island to stop after the generation in progress (it then
reports `cancelled`); the Zenoh session is always closed, so the process never hangs
on exit.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

from islandgp.common.gp.evolution import DrawShare
from islandgp.common.logs import island_context
from islandgp.common.settings import JobSpec
from islandgp.island.local_processes import stop_on_signals
from islandgp.island.runner import IslandRunner, IslandSummary
from islandgp.wire.session import ZenohSettings, open_session
from islandgp.wire.trust import Credentials


def run_island_process(
    spec: JobSpec,
    island: int,
    zenoh: ZenohSettings,
    job: str | None = None,
    resume: bytes | None = None,
    out: Path | None = None,
    worker: str | None = None,
    credentials: Credentials | None = None,
    share: DrawShare | None = None,
) -> IslandSummary:
    stop = threading.Event()
    stop_on_signals(stop)
    job = job or spec.job_id()
    with island_context(job, island), open_session(zenoh) as session:
        runner = IslandRunner(
            spec,
            island,
            session,
            job,
            resume=resume,
            worker=worker,
            stop=stop,
            credentials=credentials,
            share=share,
        )
        summary = runner.run()
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        history = [m.model_dump(mode="json") for m in runner.history]
        (out / f"island-{island}.history.json").write_text(json.dumps(history, indent=1))
        (out / f"island-{island}.checkpoint.bin").write_bytes(
            runner.engine.checkpoint(summary.final_state)
        )
    return summary
