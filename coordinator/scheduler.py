"""Placing islands on workers: queued jobs, and islands of running jobs that lost theirs.

A queued job starts, oldest first, when enough idle workers are connected for all its
islands (one island per worker). Each island is sent as an `Assignment` query that the
worker must answer `accepted`. An island of a running job whose worker is gone (or says
it is idle while holding it, for longer than `idle_holder_timeout`) is assigned again,
resumed from the island's last stored checkpoint. The timeouts are
`CoordinatorSettings` fields, documented there.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import TYPE_CHECKING

from islandgp.common.settings import JobSpec
from islandgp.coordinator.settings import CoordinatorSettings
from islandgp.coordinator.store import Store
from islandgp.wire.keys import worker_assign_key
from islandgp.wire.messages import Assignment
from islandgp.wire.status import (
    ISLAND_HELD,
    ISLAND_NEEDS_WORKER,
    IslandStatus,
    JobStatus,
    WorkerState,
)

if TYPE_CHECKING:
    import zenoh

log = logging.getLogger(__name__)
ACCEPTED = b"accepted"


class Workers:
    """What the coordinator knows of its workers (fed by the service's ingest)."""

    def __init__(self) -> None:
        self.alive: dict[str, float] = {}  # worker -> time its token was seen
        self.state: dict[str, str] = {}
        self.idle_since: dict[str, float] = {}
        self.lock = threading.Lock()

    def seen(self, wid: str, alive: bool) -> None:
        with self.lock:
            if alive:
                self.alive[wid] = time.time()
                self.state.setdefault(wid, WorkerState.IDLE)
            else:
                self.alive.pop(wid, None)
                self.state.pop(wid, None)

    def set_state(self, wid: str, state: str) -> None:
        with self.lock:
            self.state[wid] = state
            if state == WorkerState.IDLE:
                self.idle_since[wid] = time.monotonic()
            else:
                self.idle_since.pop(wid, None)

    def idle_for(self, wid: str) -> float:
        """Seconds the worker has said it is idle (0 when it is not idle)."""
        with self.lock:
            if self.state.get(wid) != WorkerState.IDLE:
                return 0.0
            return time.monotonic() - self.idle_since.get(wid, time.monotonic())


class Scheduler:
    def __init__(self, settings: CoordinatorSettings, store: Store, workers: Workers):
        self.settings = settings
        self.store = store
        self.workers = workers
        self.session: zenoh.Session | None = None
        self.started_at = time.time()

    def idle_workers(self) -> list[str]:
        """Connected idle workers that hold no island, longest-connected first."""
        busy = self.store.workers_holding_islands()
        w = self.workers
        with w.lock:
            return [
                wid
                for wid in sorted(w.alive, key=w.alive.get)  # type: ignore[arg-type]
                if w.state.get(wid) == WorkerState.IDLE and wid not in busy
            ]

    def schedule(self) -> None:
        idle = self.idle_workers()
        self._replace_lost(idle)
        self._start_queued(idle)

    def _dropped(self, job_id: str, isl) -> bool:
        """The island's worker is gone, or idle for a while without having finished it."""
        wid = isl["worker"]
        if wid not in self.workers.alive:
            return time.time() - self.started_at >= self.settings.lost_grace
        if self.workers.idle_for(wid) <= self.settings.idle_holder_timeout:
            return False
        last = self.store.last_assigned_at(job_id, isl["island"])
        return last is None or time.time() - last >= self.settings.assignment_grace

    def _replace_lost(self, idle: list[str]) -> None:
        for job in self.store.jobs_with_status(JobStatus.RUNNING):
            for isl in self.store.islands(job["id"]):
                status = isl["status"]
                if status in ISLAND_HELD and self._dropped(job["id"], isl):
                    log.info(
                        "job %s island %d: worker %s dropped it",
                        job["id"],
                        isl["island"],
                        isl["worker"],
                    )
                    self.store.set_island(job["id"], isl["island"], status=IslandStatus.LOST)
                elif status not in ISLAND_NEEDS_WORKER:
                    continue
                if not idle:
                    continue
                ck = self.store.checkpoint(job["id"], isl["island"])
                if self.assign(job, isl["island"], idle[0], ck):
                    idle.pop(0)

    def _start_queued(self, idle: list[str]) -> None:
        for job in self.store.jobs_with_status(JobStatus.QUEUED):
            spec = JobSpec.model_validate_json(job["spec"])
            if len(idle) < spec.islands:
                return
            placed = []
            for i in range(spec.islands):
                while idle and not self.assign(job, i, idle[0], None):
                    idle.pop(0)
                if not idle:
                    break
                placed.append(idle.pop(0))
            if len(placed) != spec.islands:
                return
            self.store.set_job_status(job["id"], JobStatus.RUNNING)
            log.info("job %s started on %s", job["id"], ", ".join(placed))

    def assign(self, job, island: int, worker: str, checkpoint: tuple[int, bytes] | None) -> bool:
        """Send the island to the worker; True when it accepted."""
        gen, blob = checkpoint if checkpoint else (-1, None)
        a = Assignment(
            job=job["id"], island=island, spec=job["spec"], worker=worker, checkpoint=blob
        )
        ok = False
        assert self.session is not None
        for r in self.session.get(
            worker_assign_key(worker), payload=a.encode(), timeout=self.settings.assign_timeout
        ):
            if r.ok is not None and r.ok.payload.to_bytes() == ACCEPTED:
                ok = True
        if not ok:
            log.info(
                "job %s island %d: worker %s refused or did not answer", job["id"], island, worker
            )
            self.workers.set_state(worker, WorkerState.UNAVAILABLE)
            return False
        self.workers.set_state(worker, WorkerState.BUSY)
        self.store.assign(job["id"], island, worker, gen + 1)
        log.info(
            "job %s island %d: assigned to %s%s",
            job["id"],
            island,
            worker,
            f" from generation {gen + 1}" if blob else "",
        )
        return True
