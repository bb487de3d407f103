"""The status values of jobs, islands and workers, and the sets of them that matter.

They are `StrEnum`s: they compare equal to (and are stored, sent and shown as) their
plain strings, so the store, the API and the dashboard keep reading what they read.
"""

from __future__ import annotations

from enum import StrEnum


class JobStatus(StrEnum):
    QUEUED = "queued"
    RUNNING = "running"
    FINISHED = "finished"
    FAILED = "failed"
    CANCELLED = "cancelled"


JOB_TERMINAL = frozenset({JobStatus.FINISHED, JobStatus.FAILED, JobStatus.CANCELLED})
JOB_ACTIVE = frozenset({JobStatus.QUEUED, JobStatus.RUNNING})


class IslandStatus(StrEnum):
    """An island's status. An island publishes STARTING..CANCELLED itself; the
    coordinator sets QUEUED, ASSIGNED and LOST."""

    QUEUED = "queued"
    ASSIGNED = "assigned"
    STARTING = "starting"
    RUNNING = "running"
    FINISHED = "finished"
    FAILED = "failed"
    CANCELLED = "cancelled"
    LOST = "lost"


# what an island itself may say about its life (the other values are the coordinator's)
ISLAND_REPORTED = frozenset(
    {
        IslandStatus.STARTING,
        IslandStatus.RUNNING,
        IslandStatus.FINISHED,
        IslandStatus.FAILED,
        IslandStatus.CANCELLED,
    }
)
# the island's run is over: it says nothing more in this assignment
ISLAND_DONE = frozenset({IslandStatus.FINISHED, IslandStatus.FAILED, IslandStatus.CANCELLED})
# a worker holds the island
ISLAND_HELD = frozenset({IslandStatus.ASSIGNED, IslandStatus.STARTING, IslandStatus.RUNNING})
# a running job's island that needs a (new) worker
ISLAND_NEEDS_WORKER = frozenset({IslandStatus.LOST, IslandStatus.FAILED, IslandStatus.CANCELLED})


class WorkerState(StrEnum):
    IDLE = "idle"
    BUSY = "busy"
    GONE = "gone"  # its liveliness token went away
    UNAVAILABLE = "unavailable"  # it refused or did not answer an assignment
