"""/api/v1/jobs: submit, list, inspect, cancel, results and the live event stream."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Iterator
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, Header, HTTPException, Query, Request, Response, status

from islandgp.common.settings import JobSpec
from islandgp.coordinator.api.deps import CoordinatorDep, require_reader, require_writer
from islandgp.coordinator.api.event_stream import JobEventStream
from islandgp.coordinator.job_export import export_zip
from islandgp.coordinator.results import best_path, best_render, best_so_far, job_best
from islandgp.coordinator.schemas import JobCreate, JobPublic, JobsPublic, Message, iso
from islandgp.coordinator.service import SubmitRefused
from islandgp.wire.status import JOB_TERMINAL, JobStatus

router = APIRouter(prefix="/api/v1/jobs", tags=["jobs"])
TERMINAL = JOB_TERMINAL
NOT_FOUND: dict[int | str, dict[str, Any]] = {404: {"model": Message, "description": "no such job"}}


def _job_or_404(coordinator, job_id: str):
    job = coordinator.store.job(job_id)
    if job is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no job {job_id!r}")
    return job


async def _read(coordinator, key, build, heavy: bool = False) -> str:
    """A document for a read. Small ones are built on the event loop (SQLite answers in
    well under a millisecond, less than a hop through the thread pool costs) and kept in
    the read cache until the store's next write. Big ones (`heavy`) are built in a thread
    so they never stall other requests, and never kept (they would crowd the cache)."""
    if heavy:
        return await asyncio.to_thread(build)
    return coordinator.reads.get(key, build)


def _json(text: str | bytes) -> Response:
    """A JSON body made here, which FastAPI sends without validating and encoding again."""
    return Response(text, media_type="application/json")


def _public(coordinator, job) -> JobPublic:
    islands = coordinator.store.islands(job["id"])
    best = json.loads(job["best"]) if job["best"] else best_so_far(islands)
    return JobPublic.from_rows(job, islands, best)


def heavy_slot(coordinator: CoordinatorDep) -> Iterator[None]:
    """A place in the small pool of heavy reads (evaluations, pictures): when it is
    full, 503 at once, so heavy reads can never starve /health and the API."""
    if not coordinator.heavy.acquire(blocking=False):  # a refusal holds no thread
        raise HTTPException(
            status.HTTP_503_SERVICE_UNAVAILABLE,
            "too many heavy reads at once; retry shortly",
            headers={"Retry-After": "2"},
        )
    try:
        yield
    finally:
        coordinator.heavy.release()


Heavy = Depends(heavy_slot)
BUSY: dict[int | str, dict[str, Any]] = {
    503: {"model": Message, "description": "too many heavy reads at once"}
}


async def existing_job(job_id: str, coordinator: CoordinatorDep):
    """The job's row, or 404 (before any response starts: a stream too)."""
    return _job_or_404(coordinator, job_id)


async def event_cursor(
    last_event_id: Annotated[str | None, Header(max_length=40)] = None,
    after: Annotated[int | None, Query(ge=0, le=1_000_000_000_000)] = None,
) -> int:
    """Where a stream resumes: after `Last-Event-ID` (or `?after=`)."""
    if last_event_id is None:
        return after or 0
    if not last_event_id.isdigit() or len(last_event_id) > 15:
        raise HTTPException(
            status.HTTP_400_BAD_REQUEST, "Last-Event-ID must be an event id (a decimal integer)"
        )
    return int(last_event_id)


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=JobPublic,
    dependencies=[Depends(require_writer)],
    responses={
        401: {"model": Message},
        403: {"model": Message},
        422: {"description": "invalid spec or over an operator limit"},
        429: {"model": Message, "description": "too many queued jobs"},
    },
)
def submit_job(spec: JobCreate, coordinator: CoordinatorDep) -> JobPublic:
    """Submit a job. It is stored before this answers 201, and starts when enough idle
    workers are connected for all of its islands."""
    try:  # validated once, as the body (a JobCreate is a JobSpec); the domain checks follow
        job_id = coordinator.submit(spec)
    except SubmitRefused as exc:
        if exc.kind == "queue":
            raise HTTPException(status.HTTP_429_TOO_MANY_REQUESTS, str(exc)) from None
        kind = "operator_limit" if exc.kind == "limit" else "rooms"
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            [{"loc": ["body", exc.field], "type": kind, "msg": str(exc)}],
        ) from None
    doc = _public(coordinator, coordinator.store.job(job_id))
    return doc.model_copy(update={"warnings": coordinator.spec_warnings(spec)})


@router.get("", response_model=JobsPublic, dependencies=[Depends(require_reader)])
async def list_jobs(
    coordinator: CoordinatorDep,
    status_: Annotated[JobStatus | None, Query(alias="status")] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=1_000_000_000)] = 0,
) -> Response:
    """Jobs, newest first, optionally of one status."""

    def page() -> str:
        rows, total = coordinator.store.jobs(status_, limit, offset)
        data = [_public(coordinator, r) for r in rows]
        return JobsPublic(data=data, count=total).model_dump_json()

    key = ("jobs", status_, limit, offset)
    return _json(await _read(coordinator, key, page, heavy=limit > 50))


@router.get(
    "/{job_id}",
    response_model=JobPublic,
    dependencies=[Depends(require_reader)],
    responses=NOT_FOUND,
)
async def get_job(job_id: str, coordinator: CoordinatorDep) -> Response:
    """A job: status, each island's generation, best score, steps and worker, the best."""

    def doc() -> str:
        return _public(coordinator, _job_or_404(coordinator, job_id)).model_dump_json()

    return _json(await _read(coordinator, ("job", job_id), doc))


@router.post(
    "/{job_id}/cancel",
    response_model=JobPublic,
    dependencies=[Depends(require_writer)],
    responses={**NOT_FOUND, 409: {"model": Message}},
)
def cancel_job(job_id: str, coordinator: CoordinatorDep) -> JobPublic:
    """Cancel a queued or running job; its islands stop after their current generation."""
    job = _job_or_404(coordinator, job_id)
    if job["status"] in TERMINAL or not coordinator.cancel(job_id):
        job = _job_or_404(coordinator, job_id)
        raise HTTPException(status.HTTP_409_CONFLICT, f"job {job_id} is already {job['status']}")
    return _public(coordinator, coordinator.store.job(job_id))


@router.get(
    "/{job_id}/generations",
    response_model=list[dict],
    dependencies=[Depends(require_reader)],
    responses=NOT_FOUND,
)
async def get_generations(
    job_id: str,
    coordinator: CoordinatorDep,
    island: Annotated[int | None, Query(ge=0, le=1_000_000_000)] = None,
    since: Annotated[int | None, Query(ge=0, le=1_000_000_000)] = None,
    limit: Annotated[int, Query(ge=1, le=100_000)] = 10_000,
    offset: Annotated[int, Query(ge=0, le=1_000_000_000)] = 0,
) -> Response:
    """Generation reports, by island then generation (`since`: from that generation on)."""
    _job_or_404(coordinator, job_id)

    def page() -> str:  # the stored JSON goes out as it is: no parse and re-encode
        return coordinator.store.generations_json(job_id, island, since, limit, offset)

    key = ("generations", job_id, island, since, limit, offset)
    return _json(await _read(coordinator, key, page, heavy=limit > 500))


@router.get("/{job_id}/migrations", dependencies=[Depends(require_reader)], responses=NOT_FOUND)
def get_migrations(
    job_id: str,
    coordinator: CoordinatorDep,
    limit: Annotated[int, Query(ge=1, le=100_000)] = 10_000,
    offset: Annotated[int, Query(ge=0, le=1_000_000_000)] = 0,
) -> list[dict]:
    """The migration log: one row per batch applied (its times also as ISO 8601 UTC)."""
    _job_or_404(coordinator, job_id)
    rows = coordinator.store.migrations(job_id, limit, offset)
    for m in rows:
        m["sent_at_iso"], m["applied_at_iso"] = iso(m["sent_at"]), iso(m["applied_at"])
    return rows


def _best(coordinator, job_id: str) -> tuple[JobSpec, dict]:
    job = _job_or_404(coordinator, job_id)
    spec = JobSpec.model_validate_json(job["spec"])
    if job["best"]:
        return spec, json.loads(job["best"])
    best = job_best(coordinator.store, job_id, spec)
    if best is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"job {job_id} has no results yet")
    return spec, best


@router.get(
    "/{job_id}/best",
    dependencies=[Depends(require_reader), Heavy],
    responses={**NOT_FOUND, **BUSY},
)
def get_best(job_id: str, coordinator: CoordinatorDep) -> dict:
    """The best program (so far, while running): text, score, steps, per-room results,
    island."""
    return _best(coordinator, job_id)[1]


@router.get(
    "/{job_id}/best/path",
    dependencies=[Depends(require_reader), Heavy],
    responses={**NOT_FOUND, **BUSY},
)
def get_best_path(
    job_id: str,
    coordinator: CoordinatorDep,
    room: Annotated[str | None, Query(max_length=100)] = None,
) -> dict:
    """The best program's trajectory in a room (default: the job's first room), with the
    room's walls, grid, target cells and visited cells, for drawing."""
    spec, best = _best(coordinator, job_id)
    try:
        return best_path(spec, best["program"], room)
    except KeyError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(exc.args[0])) from None


@router.get(
    "/{job_id}/best/render",
    dependencies=[Depends(require_reader), Heavy],
    responses={**NOT_FOUND, **BUSY, 200: {"content": {"image/png": {}, "image/svg+xml": {}}}},
    response_class=Response,
)
def get_best_render(
    job_id: str,
    coordinator: CoordinatorDep,
    room: Annotated[str | None, Query(max_length=100)] = None,
    format: Literal["png", "svg"] = "png",
) -> Response:
    """A picture of the best program's path in a room (PNG or SVG)."""
    spec, best = _best(coordinator, job_id)
    try:
        blob = best_render(spec, best["program"], room, format)
    except KeyError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(exc.args[0])) from None
    return Response(blob, media_type="image/png" if format == "png" else "image/svg+xml")


@router.get(
    "/{job_id}/export",
    dependencies=[Depends(require_reader), Heavy],
    responses={**NOT_FOUND, **BUSY, 200: {"content": {"application/zip": {}}}},
    response_class=Response,
)
def export_job(job_id: str, coordinator: CoordinatorDep) -> Response:
    """The job's run folder as a zip: the job spec, settings, the combined and per-island
    history (CSV and JSON), the migration log, the latest checkpoints, the best program
    with its figures, and the convergence and path pictures (`islandgp fetch` unpacks it)."""
    _job_or_404(coordinator, job_id)
    blob = export_zip(coordinator.store, job_id)
    return Response(
        blob,
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="{job_id}.zip"'},
    )


@router.get(
    "/{job_id}/events",
    response_class=JobEventStream,
    status_code=200,
    dependencies=[Depends(require_reader), Depends(existing_job)],
    responses={
        **NOT_FOUND,
        200: {"content": {"text/event-stream": {}}},
        400: {"model": Message, "description": "bad Last-Event-ID"},
    },
)
async def job_events(
    job_id: str, request: Request, cursor: Annotated[int, Depends(event_cursor)]
) -> JobEventStream:
    """Server-Sent Events: every generation report (`generation`), migration
    (`migration`), island change (`island`, `assignment`), job status change
    (`status`) and, while it is queued, each change of why it waits (`placement`), as
    they arrive. Resumable: send `Last-Event-ID` (or `?after=`). The
    stream ends after the job ends."""
    return JobEventStream(request.app.state.event_tails, job_id, cursor)
