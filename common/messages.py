"""Wire and storage messages: versioned msgpack, defined in this one module.

Every message is a msgpack map with `v` (schema version) and `type`. Decoders check
size, version, type and shape and raise MessageError naming the fault; programs inside
are checked by `common.program.check_program` before anything uses them.
"""

from __future__ import annotations

import json
from typing import Any, ClassVar, Literal

import msgpack
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from common.errors import IslandGPError
from common.program import from_key

SCHEMA_VERSION = 1
MAX_MESSAGE_BYTES = 64 * 1024 * 1024


class MessageError(IslandGPError, ValueError):
    """A message is malformed, too large, of another version or of an unexpected type."""


def encode(type_: str, body: dict[str, Any]) -> bytes:
    return msgpack.packb({"v": SCHEMA_VERSION, "type": type_, **body}, use_bin_type=True)


def decode(blob: bytes, expect: str, max_bytes: int = MAX_MESSAGE_BYTES) -> dict[str, Any]:
    if not isinstance(blob, (bytes, bytearray, memoryview)):
        raise MessageError("message must be bytes")
    if len(blob) > max_bytes:
        raise MessageError(f"message of {len(blob)} bytes exceeds the limit of {max_bytes}")
    try:
        msg = msgpack.unpackb(
            bytes(blob),
            raw=False,
            strict_map_key=True,
            max_bin_len=max_bytes,
            max_str_len=max_bytes,
        )
    except Exception as exc:  # msgpack raises several unrelated types
        raise MessageError(f"not msgpack: {exc}") from None
    if not isinstance(msg, dict):
        raise MessageError("message must be a map")
    if msg.get("v") != SCHEMA_VERSION:
        raise MessageError(f"schema version {msg.get('v')!r}, expected {SCHEMA_VERSION}")
    if msg.get("type") != expect:
        raise MessageError(f"message type {msg.get('type')!r}, expected {expect!r}")
    return msg


def _require(msg: dict, key: str, kind: type | tuple[type, ...]) -> Any:
    if key not in msg:
        raise MessageError(f"field {key!r} is missing")
    if not isinstance(msg[key], kind) or isinstance(msg[key], bool) and kind is not bool:
        raise MessageError(f"field {key!r} has the wrong type {type(msg[key]).__name__}")
    return msg[key]


# --- checkpoint: the whole state of one population ----------------------------------------


def encode_checkpoint(
    *,
    generation: int,
    population: list[np.ndarray],
    scores: np.ndarray,
    steps: np.ndarray,
    rng_state: dict,
    evaluations: int,
    settings: dict,
    seed: int,
    island: int,
) -> bytes:
    return encode(
        "checkpoint",
        {
            "generation": generation,
            "population": [np.ascontiguousarray(p, dtype=np.int8).tobytes() for p in population],
            "scores": np.ascontiguousarray(scores, dtype=np.float64).tobytes(),
            "steps": np.ascontiguousarray(steps, dtype=np.int64).tobytes(),
            "rng": json.dumps(rng_state),
            "evaluations": evaluations,
            "settings": json.dumps(settings, sort_keys=True),
            "seed": seed,
            "island": island,
        },
    )


def decode_checkpoint(blob: bytes) -> dict[str, Any]:
    msg = decode(blob, "checkpoint")
    gen = _require(msg, "generation", int)
    pop = _require(msg, "population", list)
    if not pop or not all(isinstance(p, bytes) and p for p in pop):
        raise MessageError("field 'population' must be a non-empty list of programs")
    scores = np.frombuffer(_require(msg, "scores", bytes), dtype=np.float64).copy()
    steps = np.frombuffer(_require(msg, "steps", bytes), dtype=np.int64).copy()
    if scores.shape[0] != len(pop) or steps.shape[0] != len(pop):
        raise MessageError("scores and steps must have one entry per program")
    try:
        rng = json.loads(_require(msg, "rng", str))
        settings = json.loads(_require(msg, "settings", str))
    except json.JSONDecodeError as exc:
        raise MessageError(f"bad JSON inside checkpoint: {exc}") from None
    return {
        "generation": gen,
        "population": [from_key(p) for p in pop],
        "scores": scores,
        "steps": steps,
        "rng": rng,
        "evaluations": _require(msg, "evaluations", int),
        "settings": settings,
        "seed": _require(msg, "seed", int),
        "island": _require(msg, "island", int),
    }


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
