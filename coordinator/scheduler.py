"""Placing islands on workers: queued jobs, and islands of running jobs that lost theirs.

A queued job starts, oldest first, when enough idle workers are connected for all its
islands (one island per worker). Each island is sent as an `Assignment` query that the
worker must accept with an answer signed by its key; the assignment carries a fresh
secret sealed to that key (see `islandgp.wire.trust`). An island of a running job whose
worker is gone (or says
it is idle while holding it, for longer than `idle_holder_timeout`) is assigned again,
resumed from the island's last stored checkpoint. The timeouts are
`CoordinatorSettings` fields, documented there.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from islandgp.common.settings import JobSpec
from islandgp.coordinator.settings import CoordinatorSettings
from islandgp.coordinator.store import Store
from islandgp.wire.keys import worker_assign_key
from islandgp.wire.messages import Assignment, AssignmentReply, MessageError
from islandgp.wire.status import (
    ISLAND_HELD,
    ISLAND_NEEDS_WORKER,
    IslandStatus,
    JobStatus,
    WorkerState,
)
from islandgp.wire.trust import TrustError, new_id, new_secret, open_signed_by_worker, seal_for

if TYPE_CHECKING:
    import zenoh

log = logging.getLogger(__name__)


class Workers:
    """What the coordinator knows of its workers (fed by the service's ingest)."""

    def __init__(self) -> None:
        self.alive: dict[str, float] = {}  # worker -> time its token was seen
        self.state: dict[str, str] = {}
        self.idle_since: dict[str, float] = {}
        self.keys: dict[str, bytes] = {}  # worker -> its public key (proven by its state)
        self.suspects: set[str] = set()  # workers that accepted an island and never ran it
        self.resting: dict[str, float] = {}  # worker -> until when it gets no assignment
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
    def __init__(
        self,
        settings: CoordinatorSettings,
        store: Store,
        workers: Workers,
        cancel_island: Callable[[str, int, str, bytes], None],
    ):
        """`cancel_island(job, island, assignment, secret)` tells one island to stop."""
        self.settings = settings
        self.store = store
        self.workers = workers
        self.cancel_island = cancel_island
        self.session: zenoh.Session | None = None
        self.started_at = time.time()
        self.wake_at: float | None = None  # a queued job may start then

    def idle_workers(self) -> list[str]:
        """Connected idle workers that hold no island, longest-connected first."""
        busy = self.store.workers_holding_islands()
        w = self.workers
        with w.lock:
            return [
                wid
                for wid in sorted(w.alive, key=w.alive.get)  # type: ignore[arg-type]
                if w.state.get(wid) == WorkerState.IDLE
                and wid not in busy
                and wid in w.keys
                and wid not in w.suspects
                and w.resting.get(wid, 0.0) <= time.monotonic()
            ]

    def schedule(self) -> None:
        idle = self.idle_workers()
        self._replace_lost(idle)
        self._start_queued(idle)

    def _never_started(self, job_id: str, isl) -> bool:
        """Assigned, accepted, and no signed word from the island since: a worker that
        takes islands and runs none (or one that died at once) does not hold it long."""
        if isl["status"] != IslandStatus.ASSIGNED:
            return False
        last = self.store.last_assigned_at(job_id, isl["island"])
        return last is not None and time.time() - last > self.settings.assignment_start_timeout

    def _dropped(self, job_id: str, isl) -> bool:
        """The island's worker is gone, or idle for a while without having finished it,
        or it never started it."""
        wid = isl["worker"]
        if self._never_started(job_id, isl):
            log.warning(
                "job %s island %d: worker %s accepted it and never started it; it gets no "
                "more islands",
                job_id,
                isl["island"],
                wid,
            )
            self.workers.suspects.add(wid)
            self.store.mark_suspect(wid)
            return True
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
                elif status not in ISLAND_NEEDS_WORKER and status != IslandStatus.QUEUED:
                    continue
                if not idle:
                    continue
                ck = self._resume_point(job["id"], isl["island"])
                self.assign(job, isl["island"], idle.pop(0), ck)

    def _resume_point(self, job_id: str, island: int) -> tuple[int, bytes] | None:
        """The island's last stored checkpoint, when every report up to it is stored too
        (a resume replays only what comes after it); else None: start it again."""
        ck = self.store.checkpoint(job_id, island)
        if ck is None:
            return None
        have = self.store.generation_numbers(job_id, island)
        if have[: ck[0] + 1] != list(range(ck[0] + 1)):
            log.warning(
                "job %s island %d: reports before checkpoint %d are missing; it starts again",
                job_id,
                island,
                ck[0],
            )
            return None
        return ck

    def _start_queued(self, idle: list[str]) -> None:
        """Start queued jobs, oldest first, while enough workers are idle for all their
        islands. The job is claimed (queued -> running) before any island is sent, in
        one transaction, so a cancel either comes first (the job never starts) or finds
        it running (its islands are told to stop)."""
        for job in self.store.jobs_with_status(JobStatus.QUEUED):
            if time.time() - job["created_at"] < self.settings.start_grace:
                self.wake_at = job["created_at"] + self.settings.start_grace
                return  # too fresh: a cancel may be on its way
            spec = JobSpec.model_validate_json(job["spec"])
            if len(idle) < spec.islands:
                return
            if not self.store.start_job(job["id"]):
                continue  # cancelled in the meantime
            placed = []
            for i in range(spec.islands):
                while idle and not self.assign(job, i, idle[0], None):
                    idle.pop(0)
                if not idle:
                    break
                placed.append(idle.pop(0))
            log.info(
                "job %s started: %d of %d islands placed on %s",
                job["id"],
                len(placed),
                spec.islands,
                ", ".join(placed) or "none",
            )
            if len(placed) != spec.islands:
                return  # the others are placed as workers become idle

    def assign(self, job, island: int, worker: str, checkpoint: tuple[int, bytes] | None) -> bool:
        """Send the island to the worker with a fresh assignment secret sealed to its key;
        True when the worker's signed answer accepts it and the job still runs."""
        gen, blob = checkpoint if checkpoint else (-1, None)
        key = self.workers.keys.get(worker)
        job_key = self.store.job_key(job["id"])
        if key is None or job_key is None or self.session is None:
            return False
        aid, secret = new_id(), new_secret()
        a = Assignment(
            job=job["id"],
            island=island,
            spec=job["spec"],
            worker=worker,
            assignment=aid,
            sealed_secret=seal_for(key, secret),
            sealed_job_key=seal_for(key, job_key),
            from_generation=gen + 1,
            checkpoint=blob,
        )
        if not self._accepted(worker, key, a):
            log.info(
                "job %s island %d: worker %s refused or did not answer", job["id"], island, worker
            )
            self.workers.set_state(worker, WorkerState.UNAVAILABLE)
            return False
        self.workers.set_state(worker, WorkerState.BUSY)
        if not self.store.assign(job["id"], island, worker, gen + 1, aid, secret):
            # cancelled while the island was on its way: the worker already took it
            self.cancel_island(job["id"], island, aid, secret)
            return True
        log.info(
            "job %s island %d: assigned to %s%s",
            job["id"],
            island,
            worker,
            f" from generation {gen + 1}" if blob else "",
        )
        return True

    def _accepted(self, worker: str, key: bytes, a: Assignment) -> bool:
        """The worker's signed answer accepts this very assignment."""
        assert self.session is not None
        for r in self.session.get(
            worker_assign_key(worker), payload=a.encode(), timeout=self.settings.assign_timeout
        ):
            if r.ok is None:
                continue
            try:
                env = open_signed_by_worker(r.ok.payload.to_bytes(), key)
                reply = AssignmentReply.decode(env.body)
            except (TrustError, MessageError):
                continue  # not from this worker
            if reply.worker == worker and reply.assignment == a.assignment:
                return reply.accepted
        return False
