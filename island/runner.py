"""One island of a job: evolve a population and exchange migrants over Zenoh.

`IslandRunner.run()` does the whole life of an island on an open Zenoh session:
liveliness token `islandgp/J/islands/<i>`, status on change, a generation report on
`islandgp/J/stats/<i>` every generation, a checkpoint on `islandgp/J/checkpoints/<i>`
every K generations, emigrants on `islandgp/J/migrants/<i>` at every migration point,
and immigrants from `islandgp/J/migrants/*` (or, with a ring or random_k topology, from
the keys of its senders only).

Every incoming batch is checked as it arrives, on Zenoh's thread (size, proof of the
job key, schema, version, job, sender, each program), and dropped and counted when it
fails; nothing a peer sends can crash or corrupt an island. Only batches that pass are
kept, at most `KEEP_PER_SENDER` of each sender (its latest): a flood of refused batches
takes no place from an honest one, so a sync island never waits for a batch a flood
pushed out (as it did when every sample went through one bounded ring first), and a
slow island keeps only its senders' latest batches instead of blocking anybody.
Immigrants are always scored by the receiving island: the scores a batch carries are
never used (a peer that holds the job key still cannot make a program look better).
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from dataclasses import dataclass, field

import zenoh

from islandgp.common.errors import ProgramError
from islandgp.common.gp.evolution import DrawShare, Evolution, IslandState
from islandgp.common.gp.generation_report import BestProgram, GenerationReport
from islandgp.common.migration import receivers, senders
from islandgp.common.program import check_program, from_key
from islandgp.common.settings import JobSpec, evaluation_hash
from islandgp.common.world.room import RoomGrid
from islandgp.rooms.learning import LearningRooms
from islandgp.wire import keys
from islandgp.wire.keys import island_key
from islandgp.wire.messages import (
    CheckpointMessage,
    ControlMessage,
    GenerationMessage,
    MessageError,
    MigrantBatch,
    MigrationRecord,
    StatusMessage,
)
from islandgp.wire.status import IslandStatus
from islandgp.wire.trust import Credentials, TrustError

MAX_BATCH_BYTES = 8 * 1024 * 1024
MAX_CONTROL_BYTES = 4096
MAX_PROGRAM_NODES = 100_000


def settings_hash(spec: JobSpec, grids: list[RoomGrid]) -> str:
    return evaluation_hash(spec.behaviour, [g.room.digest for g in grids], spec.world)


def _reason(exc: MessageError) -> str:
    text = str(exc)
    if "exceeds the limit" in text:
        return "oversized"
    if "schema version" in text:
        return "version"
    if "not msgpack" in text or "must be a map" in text or "must be bytes" in text:
        return "garbage"
    return "schema"


@dataclass(frozen=True)
class IslandSummary:
    """How an island's run ended."""

    state: IslandStatus
    island: int
    generation: int
    best: BestProgram
    final_state: IslandState = field(repr=False)
    migrants_in: int
    migrants_out: int
    rejected: dict[str, int]
    dropped: int


KEEP_PER_SENDER = 4  # a sync sender is at most one migration point ahead
RESEND_EVERY = 2.0  # seconds between repeats of a sync island's batch while it waits
# sync: seconds a point still waits for the batch of a neighbour whose presence token
# went. A finishing island sends its last batch and then ends its token, and the end can
# arrive first: the batch is checked (proof, decoding) before it is kept
GONE_GRACE = 5.0


@dataclass
class _Inbox:
    """Valid batches waiting for a migration point, and what was refused (written on
    Zenoh's thread, read by the island's: `lock` guards it)."""

    pending: list[MigrantBatch] = field(default_factory=list)
    rejected: Counter = field(default_factory=Counter)
    ignored: int = 0
    dropped: int = 0
    batches: int = 0
    last_generation: dict[int, int] = field(default_factory=dict)
    lock: threading.Condition = field(default_factory=threading.Condition)


class IslandRunner:
    """Runs island `island` of job `job` on `session` until its last generation."""

    def __init__(
        self,
        spec: JobSpec,
        island: int,
        session: zenoh.Session,
        job: str,
        grids: list[RoomGrid] | None = None,
        *,
        resume: bytes | None = None,
        worker: str | None = None,
        stop: threading.Event | None = None,
        evolution: Evolution | None = None,
        keep_per_sender: int = KEEP_PER_SENDER,
        clock=time.time,
        on_publish=None,
        credentials: Credentials | None = None,
        allow_paths: bool = True,
        share: DrawShare | None = None,
    ):
        """`grids` fixes the learning rooms (else the spec's learning protocol gives
        them); `credentials`: what this island signs its messages with and checks
        control and migrants against (without them it sends and accepts unsigned
        messages: only for islands started by hand on a network of its own); `share`:
        where it shares its learning draws with the other islands of its host."""
        if not 0 <= island < spec.islands:
            raise ValueError(f"island {island} is outside 0..{spec.islands - 1}")
        self.spec = spec
        self.island = island
        self.session = session
        self.job = job
        self.grids = grids
        self.resume = resume
        self.worker = worker
        self.stop = stop or threading.Event()
        self.stopped_by: str | None = None  # the control action that stopped the island
        self.clock = clock
        if evolution is None:
            settings = spec.run_settings(island)
            learning = (
                None if grids is not None else LearningRooms(settings, allow_paths=allow_paths)
            )
            evolution = Evolution(settings, grids, learning=learning, share=share)
        self.engine = evolution
        m = spec.migration
        self.accepts = senders(m.topology, island, spec.islands, m.k, spec.seed)
        self.sends_to = receivers(m.topology, island, spec.islands, m.k, spec.seed)
        self.emigrant_count = m.emigrant_count(spec.population)
        self.keep_per_sender = keep_per_sender
        self._sent: bytes | None = None  # this island's latest batch (sent again in waits)
        self.inbox = _Inbox()
        self.subs: list = []  # migrant subscribers (see _declare)
        self.migrants_in = 0
        self.migrants_out = 0
        self.sync_timeouts = 0
        self.awaited = set(self.accepts)  # sync: the senders each point still waits for
        self.gone: set[int] = set()  # sync: neighbours whose presence token went
        self.gone_since: dict[int, float] = {}  # and when this island saw it go
        self.history: list[GenerationMessage] = []
        self.on_publish = on_publish  # called with (kind, encoded message) for each publish
        self.credentials = credentials
        self._control_refused = 0  # control messages without a valid proof (Zenoh thread)

    # --- zenoh plumbing --------------------------------------------------------------------

    def _declare(self) -> None:
        s = self.session
        block = zenoh.CongestionControl.BLOCK
        mig_cc = block if self.spec.migration.mode == "sync" else zenoh.CongestionControl.DROP
        job, me = self.job, self.island
        self.pub_migrants = s.declare_publisher(
            island_key(job, keys.MIGRANTS, me), congestion_control=mig_cc
        )
        self.pub_stats = s.declare_publisher(
            island_key(job, keys.STATS, me), congestion_control=block
        )
        self.pub_status = s.declare_publisher(
            island_key(job, keys.STATUS, me), congestion_control=block
        )
        self.pub_checkpoint = s.declare_publisher(
            island_key(job, keys.CHECKPOINTS, me), congestion_control=block
        )
        # Subscribe to the batches of the islands this one accepts: with a ring or
        # random_k topology the router then forwards each island k batches a migration
        # instead of every island's N - 1 (it filters by key; the island would drop the
        # rest unread). Fully connected is one wildcard subscription.
        if len(self.accepts) < self.spec.islands - 1:
            wanted = [island_key(job, keys.MIGRANTS, j) for j in sorted(self.accepts)]
        else:
            wanted = [island_key(job, keys.MIGRANTS)]
        self.subs = [s.declare_subscriber(key, self._on_batch) for key in wanted]
        # control is checked as it arrives (on Zenoh's thread: an HMAC, microseconds), not
        # queued: a flood of forged control messages cannot push a real cancel out of a
        # buffer before the island reads it
        self.control = s.declare_subscriber(island_key(job, keys.CONTROL, me), self._on_control)
        if self.spec.migration.mode == "sync" and self.spec.islands > 1:
            # sync waits for each neighbour's batch: one whose presence token goes (it
            # crashed, or froze past its lease) is no longer waited for
            self.presence = s.liveliness().declare_subscriber(
                island_key(job, keys.PRESENCE), zenoh.handlers.RingChannel(1024), history=True
            )

    def _undeclare(self) -> None:
        for sub in getattr(self, "subs", []):
            try:
                sub.undeclare()
            except Exception:  # the session may already be closed
                pass
        for name in (
            "token",
            "presence",
            "control",
            "pub_migrants",
            "pub_stats",
            "pub_status",
            "pub_checkpoint",
        ):
            obj = getattr(self, name, None)
            if obj is not None:
                try:
                    obj.undeclare()
                except Exception:  # the session may already be closed
                    pass

    def _put(self, kind: str, publisher, blob: bytes) -> None:
        if self.credentials is not None:
            blob = self.credentials.sign(blob)
        publisher.put(blob)
        if self.on_publish is not None:
            self.on_publish(kind, blob)

    def _on_control(self, sample) -> None:
        """A cancel or stop on islandgp/J/control/<i>, proven with the assignment's
        secret, stops the island after its generation; anything else is counted."""
        if len(sample.payload) > MAX_CONTROL_BYTES:
            self._control_refused += 1
            return
        blob = sample.payload.to_bytes()
        try:
            if self.credentials is not None:
                blob = self.credentials.open_control(blob)
            msg = ControlMessage.decode(blob)
        except MessageError:
            self._control_refused += 1
            return
        if msg.job == self.job and msg.island == self.island:
            self.stopped_by = msg.action
            self.stop.set()

    def _cancel_requested(self) -> bool:
        """Whether a control message stopped the island (user cancel, or superseded)."""
        if self._control_refused:
            self.inbox.rejected["control"] = self._control_refused
        return self.stop.is_set()

    def _status(
        self,
        state: IslandStatus,
        generation: int = -1,
        error: str | None = None,
        best: IslandState | None = None,
    ) -> None:
        extra = {}
        if best is not None:
            result = best.result()
            extra = {
                "best_program": result.program,
                "best_score": result.score,
                "best_steps": result.steps,
                "validated": result.validated,
            }
        msg = StatusMessage(
            job=self.job,
            island=self.island,
            state=state,
            generation=generation,
            error=error,
            worker=self.worker,
            at=self.clock(),
            **extra,
        )
        self._put(keys.STATUS, self.pub_status, msg.encode())

    def _report(
        self,
        report: GenerationReport,
        applied: list[MigrationRecord],
        migration_seconds: float = 0.0,
    ) -> None:
        msg = GenerationMessage.of(
            report,
            job=self.job,
            island=self.island,
            migrants_in=self.migrants_in,
            migrants_out=self.migrants_out,
            batches_in=self.inbox.batches,
            dropped=self.inbox.dropped,
            rejected=self._rejected(),
            applied=applied,
            worker=self.worker,
            sent_at=self.clock(),
            migration_seconds=migration_seconds,
        )
        self.history.append(msg)
        self._put(keys.STATS, self.pub_stats, msg.encode())

    def _checkpoint(self, state: IslandState) -> None:
        blob = self.engine.checkpoint(state)
        msg = CheckpointMessage(
            job=self.job, island=self.island, generation=state.generation, state=blob
        )
        self._put(keys.CHECKPOINTS, self.pub_checkpoint, msg.encode())

    # --- incoming batches ------------------------------------------------------------------

    def _decode_batch(self, payload: bytes) -> MigrantBatch | str:
        """The batch in a sample's payload, or why it is refused."""
        if len(payload) > MAX_BATCH_BYTES:
            return "oversized"
        if self.credentials is not None:
            try:
                payload = self.credentials.open_migrants(payload, MAX_BATCH_BYTES)
            except TrustError as exc:
                return "oversized" if "exceeds" in str(exc) else "auth"
        try:
            return MigrantBatch.decode(payload, MAX_BATCH_BYTES)
        except MessageError as exc:
            return _reason(exc)

    def _bad_programs(self, batch: MigrantBatch) -> bool:
        n = len(batch.programs)
        if n == 0 or n != len(batch.scores) or n != len(batch.steps) or n > self.spec.population:
            self.inbox.rejected["schema"] += 1
            return True
        gp = self.spec.gp
        try:
            for blob in batch.programs:
                check_program(
                    from_key(blob),
                    functions=gp.functions,
                    max_depth=gp.max_depth,
                    max_nodes=MAX_PROGRAM_NODES,
                )
        except ProgramError:
            self.inbox.rejected["program"] += 1
            return True
        return False

    def _on_batch(self, sample) -> None:
        """A migrant sample, on Zenoh's thread: checked at once, kept or counted."""
        with self.inbox.lock:
            try:
                if self._accept(sample):
                    self.inbox.lock.notify_all()
            except Exception:  # never let a peer's bytes crash the island
                self.inbox.rejected["error"] += 1

    def _accept(self, sample) -> bool:
        """Validate one sample; keep it in the inbox (True) or count why it was refused."""
        inbox = self.inbox
        batch = self._decode_batch(sample.payload.to_bytes())
        if isinstance(batch, str):
            inbox.rejected[batch] += 1
            return False
        if batch.job != self.job:
            inbox.rejected["job"] += 1
            return False
        if keys.last_part(sample.key_expr) != str(batch.source) or not (
            0 <= batch.source < self.spec.islands
        ):
            inbox.rejected["source"] += 1
            return False
        if batch.source == self.island:
            return False  # our own batch, seen through a shared session
        if batch.source not in self.accepts:
            inbox.ignored += 1
            return False
        if self._bad_programs(batch):
            return False
        last = inbox.last_generation.get(batch.source)
        interval = self.spec.migration.interval
        if last is not None:
            if batch.generation == last:
                return False  # a repeat, sent while its sender waits (sync)
            if batch.generation < last:
                inbox.rejected["stale"] += 1
                return False
            inbox.dropped += max(0, (batch.generation - last) // interval - 1)
        inbox.last_generation[batch.source] = batch.generation
        inbox.batches += 1
        inbox.pending.append(batch)
        mine = [b for b in inbox.pending if b.source == batch.source]
        if len(mine) > self.keep_per_sender:  # a slow island: the sender's oldest goes
            inbox.pending.remove(mine[0])
            inbox.dropped += 1
        return True

    def _collect(self, generation: int) -> list[MigrantBatch]:
        """The batches to apply at this migration point."""
        inbox = self.inbox
        with inbox.lock:
            if self.spec.migration.mode == "async":
                batches, inbox.pending = inbox.pending, []
                return batches
            deadline = time.monotonic() + self.spec.migration.sync_timeout
            again = time.monotonic() + RESEND_EVERY
            while True:
                have = {b.source for b in inbox.pending if b.generation == generation}
                # a neighbour already past this point (a later batch came: it went on
                # while this island was down) sent this point's batch before this island
                # could hear it; it will not come
                have |= {j for j, g in inbox.last_generation.items() if g > generation}
                # a neighbour whose token went: what it sent before it went is waited
                # for GONE_GRACE seconds more, then the neighbour no longer
                gone, at = self._vanished() & self.awaited, time.monotonic()
                self.awaited -= {
                    j
                    for j in gone - have
                    if at - self.gone_since.get(j, float("-inf")) >= GONE_GRACE
                }
                if self.awaited <= have or self.stop.is_set():
                    self.awaited -= gone  # it sends nothing after this point
                    break
                if time.monotonic() > deadline:
                    # a neighbour that missed a whole wait is lost: later points go on
                    # without waiting for it (the run is then no longer reproducible, and
                    # says so)
                    self.sync_timeouts += 1
                    inbox.rejected["sync_timeout"] += 1
                    self.awaited = self.awaited & have
                    break
                inbox.lock.wait(0.05)  # woken by each batch kept; presence checked between
                if time.monotonic() > again and self._sent is not None:
                    # a neighbour resumed from an older checkpoint may have subscribed
                    # after this batch went out; without it, it would wait for this
                    # island's past batch while this one waits for its next (Zenoh's
                    # thread takes the lock to deliver, so the put is made without it)
                    inbox.lock.release()
                    try:
                        self.pub_migrants.put(self._sent)
                    finally:
                        inbox.lock.acquire()
                    again = time.monotonic() + RESEND_EVERY
            now = [b for b in inbox.pending if b.generation == generation]
            inbox.pending = [b for b in inbox.pending if b.generation > generation]
        return sorted(now, key=lambda b: b.source)

    def _vanished(self) -> set[int]:
        """Neighbours whose presence token went since it was seen (sync mode)."""
        sub = getattr(self, "presence", None)
        if sub is None:
            return set()
        index = {island_key(self.job, keys.PRESENCE, i): i for i in range(self.spec.islands)}
        while (sample := sub.try_recv()) is not None:
            i = index.get(str(sample.key_expr))
            if i is None:
                continue
            if sample.kind == zenoh.SampleKind.DELETE:
                self.gone.add(i)
                self.gone_since[i] = time.monotonic()
            elif i in self.gone:  # back (restarted from its checkpoint): wait for it again
                self.gone.discard(i)
                self.gone_since.pop(i, None)
                if i in self.accepts:
                    self.awaited.add(i)
        return self.gone

    def _migrate(self, state: IslandState) -> tuple[IslandState, list[MigrationRecord]]:
        m = self.spec.migration
        gen = state.generation
        if self.sends_to:
            out = self.engine.emigrants(state, self.emigrant_count, m.selection)
            batch = MigrantBatch(
                job=self.job,
                source=self.island,
                generation=gen,
                sent_at=self.clock(),
                settings_hash=self.engine.rooms_hash(gen),
                programs=[p.tobytes() for p, _, _ in out],
                scores=[s for _, s, _ in out],
                steps=[st for _, _, st in out],
            )
            blob = batch.encode()
            if self.credentials is not None:
                blob = self.credentials.sign_migrants(blob)
            self.pub_migrants.put(blob)
            self.migrants_out += len(out)
            self._sent = blob
        batches = self._collect(gen)
        if not batches:
            return state, []
        programs = [from_key(p) for b in batches for p in b.programs]
        # a batch's scores are a claim of its sender: immigrants are scored here, on
        # this island's rooms of this generation, whatever the batch says
        state = self.engine.immigrate(state, programs, None, None, m.replacement)
        applied_at = self.clock()
        self.migrants_in += len(programs)
        records = [
            MigrationRecord(
                generation=b.generation,
                source=b.source,
                destination=self.island,
                count=len(b.programs),
                sent_at=b.sent_at,
                applied_at=applied_at,
                applied_generation=gen,
            )
            for b in batches
        ]
        return state, records

    # --- the life of an island -------------------------------------------------------------

    def _wait_for_peers(self) -> None:
        """Start when every island has been present (or after start_timeout), so that
        early batches are not published to nobody. An island that came and already
        finished counts as present: the liveliness subscriber keeps what it saw.

        A resumed island (sync) does not wait for a neighbour that is not present by
        then: it finished, or died, while this one was down, and its batches will not
        come (if it comes back, the presence watch waits for it again)."""
        want = {island_key(self.job, keys.PRESENCE, i) for i in range(self.spec.islands)}
        seen: set[str] = set()
        sub = self.session.liveliness().declare_subscriber(
            island_key(self.job, keys.PRESENCE), zenoh.handlers.RingChannel(1024), history=True
        )
        try:
            deadline = time.monotonic() + self.spec.migration.start_timeout
            while not self.stop.is_set():
                while (sample := sub.try_recv()) is not None:
                    if sample.kind == zenoh.SampleKind.PUT:
                        seen.add(str(sample.key_expr))
                if want <= seen or time.monotonic() > deadline:
                    break
                time.sleep(0.005)
            if self.resume is not None and self.spec.migration.mode == "sync":
                absent = {
                    i for i in self.accepts if island_key(self.job, keys.PRESENCE, i) not in seen
                }
                self.gone |= absent
                self.awaited -= absent
        finally:
            sub.undeclare()

    def run(self) -> IslandSummary:
        self._declare()
        state = None
        try:
            self._status(IslandStatus.STARTING)
            if self.resume is not None:
                state = self.engine.restore(self.resume)
                if state.island != self.island:
                    raise MessageError(f"checkpoint is of island {state.island}, not {self.island}")
                report = None
            else:
                state, report = self.engine.init(self.spec.seed, self.island)
            # present from here on: initialised (or restored) and about to evolve
            self.token = self.session.liveliness().declare_token(
                island_key(self.job, keys.PRESENCE, self.island)
            )
            if self.spec.islands > 1:
                self._wait_for_peers()
            self._status(IslandStatus.RUNNING, state.generation)
            if report is not None:
                self._report(report, [])
                if (
                    self.spec.checkpoint_every
                    and state.generation % self.spec.checkpoint_every == 0
                ):
                    self._checkpoint(state)
            interval = self.spec.migration.interval
            while state.generation < self.spec.generations:
                if self._cancel_requested():
                    self._status(IslandStatus.CANCELLED, state.generation, best=state)
                    return self._summary(IslandStatus.CANCELLED, state)
                state, report = self.engine.step(state)
                applied: list[MigrationRecord] = []
                t0 = time.perf_counter()
                if self.spec.islands > 1 and state.generation % interval == 0:
                    state, applied = self._migrate(state)
                self._report(report, applied, time.perf_counter() - t0)
                g = state.generation
                if g % self.spec.checkpoint_every == 0 or g == self.spec.generations:
                    self._checkpoint(state)
            self._status(IslandStatus.FINISHED, state.generation, best=state)
            return self._summary(IslandStatus.FINISHED, state)
        except BaseException as exc:
            try:
                self._status(
                    IslandStatus.FAILED,
                    state.generation if state else -1,
                    error=f"{type(exc).__name__}: {exc}",
                )
            except Exception:
                pass
            raise
        finally:
            self._undeclare()

    def _rejected(self) -> dict[str, int]:
        with self.inbox.lock:  # Zenoh's thread may be counting
            return dict(self.inbox.rejected)

    def _summary(self, how: IslandStatus, state: IslandState) -> IslandSummary:
        return IslandSummary(
            state=how,
            island=self.island,
            generation=state.generation,
            best=state.result(),
            final_state=state,
            migrants_in=self.migrants_in,
            migrants_out=self.migrants_out,
            rejected=self._rejected(),
            dropped=self.inbox.dropped,
        )
