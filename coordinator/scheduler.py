"""Placing islands on workers: queued jobs, and islands of running jobs that lost theirs.

A queued job starts, oldest first, when enough idle workers are connected for all its
islands (one island per worker: a worker of several slots is one worker process per
slot, so here a worker is a slot, and a host is what runs several). Until then each
pass gives every queued job its *placement*, why it waits ("needs 5 slots, 3 free on 2
workers (4 busy, 1 suspect)", workers meaning hosts), stored when it changes and
logged then. Each island is sent as an `Assignment` query that the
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
from islandgp.coordinator.config import CoordinatorSettings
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
from islandgp.wire.trust import (
    TrustError,
    new_id,
    new_secret,
    open_signed_by_worker,
    seal_assignment,
    seal_for,
)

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
        self.hosts: dict[str, str] = {}  # worker -> the host it is a slot of (from its state)
        self.lock = threading.Lock()

    def host(self, wid: str) -> str:
        """The host the worker is a slot of (a worker of one slot is its own host)."""
        return self.hosts.get(wid, wid)

    def slot_use(self) -> dict[str, dict[str, int]]:
        """Connected slots per host, busy or idle by what each last said."""
        out: dict[str, dict[str, int]] = {}
        with self.lock:
            for wid in self.alive:
                use = out.setdefault(self.hosts.get(wid, wid), {"busy": 0, "idle": 0})
                use["idle" if self.state.get(wid) == WorkerState.IDLE else "busy"] += 1
        return out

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
        assignment_key: bytes | None = None,
    ):
        """`cancel_island(job, island, assignment, secret)` tells one island to stop;
        `assignment_key`: the workers' enrolment key, which proves each assignment (None:
        Zenoh authenticates every session)."""
        self.settings = settings
        self.assignment_key = assignment_key
        self.store = store
        self.workers = workers
        self.cancel_island = cancel_island
        self.session: zenoh.Session | None = None
        self.started_at = time.time()
        self.wake_at: float | None = None  # a queued job may start then
        self.placements: dict[str, str] = {}  # queued job -> why it waits, as stored
        self._islands: dict[str, int] = {}  # queued job -> its islands
        self._holding: set[str] = set()  # workers holding an island, this pass
        # running islands' progress: (job, island) -> (assignment, first generation seen,
        # when, last generation seen, when): the deadlines of _stalled
        self._progress: dict[tuple[str, int], tuple[str, int, float, int, float]] = {}
        self._specs: dict[str, JobSpec] = {}  # running jobs' specs, parsed once

    def idle_workers(self) -> list[str]:
        """Connected idle workers that hold no island, longest-connected first."""
        self._holding = busy = self.store.workers_holding_islands()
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
        if self._stalled(job_id, isl):
            self.workers.resting[wid] = time.monotonic() + self.settings.refused_rest
            return True
        if self.workers.idle_for(wid) <= self.settings.idle_holder_timeout:
            return False
        last = self.store.last_assigned_at(job_id, isl["island"])
        return last is None or time.time() - last >= self.settings.assignment_grace

    def _stalled(self, job_id: str, isl) -> bool:
        """The island has made no new generation for longer than its progress deadline:
        progress_factor times the generation time observed in this assignment, within
        progress_floor..progress_cap, plus the job's start timeout before its first
        generation, and its sync timeout when it may be waiting for a neighbour (sync
        migration, more than one island). A worker that says it runs an island and
        computes nothing (or is stuck) does not hold it for ever."""
        if isl["status"] not in (IslandStatus.STARTING, IslandStatus.RUNNING):
            return False  # an assigned island that never starts: see _never_started
        key = (job_id, isl["island"])
        now = time.monotonic()
        aid, gen = isl["assignment"], isl["generation"]
        seen = self._progress.get(key)
        if seen is None or seen[0] != aid:
            self._progress[key] = (aid, gen, now, gen, now)  # first seen: the clock starts
            return False
        _, first_gen, first_at, last_gen, last_at = seen
        if gen > last_gen:
            self._progress[key] = (aid, first_gen, first_at, gen, now)
            return False
        spec = self._spec(job_id)
        s = self.settings
        # a sync island may wait up to sync_timeout for a neighbour; a lone island never
        # waits for anybody
        waits = spec.migration.mode == "sync" and spec.islands > 1
        extra = spec.migration.sync_timeout if waits else 0.0
        done = last_gen - first_gen
        if done <= 0:  # no generation seen from this assignment yet
            deadline = s.progress_floor + spec.migration.start_timeout + extra
        else:
            per = (last_at - first_at) / done
            deadline = min(s.progress_cap, max(s.progress_floor, s.progress_factor * per)) + extra
        if now - last_at <= deadline:
            return False
        log.warning(
            "job %s island %d: no new generation from worker %s for %.0f s (its deadline, "
            "at generation %d); it is given to another",
            job_id,
            isl["island"],
            isl["worker"],
            now - last_at,
            gen,
        )
        del self._progress[key]
        return True

    def _spec(self, job_id: str) -> JobSpec:
        if job_id not in self._specs:
            row = self.store.job(job_id)
            self._specs[job_id] = JobSpec.model_validate_json(row["spec"])  # type: ignore[index]
        return self._specs[job_id]

    def _replace_lost(self, idle: list[str]) -> None:
        running = self.store.jobs_with_status(JobStatus.RUNNING)
        ids = {job["id"] for job in running}
        for key in [k for k in self._progress if k[0] not in ids]:
            del self._progress[key]
        for job_id in [j for j in self._specs if j not in ids]:
            del self._specs[job_id]
        for job in running:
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
        islands; the others get their placement (why they wait). The job is claimed
        (queued -> running) before any island is sent, in one transaction, so a cancel
        either comes first (the job never starts) or finds it running (its islands are
        told to stop)."""
        queued = self.store.jobs_with_status(JobStatus.QUEUED)
        self._forget({job["id"] for job in queued})
        ahead: str | None = None  # the oldest job that waits: no later one overtakes it
        for job in queued:
            if time.time() - job["created_at"] < self.settings.start_grace:
                self.wake_at = job["created_at"] + self.settings.start_grace
                return  # too fresh: a cancel may be on its way (and the rest are fresher)
            if job["id"] not in self._islands:  # parsed once per job, not once per pass
                self._islands[job["id"]] = JobSpec.model_validate_json(job["spec"]).islands
            islands = self._islands[job["id"]]
            if ahead is not None or len(idle) < islands:
                why = self.placement(islands, idle)
                self._place(job["id"], f"behind {ahead} in the queue; {why}" if ahead else why)
                ahead = ahead or job["id"]
                continue
            if not self.store.start_job(job["id"]):
                continue  # cancelled in the meantime
            self.placements.pop(job["id"], None)
            placed = []
            for i in range(islands):
                while idle and not self.assign(job, i, idle[0], None):
                    idle.pop(0)
                if not idle:
                    break
                placed.append(idle.pop(0))
            log.info(
                "job %s started: %d of %d islands placed on %s",
                job["id"],
                len(placed),
                islands,
                ", ".join(placed) or "none",
            )
            if len(placed) != islands:
                return  # the others are placed as workers become idle

    def placement(self, need: int, idle: list[str]) -> str:
        """Why a job of `need` islands cannot start with these idle workers."""
        w = self.workers
        free = set(idle)
        now = time.monotonic()
        others = {"busy": 0, "suspect": 0, "resting": 0, "starting": 0}
        with w.lock:
            for wid in w.alive:
                if wid in free:
                    continue
                if wid in w.suspects:
                    others["suspect"] += 1
                elif w.resting.get(wid, 0.0) > now:
                    others["resting"] += 1
                elif w.state.get(wid) == WorkerState.BUSY or wid in self._holding:
                    others["busy"] += 1
                else:  # connected, not yet proven by a signed state
                    others["starting"] += 1
        return placement_text(need, len(idle), len({w.host(wid) for wid in idle}), others)

    def _place(self, job_id: str, why: str) -> None:
        """Store and log a queued job's placement when it changed."""
        if self.placements.get(job_id) == why:
            return
        self.placements[job_id] = why
        if self.store.set_placement(job_id, why):
            log.info("job %s queued: %s", job_id, why)

    def _forget(self, queued: set[str]) -> None:
        """Drop what was kept of jobs no longer queued."""
        for kept in (self.placements, self._islands):
            for job_id in [j for j in kept if j not in queued]:
                del kept[job_id]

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
                "job %s island %d: worker %s refused or did not answer; it rests %g s",
                job["id"],
                island,
                worker,
                self.settings.refused_rest,
            )
            self.workers.set_state(worker, WorkerState.UNAVAILABLE)
            self.workers.resting[worker] = time.monotonic() + self.settings.refused_rest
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
            worker_assign_key(worker),
            payload=seal_assignment(a.encode(), self.assignment_key),
            timeout=self.settings.assign_timeout,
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


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def placement_text(need: int, free: int, hosts: int, others: dict[str, int]) -> str:
    """Why a job waits, e.g. `needs 5 slots, 3 free on 2 workers (4 busy, 1 suspect)`:
    the slots it needs, the idle ones and the hosts they are on, and what the other
    connected slots are doing (`others`: label -> slots; none connected is said so)."""
    text = f"needs {_count(need, 'slot')}, {free} free"
    if free:
        text += f" on {_count(hosts, 'worker')}"
    notes = [f"{n} {label}" for label, n in others.items() if n]
    if not free and not notes:
        notes = ["no workers connected"]
    return text + (f" ({', '.join(notes)})" if notes else "")
