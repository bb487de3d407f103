"""Coordinator settings: validated once at start; unsafe combinations are refused."""

from __future__ import annotations

from pydantic import Field, model_validator

from islandgp.common.frozen_model import FrozenModel
from islandgp.wire.session import ZenohSettings, is_loopback_host

WEAK_TOKENS = {"changeme", "token", "secret", "password", "islandgp"}


class Limits(FrozenModel):
    """Operator limits on what one job may ask for."""

    max_islands: int = Field(64, ge=1)
    max_population: int = Field(20_000, ge=2)
    max_generations: int = Field(100_000, ge=1)
    max_queued_jobs: int = Field(100, ge=1)
    max_body_bytes: int = Field(1_000_000, ge=1024)
    max_spec_bytes: int = Field(65_536, ge=1024, description="a job spec's JSON, at most")
    max_rooms: int = Field(200, ge=1, description="rooms per job (after expanding sets)")
    heavy_reads: int = Field(
        2, ge=1, le=64, description="evaluations and pictures served at once (503 beyond)"
    )
    max_connections: int = Field(
        1000,
        ge=1,
        description="HTTP connections at once (fewer where the descriptor limit needs it); "
        "a new one closes the oldest idle one, or gets 503 when none is idle",
    )
    request_timeout: float = Field(
        15.0, gt=0, le=3600, description="seconds a client has to send a whole request"
    )
    keep_alive: int = Field(
        5, ge=1, le=3600, description="seconds an idle kept-alive connection stays open"
    )


class CoordinatorSettings(FrozenModel):
    host: str = "127.0.0.1"
    port: int = Field(8080, ge=0, le=65535)
    db: str = "islandgp.db"
    token: str | None = Field(None, description="bearer token for writing endpoints")
    open_reads: bool = Field(True, description="reading endpoints need no token")
    enrol_key: str | None = Field(
        None,
        description="workers' enrolment key in hex (ISLANDGP_ENROL_KEY): a worker is given "
        "islands only when its state proves it holds this key. Unset: with Zenoh "
        "authentication the worker password is the enrolment; without, the key derived "
        "from the token (or, without a token, a key written next to the store)",
    )
    zenoh: ZenohSettings = Field(
        default_factory=lambda: ZenohSettings(mode="router", listen=["tcp/127.0.0.1:7447"])
    )
    limits: Limits = Field(default_factory=Limits)
    schedule_interval: float = Field(
        0.3, gt=0, description="seconds between scheduling rounds when nothing wakes them"
    )
    assign_timeout: float = Field(
        5.0, gt=0, description="seconds a worker has to answer an assignment query"
    )
    audit_interval: float = Field(
        5.0, gt=0, description="seconds between checks of quiet running jobs (backfill)"
    )
    lost_grace: float = Field(
        3.0,
        ge=0,
        description="seconds after the coordinator starts before an island whose worker is "
        "not (yet) seen counts as lost (workers reconnect after a coordinator restart)",
    )
    idle_holder_timeout: float = Field(
        3.0,
        gt=0,
        description="seconds a worker may say it is idle while it holds an island before "
        "the island counts as lost (its island ended without a status that reached us)",
    )
    assignment_grace: float = Field(
        5.0,
        gt=0,
        description="seconds after an assignment during which the worker's idle state (sent "
        "before it took the island) does not count against it",
    )
    assignment_start_timeout: float = Field(
        60.0,
        gt=0,
        description="seconds a worker has, after accepting an island, to publish the "
        "island's first signed status; a worker that does not is given no more islands",
    )
    progress_floor: float = Field(
        120.0,
        gt=0,
        description="seconds an island that holds a worker may go without a new generation, "
        "at least (its deadline is progress_factor times its observed generation time, "
        "within progress_floor..progress_cap, plus the job's start and sync timeouts "
        "where they apply); a silent island is given to another worker",
    )
    progress_cap: float = Field(
        3600.0, gt=0, description="the longest progress deadline (see progress_floor)"
    )
    progress_factor: float = Field(
        10.0, ge=1, description="progress deadline, in observed generation times"
    )
    start_grace: float = Field(
        0.25,
        ge=0,
        description="seconds a submitted job waits before it may start, so that a cancel "
        "sent right after the submit always finds it queued",
    )
    refused_rest: float = Field(
        5.0,
        ge=0,
        description="seconds a worker that refused (or did not answer) an assignment is "
        "not offered another, whatever states it sends",
    )
    max_island_failures: int = Field(
        3, ge=1, description="an island that fails this many times fails its job"
    )

    @model_validator(mode="after")
    def _safe(self) -> CoordinatorSettings:
        if self.enrol_key is not None:
            try:
                if len(bytes.fromhex(self.enrol_key)) < 16:
                    raise ValueError
            except ValueError:
                raise ValueError(
                    "enrol_key (ISLANDGP_ENROL_KEY) must be at least 32 hex digits"
                ) from None
        if self.token is not None and (len(self.token) < 8 or self.token.lower() in WEAK_TOKENS):
            raise ValueError("token is too weak: use at least 8 characters, not a common word")
        if self.token is None and not is_loopback_host(self.host):
            raise ValueError(f"refusing to listen on {self.host} without a token (--token)")
        if not self.open_reads and self.token is None:
            raise ValueError("closed reads need a token")
        self.zenoh.check_exposure()
        return self
