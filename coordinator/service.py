"""The coordinator's engine room: Zenoh session, ingest, scheduling, fault tolerance.

- Ingest: callbacks put stats, status and checkpoint messages of every job on a queue;
  one thread writes them to the store in batched transactions.
- Scheduling: queued jobs start, oldest first, when enough idle workers are connected
  for all their islands (one island per worker); each island is sent as an
  `Assignment` query that the worker must accept.
- Fault tolerance: a worker whose liveliness token disappears (or whose island fails)
  has its island assigned again to an idle worker, resumed from the island's last
  stored checkpoint; replayed generations replace the stored ones. After a restart the
  coordinator asks workers for the history of running jobs' islands (backfill), so
  nothing published while it was down is lost.
"""

from __future__ import annotations

import queue
import threading
import time
import uuid

import msgpack
import zenoh
from islandgp.common.settings import JobSpec
from islandgp.coordinator.read_cache import ReadCache
from islandgp.coordinator.settings import CoordinatorSettings
from islandgp.coordinator.store import Store
from islandgp.wire.messages import (
    Assignment,
    CheckpointMessage,
    GenerationMessage,
    IslandStatus,
    MessageError,
)
from islandgp.wire.session import open_session

ACTIVE = ("queued", "running")
REASSIGN = ("lost", "failed", "cancelled")


def new_job_id() -> str:
    return "j" + uuid.uuid4().hex[:12]


class Coordinator:
    def __init__(self, settings: CoordinatorSettings, store: Store):
        self.settings = settings
        self.store = store
        self.reads = ReadCache(store)
        self.inbox: queue.Queue = queue.Queue()
        self.stop = threading.Event()
        self.session = None
        self.decls: list = []
        self.alive: dict[str, float] = {}  # worker -> time its token was seen
        self.worker_state: dict[str, str] = {}
        self.started_at = time.time()
        self.ingested = 0
        self.threads: list[threading.Thread] = []
        self.wake = threading.Event()
        self.failures: dict[tuple[str, int], int] = {}
        self.idle_since: dict[str, float] = {}
        self.recancelled: dict[str, float] = {}

    # --- life -----------------------------------------------------------------------------

    def start(self) -> None:
        self.session = open_session(self.settings.zenoh)
        s = self.session
        for kind in ("stats", "status", "checkpoints"):
            self.decls.append(
                s.declare_subscriber(
                    f"islandgp/*/{kind}/*",
                    lambda smp, kind=kind: self.inbox.put((kind, smp.payload.to_bytes())),
                )
            )
        self.decls.append(
            s.declare_subscriber(
                "islandgp/workers/*/state",
                lambda smp: self.inbox.put(("worker-state", smp.payload.to_bytes())),
            )
        )
        self.decls.append(
            s.liveliness().declare_subscriber(
                "islandgp/workers/*",
                lambda smp: self.inbox.put(
                    (
                        "worker",
                        (str(smp.key_expr).rsplit("/", 1)[-1], smp.kind == zenoh.SampleKind.PUT),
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
        try:
            self.store.read("SELECT 1")
            store_ok = True
        except Exception:
            store_ok = False
        return {"store": store_ok, "zenoh": zenoh_ok}

    # --- ingest ---------------------------------------------------------------------------

    def _ingest_loop(self) -> None:
        while not self.stop.is_set():
            try:
                first = self.inbox.get(timeout=0.2)
            except queue.Empty:
                continue
            items = [first]
            deadline = time.monotonic() + 0.02
            while len(items) < 2000 and time.monotonic() < deadline:
                try:
                    items.append(self.inbox.get_nowait())
                except queue.Empty:
                    time.sleep(0.001)
            try:
                self.ingest(items)
            except Exception as exc:  # keep ingesting whatever one bad batch did
                print(f"coordinator: ingest error: {type(exc).__name__}: {exc}", flush=True)

    def ingest(self, items: list[tuple[str, object]]) -> None:
        reports, statuses, checkpoints = [], [], []
        known: dict[str, bool] = {}

        def job_known(job: str) -> bool:
            if job not in known:
                known[job] = self.store.job(job) is not None
            return known[job]

        for kind, blob in items:
            try:
                if kind == "stats":
                    m = GenerationMessage.decode(blob)
                    if job_known(m.job):
                        reports.append(m.model_dump())
                elif kind == "status":
                    st = IslandStatus.decode(blob)
                    if job_known(st.job):
                        statuses.append(st.model_dump())
                elif kind == "checkpoints":
                    c = CheckpointMessage.decode(blob)
                    if job_known(c.job):
                        checkpoints.append(c.model_dump())
                elif kind == "worker":
                    wid, alive = blob
                    self._worker_presence(wid, alive)
                elif kind == "worker-state":
                    msg = msgpack.unpackb(blob, raw=False)
                    self.worker_state[msg["worker"]] = msg["state"]
                    if msg["state"] == "idle":
                        self.idle_since[msg["worker"]] = time.monotonic()
                    self.store.set_worker(
                        msg["worker"], msg["state"], msg.get("job"), msg.get("island")
                    )
                    self.wake.set()
            except (MessageError, ValueError, KeyError, TypeError):
                continue
        if reports or statuses or checkpoints:
            self.ingested += self.store.ingest(reports, statuses, checkpoints)
        # an island still reporting for a cancelled job missed the cancel (it may not
        # have been subscribed yet): say it again, at most once a second per job
        for job in {r["job"] for r in reports}:
            row = self.store.job(job)
            if row is not None and row["status"] == "cancelled":
                if time.monotonic() - self.recancelled.get(job, 0.0) > 1.0:
                    self.recancelled[job] = time.monotonic()
                    self._control(job, {"cancel": True})
        jobs = {s["job"] for s in statuses}
        for job in jobs:
            self._after_status(job)

    def _worker_presence(self, wid: str, alive: bool) -> None:
        self.store.worker_seen(wid, alive)
        if alive:
            self.alive[wid] = time.time()
            self.worker_state.setdefault(wid, "idle")
            # a worker that comes back (after its or our outage) may hold reports we missed
            threading.Thread(target=self._backfill_running, args=(1.0,), daemon=True).start()
        else:
            self.alive.pop(wid, None)
            self.worker_state.pop(wid, None)
            for job in self.store.read("SELECT id FROM jobs WHERE status = 'running'"):
                for isl in self.store.islands(job["id"]):
                    if isl["worker"] == wid and isl["status"] not in ("finished",):
                        self.store.end_assignment(job["id"], isl["island"], wid, "worker lost")
                        self.store.set_island(job["id"], isl["island"], status="lost")
                        self.store.write(
                            lambda db, j=job["id"], i=isl["island"]: Store.event(
                                db,
                                j,
                                "island",
                                {"job": j, "island": i, "state": "lost", "worker": wid},
                            )
                        )
        self.wake.set()

    def _after_status(self, job_id: str) -> None:
        job = self.store.job(job_id)
        if job is None or job["status"] != "running":
            return
        islands = self.store.islands(job_id)
        spec = JobSpec.model_validate_json(job["spec"])
        for isl in islands:
            if isl["status"] in ("failed", "cancelled") and isl["worker"]:
                self.store.end_assignment(job_id, isl["island"], isl["worker"], isl["status"])
                n = self.failures.get((job_id, isl["island"]), 0) + 1
                self.failures[(job_id, isl["island"])] = n
                if isl["status"] == "failed" and n >= 3:
                    self.store.set_job_status(
                        job_id, "failed", error=f"island {isl['island']}: {isl['error']}"
                    )
                    self._control(job_id, {"cancel": True})
                    return
        if all(i["status"] == "finished" for i in islands):
            self._finish(job_id, spec)
        self.wake.set()

    def _finish(self, job_id: str, spec: JobSpec) -> None:
        want = list(range(spec.generations + 1))
        missing = [
            i for i in range(spec.islands) if self.store.generation_numbers(job_id, i) != want
        ]
        if missing:
            self.backfill(job_id)
            missing = [
                i for i in range(spec.islands) if self.store.generation_numbers(job_id, i) != want
            ]
            if missing:
                return  # the next status or backfill completes it
        from islandgp.coordinator.results import job_best

        best = job_best(self.store, job_id, spec)
        self.store.set_job_status(job_id, "finished", best=best)
        for isl in self.store.islands(job_id):
            if isl["worker"]:
                self.store.end_assignment(job_id, isl["island"], isl["worker"], "finished")

    # --- backfill -------------------------------------------------------------------------

    def backfill(self, job_id: str) -> int:
        """Ask workers for the reports they keep of this job's islands; store them."""
        if self.session is None:
            return 0
        items = []
        for r in self.session.get(f"islandgp/{job_id}/history/*", timeout=5):
            if r.ok is None:
                continue
            try:
                h = msgpack.unpackb(r.ok.payload.to_bytes(), raw=False)
            except Exception:
                continue
            items += [("stats", b) for b in h.get("reports", [])]
            if h.get("status"):
                items.append(("status", h["status"]))
            if h.get("checkpoint"):
                items.append(("checkpoints", h["checkpoint"]))
        if items:
            self.ingest(items)
        return len(items)

    def _backfill_running(self, delay: float = 0.5) -> None:
        """Backfill every running job and check whether it is complete (after a restart,
        when a worker comes back, and every few seconds)."""
        time.sleep(delay)
        for job in self.store.read("SELECT id FROM jobs WHERE status = 'running'"):
            self._recheck(job["id"], "backfill")

    def _recheck(self, job_id: str, what: str) -> None:
        """Backfill one running job and see whether it is complete; a failure is logged
        (the next audit tries again)."""
        try:
            self.backfill(job_id)
            self._after_status(job_id)
        except Exception as exc:
            print(f"coordinator: {what} of {job_id} failed: {exc}", flush=True)

    def _audit_loop(self) -> None:
        """Every few seconds, backfill running jobs whose islands went quiet: reports
        published while this coordinator (or its router) was down are fetched from the
        workers, and a job whose last status was lost still completes."""
        while not self.stop.wait(self.settings.audit_interval):
            quiet = time.time() - self.settings.audit_interval
            for job in self.store.read("SELECT id FROM jobs WHERE status = 'running'"):
                islands = self.store.islands(job["id"])
                if any((i["updated_at"] or 0) < quiet for i in islands):
                    self._recheck(job["id"], "audit")

    # --- scheduling -----------------------------------------------------------------------

    def _schedule_loop(self) -> None:
        while not self.stop.is_set():
            self.wake.wait(self.settings.schedule_interval)
            self.wake.clear()
            if self.stop.is_set():
                return
            try:
                self.schedule()
            except Exception as exc:
                print(f"coordinator: scheduling error: {type(exc).__name__}: {exc}", flush=True)

    def idle_workers(self) -> list[str]:
        busy = {
            r["worker"]
            for r in self.store.read(
                "SELECT i.worker FROM islands i JOIN jobs j ON j.id = i.job "
                "WHERE j.status = 'running' AND i.status IN ('assigned', 'starting', 'running')"
            )
        }
        return [
            w
            for w in sorted(self.alive, key=self.alive.get)
            if self.worker_state.get(w) == "idle" and w not in busy
        ]

    def schedule(self) -> None:
        idle = self.idle_workers()
        in_grace = time.time() - self.started_at < self.settings.lost_grace
        # 1. islands of running jobs that lost their worker
        for job in self.store.read("SELECT * FROM jobs WHERE status = 'running' ORDER BY seq"):
            for isl in self.store.islands(job["id"]):
                holding = isl["status"] in ("assigned", "starting", "running")
                w = isl["worker"]
                # a worker that is gone, or idle for a while without having finished it
                dropped = holding and (
                    (w not in self.alive and not in_grace)
                    or (
                        self.worker_state.get(w) == "idle"
                        and time.monotonic() - self.idle_since.get(w, time.monotonic()) > 3.0
                        and not self._recently_assigned(job["id"], isl["island"])
                    )
                )
                lost = isl["status"] in REASSIGN or dropped
                if not lost:
                    continue
                if isl["status"] not in REASSIGN:
                    self.store.set_island(job["id"], isl["island"], status="lost")
                if not idle:
                    continue
                ck = self.store.checkpoint(job["id"], isl["island"])
                if self._assign(job, isl["island"], idle[0], ck):
                    idle.pop(0)
        # 2. queued jobs, oldest first, when all their islands can be placed
        for job in self.store.read("SELECT * FROM jobs WHERE status = 'queued' ORDER BY seq"):
            spec = JobSpec.model_validate_json(job["spec"])
            if len(idle) < spec.islands:
                break
            placed = []
            for i in range(spec.islands):
                while idle and not self._assign(job, i, idle[0], None):
                    idle.pop(0)
                if not idle:
                    break
                placed.append(idle.pop(0))
            if len(placed) == spec.islands:
                self.store.set_job_status(job["id"], "running")
            else:
                break

    def _recently_assigned(self, job_id: str, island: int) -> bool:
        rows = self.store.read(
            "SELECT MAX(assigned_at) AS t FROM assignments WHERE job = ? AND island = ?",
            (job_id, island),
        )
        return rows[0]["t"] is not None and time.time() - rows[0]["t"] < 5.0

    def _assign(self, job, island: int, worker: str, checkpoint) -> bool:
        gen, blob = checkpoint if checkpoint else (-1, None)
        a = Assignment(
            job=job["id"], island=island, spec=job["spec"], worker=worker, checkpoint=blob
        )
        ok = False
        for r in self.session.get(
            f"islandgp/workers/{worker}/assign",
            payload=a.encode(),
            timeout=self.settings.assign_timeout,
        ):
            if r.ok is not None and r.ok.payload.to_bytes() == b"accepted":
                ok = True
        if not ok:
            self.worker_state[worker] = "unavailable"
            return False
        self.worker_state[worker] = "busy"
        self.idle_since.pop(worker, None)
        self.store.assign(job["id"], island, worker, gen + 1)
        return True

    # --- user actions ---------------------------------------------------------------------

    def _control(self, job_id: str, msg: dict) -> None:
        if self.session is not None:
            self.session.put(f"islandgp/{job_id}/control", msgpack.packb(msg))

    def cancel(self, job_id: str) -> None:
        self.store.set_job_status(job_id, "cancelled")
        self.store.write(
            lambda db: db.execute(
                "UPDATE islands SET status = 'cancelled' WHERE job = ? AND status != 'finished'",
                (job_id,),
            )
        )
        for _ in range(3):  # islands check for it every generation; repeat to be sure
            self._control(job_id, {"cancel": True})
        self.wake.set()
