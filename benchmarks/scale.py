"""Scale benchmark: what one job costs the wire, the router and the coordinator at 5, 20
and 50 islands, fully connected (or `--topology ring` / `random_k`), on one machine.

One router (`islandgp router`), one coordinator (a client of it, as across machines) and
50 worker processes (one slot and one evaluator thread each) on loopback; then one job
each of 5, 20 and 50 islands of 10 programs for 10 generations, with the default
migration (10% every 5 generations, fully connected unless `--topology`, async) and
checkpoints (every 5).
A tap in this process hears every message on `islandgp/**`. Printed, per job size
(figures per island-generation count generations 0..G, so a report is 1.0):

- messages and bytes published per island-generation: generation reports, migrant
  batches, checkpoints, statuses;
- migrant batches received per island-generation, from the islands' own counters
  (`batches_in` of each island's last report): fully connected, each island hears
  every other, N - 1 per batch published;
- bytes into the router (what was published) and out of it (each message times its
  subscribers, the tap left out: a migrant batch goes to the islands that subscribe to
  its source, every other island when fully connected, 1 on a ring, k with random_k)
  per island-generation;
- coordinator and router CPU (user + sys from /proc/PID/stat) over the job, per
  island-generation; the coordinator's idle CPU with every worker connected, for
  reference;
- ingest lag: a report's storage time (the coordinator's event log) minus its `sent_at`,
  median and p90;
- the job's wall time, submit to finished.

    python -m benchmarks.scale [--islands 5,20,50] [--population 10] [--generations 10]
                               [--topology fully_connected|ring|random_k] [--k 2]
                               [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import sqlite3
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "support"))

from cluster import ISLANDGP, Cluster, small_job  # noqa: E402
from zenoh_tap import Tap  # noqa: E402

from islandgp.common.migration import receivers  # noqa: E402
from islandgp.island.local_processes import free_ports, stop_processes  # noqa: E402
from islandgp.wire.session import ZenohSettings  # noqa: E402

KINDS = ("stats", "migrants", "checkpoints", "status")


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a process so far (/proc/PID/stat fields 14 and 15)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_job(c: Cluster, tap: Tap, router_pid: int, islands: int, args) -> dict:
    spec = small_job(
        name=f"scale-{islands}",
        islands=islands,
        population=args.population,
        generations=args.generations,
        seed=islands,
        checkpoint_every=5,
        migration={"interval": 5, "fraction": 0.1, "topology": args.topology, "k": args.k},
    )
    workers = [w.pid for w in c.workers]
    cpu0 = (
        cpu_seconds(c.coordinator.pid),
        cpu_seconds(router_pid),
        sum(map(cpu_seconds, workers)),
    )
    tap.take()
    t0 = time.monotonic()
    job = c.submit(spec)
    done = c.wait_job(job, timeout=900)
    wall = time.monotonic() - t0
    time.sleep(1.0)  # the last messages reach the tap
    cpu1 = (
        cpu_seconds(c.coordinator.pid),
        cpu_seconds(router_pid),
        sum(map(cpu_seconds, workers)),
    )
    lines = [ln for ln in tap.take() if f"/{job}/" in ln["key"]]
    with sqlite3.connect(c.db) as db:
        events = [
            (json.loads(d)["sent_at"], at)
            for d, at in db.execute(
                "SELECT data, at FROM events WHERE job = ? AND kind = 'generation'", (job,)
            )
        ]
        last = [
            json.loads(d)
            for (d,) in db.execute(
                "SELECT data FROM generations WHERE job = ? AND generation = ?",
                (job, args.generations),
            )
        ]
    ig = islands * (args.generations + 1)  # island-generations, 0..G
    count: dict[str, int] = defaultdict(int)
    size: dict[str, int] = defaultdict(int)
    for ln in lines:
        count[ln["kind"]] += 1
        size[ln["kind"]] += ln["bytes"]
    received = sum(r.get("batches_in", 0) for r in last)
    # out of the router: a batch to each island subscribed to its source (an island
    # subscribes to the islands it accepts), the rest to the coordinator
    fanout = {i: len(receivers(args.topology, i, islands, args.k, islands)) for i in range(islands)}
    out = sum(
        ln["bytes"] * fanout[int(ln["key"].rsplit("/", 1)[1])]
        for ln in lines
        if ln["kind"] == "migrants"
    ) + sum(size[k] for k in KINDS if k != "migrants")
    lags = [at - sent for sent, at in events]
    return {
        "islands": islands,
        "topology": args.topology,
        "status": done["status"],
        "wall_s": wall,
        "per_island_generation": {
            **{f"{k}_messages": count[k] / ig for k in KINDS},
            **{f"{k}_bytes": size[k] / ig for k in KINDS},
            "migrants_received": received / ig,
            "bytes_into_router": sum(size[k] for k in KINDS) / ig,
            "bytes_out_of_router": out / ig,
            "coordinator_cpu_ms": 1000 * (cpu1[0] - cpu0[0]) / ig,
            "router_cpu_ms": 1000 * (cpu1[1] - cpu0[1]) / ig,
            "worker_cpu_ms": 1000 * (cpu1[2] - cpu0[2]) / ig,
        },
        "bytes_per_message": {k: size[k] / count[k] if count[k] else 0 for k in KINDS},
        "coordinator_cpu_s": cpu1[0] - cpu0[0],
        "router_cpu_s": cpu1[1] - cpu0[1],
        "ingest_lag_s": {
            "median": float(np.median(lags)) if lags else None,
            "p90": float(np.percentile(lags, 90)) if lags else None,
            "reports": len(lags),
        },
    }


def table(console, rows: list[dict]) -> None:
    from rich.table import Table

    t = Table(title=f"per island-generation (generations 0..G), {rows[0]['topology']}")
    t.add_column("figure")
    for r in rows:
        t.add_column(f"{r['islands']} islands", justify="right")

    def line(name, fn):
        t.add_row(name, *[fn(r) for r in rows])

    pig = "per_island_generation"
    line("job wall time (submit to finished)", lambda r: f"{r['wall_s']:.1f} s")
    for k, label in (
        ("stats", "generation reports"),
        ("migrants", "migrant batches published"),
        ("checkpoints", "checkpoints"),
        ("status", "statuses"),
    ):
        line(
            f"{label}: messages / bytes",
            lambda r, k=k: f"{r[pig][f'{k}_messages']:.2f} / {r[pig][f'{k}_bytes']:.0f} B",
        )
    line("migrant batches received", lambda r: f"{r[pig]['migrants_received']:.2f}")
    line("bytes into the router", lambda r: f"{r[pig]['bytes_into_router']:.0f} B")
    line("bytes out of the router", lambda r: f"{r[pig]['bytes_out_of_router']:.0f} B")
    line("coordinator CPU", lambda r: f"{r[pig]['coordinator_cpu_ms']:.2f} ms")
    line("router CPU", lambda r: f"{r[pig]['router_cpu_ms']:.2f} ms")
    line("worker CPU (evolution, all workers)", lambda r: f"{r[pig]['worker_cpu_ms']:.1f} ms")
    line("coordinator CPU over the job", lambda r: f"{r['coordinator_cpu_s']:.2f} s")
    line(
        "ingest lag median / p90",
        lambda r: (
            f"{1000 * r['ingest_lag_s']['median']:.0f} / {1000 * r['ingest_lag_s']['p90']:.0f} ms"
        ),
    )
    console.print(t)


def main(argv: list[str] | None = None) -> int:
    from rich.console import Console

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--islands", default="5,20,50", help="job sizes, comma-separated")
    ap.add_argument("--population", type=int, default=10)
    ap.add_argument("--generations", type=int, default=10)
    ap.add_argument(
        "--topology", default="fully_connected", choices=("fully_connected", "ring", "random_k")
    )
    ap.add_argument("--k", type=int, default=2, help="random_k: senders each island accepts")
    ap.add_argument("--json", help="also write the figures to this file")
    args = ap.parse_args(argv)
    sizes = [int(x) for x in args.islands.split(",")]
    console = Console(width=160)
    console.print(
        f"[bold]islandgp scale benchmark[/bold] (loopback; islands {sizes} x "
        f"{args.population} programs, {args.generations} generations, {args.topology})"
    )
    began = time.monotonic()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        (port,) = free_ports(1)
        router = f"tcp/127.0.0.1:{port}"
        router_log = open(Path(tmp) / "router.log", "w")  # noqa: SIM115
        router_proc = subprocess.Popen(
            [ISLANDGP, "router", "--listen", router], stdout=router_log, stderr=subprocess.STDOUT
        )
        c = Cluster(Path(tmp), extra=["--connect", router])
        c.router = router
        try:
            time.sleep(1.0)
            c.start_coordinator()
            n = max(sizes)
            t0 = time.monotonic()
            with console.status(f"starting {n} worker processes..."):
                env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
                c.start_workers(n, env=env, extra=["--threads", "1"])
                c.wait_workers(n, timeout=900)
            console.print(f"{n} workers idle after {time.monotonic() - t0:.0f} s")
            idle0 = cpu_seconds(c.coordinator.pid)
            time.sleep(5.0)
            idle = (cpu_seconds(c.coordinator.pid) - idle0) / 5.0
            console.print(
                f"coordinator CPU at rest with {n} workers connected: {1000 * idle:.0f} ms/s"
            )
            with Tap(ZenohSettings(mode="client", connect=[router])) as tap:
                for k in sizes:
                    with console.status(f"a job of {k} islands..."):
                        rows.append(run_job(c, tap, router_proc.pid, k, args))
                    c.wait_workers(n, timeout=120)  # all idle again
        finally:
            c.close()
            stop_processes([router_proc])
            router_log.close()
    table(console, rows)
    console.print(f"benchmark wall time: {time.monotonic() - began:.0f} s")
    if args.json:
        Path(args.json).write_text(
            json.dumps({"idle_coordinator_cpu_s_per_s": idle, "jobs": rows}, indent=2) + "\n"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
