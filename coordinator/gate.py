"""The coordinator's gate: only what the assigned worker proves it sent is stored.

Every island message (report, status, checkpoint) arrives in an envelope signed with
the secret of one assignment (see `islandgp.wire.trust`). The gate checks, in order:

1. the proof: the signer is an assignment this coordinator made, and the HMAC verifies
   with its secret (`unsigned`, `signer`, `bad_proof` otherwise);
2. the body: a message of the channel's type, of that assignment's job and island
   (`garbage`, `mismatch`);
3. the job: it is running (`job_not_running`; a proven message of a job that ended
   calls `on_late`: an island of a cancelled job that still runs is told again);
4. the content: a report's generation lies in 0..G and belongs to the assignment that
   signed it: generation g belongs to the island's latest assignment whose first
   generation is at most g (`out_of_range`, `superseded`); a status or checkpoint comes
   from the island's current assignment (`superseded`); `finished` only at generation G
   (`bad_transition`); a checkpoint decodes, is of this island and generation, within
   0..G, made with the job's own settings and population (`bad_checkpoint`);
5. the claims (`islandgp.coordinator.verify`): a report's best program, and its
   champion, score what the report says on the island's own rooms, and so does a
   checkpoint's champion (`bad_score`, `bad_program`). Scores that decide anything are
   computed here, never taken from a worker: an assignment whose claim fails is a liar
   (`on_lied`: the service marks its worker suspect and gives the island to another),
   and nothing more it signs is admitted (`liar`).

Anything refused is counted by channel and reason (exported in /metrics), logged (the
first of each channel and reason, then at most once a minute each, with the count so
far: a flood of forgeries cannot flood the log) and never stored. A message that
proves to come from a superseded assignment (a worker that was frozen or cut off and
came back) makes the service tell that worker to stop.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter, OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from islandgp.common.gp.checkpoint import decode_checkpoint
from islandgp.common.settings import JobSpec, settings_document
from islandgp.coordinator.store import Store
from islandgp.coordinator.verify import ClaimError, Verifier
from islandgp.wire import keys
from islandgp.wire.messages import (
    CheckpointMessage,
    GenerationMessage,
    MessageError,
    StatusMessage,
)
from islandgp.wire.status import IslandStatus, JobStatus
from islandgp.wire.trust import TrustError, open_hmac, peek_signer

log = logging.getLogger(__name__)

REFUSAL_LOG_EVERY = 60.0  # seconds between log lines of one kind of refusal
KEEP_ASSIGNMENTS = 10_000  # assignments (and unknown signer ids) the gate keeps at most
KEEP_SPECS = 256  # job specs the gate keeps parsed

CHANNEL_MESSAGES: dict[str, Any] = {
    keys.STATS: GenerationMessage,
    keys.STATUS: StatusMessage,
    keys.CHECKPOINTS: CheckpointMessage,
}


@dataclass(frozen=True)
class AssignmentInfo:
    aid: str
    job: str
    island: int
    worker: str
    from_generation: int
    secret: bytes


LIES = ("bad_score", "bad_program")  # refusals that prove the signer lied


class Refused(Exception):
    """A message the gate does not store; `expected` when it is the normal tail of a job's
    life (its own islands finishing the generation in progress after a cancel), which is
    counted and logged at INFO, not as a warning; `detail` says what a lie claimed."""

    def __init__(
        self,
        reason: str,
        assignment: AssignmentInfo | None = None,
        expected: bool = False,
        detail: str = "",
    ):
        super().__init__(reason)
        self.reason = reason
        self.assignment = assignment
        self.expected = expected
        self.detail = detail


class Gate:
    def __init__(
        self,
        store: Store,
        on_superseded: Callable[[AssignmentInfo], None],
        on_lied: Callable[[AssignmentInfo, str], None] | None = None,
        verifier: Verifier | None = None,
        on_late: Callable[[AssignmentInfo], None] | None = None,
    ):
        self.store = store
        self.on_superseded = on_superseded
        self.on_lied = on_lied
        self.on_late = on_late  # a proven message of a job that is no longer running
        self.verifier = verifier or Verifier()
        self.rejected: Counter[tuple[str, str]] = Counter()
        self._lock = threading.Lock()
        # both keyed by what a message names: LRUs, so fresh signer ids cannot grow them
        self._assignments: OrderedDict[str, AssignmentInfo | None] = OrderedDict()
        self._specs: OrderedDict[str, JobSpec] = OrderedDict()
        # reads that hold until the store's next write (a batch shares them)
        self._version = -1
        self._rows: dict[tuple, object] = {}
        self._logged: dict[tuple[str, str], float] = {}  # refusal -> when last logged
        self._assignments_version = -1  # the store's writes when unknown ids were last kept
        self.liars: set[str] = set()  # assignments whose claims failed: nothing more of theirs

    # --- caches ---------------------------------------------------------------------------

    def assignment(self, aid: str) -> AssignmentInfo | None:
        """The assignment `aid` names (None: no such assignment). Unknown ids are kept
        too (a flood of one forged id costs one read), in a bounded LRU."""
        with self._lock:
            if aid in self._assignments:
                found = self._assignments[aid]
                if found is not None or self._assignments_version == self.store.writes:
                    self._assignments.move_to_end(aid)
                    return found
        row = self.store.assignment_by_id(aid)
        info = None
        if row is not None:
            info = AssignmentInfo(
                aid,
                row["job"],
                row["island"],
                row["worker"],
                row["from_generation"],
                bytes(row["secret"]),
            )
        with self._lock:
            if info is None and self._assignments_version != self.store.writes:
                # an unknown id is known to be unknown only until the next write (which
                # may make it): the negative entries go when the store changes
                for k in [k for k, v in self._assignments.items() if v is None]:
                    del self._assignments[k]
                self._assignments_version = self.store.writes
            self._assignments[aid] = info
            self._assignments.move_to_end(aid)
            while len(self._assignments) > KEEP_ASSIGNMENTS:
                self._assignments.popitem(last=False)
        return info

    def spec(self, job_id: str) -> JobSpec | None:
        if job_id not in self._specs:
            row = self.store.job(job_id)
            if row is None:
                return None
            self._specs[job_id] = JobSpec.model_validate_json(row["spec"])
            while len(self._specs) > KEEP_SPECS:
                self._specs.popitem(last=False)
        self._specs.move_to_end(job_id)
        return self._specs[job_id]

    def _cached(self, key: tuple, read: Callable[[], Any]) -> Any:
        if self.store.writes != self._version:
            self._version, self._rows = self.store.writes, {}
        if key not in self._rows:
            self._rows[key] = read()
        return self._rows[key]

    def owner(self, job: str, island: int, generation: int) -> str | None:
        """The assignment that generation `generation` of the island belongs to."""
        rows = self._cached(
            ("assignments", job, island), lambda: self.store.island_assignments(job, island)
        )
        owner = None
        for row in rows:
            if row["from_generation"] <= generation:
                owner = row["aid"]
        return owner

    # --- the check ------------------------------------------------------------------------

    def admit(self, channel: str, blob: bytes) -> dict | None:
        """The message as a dict to store (with its `assignment`), or None (counted)."""
        try:
            return self._check(channel, blob)
        except Refused as exc:
            kind = (channel, exc.reason)
            self.rejected[kind] += 1
            self._log(kind, exc.assignment, exc.expected)
            if exc.reason == "superseded" and exc.assignment is not None:
                self.on_superseded(exc.assignment)
            if exc.reason == "job_not_running" and exc.assignment is not None and self.on_late:
                self.on_late(exc.assignment)
            if exc.reason in LIES and exc.assignment is not None:
                self.liars.add(exc.assignment.aid)
                if self.on_lied is not None:
                    self.on_lied(exc.assignment, exc.detail)
            return None

    def _log(self, kind: tuple[str, str], a: AssignmentInfo | None, expected: bool) -> None:
        now = time.monotonic()
        if now - self._logged.get(kind, -REFUSAL_LOG_EVERY) < REFUSAL_LOG_EVERY:
            return
        self._logged[kind] = now
        who = f" (job {a.job} island {a.island}, worker {a.worker})" if a is not None else ""
        level = logging.INFO if expected else logging.WARNING
        log.log(
            level, "refused a %s message: %s%s; %d such so far", *kind, who, self.rejected[kind]
        )

    def _check(self, channel: str, blob: bytes) -> dict:
        try:
            signer = peek_signer(blob)
        except TrustError as exc:
            raise Refused(exc.reason) from None
        info = self.assignment(signer)
        if info is None:
            raise Refused("signer")
        try:
            body = open_hmac(blob, {info.aid: info.secret}).body
            msg = CHANNEL_MESSAGES[channel].decode(body)
        except TrustError as exc:
            raise Refused(exc.reason) from None
        except MessageError:
            raise Refused("garbage") from None
        if msg.job != info.job or msg.island != info.island:
            raise Refused("mismatch")
        if info.aid in self.liars:
            raise Refused("liar", info)
        job = self._cached(("job", info.job), lambda: self.store.job(info.job))
        spec = self.spec(info.job)
        if job is None or spec is None or job["status"] != JobStatus.RUNNING:
            # signed by one of the job's own assignments: after a cancel its islands
            # finish the generation in progress, and their last messages arrive late
            cancelled = job is not None and job["status"] == JobStatus.CANCELLED
            raise Refused("job_not_running", info, expected=cancelled)
        if channel == keys.STATS:
            self._check_report(msg, info, spec)
        else:
            current = self._current(info)
            if current != info.aid:
                raise Refused("superseded", info)
            if channel == keys.STATUS:
                self._check_status(msg, spec)
            else:
                self._check_checkpoint(msg, spec, info)
        return {**msg.model_dump(), "assignment": info.aid}

    def _current(self, info: AssignmentInfo) -> str | None:
        rows = self._cached(("islands", info.job), lambda: self.store.islands(info.job))
        return rows[info.island]["assignment"] if info.island < len(rows) else None

    def _check_report(self, msg: GenerationMessage, info: AssignmentInfo, spec: JobSpec) -> None:
        if not 0 <= msg.generation <= spec.generations:
            raise Refused("out_of_range")
        if self.owner(info.job, info.island, msg.generation) != info.aid:
            raise Refused("superseded", info)
        try:
            self.verifier.report(spec, info.island, msg.model_dump())
        except ClaimError as exc:
            raise Refused(exc.reason, info, detail=exc.detail) from None

    def _check_status(self, msg: StatusMessage, spec: JobSpec) -> None:
        if msg.state == IslandStatus.FINISHED and msg.generation != spec.generations:
            raise Refused("bad_transition")
        if msg.generation > spec.generations:
            raise Refused("out_of_range")

    def _check_checkpoint(
        self, msg: CheckpointMessage, spec: JobSpec, info: AssignmentInfo
    ) -> None:
        if not 0 <= msg.generation <= spec.generations:
            raise Refused("bad_checkpoint")
        try:
            data = decode_checkpoint(msg.state)
        except (MessageError, ValueError):
            raise Refused("bad_checkpoint") from None
        if (
            data["island"] != msg.island
            or data["generation"] != msg.generation
            or settings_document(data["settings"])
            != settings_document(spec.run_settings(msg.island))
            or len(data["population"]) != spec.population
        ):
            raise Refused("bad_checkpoint")
        try:  # a resume carries the champion on: it must be what it claims
            self.verifier.champion(spec, msg.island, data["champion"], msg.generation)
        except ClaimError as exc:
            raise Refused(exc.reason, info, detail=exc.detail) from None
