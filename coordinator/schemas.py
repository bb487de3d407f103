"""Request and response schemas of the REST API, one per role."""

from __future__ import annotations

import json
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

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


class WorkersPublic(BaseModel):
    data: list[WorkerPublic]
    count: int


class Health(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={"examples": [{"status": "ok", "store": True, "zenoh": True}]}
    )

    status: str
    store: bool
    zenoh: bool


class Message(BaseModel):
    detail: str
