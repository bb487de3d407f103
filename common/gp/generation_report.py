"""The generation report: one record, declared once.

The engine makes one per generation; the wire's `GenerationMessage` is this record plus
who sent it and the migration counters; run folders write its fields as the columns of
`history.csv`; the coordinator stores and serves it.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class GenerationReport(BaseModel):
    """What one generation of one population looks like."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    generation: int
    best_score: float
    mean_score: float
    median_score: float
    best_steps: int
    mean_size: float
    max_size: int
    distinct: int
    evaluations: int  # programs actually run (cache misses): a speed figure
    seconds: float
    best_program: str
    # with validation rooms: the best of this generation's hall of fame on them, and the
    # champion (the best on them so far: the run's result); their scores are pick scores:
    # the validation score, or with `learning.pick_with` its mean with the score there
    validation_score: float | None = None
    validation_steps: int | None = None
    champion_score: float | None = None
    champion_steps: int | None = None
    champion_program: str | None = None
    champion_generation: int | None = None
    champion_learning_score: float | None = None  # on the learning rooms of its generation


HISTORY_FIELDS: tuple[str, ...] = tuple(
    f for f in GenerationReport.model_fields if not f.endswith("_program")
)


class BestProgram(BaseModel):
    """The best program of a run, or of one island (its text and its figures)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    program: str
    score: float  # its pick score when the run has validation rooms (else on the learning rooms)
    steps: int
    island: int = 0
    generation: int = 0
    learning_score: float | None = None  # on the learning rooms of its generation
    validated: bool = False  # chosen on validation rooms (then `score` is its score there)
