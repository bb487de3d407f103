"""Island benchmark: migration cost on loopback and the speed-up of island processes.

Prints, measured in this run: the transport latency of a migrant batch (publish to
receipt) and publish-to-apply time, bytes per batch, migration time as a share of
generation time (10% every 5 generations) with async migration, which never waits, and
with sync migration (the default), whose waits for a neighbour's batch count; each
island scores its immigrants itself (a batch's scores are never trusted), so the async
share is also printed beyond those evaluations, the part the target bounds. Then the
throughput of 2 island processes against 1 (each process single-threaded, so the
islands are what runs in parallel).
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from islandgp.common.settings import JobSpec
from islandgp.island.archipelago import Archipelago

TARGET_OVERHEAD = 0.01
TARGET_SPEEDUP = 1.8


def run(spec: JobSpec, threads: int | None) -> tuple[Archipelago, float]:
    env = dict(os.environ)
    if threads is not None:
        env["NUMBA_NUM_THREADS"] = str(threads)
    with tempfile.TemporaryDirectory() as tmp:
        arch = Archipelago(spec, Path(tmp) / "run", env=env, watch_migrants=True)
        try:
            arch.start()
            # time from the first generation-0 report to the last report
            assert arch.wait(timeout=1800)
        finally:
            arch.close()
    first = min(m.sent_at for r in arch.reports.values() for m in r.values() if m.generation == 0)
    last = max(m.sent_at for r in arch.reports.values() for m in r.values())
    return arch, last - first


def main() -> int:
    from rich.console import Console

    console = Console(width=160)
    console.print("[bold]islandgp island benchmark[/bold] (learning set, loopback Zenoh)")
    # async: migration's own cost (sending, receiving, applying) with no waiting;
    # sync (the default): the same plus each island's wait for its neighbour's batch
    shares = {}
    for mode in ("async", "sync"):
        spec = JobSpec.model_validate(
            {
                "rooms": "learning",
                "islands": 2,
                "population": 400,
                "generations": 30,
                "seed": 1,
                "migration": {"mode": mode},
            }
        )
        with console.status(f"2 islands x 400, 30 generations, {mode} migration..."):
            arch, wall = run(spec, threads=1)
        gen_s = sum(m.seconds for r in arch.reports.values() for m in r.values())
        mig_s = sum(m.migration_seconds for r in arch.reports.values() for m in r.values())
        shares[mode] = mig_s / (gen_s + mig_s)
        if mode == "async":
            recs = arch.migrations()
            # transport: publish on an island to receipt by the launcher's process
            transport = [arch.batch_arrivals[k] - b.sent_at for k, b in arch.batches.items()]
            apply = [r["applied_at"] - r["sent_at"] for r in recs]
            sizes = [len(b.encode()) for b in arch.batches.values()]
            immigrants = sum(r["count"] for r in recs)
            scored = sum(m.evaluations for r in arch.reports.values() for m in r.values())
            scoring = immigrants / (immigrants + scored)
    console.print(f"batches applied: {len(recs)}, programs per batch: {recs[0]['count']}")
    console.print(
        f"publish -> receipt (transport):  median {1000 * np.median(transport):7.2f} ms"
        f"   p90 {1000 * np.percentile(transport, 90):7.2f} ms"
    )
    console.print(f"publish -> apply (async, next point): median {np.median(apply):6.2f} s")
    console.print(f"bytes per batch:                 median {np.median(sizes):7.0f} B")
    share = shares["async"] - scoring
    console.print(
        f"migration time / generation time, async: {100 * shares['async']:6.3f} % (scoring "
        f"immigrants ~{100 * scoring:.2f} %, their share of programs scored; the rest "
        f"{100 * share:.3f} %)   target < {100 * TARGET_OVERHEAD:.0f} %: "
        f"{'meets target' if share < TARGET_OVERHEAD else 'MISSES target'}"
    )
    console.print(
        f"migration time / generation time, sync:  {100 * shares['sync']:6.3f} %   "
        "(waiting for the slower neighbour included)"
    )

    one = JobSpec(rooms="learning", islands=1, population=400, generations=15, seed=2)
    two = JobSpec(rooms="learning", islands=2, population=400, generations=15, seed=2)
    with console.status("throughput: 1 island process (1 thread)..."):
        a1, w1 = run(one, threads=1)
    with console.status("throughput: 2 island processes (1 thread each)..."):
        a2, w2 = run(two, threads=1)
    with console.status("reference: 1 island process with 2 threads..."):
        a3, w3 = run(one, threads=2)

    def throughput(arch, wall):
        evals = sum(m.evaluations for r in arch.reports.values() for m in r.values())
        return evals / wall

    t1, t2, t3 = throughput(a1, w1), throughput(a2, w2), throughput(a3, w3)
    console.print(f"1 process, 1 thread:   {t1:8.0f} programs evaluated/s")
    console.print(
        f"2 processes, 1 thread: {t2:8.0f} programs evaluated/s   speed-up {t2 / t1:5.2f} x"
        f"   target >= {TARGET_SPEEDUP}: "
        f"{'meets target' if t2 / t1 >= TARGET_SPEEDUP else 'MISSES target'}"
    )
    console.print(f"1 process, 2 threads:  {t3:8.0f} programs evaluated/s   ({t3 / t1:5.2f} x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
