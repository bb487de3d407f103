"""Hostile-load benchmark: the figures of issue 27's *Done when*, measured, never asserted.

Prints, for a real coordinator process on loopback (a job running on two niced workers):
- `/health` latency (median, 95th percentile, maximum) alone, under 500 open event
  streams, and under 300 clients asking for renders as fast as they are answered;
- the coordinator's resident memory before and after 1,000,000 forged envelopes (fresh
  signer ids, a forged HMAC each) published on a job's report keys, and how many of
  them it refused.

The load generator runs on the same two cores as the coordinator, so the figures are
an upper bound on what a machine with a separate client would see.
"""

from __future__ import annotations

import argparse
import asyncio
import multiprocessing
import os
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "support"))

from cluster import Cluster, refused, small_job  # noqa: E402

from benchmarks.coordinator import reports_ingested, rss_mb  # noqa: E402

TARGET_P95_MS = 100
STREAMS = 500
RENDERS = 300
ENVELOPES = 1_000_000
STATUS_CHANNEL = "status"


def probe_health(url: str, seconds: float) -> list[float]:
    """GET /health every 20 ms for `seconds` on one kept-alive connection; latencies."""
    lat = []
    stop = time.monotonic() + seconds
    with httpx.Client(base_url=url, timeout=30) as client:
        while time.monotonic() < stop:
            t0 = time.perf_counter()
            assert client.get("/health").status_code == 200
            lat.append(time.perf_counter() - t0)
            time.sleep(0.02)
    return lat


def _load_process(kind: str, url: str, job: str, n: int, stop, out) -> None:
    counts: dict = {}
    load = (streams if kind == "streams" else renders)(url, job, n)
    try:
        asyncio.run(load(stop, counts))
    finally:
        out.put(counts)


def under(kind: str, url: str, job: str, n: int, seconds: float) -> tuple[list[float], dict]:
    """/health latencies while `n` clients of `kind` run in a process of their own (so
    that the load's Python does not slow the probe's)."""
    ctx = multiprocessing.get_context("spawn")
    stop, out = ctx.Event(), ctx.Queue()
    proc = ctx.Process(target=_load_process, args=(kind, url, job, n, stop, out))
    proc.start()
    time.sleep(5)  # the load in place first
    lat = probe_health(url, seconds)
    stop.set()
    counts = out.get(timeout=120)
    proc.join(60)
    return lat, counts


def streams(url: str, job: str, n: int):
    async def load(stop, counts: dict) -> None:
        limits = httpx.Limits(max_connections=n + 10, max_keepalive_connections=0)
        async with httpx.AsyncClient(base_url=url, timeout=None, limits=limits) as client:

            async def one() -> None:
                try:
                    async with client.stream("GET", f"/api/v1/jobs/{job}/events") as r:
                        counts[r.status_code] = counts.get(r.status_code, 0) + 1
                        async for _ in r.aiter_bytes():
                            if stop.is_set():
                                return
                except httpx.HTTPError as exc:
                    counts[type(exc).__name__] = counts.get(type(exc).__name__, 0) + 1

            tasks = [asyncio.create_task(one()) for _ in range(n)]
            while not stop.is_set():
                await asyncio.sleep(0.1)
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

    return load


def renders(url: str, job: str, n: int):
    async def load(stop, counts: dict) -> None:
        limits = httpx.Limits(max_connections=n + 10)
        async with httpx.AsyncClient(base_url=url, timeout=60, limits=limits) as client:

            async def one() -> None:
                while not stop.is_set():
                    try:
                        r = await client.get(f"/api/v1/jobs/{job}/best/render")
                        key: object = r.status_code
                    except httpx.HTTPError as exc:  # a kept-alive connection the server
                        key = type(exc).__name__  # closed as it was reused, say
                    counts[key] = counts.get(key, 0) + 1

            await asyncio.gather(*(one() for _ in range(n)))

    return load


def forge(c: Cluster, job: str, n: int, start: int = 0) -> float:
    """`n` envelopes with fresh signer ids (numbered from `start`) and a random key on the
    job's report keys; seconds to publish them."""
    import zenoh

    from islandgp.wire.keys import STATUS, island_key
    from islandgp.wire.messages import StatusMessage
    from islandgp.wire.session import ZenohSettings, open_session
    from islandgp.wire.trust import seal_hmac

    body = StatusMessage(job=job, island=0, state="running").encode()
    key = os.urandom(32)
    with open_session(ZenohSettings(mode="client", connect=[c.router])) as s:
        pub = s.declare_publisher(
            island_key(job, STATUS, 0), congestion_control=zenoh.CongestionControl.BLOCK
        )
        t0 = time.perf_counter()
        for k in range(start, start + n):
            pub.put(seal_hmac(key, f"forged-{k}", body))
        dt = time.perf_counter() - t0
        pub.undeclare()
    return dt


def answers(counts: dict) -> str:
    return ", ".join(f"{n} x {code}" for code, n in sorted(counts.items(), key=str))


def ms(lat: list[float]) -> str:
    p50, p95 = 1000 * np.percentile(lat, 50), 1000 * np.percentile(lat, 95)
    verdict = "meets target" if p95 < TARGET_P95_MS else "MISSES target"
    return (
        f"median {p50:6.1f} ms, p95 {p95:6.1f} ms, max {1000 * max(lat):7.1f} ms "
        f"({len(lat)} probes)   target p95 < {TARGET_P95_MS} ms: {verdict}"
    )


def refused_status(c: Cluster) -> float:
    return sum(v for (ch, _), v in refused(c).items() if ch == STATUS_CHANNEL)


def flood(c: Cluster, job: str, pid: int, console) -> None:
    """The forged envelopes in rounds of a quarter, the coordinator's memory after each:
    bounded memory levels off, a leak grows by about the same step every round."""
    rounds = 4
    step = ENVELOPES // rounds
    before = rss_mb(pid)
    console.print(f"coordinator RSS before the forgeries: {before:.0f} MB")
    base = refused_status(c)
    for r in range(rounds):
        with console.status(f"publishing forged envelopes {r * step:,} to {(r + 1) * step:,}..."):
            dt = forge(c, job, step, start=r * step)
            want = base + (r + 1) * step
            n, last, deadline = 0.0, -1.0, time.monotonic() + 600
            while n != last and n < want and time.monotonic() < deadline:
                last = n  # until every one is refused, or none more for 5 s
                time.sleep(5)
                n = refused_status(c)
        now = rss_mb(pid)
        console.print(
            f"  after {(r + 1) * step:>9,} forged envelopes ({dt:.0f} s to publish this "
            f"round): {n - base:>9,.0f} refused, RSS {now:.0f} MB ({now - before:+.0f} MB)"
        )


def main(argv: list[str] | None = None) -> int:
    from rich.console import Console

    parser = argparse.ArgumentParser(prog="python -m benchmarks.hostile", description=__doc__)
    parser.add_argument(
        "--only",
        choices=["streams", "renders", "forgeries"],
        action="append",
        help="measure only this load (repeatable; default: all three)",
    )
    parts = set(parser.parse_args(argv).only or ["streams", "renders", "forgeries"])
    console = Console(width=160)
    console.print("[bold]islandgp hostile-load benchmark[/bold] (loopback, one machine)")
    with tempfile.TemporaryDirectory() as tmp:
        c = Cluster(Path(tmp))
        try:
            c.start_coordinator()
            pid = c.coordinator.pid  # type: ignore[union-attr]
            env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
            c.start_workers(2, env=env, nice=10)
            done = c.submit(small_job())
            assert c.wait_job(done, timeout=240)["status"] == "finished"
            # a job at a pace of a few generations a second per island, as real jobs go
            job = c.submit(small_job(generations=100_000, population=300, rooms="learning"))
            c.wait_job(job, states=("running",))
            console.print(f"/health alone:                  {ms(probe_health(c.url, 10))}")
            if "streams" in parts:
                with console.status(f"{STREAMS} event streams..."):
                    t0, n0 = time.monotonic(), reports_ingested(c)
                    lat, counts = under("streams", c.url, job, STREAMS, 15)
                    rate = (reports_ingested(c) - n0) / (time.monotonic() - t0)
                console.print(f"/health, {STREAMS} event streams:     {ms(lat)}")
                console.print(
                    f"  streams answered: {answers(counts)}; the job made {rate:.0f} "
                    f"generation reports a second, each an event to every stream"
                )
            if "renders" in parts:
                with console.status(f"{RENDERS} clients asking for renders..."):
                    lat, counts = under("renders", c.url, done, RENDERS, 15)
                console.print(f"/health, {RENDERS} render clients:    {ms(lat)}")
                console.print(f"  renders answered: {answers(counts)}")
            if "forgeries" in parts:
                flood(c, job, pid, console)
            c.post(f"/api/v1/jobs/{job}/cancel")
        finally:
            c.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
