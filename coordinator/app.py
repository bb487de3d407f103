"""The FastAPI application: lifespan opens the store and Zenoh, routers, the dashboard."""

from __future__ import annotations

import gc
import logging
import sqlite3
from contextlib import asynccontextmanager
from importlib.resources import files

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse, Response
from fastapi.staticfiles import StaticFiles

from islandgp.common.version import __version__
from islandgp.coordinator.api.event_stream import JobTails
from islandgp.coordinator.api.routes import jobs, system
from islandgp.coordinator.config import CoordinatorSettings
from islandgp.coordinator.metrics import Metrics, RequestTimer
from islandgp.coordinator.service import Coordinator
from islandgp.coordinator.store import Store

DASHBOARD = files("islandgp.dashboards")
log = logging.getLogger(__name__)


def create_app(settings: CoordinatorSettings) -> FastAPI:
    """The app; its store is opened here (a bad database file is a one-line StoreError
    before any server starts), its Zenoh session when the server starts."""
    store = Store(settings.db)
    metrics = Metrics()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        coordinator = Coordinator(settings, store, metrics)
        coordinator.start()
        app.state.coordinator = coordinator
        app.state.event_tails = JobTails(store)
        # everything loaded so far lives as long as the process: keep it out of the
        # collector's scans, which otherwise show as pauses in the latency tail
        gc.collect()
        gc.freeze()
        try:
            yield
        finally:
            coordinator.close()  # closing Zenoh here is what lets uvicorn exit on SIGINT
            store.close()

    app = FastAPI(
        title="islandgp coordinator",
        version=__version__,
        lifespan=lifespan,
        max_body_size=settings.limits.max_body_bytes,
        description="Submit island-model GP jobs, follow them live, get results.",
    )

    @app.exception_handler(RequestValidationError)
    async def invalid_request(request: Request, exc: RequestValidationError) -> JSONResponse:
        """422 naming each field and reason; never echoing the input (it may hold what JSON
        cannot carry back: NaN, Infinity, lone surrogates)."""
        detail = [
            {"loc": [_printable(x) for x in e["loc"]], "type": e["type"], "msg": e["msg"]}
            for e in exc.errors()
        ]
        return JSONResponse(status_code=422, content={"detail": detail})

    @app.exception_handler(sqlite3.Error)
    async def store_failed(request: Request, exc: sqlite3.Error) -> JSONResponse:
        """The store cannot answer (a read-only or full disk): 503, nothing half-written."""
        log.error("store error on %s %s: %s", request.method, request.url.path, exc)
        return JSONResponse(
            status_code=503,
            content={"detail": f"the store cannot be used right now: {exc}"},
            headers={"Retry-After": "5"},
        )

    app.add_middleware(RequestTimer, metrics=metrics)
    app.include_router(jobs.router)
    app.include_router(system.router)
    if not settings.open_reads:
        _declare_closed_reads(app)
    page = (DASHBOARD / "index.html").read_bytes()
    app.mount("/static", StaticFiles(packages=[("islandgp.dashboards", "static")]), name="static")

    @app.get("/", include_in_schema=False)
    def dashboard() -> Response:
        return Response(page, media_type="text/html")

    return app


def _printable(part: object) -> object:
    if isinstance(part, int):
        return part
    return str(part).encode("utf-8", "backslashreplace").decode("utf-8")


def _declare_closed_reads(app: FastAPI) -> None:
    """With closed reads, the OpenAPI document says that every read under /api/v1 needs
    the bearer token too (the check itself is `require_reader`)."""

    def openapi() -> dict:
        if app.openapi_schema is None:
            doc = get_openapi(
                title=app.title,
                version=app.version,
                description=app.description,
                routes=app.routes,
            )
            for path, ops in doc["paths"].items():
                if path.startswith("/api/v1/") and "get" in ops:
                    ops["get"]["security"] = [{"HTTPBearer": []}]
                    ops["get"].setdefault("responses", {}).update(
                        {
                            "401": {"description": "missing bearer token"},
                            "403": {"description": "wrong token"},
                        }
                    )
            app.openapi_schema = doc
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
