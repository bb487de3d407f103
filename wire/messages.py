"""The wire: every message that crosses Zenoh, defined in this one module.

Messages are versioned msgpack maps (`islandgp.common.codec`); decoders check size,
version, type and shape and raise MessageError naming the fault; programs inside are
checked by `islandgp.common.program.check_program` before anything uses them.
"""

from __future__ import annotations

from typing import ClassVar, Literal

from islandgp.common.codec import MAX_MESSAGE_BYTES, MessageError, decode, encode
from pydantic import BaseModel, ConfigDict, Field, ValidationError

__all__ = ["MessageError"]


# --- island-model messages ------------------------------------------------------------------


class Message(BaseModel):
    """Base of wire messages: strict types, no unknown fields, immutable."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)
    TYPE: ClassVar[str] = ""

    def encode(self) -> bytes:
        return encode(self.TYPE, self.model_dump())

    @classmethod
    def decode(cls, blob: bytes, max_bytes: int = MAX_MESSAGE_BYTES):
        msg = decode(blob, cls.TYPE, max_bytes)
        body = {k: v for k, v in msg.items() if k not in ("v", "type")}
        try:
            return cls.model_validate(body)
        except ValidationError as exc:
            first = exc.errors()[0]
            loc = ".".join(str(p) for p in first["loc"]) or cls.TYPE
            raise MessageError(f"{cls.TYPE}: {loc}: {first['msg']}") from None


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


class GenerationMessage(Message):
    """One island's generation report, with its migration counters."""

    TYPE: ClassVar[str] = "generation"
    job: str
    island: int
    generation: int
    best_score: float
    mean_score: float
    median_score: float
    best_steps: int
    mean_size: float
    max_size: int
    distinct: int
    evaluations: int
    seconds: float
    best_program: str
    migrants_in: int = 0
    migrants_out: int = 0
    batches_in: int = 0
    dropped: int = 0
    rejected: dict[str, int] = Field(default_factory=dict)
    applied: list[MigrationRecord] = Field(default_factory=list)
    worker: str | None = None
    sent_at: float = 0.0
    migration_seconds: float = 0.0


class IslandStatus(Message):
    """An island's state, published on every change."""

    TYPE: ClassVar[str] = "status"
    job: str
    island: int
    state: Literal["starting", "running", "finished", "failed", "cancelled"]
    generation: int = -1
    error: str | None = None
    best_program: str | None = None
    best_score: float | None = None
    best_steps: int | None = None
    worker: str | None = None
    at: float = 0.0


class CheckpointMessage(Message):
    """A checkpoint of one island (the bytes of `Evolution.checkpoint`)."""

    TYPE: ClassVar[str] = "island-checkpoint"
    job: str
    island: int
    generation: int
    state: bytes


class Assignment(Message):
    """A coordinator's order to a worker: run island `island` of job `job`."""

    TYPE: ClassVar[str] = "assignment"
    job: str
    island: int
    spec: str  # the JobSpec as JSON
    worker: str
    checkpoint: bytes | None = None
