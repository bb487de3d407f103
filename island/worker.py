"""An idle worker: announces itself, waits for an assignment, runs that island, repeats.

- liveliness token `islandgp/workers/<id>` while it runs;
- its state (`idle`, `busy`) on `islandgp/workers/<id>/state` on every change;
- assignments arrive as queries on `islandgp/workers/<id>/assign` (an `Assignment`),
  answered `accepted` or an error, so the coordinator knows for sure;
- it keeps the reports, status and latest checkpoint of the islands it ran and answers
  `islandgp/<job>/history/<island>` queries with them, so a coordinator that was down
  can backfill what it missed.

One island at a time per worker process: a worker of several slots is a supervisor with
one such process per slot (`islandgp.island.supervisor`), and each says which slot of
which host it is in its state. SIGTERM or Ctrl-C stops the island in progress after its
current generation and exits.
"""

from __future__ import annotations

import logging
import os
import queue
import signal
import threading
import time
from collections import Counter, OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh

from islandgp.common import jit
from islandgp.common.errors import IslandGPError
from islandgp.common.logs import island_context
from islandgp.common.settings import JobSpec
from islandgp.island.draw_share import SharedDraws
from islandgp.island.local_processes import worker_prefix
from islandgp.island.runner import IslandRunner
from islandgp.wire import keys
from islandgp.wire.keys import island_key, worker_assign_key, worker_key, worker_state_key
from islandgp.wire.messages import (
    Assignment,
    AssignmentReply,
    GenerationMessage,
    HistoryMessage,
    MessageError,
    WorkerStateMessage,
)
from islandgp.wire.session import ZenohSettings, open_session
from islandgp.wire.status import WorkerState
from islandgp.wire.trust import (
    ENROL_ENV,
    Credentials,
    Envelope,
    TrustError,
    WorkerIdentity,
    enrol_key_from_env,
    enrolment_proof,
    open_assignment,
)

log = logging.getLogger(__name__)

KEEP_HISTORIES = 32  # islands whose history a worker keeps for backfills
SEEN_ASSIGNMENTS = 1024  # assignment ids a worker remembers, to refuse a replayed one
HEARTBEAT = 5.0  # seconds between repeats of the worker's state (a restarted coordinator
# learns of idle workers within this)


def _threads(n: int | None) -> str:
    return f"{n} evaluator thread{'' if n == 1 else 's'}"


@dataclass(frozen=True)
class Slot:
    """Where a worker process sits: slot `index` of the `count` slots of worker `host`
    (None: it is a worker of its own), and the evaluator threads of its islands (None:
    leave them as they are)."""

    host: str | None = None
    index: int = 0
    count: int = 1
    threads: int | None = None


@dataclass
class IslandHistory:
    """What this worker published for one island, as the encoded messages."""

    reports: dict[int, bytes] = field(default_factory=dict)
    status: bytes | None = None
    checkpoint: bytes | None = None

    def message(self) -> HistoryMessage:
        return HistoryMessage(
            reports=list(self.reports.values()), status=self.status, checkpoint=self.checkpoint
        )


class Worker:
    def __init__(
        self,
        zenoh_settings: ZenohSettings,
        ident: str | None = None,
        max_islands: int | None = None,
        slot: Slot | None = None,
        on_ready: Callable[[str], None] | None = None,
        share: SharedDraws | None = None,
    ):
        """`on_ready(id)` is called once its session is open and it is announced;
        `share`: where its islands share learning draws with the other slots of its host."""
        self.settings = zenoh_settings
        self.share = share
        # the id ends with the fingerprint of the worker's public key (see wire.trust)
        self.identity = WorkerIdentity(ident or worker_prefix())
        self.id = self.identity.id
        # the proof that its operator enrolled it (ISLANDGP_ENROL_KEY), or none
        key = enrol_key_from_env(dict(os.environ))
        self.enrolment = (
            enrolment_proof(key, self.id, self.identity.public_key) if key is not None else b""
        )
        self.enrol_key = key  # ... which also proves the coordinator's assignments
        self.assignments_seen: OrderedDict[str, None] = OrderedDict()  # ids, the latest
        self.refused_assignments: Counter[str] = Counter()  # without the proof, by reason
        self.slot = slot or Slot()
        self.threads = self.slot.threads
        self.on_ready = on_ready
        self.stop = threading.Event()
        self.island_stop = threading.Event()
        self.assignments: queue.Queue[Assignment] = queue.Queue(maxsize=1)
        self.busy = threading.Event()
        self.histories: OrderedDict[tuple[str, int], IslandHistory] = OrderedDict()
        self.lock = threading.Lock()
        self.max_islands = max_islands
        self.done = 0
        self.current: tuple[WorkerState, Assignment | None] = (WorkerState.IDLE, None)
        self.seq = 0  # states signed so far (see WorkerStateMessage.seq)
        self.state_lock = threading.Lock()

    def stop_on_signals(self) -> None:
        """SIGTERM and SIGINT stop the island in progress after its generation, then the
        worker (call from the main thread)."""

        def handler(signum, frame):
            self.stop.set()
            self.island_stop.set()

        signal.signal(signal.SIGTERM, handler)
        signal.signal(signal.SIGINT, handler)

    # --- queries -------------------------------------------------------------------------

    def _reply(self, query, a: Assignment, accepted: bool, reason: str = "") -> None:
        reply = AssignmentReply(
            assignment=a.assignment, worker=self.id, accepted=accepted, reason=reason
        )
        query.reply(str(query.key_expr), self.identity.sign(reply.encode()))

    def _on_assign(self, query) -> None:
        with query:
            try:
                payload = query.payload.to_bytes() if query.payload is not None else b""
                a = Assignment.decode(open_assignment(payload, self.enrol_key))
            except TrustError as exc:
                self._refuse_assignment(query, exc.reason, f"not from the coordinator: {exc}")
                return
            except MessageError as exc:
                query.reply_err(f"bad assignment: {exc}".encode())
                return
            if a.worker != self.id:
                self._reply(query, a, False, "assignment for another worker")
                return
            with self.lock:  # queries may arrive on several of Zenoh's threads
                replayed = a.assignment in self.assignments_seen
                self.assignments_seen[a.assignment] = None
                while len(self.assignments_seen) > SEEN_ASSIGNMENTS:
                    self.assignments_seen.popitem(last=False)
            if replayed:
                self._refuse_assignment(query, "replayed", "an assignment it was given before")
                return
            if self.busy.is_set() or self.stop.is_set():
                self._reply(query, a, False, "busy")
                return
            try:
                self.assignments.put_nowait(a)
            except queue.Full:
                self._reply(query, a, False, "busy")
                return
            self.busy.set()
            self._reply(query, a, True)

    def _refuse_assignment(self, query, reason: str, words: str) -> None:
        """Refuse an assignment the coordinator did not send (or sent before), saying why
        to the sender and, once per reason, in the log."""
        with self.lock:
            self.refused_assignments[reason] += 1
            first = self.refused_assignments[reason] == 1
        if first:
            hint = "" if reason == "replayed" else f"; is {ENROL_ENV} the coordinator's?"
            log.warning("refused an assignment %s (reason %s%s)", words, reason, hint)
        query.reply_err(f"refused assignment: {words}".encode())

    def _on_history(self, query) -> None:
        with query:
            with self.lock:
                items = [(k, h.message().encode()) for k, h in self.histories.items()]
            for (job, island), blob in items:
                k = island_key(job, keys.HISTORY, island)
                if zenoh.KeyExpr(k).intersects(query.key_expr):
                    query.reply(k, blob)

    def _record(self, job: str, island: int):
        with self.lock:
            self.histories[(job, island)] = h = IslandHistory()
            while len(self.histories) > KEEP_HISTORIES:
                self.histories.popitem(last=False)

        def on_publish(kind: str, blob: bytes) -> None:
            with self.lock:
                if kind == keys.STATS:
                    report = GenerationMessage.decode(Envelope.decode(blob).body)
                    h.reports[report.generation] = blob
                elif kind == keys.STATUS:
                    h.status = blob
                else:
                    h.checkpoint = blob

        return on_publish

    # --- the loop --------------------------------------------------------------------------

    def _state(self, pub, state: WorkerState | None, a: Assignment | None = None) -> None:
        """Publish this state (None: the current one again), signed, with the next seq;
        one at a time, so seq order is publish order."""
        with self.state_lock:
            if state is not None:
                self.current = (state, a)
            state, a = self.current
            self.seq += 1
            msg = WorkerStateMessage(
                worker=self.id,
                state=state,
                public_key=self.identity.public_key,
                job=a.job if a else None,
                island=a.island if a else None,
                at=time.time(),
                host=self.slot.host,
                slot=self.slot.index,
                slots=self.slot.count,
                threads=self.threads,
                seq=self.seq,
                enrolment=self.enrolment,
            )
            pub.put(self.identity.sign(msg.encode()))

    def _heartbeat(self, pub) -> None:
        while not self.stop.wait(HEARTBEAT):
            try:
                self._state(pub, None)
            except Exception:  # the session is closing
                return

    def run(self) -> int:
        # islands run on this thread: its numba thread count is theirs
        self.threads = jit.set_threads(self.slot.threads) if self.slot.threads else jit.threads()
        with open_session(self.settings) as session:
            token = session.liveliness().declare_token(worker_key(self.id))
            state_pub = session.declare_publisher(
                worker_state_key(self.id), congestion_control=zenoh.CongestionControl.BLOCK
            )
            assign_q = session.declare_queryable(
                worker_assign_key(self.id), self._on_assign, complete=True
            )
            history_q = session.declare_queryable(
                island_key(keys.ANY, keys.HISTORY), self._on_history
            )
            try:
                log.info("worker %s ready%s", self.id, self._where())
                self._state(state_pub, WorkerState.IDLE)
                threading.Thread(target=self._heartbeat, args=(state_pub,), daemon=True).start()
                if self.on_ready is not None:
                    self.on_ready(self.id)
                while not self.stop.is_set():
                    try:
                        a = self.assignments.get(timeout=0.2)
                    except queue.Empty:
                        continue
                    self._state(state_pub, WorkerState.BUSY, a)
                    with island_context(a.job, a.island):
                        self._island(session, a)
                    self.done += 1
                    self.busy.clear()
                    if self.stop.is_set():
                        break
                    self._state(state_pub, WorkerState.IDLE)
                    if self.max_islands is not None and self.done >= self.max_islands:
                        break
            finally:
                for obj in (history_q, assign_q, state_pub, token):
                    try:
                        obj.undeclare()
                    except Exception:
                        pass
        return 0

    def _where(self) -> str:
        s = self.slot
        parts = [f"slot {s.index} of {s.count} of {s.host}"] if s.count > 1 else []
        parts.append(f"{_threads(self.threads)} per island")
        return " (" + "; ".join(parts) + ")"

    def _island(self, session, a: Assignment) -> None:
        """Run one island; its failure is logged (the island reports it as its status)."""
        log.info(
            "assigned to %s%s, running with %s",
            self.id,
            " (resuming)" if a.checkpoint else "",
            _threads(self.threads),
        )
        try:
            self._run_island(session, a)
        except IslandGPError as exc:
            log.error("failed: %s", exc)
        except Exception as exc:  # reported as the island's failed status
            log.exception("failed: %s", exc)

    def _run_island(self, session, a: Assignment) -> None:
        credentials = Credentials(
            a.assignment,
            self.identity.unseal(a.sealed_secret),
            self.identity.unseal(a.sealed_job_key),
        )
        spec = JobSpec.model_validate_json(a.spec)
        share = self.share
        before = (share.built, share.loaded) if share is not None else (0, 0)
        runner = IslandRunner(
            spec,
            a.island,
            session,
            a.job,
            resume=a.checkpoint,
            worker=self.id,
            stop=self.island_stop,
            on_publish=self._record(a.job, a.island),
            credentials=credentials,
            allow_paths=False,
            share=share,
        )
        self.island_stop.clear()
        summary = runner.run()
        log.info("%s at generation %d", summary.state, summary.generation)
        if share is not None:
            made, shared = share.built - before[0], share.loaded - before[1]
            log.info("learning draws made %d, shared %d (with the other slots)", made, shared)


def run_worker(
    settings: ZenohSettings,
    ident: str | None = None,
    max_islands: int | None = None,
    threads: int | None = None,
) -> int:
    """A worker of one slot in this process, until SIGTERM or Ctrl-C (or `max_islands`)."""
    prefix = ident or worker_prefix()
    w = Worker(settings, prefix, max_islands, Slot(host=prefix, threads=threads))
    w.stop_on_signals()
    return w.run()
