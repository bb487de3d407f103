"""Request and response schemas of the REST API, one per role."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, computed_field

from islandgp.common.settings import JobSpec

EXAMPLE_JOB: dict[str, Any] = {
    "name": "demo",
    "behaviour": "wall",
    "rooms": "learning",
    "islands": 3,
    "population": 40,
    "generations": 8,
    "seed": 1,
    "migration": {"interval": 5, "fraction": 0.1, "topology": "fully_connected", "mode": "async"},
    "gp": {"functions": "MEM2", "init_depth": [2, 4], "max_depth": 17, "tournament": 7},
    "world": {"budget": 600},
}


def iso(t: float | None) -> str | None:
    """An epoch time as ISO 8601 in UTC, to the microsecond
    (`2026-12-15T04:19:07.123456+00:00`); None stays None."""
    if t is None:
        return None
    return datetime.fromtimestamp(t, UTC).isoformat(timespec="microseconds")


ISO = "as ISO 8601 in UTC (the same instant as the epoch seconds)"


class JobCreate(JobSpec):
    """A job as submitted: every omitted field takes the spec's default."""

    model_config = ConfigDict(
        frozen=True, extra="forbid", json_schema_extra={"examples": [EXAMPLE_JOB]}
    )


class IslandPublic(BaseModel):
    island: int
    status: str
    worker: str | None
    generation: int
    best_score: float | None
    best_steps: int | None
    error: str | None = None


EXAMPLE_PUBLIC: dict[str, Any] = {
    "id": "j3f9c2a1b7e04",
    "name": "demo",
    "status": "running",
    "created_at": 1797150000.0,
    "started_at": 1797150001.2,
    "finished_at": None,
    "created_at_iso": "2026-12-13T08:20:00.000000+00:00",
    "started_at_iso": "2026-12-13T08:20:01.200000+00:00",
    "finished_at_iso": None,
    "placement": None,
    "error": None,
    "spec": EXAMPLE_JOB,
    "islands": [
        {
            "island": 0,
            "status": "running",
            "worker": "w-host-4242-a1b2c3",
            "generation": 5,
            "best_score": 81.4,
            "best_steps": 5600,
            "error": None,
        }
    ],
    "best": {
        "program": "(PROGN2 MF (IFLTE S00 S03 TL TR))",
        "score": 81.4,
        "steps": 5600,
        "island": 0,
        "generation": 5,
    },
    "progress": 0.67,
}


class JobPublic(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [EXAMPLE_PUBLIC]})

    id: str
    name: str | None
    status: str = Field(description="queued, running, finished, failed or cancelled")
    created_at: float
    started_at: float | None
    finished_at: float | None
    error: str | None
    spec: dict[str, Any]
    islands: list[IslandPublic]
    best: dict[str, Any] | None = Field(None, description="the best program over the islands")
    progress: float = Field(description="share of all islands' generations done, 0..1")
    placement: str | None = Field(
        None,
        description="why a queued job waits, e.g. 'needs 5 slots, 3 free on 2 workers "
        "(4 busy)' (workers: hosts, each of one or more slots); None once it is placed",
    )
    warnings: list[str] = Field(
        default_factory=list,
        description="in the answer to a submit: what the spec chose without saying so, "
        "e.g. that naming rooms and no learning settings runs the study's protocol",
    )

    @computed_field(description="created_at " + ISO)  # type: ignore[prop-decorator]
    @property
    def created_at_iso(self) -> str:
        return iso(self.created_at) or ""

    @computed_field(description="started_at " + ISO)  # type: ignore[prop-decorator]
    @property
    def started_at_iso(self) -> str | None:
        return iso(self.started_at)

    @computed_field(description="finished_at " + ISO)  # type: ignore[prop-decorator]
    @property
    def finished_at_iso(self) -> str | None:
        return iso(self.finished_at)

    @classmethod
    def from_rows(cls, job, islands, best) -> JobPublic:
        spec = json.loads(job["spec"])
        total = (spec["generations"] + 1) * len(islands)
        done = sum(max(0, i["generation"] + 1) for i in islands)
        return cls(
            id=job["id"],
            name=job["name"],
            status=job["status"],
            created_at=job["created_at"],
            started_at=job["started_at"],
            finished_at=job["finished_at"],
            error=job["error"],
            spec=spec,
            islands=[
                IslandPublic(
                    island=i["island"],
                    status=i["status"],
                    worker=i["worker"],
                    generation=i["generation"],
                    best_score=i["best_score"],
                    best_steps=i["best_steps"],
                    error=i["error"],
                )
                for i in islands
            ],
            best=best,
            progress=min(1.0, done / total) if total else 0.0,
            placement=job["placement"] if job["status"] == "queued" else None,
        )


class JobsPublic(BaseModel):
    data: list[JobPublic]
    count: int


class WorkerPublic(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "id": "w-host-4242-a1b2c3",
                    "alive": True,
                    "state": "busy",
                    "job": "j3f9c2a1b7e04",
                    "island": 0,
                    "first_seen": 1797149990.0,
                    "last_seen": 1797150001.2,
                    "first_seen_iso": "2026-12-13T08:19:50.000000+00:00",
                    "last_seen_iso": "2026-12-13T08:20:01.200000+00:00",
                    "host": "w-host-4240-9f3e",
                    "slot": 0,
                    "slots": 3,
                    "threads": 1,
                }
            ]
        }
    )

    id: str
    alive: bool
    state: str
    job: str | None
    island: int | None
    first_seen: float | None
    last_seen: float | None
    host: str = Field(description="the worker (supervisor) this process is a slot of")
    slot: int = Field(description="its slot, 0..slots-1")
    slots: int = Field(description="the slots of its host")
    threads: int | None = Field(description="evaluator threads of each of its islands")

    @computed_field(description="first_seen " + ISO)  # type: ignore[prop-decorator]
    @property
    def first_seen_iso(self) -> str | None:
        return iso(self.first_seen)

    @computed_field(description="last_seen " + ISO)  # type: ignore[prop-decorator]
    @property
    def last_seen_iso(self) -> str | None:
        return iso(self.last_seen)


class HostPublic(BaseModel):
    """One host (a worker of one or more slots) with a connected slot."""

    host: str
    slots: int = Field(description="the slots it runs")
    connected: int = Field(description="its slots connected now")
    busy: int = Field(description="connected slots running an island")
    idle: int = Field(description="connected slots waiting for one")


class WorkersPublic(BaseModel):
    data: list[WorkerPublic] = Field(description="every worker process seen: one per slot")
    count: int
    hosts: list[HostPublic] = Field(
        default_factory=list, description="hosts with a connected slot, and their slots' use"
    )


class Health(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={"examples": [{"status": "ok", "store": True, "zenoh": True}]}
    )

    status: str
    store: bool
    zenoh: bool


class Message(BaseModel):
    detail: str
