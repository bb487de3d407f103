"""The coordinator's Prometheus figures (`GET /metrics`), kept cheap to scrape.

Cumulative figures are counters (`_total`), what holds now are gauges (docs/rest.md's
"Metrics" lists them all): jobs by status, reports stored (gauges); reports ingested,
migrants, refused messages, read cache hits and misses (counters); workers by state
with `gone`, slots busy and idle, in all and per host (gauges); HTTP request durations
by route template, and the ingest lag of generation reports (histograms); and the
process's own figures.

A scrape reads one small query (jobs by status, workers by state) and figures kept in
memory; no table of reports or migrations is scanned.
"""

from __future__ import annotations

import time
from collections import Counter
from typing import Protocol

from prometheus_client import (
    CollectorRegistry,
    Histogram,
    PlatformCollector,
    ProcessCollector,
    generate_latest,
)
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily
from prometheus_client.registry import Collector

from islandgp.coordinator.gate import Gate
from islandgp.coordinator.read_cache import ReadCache
from islandgp.coordinator.scheduler import Workers
from islandgp.coordinator.store import Store
from islandgp.wire.status import JobStatus, WorkerState


class Observed(Protocol):
    """What a scrape reads of the coordinator (`islandgp.coordinator.service.Coordinator`),
    typed by shape so that the figures sit below the service that keeps them."""

    store: Store
    gate: Gate
    reads: ReadCache
    workers: Workers
    ingested: int
    refused_workers: Counter[str]
    refused_early: Counter[tuple[str, str]]


REQUEST_BUCKETS = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60)
LAG_BUCKETS = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60, 300)
UNMATCHED = "unmatched"  # the route label of a request no route took (a 404)


class Metrics:
    """The registry: process figures, the two histograms, and the coordinator's figures
    once `watch` is called."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        ProcessCollector(registry=self.registry)
        PlatformCollector(registry=self.registry)
        self.requests = Histogram(
            "islandgp_http_request_duration_seconds",
            "HTTP requests: seconds to the last byte (an event stream: its whole life), by "
            "method, route template and status",
            ["method", "route", "status"],
            buckets=REQUEST_BUCKETS,
            registry=self.registry,
        )
        self.ingest_lag = Histogram(
            "islandgp_ingest_lag_seconds",
            "seconds from a generation report's sending (its sent_at) to its storage",
            buckets=LAG_BUCKETS,
            registry=self.registry,
        )
        self._watched = False

    def watch(self, coordinator: Observed) -> None:
        if not self._watched:
            self.registry.register(_Figures(coordinator))
            self._watched = True

    def text(self) -> bytes:
        return generate_latest(self.registry)


class _Figures(Collector):
    """The coordinator's current figures, read at each scrape."""

    def __init__(self, coordinator: Observed):
        self.c = coordinator

    def collect(self):
        c = self.c
        counts = c.store.counts()
        jobs = GaugeMetricFamily("islandgp_jobs", "jobs by status", labels=["status"])
        for st in JobStatus:
            jobs.add_metric([st.value], counts["jobs"].get(st, 0))
        yield jobs
        yield GaugeMetricFamily(
            "islandgp_generation_reports", "generation reports stored", value=c.store.report_rows
        )
        yield CounterMetricFamily(
            "islandgp_reports_ingested", "generation reports stored since start", value=c.ingested
        )
        yield CounterMetricFamily(
            "islandgp_migrants",
            "migrants applied, in the generation reports stored since start (all jobs)",
            value=c.store.migrants_stored,
        )
        refused = CounterMetricFamily(
            "islandgp_refused_messages",
            "messages refused: island messages by the gate (no valid proof, superseded, out "
            "of range, ...), worker states without a valid signature",
            labels=["channel", "reason"],
        )
        for (channel, reason), n in list(c.gate.rejected.items()):
            refused.add_metric([channel, reason], n)
        for reason, n in list(c.refused_workers.items()):
            refused.add_metric(["worker-state", reason], n)
        for (channel, reason), n in list(c.refused_early.items()):
            refused.add_metric([channel, reason], n)
        yield refused
        cache = CounterMetricFamily(
            "islandgp_read_cache",
            "API documents served from the read cache (hit) or built (miss)",
            labels=["result"],
        )
        cache.add_metric(["hit"], c.reads.hits)
        cache.add_metric(["miss"], c.reads.misses)
        yield cache
        yield from self._workers(counts["workers"])

    def _workers(self, states: dict[str, int]):
        workers = GaugeMetricFamily(
            "islandgp_workers",
            "worker processes (one per slot) by state; gone: seen, and their liveliness "
            "token vanished",
            labels=["state"],
        )
        names = [WorkerState.IDLE.value, WorkerState.BUSY.value, WorkerState.GONE.value]
        for state in names + sorted(set(states) - set(names)):
            workers.add_metric([state], states.get(state, 0))
        yield workers
        use = self.c.workers.slot_use()
        slots = GaugeMetricFamily("islandgp_slots", "connected slots by state", labels=["state"])
        per_host = GaugeMetricFamily(
            "islandgp_host_slots",
            "connected slots per host (worker), by state",
            labels=["host", "state"],
        )
        for state in ("busy", "idle"):
            slots.add_metric([state], sum(u[state] for u in use.values()))
            for host, u in sorted(use.items()):
                per_host.add_metric([host, state], u[state])
        yield slots
        yield per_host


class RequestTimer:
    """ASGI middleware: every HTTP request's duration into the histogram, labelled by
    method, the route's path template (never the raw path, so the labels stay few) and
    the status."""

    def __init__(self, app, metrics: Metrics):
        self.app = app
        self.histogram = metrics.requests

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = 500

        async def timed_send(message):
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, timed_send)
        finally:
            route = getattr(scope.get("route"), "path", None) or UNMATCHED
            self.histogram.labels(scope["method"], route, str(status)).observe(
                time.perf_counter() - start
            )
