"""The wire: every message that crosses Zenoh, defined in this one module.

Messages are versioned msgpack maps (`islandgp.common.codec`); decoders check size,
version, type and shape and raise MessageError naming the fault; programs inside are
checked by `islandgp.common.program.check_program` before anything uses them.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from islandgp.common.codec import MAX_MESSAGE_BYTES, MessageError, decode, encode
from islandgp.common.gp.generation_report import GenerationReport
from islandgp.wire.status import ISLAND_REPORTED, IslandStatus, WorkerState

__all__ = [
    "Assignment",
    "AssignmentReply",
    "CheckpointMessage",
    "ControlMessage",
    "GenerationMessage",
    "HistoryMessage",
    "MessageError",
    "MigrantBatch",
    "MigrationRecord",
    "StatusMessage",
    "WorkerStateMessage",
]


# --- island-model messages ------------------------------------------------------------------


STRICT = ConfigDict(frozen=True, extra="forbid", strict=True)


class Wire:
    """What makes a model a wire message: its `TYPE` and msgpack encode / decode."""

    TYPE: ClassVar[str] = ""

    def encode(self) -> bytes:
        return encode(self.TYPE, self.model_dump(mode="python"))  # type: ignore[attr-defined]

    @classmethod
    def decode(cls, blob: bytes, max_bytes: int = MAX_MESSAGE_BYTES) -> Self:
        msg = decode(blob, cls.TYPE, max_bytes)
        body = {k: v for k, v in msg.items() if k not in ("v", "type")}
        try:
            return cls.model_validate(body)  # type: ignore[attr-defined,no-any-return]
        except ValidationError as exc:
            first = exc.errors()[0]
            loc = ".".join(str(p) for p in first["loc"]) or cls.TYPE
            raise MessageError(f"{cls.TYPE}: {loc}: {first['msg']}") from None


class Message(Wire, BaseModel):
    """Base of wire messages: strict types, no unknown fields, immutable."""

    model_config = STRICT


class MigrantBatch(Message):
    """Emigrants of one island at one migration point (programs encoded, never pickled)."""

    TYPE: ClassVar[str] = "migrants"
    job: str = Field(max_length=200)
    source: int = Field(ge=0)
    generation: int = Field(ge=0)
    sent_at: float
    settings_hash: str = Field(max_length=64)
    programs: list[bytes] = Field(max_length=100_000)
    scores: list[float]
    steps: list[int]


class MigrationRecord(Message):
    """One batch applied: the line written to migrations.jsonl."""

    TYPE: ClassVar[str] = "migration"
    generation: int  # the batch's (sender's) generation
    source: int
    destination: int
    count: int
    sent_at: float
    applied_at: float
    applied_generation: int


class GenerationMessage(Wire, GenerationReport):
    """One island's generation report (the engine's record), with who sent it and the
    island's migration counters."""

    model_config = STRICT
    TYPE: ClassVar[str] = "generation"
    job: str
    island: int
    migrants_in: int = 0
    migrants_out: int = 0
    batches_in: int = 0
    dropped: int = 0
    rejected: dict[str, int] = Field(default_factory=dict)
    applied: list[MigrationRecord] = Field(default_factory=list)
    worker: str | None = None
    sent_at: float = 0.0
    migration_seconds: float = 0.0

    @classmethod
    def of(cls, report: GenerationReport, **fields: Any) -> GenerationMessage:
        return cls(**report.model_dump(), **fields)

    def report(self) -> GenerationReport:
        """The engine's record inside this message."""
        return GenerationReport(**{k: getattr(self, k) for k in GenerationReport.model_fields})


class StatusMessage(Message):
    """An island's status, published on every change."""

    TYPE: ClassVar[str] = "status"
    job: str
    island: int
    state: IslandStatus = Field(strict=False)
    generation: int = -1
    error: str | None = None
    best_program: str | None = None  # the island's result (its champion, when validated)
    best_score: float | None = None
    best_steps: int | None = None
    validated: bool = False  # best_score is on the validation rooms
    worker: str | None = None
    at: float = 0.0

    @field_validator("state")
    @classmethod
    def _island_says(cls, value: IslandStatus) -> IslandStatus:
        if value not in ISLAND_REPORTED:
            raise ValueError(f"an island does not report {value.value!r}")
        return value


class CheckpointMessage(Message):
    """A checkpoint of one island (the bytes of `Evolution.checkpoint`)."""

    TYPE: ClassVar[str] = "island-checkpoint"
    job: str
    island: int
    generation: int
    state: bytes


class Assignment(Message):
    """A coordinator's order to a worker: run island `island` of job `job`.

    `assignment` names this assignment; its secret (which signs everything the island
    publishes) and the job key (which signs migrant batches) are sealed to the worker's
    public key, so only that worker can read them (see `islandgp.wire.trust`)."""

    TYPE: ClassVar[str] = "assignment"
    job: str
    island: int
    spec: str  # the JobSpec as JSON
    worker: str
    assignment: str = Field(max_length=64)
    sealed_secret: bytes = Field(max_length=256)
    sealed_job_key: bytes = Field(max_length=256)
    from_generation: int = 0
    checkpoint: bytes | None = None


class AssignmentReply(Message):
    """A worker's answer to an assignment, signed with its key."""

    TYPE: ClassVar[str] = "assignment-reply"
    assignment: str
    worker: str
    accepted: bool
    reason: str = ""


class WorkerStateMessage(Message):
    """A worker's state, published on every change (and every few seconds).

    A worker of several slots is one process per slot, each with its own id and key;
    `host` names the worker they belong to (its supervisor), `slot` is this one's index
    among `slots`, and `threads` the evaluator threads its islands use. Messages of
    workers that predate slots decode with the defaults (a host of one slot). `seq` and
    `at` make a captured state worthless: see `seq`."""

    TYPE: ClassVar[str] = "worker-state"
    worker: str
    state: WorkerState = Field(strict=False)
    public_key: bytes = Field(max_length=64)  # Ed25519; the worker id ends with its fingerprint
    job: str | None = None
    island: int | None = None
    at: float = 0.0
    host: str | None = Field(None, max_length=200)  # None: the worker is its own host
    slot: int = Field(0, ge=0, le=4096)
    slots: int = Field(1, ge=1, le=4096)
    threads: int | None = Field(None, ge=1, le=4096)
    # counts the states this worker process signed: a state whose seq is not above the
    # last one accepted is a replay (the coordinator refuses it)
    seq: int = Field(0, ge=0, le=2**62)
    # HMAC of the coordinator's enrolment key over (worker, public_key): the worker was
    # started by whoever holds that key (see islandgp.wire.trust.enrolment_proof)
    enrolment: bytes = Field(b"", max_length=64)


class HistoryMessage(Message):
    """A worker's answer to a history query: what it kept of one island, as the
    encoded messages it published (reports, the last status, the last checkpoint)."""

    TYPE: ClassVar[str] = "history"
    reports: list[bytes] = Field(default_factory=list)
    status: bytes | None = None
    checkpoint: bytes | None = None


class ControlMessage(Message):
    """The coordinator's order to one island: `cancel` (the user cancelled the job) or
    `stop` (this assignment is over: the island was given to another worker)."""

    TYPE: ClassVar[str] = "control"
    job: str
    island: int
    action: Literal["cancel", "stop"] = "cancel"
    at: float = 0.0
