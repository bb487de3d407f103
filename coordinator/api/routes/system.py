"""/api/v1/workers, /health and /metrics."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Response
from prometheus_client import CollectorRegistry, Counter, Gauge, generate_latest
from prometheus_client.exposition import CONTENT_TYPE_LATEST

from islandgp.coordinator.api.deps import CoordinatorDep, require_reader
from islandgp.coordinator.schemas import Health, WorkerPublic, WorkersPublic
from islandgp.wire.status import JobStatus, WorkerState

router = APIRouter(tags=["system"])


@router.get("/api/v1/workers", response_model=WorkersPublic, dependencies=[Depends(require_reader)])
async def list_workers(coordinator: CoordinatorDep) -> Response:
    """Workers seen: liveliness (alive), state (idle, busy, gone), current assignment."""

    def doc() -> str:
        data = [
            WorkerPublic(
                id=r["id"],
                alive=bool(r["alive"]),
                state=r["state"],
                job=r["job"],
                island=r["island"],
                first_seen=r["first_seen"],
                last_seen=r["last_seen"],
            )
            for r in coordinator.store.workers()
        ]
        return WorkersPublic(data=data, count=len(data)).model_dump_json()

    # one quick read, on the event loop, kept until the store's next write
    return Response(coordinator.reads.get(("workers",), doc), media_type="application/json")


@router.get("/health", response_model=Health, responses={503: {"model": Health}})
def health(coordinator: CoordinatorDep, response: Response) -> Health:
    """The store answers and the Zenoh session is open."""
    h = coordinator.healthy()
    ok = h["store"] and h["zenoh"]
    if not ok:
        response.status_code = 503
    return Health(status="ok" if ok else "unhealthy", **h)


@router.get("/metrics", response_class=Response, responses={200: {"content": {"text/plain": {}}}})
def metrics(coordinator: CoordinatorDep) -> Response:
    """Prometheus text: jobs by status, generation reports ingested, migrants, workers."""
    counts = coordinator.store.counts()
    reg = CollectorRegistry()
    jobs = Gauge("islandgp_jobs", "jobs by status", ["status"], registry=reg)
    for st in JobStatus:
        jobs.labels(st).set(counts["jobs"].get(st, 0))
    Gauge("islandgp_generation_reports", "generation reports stored", registry=reg).set(
        counts["generations"]
    )
    Gauge("islandgp_reports_ingested", "generation reports ingested since start", registry=reg).set(
        coordinator.ingested
    )
    Gauge("islandgp_migrants", "migrants applied (all jobs)", registry=reg).set(counts["migrants"])
    cache = Gauge(
        "islandgp_read_cache", "API documents served from the read cache", ["result"], registry=reg
    )
    cache.labels("hit").set(coordinator.reads.hits)
    cache.labels("miss").set(coordinator.reads.misses)
    workers = Gauge("islandgp_workers", "connected workers by state", ["state"], registry=reg)
    for ws in (WorkerState.IDLE, WorkerState.BUSY):
        workers.labels(ws).set(counts["workers"].get(ws, 0))
    refused = Counter(
        "islandgp_refused_messages",
        "island messages refused by the gate (no valid proof, superseded, out of range, ...)",
        ["channel", "reason"],
        registry=reg,
    )
    for (channel, reason), n in list(coordinator.gate.rejected.items()):
        refused.labels(channel, reason).inc(n)
    for reason, n in list(coordinator.refused_workers.items()):
        refused.labels("worker-state", reason).inc(n)
    return Response(generate_latest(reg), media_type=CONTENT_TYPE_LATEST)
