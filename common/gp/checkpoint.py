"""Checkpoints: the whole state of one population as bytes (programs never pickled)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from islandgp.common.codec import MessageError, decode, encode, require
from islandgp.common.program import from_key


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
    champion: dict | None = None,
) -> bytes:
    """`champion`: the best program on the validation rooms so far (program, score,
    steps, learning_score, generation), or None."""
    record = None
    if champion is not None:
        record = {
            **champion,
            "program": np.ascontiguousarray(champion["program"], dtype=np.int8).tobytes(),
        }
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
            "champion": record,
        },
    )


def decode_checkpoint(blob: bytes) -> dict[str, Any]:
    msg = decode(blob, "checkpoint")
    gen = require(msg, "generation", int)
    pop = require(msg, "population", list)
    if not pop or not all(isinstance(p, bytes) and p for p in pop):
        raise MessageError("field 'population' must be a non-empty list of programs")
    scores = np.frombuffer(require(msg, "scores", bytes), dtype=np.float64).copy()
    steps = np.frombuffer(require(msg, "steps", bytes), dtype=np.int64).copy()
    if scores.shape[0] != len(pop) or steps.shape[0] != len(pop):
        raise MessageError("scores and steps must have one entry per program")
    try:
        rng = json.loads(require(msg, "rng", str))
        settings = json.loads(require(msg, "settings", str))
    except json.JSONDecodeError as exc:
        raise MessageError(f"bad JSON inside checkpoint: {exc}") from None
    return {
        "champion": _champion(msg.get("champion")),
        "generation": gen,
        "population": [from_key(p) for p in pop],
        "scores": scores,
        "steps": steps,
        "rng": rng,
        "evaluations": require(msg, "evaluations", int),
        "settings": settings,
        "seed": require(msg, "seed", int),
        "island": require(msg, "island", int),
    }


def _champion(record: object) -> dict[str, Any] | None:
    if record is None:
        return None
    if not isinstance(record, dict):
        raise MessageError("field 'champion' must be a map")
    program = require(record, "program", bytes)
    if not program:
        raise MessageError("the champion has no program")
    return {
        "program": from_key(program),
        "score": float(require(record, "score", (int, float))),
        "steps": require(record, "steps", int),
        "learning_score": float(require(record, "learning_score", (int, float))),
        "generation": require(record, "generation", int),
    }
