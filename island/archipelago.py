"""A local archipelago: N island processes on this machine talking over Zenoh on loopback.

The launcher opens its own peer session, starts one `python -m island` process per
island (peers with explicit loopback endpoints, a full mesh, multicast off), listens to
their stats, status and checkpoints, shows one combined progress view, and at the end
writes the run folder: the same files as a single population, plus per-island
histories, `migrations.jsonl` and the latest checkpoint of each island.
"""

from __future__ import annotations

import json
import queue
import socket
import subprocess
import sys
import time
from pathlib import Path

from islandgp.common.settings import JobSpec, ZenohSettings
from islandgp.wire.messages import (
    CheckpointMessage,
    GenerationMessage,
    IslandStatus,
    MessageError,
    MigrantBatch,
)
from islandgp.wire.session import key, open_session

DONE = ("finished", "failed", "cancelled")


def free_ports(count: int) -> list[int]:
    """Distinct loopback ports that are free right now."""
    socks, ports = [], []
    for _ in range(count):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        socks.append(s)
        ports.append(s.getsockname()[1])
    for s in socks:
        s.close()
    return ports


class Archipelago:
    """Start, watch and collect one job's islands as local processes."""

    def __init__(
        self,
        spec: JobSpec,
        out: Path,
        job: str | None = None,
        python: str = sys.executable,
        env: dict | None = None,
        connect: list[str] | None = None,
        watch_migrants: bool = False,
    ):
        """`connect`: extra endpoints every process also connects to (a shared router);
        `watch_migrants`: keep every batch and checkpoint seen (for tests and audits)."""
        self.spec = spec
        self.out = Path(out)
        self.job = job or spec.job_id()
        self.python = python
        self.env = env
        self.procs: list[subprocess.Popen] = []
        self.reports: dict[int, dict[int, GenerationMessage]] = {i: {} for i in range(spec.islands)}
        self.status: dict[int, IslandStatus] = {}
        self.checkpoints: dict[int, CheckpointMessage] = {}
        self.inbox: queue.Queue = queue.Queue()
        self.session = None
        self.subs: list = []
        self.started_at = 0.0
        self.connect = list(connect or [])
        self.watch_migrants = watch_migrants
        self.batches: dict[tuple[int, int], MigrantBatch] = {}
        self.batch_arrivals: dict[tuple[int, int], float] = {}
        self.all_checkpoints: dict[tuple[int, int], CheckpointMessage] = {}

    # --- start and stop -------------------------------------------------------------------

    def start(self) -> None:
        n = self.spec.islands
        ports = free_ports(n + 1)
        ep = [f"tcp/127.0.0.1:{p}" for p in ports]
        self.session = open_session(
            ZenohSettings(mode="peer", listen=[ep[0]], connect=self.connect)
        )
        kinds = ["stats", "status", "checkpoints"] + (["migrants"] if self.watch_migrants else [])
        for kind in kinds:
            self.subs.append(
                self.session.declare_subscriber(
                    key(self.job, kind, "*"),
                    lambda sample, kind=kind: self.inbox.put(
                        (kind, sample.payload.to_bytes(), time.time())
                    ),
                )
            )
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "logs").mkdir(exist_ok=True)
        spec_file = self.out / "job.json"
        spec_file.write_text(json.dumps(self.spec.model_dump(mode="json"), indent=2) + "\n")
        self.started_at = time.time()
        for i in range(n):
            args = [
                self.python,
                "-m",
                "islandgp.island",
                "--job-file",
                str(spec_file),
                "--island",
                str(i),
                "--job",
                self.job,
                "--mode",
                "peer",
                "--listen",
                ep[i + 1],
                "--connect",
                ep[0],
            ]
            for extra in self.connect:
                args += ["--connect", extra]
            for j in range(i):
                args += ["--connect", ep[j + 1]]
            log = open(self.out / "logs" / f"island-{i}.log", "w")  # noqa: SIM115
            self.procs.append(
                subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=self.env)
            )
            log.close()

    def close(self, grace: float = 10.0) -> None:
        """Let finished islands exit by themselves, then stop whatever still runs."""
        deadline = time.monotonic() + grace
        for i, p in enumerate(self.procs):
            if self._final_seen(i):
                try:
                    p.wait(timeout=max(0.1, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
        from islandgp.island.process import stop_processes

        stop_processes(self.procs)
        for s in self.subs:
            s.undeclare()
        self.subs = []
        if self.session is not None:
            self.session.close()
            self.session = None

    # --- watching --------------------------------------------------------------------------

    def poll(self, timeout: float = 0.1) -> None:
        """Take in every message that has arrived (waiting up to `timeout` for the first)."""
        try:
            item = self.inbox.get(timeout=timeout)
        except queue.Empty:
            return
        while True:
            self._take(*item)
            try:
                item = self.inbox.get_nowait()
            except queue.Empty:
                return

    def _take(self, kind: str, blob: bytes, arrived: float) -> None:
        try:
            if kind == "stats":
                m = GenerationMessage.decode(blob)
                if m.job == self.job and m.island in self.reports:
                    self.reports[m.island][m.generation] = m  # a replayed generation replaces
            elif kind == "status":
                st = IslandStatus.decode(blob)
                if st.job == self.job:
                    self.status[st.island] = st
            elif kind == "checkpoints":
                cp = CheckpointMessage.decode(blob)
                if cp.job == self.job:
                    self.checkpoints[cp.island] = cp
                    if self.watch_migrants:
                        self.all_checkpoints[(cp.island, cp.generation)] = cp
            else:
                b = MigrantBatch.decode(blob)
                self.batches[(b.source, b.generation)] = b
                self.batch_arrivals[(b.source, b.generation)] = arrived
        except MessageError:
            pass

    def island_done(self, i: int) -> bool:
        st = self.status.get(i)
        return (st is not None and st.state in DONE) or self.procs[i].poll() is not None

    def done(self) -> bool:
        return all(self.island_done(i) for i in range(self.spec.islands))

    def latest(self, i: int) -> GenerationMessage | None:
        r = self.reports[i]
        return r[max(r)] if r else None

    def wait(self, timeout: float | None = None, on_update=None) -> bool:
        """Poll until every island is done (or the timeout); True when all are done."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self.done():
            if deadline is not None and time.monotonic() > deadline:
                return False
            self.poll(0.1)
            if on_update:
                on_update(self)
        end = time.monotonic() + 5.0  # the last messages may still be in flight
        while time.monotonic() < end:
            self.poll(0.05)
            if all(self._final_seen(i) for i in range(self.spec.islands)):
                break
        if on_update:
            on_update(self)
        return True

    def _final_seen(self, i: int) -> bool:
        """The final status is in, and a finished island's last report too (stats and
        status arrive on separate subscriber threads, in either order)."""
        st = self.status.get(i)
        if st is None or st.state not in DONE:
            return self.procs[i].poll() is not None and not self.procs[i].returncode == 0
        return st.state != "finished" or st.generation in self.reports[i]

    # --- results ---------------------------------------------------------------------------

    def best(self) -> tuple[int, str, float, int] | None:
        """(island, program, score, steps) of the best over all islands (ties: fewer steps)."""
        cands = []
        for i in range(self.spec.islands):
            st = self.status.get(i)
            if st is not None and st.state == "finished" and st.best_program:
                cands.append((-st.best_score, st.best_steps, i, st.best_program))
                continue
            last = self.latest(i)
            if last is not None:
                cands.append((-last.best_score, last.best_steps, i, last.best_program))
        if not cands:
            return None
        s, steps, i, prog = min(cands)
        return i, prog, -s, steps

    def migrations(self) -> list[dict]:
        rows = []
        for reps in self.reports.values():
            for g in sorted(reps):
                for rec in reps[g].applied:
                    rows.append(rec.model_dump())
        rows.sort(
            key=lambda r: (r["applied_generation"], r["destination"], r["source"], r["generation"])
        )
        return rows

    def combined_history(self) -> list[dict]:
        """Per generation over the islands that reported it: the best program's figures,
        the mean of the islands' means, sums of counts."""
        gens = sorted(set().union(*[set(r) for r in self.reports.values()]))
        rows = []
        for g in gens:
            reps = [r[g] for r in self.reports.values() if g in r]
            best = min(reps, key=lambda m: (-m.best_score, m.best_steps, m.island))
            rows.append(
                {
                    "generation": g,
                    "best_score": best.best_score,
                    "mean_score": sum(m.mean_score for m in reps) / len(reps),
                    "median_score": sorted(m.median_score for m in reps)[len(reps) // 2],
                    "best_steps": best.best_steps,
                    "mean_size": sum(m.mean_size for m in reps) / len(reps),
                    "max_size": max(m.max_size for m in reps),
                    "distinct": sum(m.distinct for m in reps),
                    "evaluations": sum(m.evaluations for m in reps),
                    "seconds": max(m.seconds for m in reps),
                    "islands": len(reps),
                    "best_island": best.island,
                    "best_program": best.best_program,
                }
            )
        return rows

    def island_history(self, i: int) -> list[dict]:
        return [m.model_dump(exclude={"applied"}) for _, m in sorted(self.reports[i].items())]


def write_run_folder(arch: Archipelago, grids) -> dict:
    """The run folder of a local archipelago; returns a summary for printing."""
    from islandgp.common.evaluator import Evaluator
    from islandgp.common.program import parse
    from islandgp.common.render import render_convergence, render_islands
    from islandgp.island import run_folder

    out = arch.out
    spec = arch.spec
    history = arch.combined_history()
    run_folder.write_settings(
        out,
        spec.run_settings(),
        grids,
        {
            "command": "evolve",
            "job": arch.job,
            "islands": spec.islands,
            "migration": spec.migration.model_dump(mode="json"),
            "job_spec": spec.model_dump(mode="json"),
        },
    )
    run_folder.write_history(out, history)
    (out / "islands").mkdir(exist_ok=True)
    for i in range(spec.islands):
        run_folder.write_history(out / "islands", arch.island_history(i), f"island-{i}")
    with (out / "migrations.jsonl").open("w") as fh:
        for row in arch.migrations():
            fh.write(
                json.dumps(
                    {
                        k: row[k]
                        for k in (
                            "generation",
                            "source",
                            "destination",
                            "count",
                            "sent_at",
                            "applied_at",
                            "applied_generation",
                        )
                    }
                )
                + "\n"
            )
    (out / "checkpoints").mkdir(exist_ok=True)
    for i, cp in arch.checkpoints.items():
        (out / "checkpoints" / f"island-{i}.bin").write_bytes(cp.state)
    statuses = {
        i: (arch.status[i].state if i in arch.status else "lost") for i in range(spec.islands)
    }
    (out / "islands.json").write_text(
        json.dumps(
            {
                "job": arch.job,
                "islands": [
                    {
                        "island": i,
                        "state": statuses[i],
                        "error": arch.status[i].error if i in arch.status else "no final status",
                        "generations": len(arch.reports[i]),
                        "exit_code": arch.procs[i].returncode,
                    }
                    for i in range(spec.islands)
                ],
            },
            indent=2,
        )
        + "\n"
    )
    if history:
        render_convergence(
            history,
            out / "convergence.png",
            f"{spec.behaviour}, {spec.islands} islands x {spec.population}",
        )
        render_islands(
            {i: arch.island_history(i) for i in range(spec.islands)}, out / "islands.png"
        )
    best = arch.best()
    pictures = []
    if best is not None:
        island, text, score, steps = best
        evaluator = Evaluator(grids, spec.behaviour, spec.world)
        pictures = run_folder.write_best(
            out,
            evaluator,
            parse(text),
            spec.run_settings(),
            {"island": island, "generation": history[-1]["generation"]},
        )
    return {"best": best, "pictures": pictures, "statuses": statuses}


def run_local(spec: JobSpec, out: Path, *, quiet: bool = False, job: str | None = None) -> dict:
    """Run a whole job locally with a combined live view; returns the run summary."""
    from islandgp.island.process import load_grids
    from rich.live import Live
    from rich.table import Table

    grids = load_grids(spec)

    def table(arch: Archipelago) -> Table:
        t = Table(
            title=f"job {arch.job}: {spec.islands} islands x {spec.population}, "
            f"{spec.generations} generations, {time.time() - arch.started_at:.0f} s"
        )
        for col in ("island", "state", "gen", "best", "steps", "in", "out", "drop/rej"):
            t.add_column(col, justify="right")
        for i in range(spec.islands):
            last = arch.latest(i)
            st = arch.status.get(i)
            state = st.state if st else "starting"
            if arch.procs[i].poll() not in (None, 0) and state not in DONE:
                state = f"exited {arch.procs[i].returncode}"
            if last is None:
                t.add_row(str(i), state, "-", "-", "-", "-", "-", "-")
            else:
                t.add_row(
                    str(i),
                    state,
                    f"{last.generation}/{spec.generations}",
                    f"{last.best_score:.2f}",
                    str(last.best_steps),
                    str(last.migrants_in),
                    str(last.migrants_out),
                    f"{last.dropped}/{sum(last.rejected.values())}",
                )
        return t

    arch = Archipelago(spec, out, job=job)
    try:
        arch.start()
        if quiet:
            arch.wait()
        else:
            with Live(table(arch), refresh_per_second=4) as live:
                arch.wait(on_update=lambda a: live.update(table(a)))
            live.console.print()
    finally:
        arch.close()
    summary = write_run_folder(arch, grids)
    summary["job"] = arch.job
    return summary
