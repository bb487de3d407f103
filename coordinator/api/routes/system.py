"""/api/v1/workers, /health and /metrics."""

from __future__ import annotations

import asyncio
from concurrent.futures import ThreadPoolExecutor

from fastapi import APIRouter, Depends, Response
from prometheus_client.exposition import CONTENT_TYPE_LATEST

from islandgp.coordinator.api.deps import CoordinatorDep, require_reader
from islandgp.coordinator.schemas import Health, HostPublic, WorkerPublic, WorkersPublic
from islandgp.wire.status import WorkerState

router = APIRouter(tags=["system"])


@router.get("/api/v1/workers", response_model=WorkersPublic, dependencies=[Depends(require_reader)])
async def list_workers(coordinator: CoordinatorDep) -> Response:
    """Workers seen, one per slot: liveliness (alive), state (idle, busy, gone), current
    assignment, the host each is a slot of; and per connected host its slots' use."""

    def doc() -> str:
        data: list[WorkerPublic] = []
        hosts: dict[str, HostPublic] = {}
        for r in coordinator.store.workers():
            w = WorkerPublic(
                id=r["id"],
                alive=bool(r["alive"]),
                state=r["state"],
                job=r["job"],
                island=r["island"],
                first_seen=r["first_seen"],
                last_seen=r["last_seen"],
                host=r["host"] or r["id"],
                slot=r["slot"] or 0,
                slots=r["slots"] or 1,
                threads=r["threads"],
            )
            data.append(w)
            if w.alive:
                h = hosts.setdefault(
                    w.host, HostPublic(host=w.host, slots=0, connected=0, busy=0, idle=0)
                )
                h.slots = max(h.slots, w.slots)
                h.connected += 1
                h.busy += w.state == WorkerState.BUSY
                h.idle += w.state == WorkerState.IDLE
        return WorkersPublic(
            data=data, count=len(data), hosts=list(hosts.values())
        ).model_dump_json()

    # one quick read, on the event loop, kept until the store's next write
    return Response(coordinator.reads.get(("workers",), doc), media_type="application/json")


# /health and /metrics run on threads of their own: never behind heavy reads, streams or
# any other work in the server's shared thread pool
SYSTEM_POOL = ThreadPoolExecutor(max_workers=2, thread_name_prefix="islandgp-health")


async def _system(fn):
    return await asyncio.get_running_loop().run_in_executor(SYSTEM_POOL, fn)


@router.get("/health", response_model=Health, responses={503: {"model": Health}})
async def health(coordinator: CoordinatorDep, response: Response) -> Health:
    """The store answers and the Zenoh session is open."""
    h = await _system(coordinator.healthy)
    ok = h["store"] and h["zenoh"]
    if not ok:
        response.status_code = 503
    return Health(status="ok" if ok else "unhealthy", **h)


@router.get("/metrics", response_class=Response, responses={200: {"content": {"text/plain": {}}}})
async def metrics(coordinator: CoordinatorDep) -> Response:
    """Prometheus text: jobs by status, reports stored and ingested, migrants, refusals,
    workers and slots, request durations by route, ingest lag, the process (see
    `islandgp.coordinator.metrics`)."""
    return Response(await _system(coordinator.metrics.text), media_type=CONTENT_TYPE_LATEST)
