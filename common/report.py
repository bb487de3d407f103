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


HISTORY_FIELDS: tuple[str, ...] = tuple(
    f for f in GenerationReport.model_fields if f != "best_program"
)


class BestProgram(BaseModel):
    """The best program of a run, or of one island (its text and its figures)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    program: str
    score: float
    steps: int
    island: int = 0
    generation: int = 0
