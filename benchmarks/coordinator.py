"""Coordinator benchmark: report ingest rate, REST latency under load, memory at 1M reports.

Prints, measured in this run:
- generation reports ingested per second, through the coordinator's ingest path (decode
  and store in batched transactions), and end to end over Zenoh into a running
  coordinator process;
- REST latency (median and 99th percentile) with 50 concurrent clients on loopback
  while a job runs;
- the coordinator process's resident memory with 1,000,000 stored reports.
"""

from __future__ import annotations

import asyncio
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "support"))

from cluster import Cluster, small_job  # noqa: E402

from islandgp.coordinator.store import Store  # noqa: E402
from islandgp.wire.messages import GenerationMessage  # noqa: E402

TARGET_INGEST = 5000
TARGET_P99_MS = 50
# generations of the job the load runs beside: the coordinator's default limit, so the job
# outlives the benchmark; the reports sent over Zenoh claim generations below it
LONG_JOB = 100_000


PROGRAM = "(PROGN2 MF (IFLTE S00 S03 TL TR))"
ROOMS = "learning"  # a fixed room set: one evaluator serves every generation's check
BEHAVIOUR = "wall"  # as small_job's
_FIGURES: dict[str, tuple[float, int]] = {}


def figures(rooms: str = ROOMS) -> tuple[float, int]:
    """PROGRAM's true score and steps on `rooms`: the coordinator scores every report's
    best itself and refuses a report that claims other figures."""
    if rooms not in _FIGURES:
        from islandgp.common.settings import JobSpec
        from islandgp.coordinator.verify import Verifier

        _FIGURES[rooms] = Verifier().score(
            JobSpec(rooms=rooms, behaviour=BEHAVIOUR), 0, "learning", 0, PROGRAM
        )
    return _FIGURES[rooms]


def report(job: str, island: int, gen: int) -> GenerationMessage:
    score, steps = figures()
    return GenerationMessage(
        job=job,
        island=island,
        generation=gen,
        best_score=score,
        mean_score=20.0,
        median_score=18.0,
        best_steps=steps,
        mean_size=40.0,
        max_size=120,
        distinct=390,
        evaluations=380,
        seconds=0.5,
        best_program=PROGRAM,
    )


def reports_ingested(c: Cluster) -> float:
    """Generation reports the coordinator has ingested (its /metrics counter)."""
    for line in c.get("/metrics").text.splitlines():
        if line.startswith("islandgp_reports_ingested"):
            return float(line.split()[-1])
    return 0.0


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def running_job(store: Store, job: str, islands: int, generations: int) -> list[bytes]:
    """A running job whose islands are assigned; returns each island's secret."""
    from islandgp.common.settings import JobSpec
    from islandgp.wire.trust import new_secret

    spec = JobSpec(
        islands=islands, generations=generations, population=10, rooms=ROOMS, behaviour=BEHAVIOUR
    )
    store.add_job(job, "bench", spec.model_dump(mode="json"), islands, new_secret())
    store.start_job(job)
    secrets = [new_secret() for _ in range(islands)]
    for i, secret in enumerate(secrets):
        store.assign(job, i, "w-bench", 0, f"{job}-a{i}", secret)
    return secrets


def signed(job: str, secrets: list[bytes], island: int, gen: int) -> bytes:
    from islandgp.wire.trust import seal_hmac

    return seal_hmac(secrets[island], f"{job}-a{island}", report(job, island, gen).encode())


def fill_store(db: Path, n: int) -> int:
    """A store holding one running job of 10 islands with `n` generation reports, each
    from its island's assignment; returns the number stored."""
    store = Store(db)
    running_job(store, "jbig", 10, 99_999)
    stored = 0
    for start in range(0, n, 20_000):
        rows = [
            {**report("jbig", i % 10, i // 10).model_dump(), "assignment": f"jbig-a{i % 10}"}
            for i in range(start, min(n, start + 20_000))
        ]
        stored += store.ingest(rows, [], [])
    store.close()
    return stored


def ingest_in_process(tmp: Path, n: int) -> float:
    """Reports through the coordinator's whole ingest path: the gate (proof, ownership,
    range), decoding, and SQLite in batched transactions."""
    from islandgp.coordinator.config import CoordinatorSettings
    from islandgp.coordinator.service import Coordinator

    store = Store(tmp / "ingest.db")
    secrets = running_job(store, "jb", 10, 1_000_000)
    coord = Coordinator(CoordinatorSettings(db=str(tmp / "ingest.db")), store)
    blobs = [("stats", signed("jb", secrets, i % 10, i // 10)) for i in range(n)]
    t0 = time.perf_counter()
    for k in range(0, n, 2000):  # the ingest thread's batch size
        coord.ingest(blobs[k : k + 2000])
    rate = n / (time.perf_counter() - t0)
    stored = store.read("SELECT COUNT(*) AS n FROM generations WHERE job = 'jb'")[0]["n"]
    if stored != n:
        raise RuntimeError(f"the coordinator stored {stored} of {n} reports: it refused some")
    return rate


def ingest_over_zenoh(c: Cluster, job: str, n: int) -> float:
    """Signed reports published over Zenoh into the running coordinator (the benchmark
    signs with the secrets it reads from the coordinator's own store)."""
    import sqlite3

    from islandgp.wire.session import ZenohSettings, open_session
    from islandgp.wire.trust import seal_hmac

    with sqlite3.connect(c.db) as db:
        keys = dict(
            db.execute(
                "SELECT island, aid || ':' || hex(secret) FROM assignments WHERE job = ? "
                "AND ended_at IS NULL",
                (job,),
            ).fetchall()
        )
    islands = sorted(keys)

    def blob(i: int) -> bytes:
        island = islands[i % len(islands)]
        aid, secret = keys[island].split(":")
        body = report(job, island, LONG_JOB // 2 + i // len(islands)).encode()
        return seal_hmac(bytes.fromhex(secret), aid, body)

    with open_session(ZenohSettings(mode="client", connect=[c.router])) as s:
        import zenoh

        pubs = [
            s.declare_publisher(
                f"islandgp/{job}/stats/{i}", congestion_control=zenoh.CongestionControl.BLOCK
            )
            for i in islands
        ]
        blobs = [blob(i) for i in range(n)]
        before = c.get(f"/api/v1/jobs/{job}/generations", params={"limit": 1}).status_code
        assert before == 200
        t0 = time.perf_counter()
        for i, b in enumerate(blobs):
            pubs[i % len(islands)].put(b)
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and reports_ingested(c) < n:
            time.sleep(0.05)
        dt = time.perf_counter() - t0
        for p in pubs:
            p.undeclare()
    return n / dt


async def load(url: str, job: str, clients: int, seconds: float) -> list[float]:
    lat: list[float] = []
    paths = [
        f"/api/v1/jobs/{job}",
        "/api/v1/jobs?limit=10",
        "/api/v1/workers",
        f"/api/v1/jobs/{job}/generations?island=0&since=0&limit=50",
    ]
    stop = time.monotonic() + seconds

    async def client(k: int):
        async with httpx.AsyncClient(base_url=url, timeout=30) as c:
            i = k
            while time.monotonic() < stop:
                t0 = time.perf_counter()
                r = await c.get(paths[i % len(paths)])
                lat.append(time.perf_counter() - t0)
                assert r.status_code == 200
                i += 1

    await asyncio.gather(*(client(k) for k in range(clients)))
    return lat


WRK_SCRIPT = """
local paths = {%s}
local i = 0
request = function()
  i = i + 1
  return wrk.format("GET", paths[(i %% #paths) + 1])
end
"""


def _ms(text: str) -> float:
    for unit, scale in (("us", 1e-3), ("ms", 1.0), ("s", 1000.0)):
        if text.endswith(unit):
            return float(text[: -len(unit)]) * scale
    return float(text)


def load_wrk(url: str, job: str, clients: int, seconds: int) -> dict | None:
    """50 connections from wrk (a C load generator, Debian's `wrk`), so the client does
    not eat the CPU the server needs; None when wrk is not installed."""
    import shutil
    import subprocess

    if shutil.which("wrk") is None:
        return None
    paths = [
        f"/api/v1/jobs/{job}",
        "/api/v1/jobs?limit=10",
        "/api/v1/workers",
        f"/api/v1/jobs/{job}/generations?island=0&since=0&limit=50",
    ]
    with tempfile.NamedTemporaryFile("w", suffix=".lua", delete=False) as fh:
        fh.write(WRK_SCRIPT % ", ".join(f'"{p}"' for p in paths))
    out = subprocess.run(
        ["wrk", "-t2", f"-c{clients}", f"-d{seconds}s", "--latency", "-s", fh.name, url],
        capture_output=True,
        text=True,
        timeout=seconds + 60,
    )
    found = {}
    for line in out.stdout.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[0] in ("50%", "99%"):
            found[parts[0]] = _ms(parts[1])
        if line.startswith("Requests/sec:"):
            found["rps"] = float(line.split()[1])
        if "Non-2xx" in line:
            found["errors"] = int(line.split()[-1])
    return found


def main() -> int:
    from rich.console import Console

    skip_memory = "--skip-memory" in sys.argv

    console = Console(width=160)
    console.print("[bold]islandgp coordinator benchmark[/bold] (loopback)")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        with console.status("ingest path, 50,000 reports in batches..."):
            rate = ingest_in_process(tmp, 50_000)
        console.print(
            f"ingest (decode + SQLite, batched):   {rate:9.0f} reports/s   target >= "
            f"{TARGET_INGEST}: {'meets target' if rate >= TARGET_INGEST else 'MISSES'}"
        )
        c = Cluster(tmp / "cluster")
        (tmp / "cluster").mkdir()
        try:
            c.start_coordinator()
            # the workers evolve at low priority, one thread each, as on a shared machine;
            # the coordinator must still answer while they keep both cores busy
            import os as _os

            c.start_workers(2, env={**_os.environ, "NUMBA_NUM_THREADS": "1"}, nice=10)
            c.wait_workers(2)
            job = c.submit(small_job(islands=2, generations=LONG_JOB, population=100, rooms=ROOMS))
            c.wait_job(job, states=("running",))
            with console.status("50 concurrent clients for 10 s while a job runs..."):
                wrk = load_wrk(c.url, job, 50, 10)
                lat = asyncio.run(load(c.url, job, 50, 10.0))
            p50, p99 = 1000 * np.percentile(lat, 50), 1000 * np.percentile(lat, 99)
            if wrk:
                ok = wrk["99%"] < TARGET_P99_MS
                console.print(
                    f"REST latency, 50 wrk connections:    median {wrk['50%']:6.1f} ms, p99 "
                    f"{wrk['99%']:6.1f} ms ({wrk['rps']:.0f} requests/s, "
                    f"{wrk.get('errors', 0)} non-2xx)   target p99 < {TARGET_P99_MS} ms: "
                    f"{'meets target' if ok else 'MISSES target'}"
                )
            else:
                console.print(
                    "wrk is not installed (apt-get install wrk): only the Python "
                    "client's figure below"
                )
            console.print(
                f"REST latency, 50 Python clients:     median {p50:6.1f} ms, p99 {p99:6.1f} ms "
                f"over {len(lat)} requests ({len(lat) / 10:.0f}/s; this client shares the cores)"
            )
            with console.status("end to end over Zenoh, 20,000 reports..."):
                zrate = ingest_over_zenoh(c, job, 20_000)
            console.print(f"ingest over Zenoh, end to end:       {zrate:9.0f} reports/s")
            c.post(f"/api/v1/jobs/{job}/cancel")
        finally:
            c.close()
        if skip_memory:
            return 0
        with console.status("filling a store with 1,000,000 reports..."):
            fill_store(tmp / "big.db", 1_000_000)
        big = Cluster(tmp / "big")
        (tmp / "big").mkdir()
        big.db = tmp / "big.db"
        try:
            big.start_coordinator()
            for path in (
                "/api/v1/jobs",
                "/api/v1/jobs/jbig",
                "/metrics",
                "/api/v1/jobs/jbig/generations?island=3&since=99000",
            ):
                assert big.get(path).status_code == 200
            mem = rss_mb(big.coordinator.pid)
            size = (tmp / "big.db").stat().st_size / 2**20
            console.print(
                f"coordinator memory, 1,000,000 stored reports: {mem:7.1f} MB RSS "
                f"(database file {size:.0f} MB)"
            )
        finally:
            big.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
