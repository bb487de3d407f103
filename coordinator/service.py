"""The coordinator's engine room: its Zenoh session, ingest, and the life of jobs.

- Ingest: callbacks put stats, status, checkpoint and worker messages on a queue; one
  thread writes them to the store in batched transactions.
- Scheduling (`islandgp.coordinator.scheduler`): queued jobs start when enough idle
  workers are connected; islands whose worker is lost are assigned again.
- Fault tolerance: a worker whose liveliness token disappears (or whose island fails)
  has its island assigned again, resumed from the island's last stored checkpoint;
  replayed generations replace the stored ones. After a restart the coordinator asks
  workers for the history of running jobs' islands (backfill), so nothing published
  while it was down is lost.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import threading
import time
import uuid
from collections import Counter, OrderedDict
from collections.abc import Callable
from pathlib import Path
from typing import cast

import zenoh

from islandgp.common.codec import MAX_MESSAGE_BYTES
from islandgp.common.errors import IslandGPError
from islandgp.common.learning_protocol import study_protocol_warning
from islandgp.common.settings import JobSpec
from islandgp.coordinator.config import CoordinatorSettings
from islandgp.coordinator.gate import REFUSAL_LOG_EVERY, AssignmentInfo, Gate
from islandgp.coordinator.metrics import Metrics
from islandgp.coordinator.read_cache import ReadCache
from islandgp.coordinator.results import job_best
from islandgp.coordinator.scheduler import Scheduler, Workers
from islandgp.coordinator.store import Store
from islandgp.rooms.catalog import generated_area
from islandgp.rooms.learning import check_generated_area, grids_for
from islandgp.wire import keys
from islandgp.wire.keys import island_key, worker_key, worker_state_key
from islandgp.wire.messages import (
    ControlMessage,
    HistoryMessage,
    MessageError,
    WorkerStateMessage,
)
from islandgp.wire.session import open_session
from islandgp.wire.status import IslandStatus, JobStatus
from islandgp.wire.trust import (
    ENROL_ENV,
    Envelope,
    enrol_key_from_token,
    enrolled,
    new_secret,
    open_signed_by_worker,
    seal_hmac,
)

log = logging.getLogger(__name__)

WORKER_PRESENCE = "worker"  # inbox kinds beside the island channels
WORKER_STATE = "worker-state"
INGEST_BATCH = 2000  # messages per store transaction at most
INGEST_WAIT = 0.02  # seconds to gather a batch
RECANCEL_EVERY = 1.0  # seconds between repeats of a cancel to a job's late islands
BACKFILL_TIMEOUT = 5.0  # seconds to wait for workers' history answers
STOP_EVERY = 2.0  # seconds between stop orders to one superseded assignment
MAX_STATE_AGE = 300.0  # seconds a worker state's `at` may be from this clock (a replay
# of an old capture after a restart is refused; clocks may differ by less than this)
KEEP_WORKER_SEQS = 100_000  # workers whose last state seq is kept (an LRU)


# the largest message each channel takes, checked before it is read or queued
MAX_BYTES = {
    keys.STATS: 4 * 1024 * 1024,  # a report names at most two programs
    keys.STATUS: 4 * 1024 * 1024,
    keys.CHECKPOINTS: MAX_MESSAGE_BYTES // 2,  # a whole population
    WORKER_STATE: 64 * 1024,
}
INBOX_BYTES = 256 * 1024 * 1024  # what may wait for the ingest thread, at most
INBOX_ITEMS = 500_000


class Inbox:
    """The ingest queue, bounded in items and bytes: a flood of forgeries cannot grow
    the coordinator's memory without limit (an offer beyond the bounds is refused)."""

    def __init__(self, max_bytes: int = INBOX_BYTES, max_items: int = INBOX_ITEMS):
        self.max_bytes, self.max_items = max_bytes, max_items
        self._q: queue.Queue = queue.Queue()
        self._lock = threading.Lock()
        self.bytes = 0

    def offer(self, item: tuple[str, object], size: int) -> bool:
        with self._lock:
            if self.bytes + size > self.max_bytes or self._q.qsize() >= self.max_items:
                return False
            self.bytes += size
        self._q.put((item, size))
        return True

    def put(self, item: tuple[str, object]) -> None:
        """Queue an item that did not come from the network (never refused)."""
        self._q.put((item, 0))

    def _taken(self, entry: tuple[tuple[str, object], int]) -> tuple[str, object]:
        item, size = entry
        with self._lock:
            self.bytes -= size
        return item

    def get(self, timeout: float) -> tuple[str, object]:
        return self._taken(self._q.get(timeout=timeout))

    def get_nowait(self) -> tuple[str, object]:
        return self._taken(self._q.get_nowait())

    def qsize(self) -> int:
        return self._q.qsize()


ENROL_HINT = (
    f" (an anonymous worker: it gets no island; start workers with {ENROL_ENV}, the key "
    "the token gives (`islandgp run` and `make run` do), or the coordinator's own key)"
)


def enrolment_key(settings: CoordinatorSettings) -> bytes | None:
    """The key a worker must prove it holds before it gets an island: the operator's
    ISLANDGP_ENROL_KEY; else None when Zenoh authenticates every session (the worker
    password is the enrolment); else the key the API token gives, or without a token a
    fresh one; either is written to `<db>.enrol-key` (mode 0600) for the workers of this
    machine (ISLANDGP_ENROL_KEY=$(cat islandgp.db.enrol-key) islandgp worker ...)."""
    if settings.enrol_key is not None:
        return bytes.fromhex(settings.enrol_key)
    z = settings.zenoh
    if z.authenticates_clients or (z.mode != "router" and z.authenticated):
        return None
    key = enrol_key_from_token(settings.token) if settings.token is not None else new_secret()
    if settings.db != ":memory:":
        path = Path(settings.db + ".enrol-key")
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(fd, "w") as fh:
                fh.write(key.hex() + "\n")
            log.info("workers on this machine enrol with %s=$(cat %s)", ENROL_ENV, path)
        except OSError as exc:
            log.warning("cannot write the workers' enrolment key to %s: %s", path, exc)
    return key


def new_job_id() -> str:
    return "j" + uuid.uuid4().hex[:12]


class SubmitRefused(IslandGPError):
    """A job this coordinator will not take: over one of its limits (`kind` "limit"),
    rooms it cannot build ("rooms"), or a full queue ("queue"); `field` names the part
    of the spec at fault."""

    def __init__(self, kind: str, field: str, message: str):
        super().__init__(message)
        self.kind, self.field = kind, field


class Coordinator:
    def __init__(self, settings: CoordinatorSettings, store: Store, metrics: Metrics | None = None):
        self.settings = settings
        self.store = store
        self.metrics = metrics or Metrics()
        self.reads = ReadCache(store)
        self.inbox = Inbox()
        self.refused_early: Counter[tuple[str, str]] = Counter()  # before the gate
        self._early_lock = threading.Lock()
        self.stop = threading.Event()
        self.session: zenoh.Session | None = None
        self.decls: list = []
        self.workers = Workers()
        self.workers.keys.update(store.worker_keys())
        self.workers.suspects.update(store.suspects())
        self.enrol_key = enrolment_key(settings)  # None: Zenoh authentication enrols
        # assignments are proven with the enrolment key, or where Zenoh enrols, with the
        # key the token gives (for workers that hold it; see wire.trust)
        proof = self.enrol_key
        if proof is None and settings.token is not None:
            proof = enrol_key_from_token(settings.token)
        self.scheduler = Scheduler(
            settings, store, self.workers, self._control_island, assignment_key=proof
        )
        self.gate = Gate(store, self._stop_superseded, self._liar, on_late=self._late)
        self.liars: set[str] = set()  # assignments whose claims failed (acted on once)
        self.refused_workers: Counter[str] = Counter()  # worker messages without proof
        self.worker_seq: OrderedDict[str, int] = OrderedDict()  # last seq accepted, by worker
        self.refusals_logged: dict[str, float] = {}
        self.stopped: dict[str, float] = {}
        # heavy reads (evaluations, pictures) take a place here (see api.routes.jobs)
        self.heavy = threading.BoundedSemaphore(settings.limits.heavy_reads)
        self.ingested = 0
        self.threads: list[threading.Thread] = []
        self.wake = threading.Event()
        self.failures: dict[tuple[str, int], int] = {}
        self.recancelled: dict[str, float] = {}
        self.metrics.watch(self)

    # --- life -----------------------------------------------------------------------------

    def _queue(self, kind: str) -> Callable[[zenoh.Sample], None]:
        """A subscriber callback that puts a sample on the inbox, unless it is larger than
        its channel allows (refused unread: `oversized`) or the inbox is full (`overflow`:
        a flood; what an island published is backfilled from its worker later)."""
        limit = MAX_BYTES[kind]

        def put(smp: zenoh.Sample) -> None:
            size = len(smp.payload)
            if size > limit:
                self._refuse_early(kind, "oversized")
            elif not self.inbox.offer((kind, smp.payload.to_bytes()), size):
                self._refuse_early(kind, "overflow")

        return put

    def _refuse_early(self, kind: str, reason: str) -> None:
        """Count (and log, at most once a minute each) a message refused unread."""
        now = time.monotonic()
        with self._early_lock:
            self.refused_early[(kind, reason)] += 1
            n = self.refused_early[(kind, reason)]
            if now - self.refusals_logged.get(f"{kind}/{reason}", -REFUSAL_LOG_EVERY) < (
                REFUSAL_LOG_EVERY
            ):
                return
            self.refusals_logged[f"{kind}/{reason}"] = now
        log.warning("refused a %s message unread: %s; %d such so far", kind, reason, n)

    def start(self) -> None:
        self.session = s = open_session(self.settings.zenoh)
        self.scheduler.session = s
        for kind in (keys.STATS, keys.STATUS, keys.CHECKPOINTS):
            self.decls.append(s.declare_subscriber(island_key(keys.ANY, kind), self._queue(kind)))
        self.decls.append(s.declare_subscriber(worker_state_key(), self._queue(WORKER_STATE)))
        self.decls.append(
            s.liveliness().declare_subscriber(
                worker_key(),
                lambda smp: self.inbox.put(
                    (
                        WORKER_PRESENCE,
                        (keys.last_part(smp.key_expr), smp.kind == zenoh.SampleKind.PUT),
                    )
                ),
                history=True,
            )
        )
        for target in (self._ingest_loop, self._schedule_loop, self._audit_loop):
            t = threading.Thread(target=target, daemon=True, name=target.__name__)
            t.start()
            self.threads.append(t)
        # after a restart: fetch what running islands published while we were down
        threading.Thread(target=self._backfill_running, daemon=True).start()

    def close(self) -> None:
        self.stop.set()
        self.wake.set()
        for t in self.threads:
            t.join(timeout=10)
        for d in self.decls:
            try:
                d.undeclare()
            except Exception:
                pass
        self.decls = []
        if self.session is not None:
            self.session.close()
            self.session = None

    def healthy(self) -> dict:
        zenoh_ok = self.session is not None and not self.session.is_closed()
        return {"store": self.store.check(), "zenoh": zenoh_ok}

    # --- ingest ---------------------------------------------------------------------------

    def _ingest_loop(self) -> None:
        while not self.stop.is_set():
            try:
                first = self.inbox.get(timeout=0.2)
            except queue.Empty:
                continue
            items = [first]
            deadline = time.monotonic() + INGEST_WAIT
            while len(items) < INGEST_BATCH and time.monotonic() < deadline:
                try:
                    items.append(self.inbox.get_nowait())
                except queue.Empty:
                    time.sleep(0.001)
            try:
                self.ingest(items)
            except Exception:  # keep ingesting whatever one bad batch did
                log.exception("ingest error")

    def ingest(self, items: list[tuple[str, object]]) -> None:
        """Admit a batch of inbox items through the gate, store the island messages in one
        transaction, and act on what changed."""
        island_msgs: dict[str, list[dict]] = {keys.STATS: [], keys.STATUS: [], keys.CHECKPOINTS: []}
        for kind, blob in items:
            if kind in island_msgs:
                admitted = self.gate.admit(kind, blob)  # type: ignore[arg-type]
                if admitted is not None:
                    island_msgs[kind].append(admitted)
            elif kind == WORKER_PRESENCE:
                wid, alive = cast(tuple[str, bool], blob)
                self._worker_presence(wid, alive)
            elif kind == WORKER_STATE:
                self._worker_state(cast(bytes, blob))
        reports, statuses = island_msgs[keys.STATS], island_msgs[keys.STATUS]
        if reports or statuses or island_msgs[keys.CHECKPOINTS]:
            self.ingested += self.store.ingest(reports, statuses, island_msgs[keys.CHECKPOINTS])
            now = time.time()
            for r in reports:
                if r.get("sent_at"):
                    self.metrics.ingest_lag.observe(max(0.0, now - r["sent_at"]))
        self._recancel({r["job"] for r in reports})
        # a finished island's last report may come after its status (they travel on
        # separate subscriptions): check completion on either
        for job in {s["job"] for s in statuses} | {r["job"] for r in reports}:
            self._after_status(job)

    def _worker_state(self, blob: bytes) -> None:
        """A worker's signed state; its public key is learnt here, once, and must be the
        one its id names. Its seq must be above the last one accepted from that worker
        and its `at` within MAX_STATE_AGE of this clock: a captured state, replayed, is
        refused (`replayed`, `stale`)."""
        try:
            ws = WorkerStateMessage.decode(Envelope.decode(blob).body)
            env = open_signed_by_worker(blob, ws.public_key)
        except MessageError:
            self._refuse_worker("unsigned")
            return
        known = self.workers.keys.get(ws.worker)
        if env.signer != ws.worker or (known is not None and known != ws.public_key):
            self._refuse_worker("signer", ws.worker)
            return
        if (
            known is None
            and self.enrol_key is not None
            and not enrolled(self.enrol_key, ws.worker, ws.public_key, ws.enrolment)
        ):
            self._refuse_worker("not_enrolled", ws.worker)
            return
        last = self.worker_seq.get(ws.worker)
        if last is not None and ws.seq <= last:
            self._refuse_worker("replayed", ws.worker)  # a captured state, sent again
            return
        if not abs(time.time() - ws.at) <= MAX_STATE_AGE:
            self._refuse_worker("stale", ws.worker)  # made long ago (or far ahead)
            return
        self.worker_seq[ws.worker] = ws.seq
        self.worker_seq.move_to_end(ws.worker)
        while len(self.worker_seq) > KEEP_WORKER_SEQS:
            self.worker_seq.popitem(last=False)
        if known is None:
            self.workers.keys[ws.worker] = ws.public_key
            self.store.worker_seen(ws.worker, True)
            self.store.set_worker_key(ws.worker, ws.public_key)
        host = ws.host or ws.worker
        self.workers.hosts[ws.worker] = host
        self.workers.set_state(ws.worker, ws.state)
        self.store.set_worker(
            ws.worker, ws.state, ws.job, ws.island, (host, ws.slot, ws.slots, ws.threads)
        )
        self.wake.set()

    def _refuse_worker(self, reason: str, worker: str = "") -> None:
        """Count a worker state without a valid proof; log the first of each reason, then
        at most once a minute."""
        self.refused_workers[reason] += 1
        now = time.monotonic()
        if now - self.refusals_logged.get(reason, -REFUSAL_LOG_EVERY) >= REFUSAL_LOG_EVERY:
            self.refusals_logged[reason] = now
            log.warning(
                "refused a worker state: %s%s; %d such so far%s",
                reason,
                f" (claims to be {worker})" if worker else "",
                self.refused_workers[reason],
                ENROL_HINT if reason == "not_enrolled" else "",
            )

    def _recancel(self, jobs: set[str]) -> None:
        """An island still reporting for a cancelled job missed the cancel (it may not have
        been subscribed yet): say it again, at most once a second per job."""
        for job in jobs:
            row = self.store.job(job)
            if row is not None and row["status"] == JobStatus.CANCELLED:
                if time.monotonic() - self.recancelled.get(job, 0.0) > RECANCEL_EVERY:
                    self.recancelled[job] = time.monotonic()
                    self._cancel_islands(job)

    def _worker_presence(self, wid: str, alive: bool) -> None:
        self.store.worker_seen(wid, alive)
        self.workers.seen(wid, alive)
        if alive:
            log.info("worker %s connected", wid)
            # a worker that comes back (after its or our outage) may hold reports we missed
            threading.Thread(target=self._backfill_running, args=(1.0,), daemon=True).start()
        else:
            log.info("worker %s gone", wid)
            for job in self.store.jobs_with_status(JobStatus.RUNNING):
                for isl in self.store.islands(job["id"]):
                    if isl["worker"] == wid and isl["status"] != IslandStatus.FINISHED:
                        self.store.lose_island(job["id"], isl["island"], wid, "worker lost")
                        log.info(
                            "job %s island %d: lost with worker %s", job["id"], isl["island"], wid
                        )
        self.wake.set()

    def _after_status(self, job_id: str) -> None:
        job = self.store.job(job_id)
        if job is None or job["status"] != JobStatus.RUNNING:
            return
        islands = self.store.islands(job_id)
        spec = JobSpec.model_validate_json(job["spec"])
        for isl in islands:
            if isl["status"] in (IslandStatus.FAILED, IslandStatus.CANCELLED) and isl["worker"]:
                self.store.end_assignment(job_id, isl["island"], isl["worker"], isl["status"])
                n = self.failures.get((job_id, isl["island"]), 0) + 1
                self.failures[(job_id, isl["island"])] = n
                if isl["status"] == IslandStatus.FAILED and n >= self.settings.max_island_failures:
                    error = f"island {isl['island']}: {isl['error']}"
                    self.store.set_job_status(job_id, JobStatus.FAILED, error=error)
                    log.warning("job %s failed: %s", job_id, error)
                    self._cancel_islands(job_id)
                    return
        if all(i["status"] == IslandStatus.FINISHED for i in islands):
            self._finish(job_id, spec)
        self.wake.set()

    def _finish(self, job_id: str, spec: JobSpec) -> None:
        want = list(range(spec.generations + 1))
        missing = [
            i for i in range(spec.islands) if self.store.generation_numbers(job_id, i) != want
        ]
        if missing:
            return  # the audit backfills quiet islands and completes it
        best = job_best(self.store, job_id, spec, held_out=True)
        self.store.set_job_status(job_id, JobStatus.FINISHED, best=best)
        for isl in self.store.islands(job_id):
            if isl["worker"]:
                self.store.end_assignment(
                    job_id, isl["island"], isl["worker"], IslandStatus.FINISHED
                )
        log.info("job %s finished", job_id)

    # --- backfill -------------------------------------------------------------------------

    def backfill(self, job_id: str) -> int:
        """Ask workers for the reports they keep of this job's islands; store them."""
        if self.session is None:
            return 0
        items: list[tuple[str, object]] = []
        for r in self.session.get(island_key(job_id, keys.HISTORY), timeout=BACKFILL_TIMEOUT):
            if r.ok is None:
                continue
            try:
                h = HistoryMessage.decode(r.ok.payload.to_bytes())
            except MessageError:
                continue
            items += [(keys.STATS, b) for b in h.reports]
            if h.status:
                items.append((keys.STATUS, h.status))
            if h.checkpoint:
                items.append((keys.CHECKPOINTS, h.checkpoint))
        if items:
            log.info("job %s: backfilled %d messages", job_id, len(items))
            self.ingest(items)
        return len(items)

    def _backfill_running(self, delay: float = 0.5) -> None:
        """Backfill every running job and check whether it is complete (after a restart,
        when a worker comes back, and every few seconds)."""
        time.sleep(delay)
        for job in self.store.jobs_with_status(JobStatus.RUNNING):
            self._recheck(job["id"], "backfill")

    def _recheck(self, job_id: str, what: str) -> None:
        """Backfill one running job and see whether it is complete; a failure is logged
        (the next audit tries again)."""
        try:
            self.backfill(job_id)
            self._after_status(job_id)
        except Exception as exc:
            log.warning("%s of %s failed: %s", what, job_id, exc)

    def _audit_loop(self) -> None:
        """Every few seconds, backfill running jobs whose islands went quiet: reports
        published while this coordinator (or its router) was down are fetched from the
        workers, and a job whose last status was lost still completes."""
        while not self.stop.wait(self.settings.audit_interval):
            quiet = time.time() - self.settings.audit_interval
            for job in self.store.jobs_with_status(JobStatus.RUNNING):
                islands = self.store.islands(job["id"])
                if any((i["updated_at"] or 0) < quiet for i in islands):
                    self._recheck(job["id"], "audit")

    # --- scheduling -----------------------------------------------------------------------

    def _schedule_loop(self) -> None:
        while not self.stop.is_set():
            wait = self.settings.schedule_interval
            if self.scheduler.wake_at is not None:
                wait = max(0.0, min(wait, self.scheduler.wake_at - time.time()))
                self.scheduler.wake_at = None
            self.wake.wait(wait)
            self.wake.clear()
            if self.stop.is_set():
                return
            try:
                self.scheduler.schedule()
            except Exception:
                log.exception("scheduling error")

    # --- user actions ---------------------------------------------------------------------

    def _control_island(
        self, job_id: str, island: int, aid: str, secret: bytes, action: str = "cancel"
    ) -> None:
        """Tell one island (the holder of assignment `aid`) to stop, signed with its secret."""
        if self.session is None:
            return
        msg = ControlMessage(job=job_id, island=island, action=action, at=time.time())  # type: ignore[arg-type]
        # ahead of data on every link (and never dropped): a flood of reports or forgeries
        # on the same links does not delay a cancel
        self.session.put(
            island_key(job_id, keys.CONTROL, island),
            seal_hmac(secret, aid, msg.encode()),
            priority=zenoh.Priority.REAL_TIME,
            congestion_control=zenoh.CongestionControl.BLOCK,
            express=True,
        )

    def _cancel_islands(self, job_id: str) -> None:
        """Tell every island of the job to stop (each current assignment, signed)."""
        for isl in self.store.islands(job_id):
            if isl["assignment"]:
                a = self.gate.assignment(isl["assignment"])
                if a is not None:
                    self._control_island(job_id, a.island, a.aid, a.secret)

    def _stop_superseded(self, a: AssignmentInfo) -> None:
        """A worker still runs an island that was given to another: tell it to stop (at
        most every few seconds per assignment)."""
        now = time.monotonic()
        if now - self.stopped.get(a.aid, 0.0) < STOP_EVERY:
            return
        self.stopped[a.aid] = now
        log.info("job %s island %d: told worker %s (superseded) to stop", a.job, a.island, a.worker)
        self._control_island(a.job, a.island, a.aid, a.secret, "stop")

    def _late(self, a: AssignmentInfo) -> None:
        """A proven message of an assignment whose job is no longer running: an island of
        a cancelled job still runs (it missed every cancel so far): say it again, to
        that very assignment, at most once a second each, until it stops (its silence
        is the answer)."""
        now = time.monotonic()
        if now - self.recancelled.get(a.aid, 0.0) <= RECANCEL_EVERY:
            return
        row = self.store.job(a.job)
        if row is not None and row["status"] == JobStatus.CANCELLED:
            self.recancelled[a.aid] = now
            self._control_island(a.job, a.island, a.aid, a.secret)

    def _liar(self, a: AssignmentInfo, detail: str) -> None:
        """An assignment claimed figures its programs do not score: its worker gets no
        more islands, and the island, when it still holds it, is given to another
        (resumed from its last checkpoint, whose champion the gate checked too)."""
        if a.aid in self.liars:
            return
        self.liars.add(a.aid)
        log.warning(
            "job %s island %d: worker %s claimed a result it did not compute (%s); it gets "
            "no more islands",
            a.job,
            a.island,
            a.worker,
            detail,
        )
        self.workers.suspects.add(a.worker)
        self.store.mark_suspect(a.worker)
        rows = self.store.islands(a.job)
        if a.island < len(rows) and rows[a.island]["assignment"] == a.aid:
            self.store.lose_island(a.job, a.island, a.worker, "claimed a score it did not earn")
        self._control_island(a.job, a.island, a.aid, a.secret, "stop")
        self.wake.set()

    @staticmethod
    def spec_warnings(spec: JobSpec) -> list[str]:
        """What a spec chose without saying so (the answer to its submit says it): rooms
        named and no learning settings run the study's protocol."""
        words = study_protocol_warning(spec)
        return [words] if words is not None else []

    def submit(self, spec: JobSpec) -> str:
        """Store a job (validated by the caller) and wake the scheduler; its id. Checks
        this coordinator's limits first, the rooms' count before any is built (a
        thousand large generated rooms would cost minutes of CPU), then builds them
        (SubmitRefused names the fault)."""
        limits = self.settings.limits
        for field, value, limit in (
            ("islands", spec.islands, limits.max_islands),
            ("population", spec.population, limits.max_population),
            ("generations", spec.generations, limits.max_generations),
        ):
            if value > limit:
                raise SubmitRefused(
                    "limit", field, f"{field} {value} is over this coordinator's limit of {limit}"
                )
        data = spec.model_dump(mode="json")
        if len(json.dumps(data)) > limits.max_spec_bytes:
            raise SubmitRefused(
                "limit", "spec", f"the job spec is over {limits.max_spec_bytes} bytes"
            )
        try:
            check_generated_area(spec)
        except IslandGPError as exc:
            raise SubmitRefused("limit", "rooms", str(exc)) from None
        for what, rooms in (
            ("rooms", spec.rooms),
            ("learning.validation", spec.learning.validation),
            ("learning.test", spec.learning.test),
            ("learning.pick_with", spec.learning.pick_with),
        ):
            try:
                planned, _ = generated_area(rooms, spec.learning.draw)
            except IslandGPError:
                continue  # named below, where the rooms are resolved
            if planned > limits.max_rooms:
                raise SubmitRefused(
                    "limit",
                    "rooms",
                    f"{what}: {planned} rooms, over the limit of {limits.max_rooms}",
                )
        try:
            grids = grids_for(spec, allow_paths=False)
        except IslandGPError as exc:
            raise SubmitRefused("rooms", "rooms", str(exc)) from None
        if len(grids) > limits.max_rooms:
            raise SubmitRefused(
                "limit", "rooms", f"{len(grids)} rooms, over the limit of {limits.max_rooms}"
            )
        if self.store.count_jobs(JobStatus.QUEUED) >= limits.max_queued_jobs:
            raise SubmitRefused(
                "queue", "", f"{limits.max_queued_jobs} jobs are already queued; try later"
            )
        job_id = new_job_id()
        self.store.add_job(job_id, spec.name, data, spec.islands, new_secret())
        self.wake.set()
        return job_id

    def cancel(self, job_id: str) -> bool:
        """Cancel a job that has not ended; False when it had."""
        if not self.store.cancel_job(job_id):
            return False
        log.info("job %s cancelled", job_id)
        for _ in range(3):  # islands check for it every generation; repeat to be sure
            self._cancel_islands(job_id)
        self.wake.set()
        return True
