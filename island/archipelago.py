"""A local archipelago: N island processes on this machine talking over Zenoh on loopback.

The launcher opens its own peer session, starts one `islandgp island` process per
island (peers with explicit loopback endpoints, a full mesh, multicast off), listens to
their stats, status and checkpoints, shows one combined progress view, and at the end
writes the run folder: the same files as a single population, plus per-island
histories, `migrations.jsonl` and the latest checkpoint of each island.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from islandgp.common.errors import IslandsFailed
from islandgp.common.gp.generation_report import BestProgram, GenerationReport
from islandgp.common.ranking import best_of
from islandgp.common.settings import JobSpec
from islandgp.common.world.room import RoomGrid
from islandgp.island.draw_share import ENV as SHARED_DRAWS_ENV
from islandgp.island.draw_share import new_folder
from islandgp.island.job_folder import (
    ArchipelagoReport,
    IslandEnd,
    combine,
    island_history,
    migrations,
    write_job_folder,
)
from islandgp.island.kernel_warmup import compile_kernels
from islandgp.island.local_processes import free_ports, stop_processes
from islandgp.island.run_folder import RunFolder
from islandgp.rooms.learning import grids_for
from islandgp.wire import keys
from islandgp.wire.keys import island_key
from islandgp.wire.messages import (
    CheckpointMessage,
    GenerationMessage,
    MessageError,
    MigrantBatch,
    StatusMessage,
)
from islandgp.wire.session import ZenohSettings, open_session
from islandgp.wire.status import ISLAND_DONE, IslandStatus
from islandgp.wire.trust import CREDENTIALS_ENV, Credentials, new_secret, open_hmac

log = logging.getLogger(__name__)


@dataclass
class ArchipelagoResult:
    """How a local archipelago ended."""

    job: str
    best: BestProgram | None
    statuses: dict[int, str]
    folder: RunFolder
    pictures: list[Path] = field(default_factory=list)
    errors: dict[int, str] = field(default_factory=dict)  # island -> why it did not finish

    @property
    def finished(self) -> bool:
        return all(st == IslandStatus.FINISHED for st in self.statuses.values())


class Archipelago:
    """Start, watch and collect one job's islands as local processes."""

    def __init__(
        self,
        spec: JobSpec,
        out: str | Path,
        job: str | None = None,
        python: str = sys.executable,
        env: dict | None = None,
        connect: list[str] | None = None,
        watch_migrants: bool = False,
        share_draws: bool = True,
    ):
        """`connect`: extra endpoints every process also connects to (a shared router);
        `watch_migrants`: keep every batch and checkpoint seen (for tests and audits);
        `share_draws`: the islands make each learning draw once, in a private folder
        they share (island.draw_share), instead of once each."""
        self.spec = spec
        self.share_draws = share_draws
        self.draws_folder: Path | None = None
        self.out = Path(out)
        self.job = job or spec.job_id()
        self.python = python
        self.env = env
        # each island signs with its own secret; all share the job key for migrants
        job_key = new_secret()
        self.credentials = [Credentials.fresh(job_key) for _ in range(spec.islands)]
        self.secrets = {c.assignment: c.secret for c in self.credentials}
        self.signers = {c.assignment: i for i, c in enumerate(self.credentials)}
        self.procs: list[subprocess.Popen] = []
        self.reports: dict[int, dict[int, GenerationMessage]] = {i: {} for i in range(spec.islands)}
        self.status: dict[int, StatusMessage] = {}
        self.checkpoints: dict[int, CheckpointMessage] = {}
        self.inbox: queue.Queue = queue.Queue()
        self.session: zenoh.Session | None = None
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
        if self.share_draws:
            self.draws_folder = new_folder()
        ports = free_ports(n + 1)
        ep = [f"tcp/127.0.0.1:{p}" for p in ports]
        self.session = open_session(
            ZenohSettings(mode="peer", listen=[ep[0]], connect=self.connect)
        )
        kinds = [keys.STATS, keys.STATUS, keys.CHECKPOINTS]
        if self.watch_migrants:
            kinds.append(keys.MIGRANTS)
        for kind in kinds:
            self.subs.append(
                self.session.declare_subscriber(island_key(self.job, kind), self._queue(kind))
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
                "islandgp",
                "island",
                "--config",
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
                subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=self._env(i))
            )
            log.close()

    def _env(self, island: int) -> dict[str, str]:
        """The island process's environment: the launcher's (or `env`), plus its
        credentials (private to this user, unlike a command line)."""
        env = dict(os.environ if self.env is None else self.env)
        env[CREDENTIALS_ENV] = self.credentials[island].to_text()
        if self.draws_folder is not None:
            env[SHARED_DRAWS_ENV] = str(self.draws_folder)
        else:
            env.pop(SHARED_DRAWS_ENV, None)
        return env

    def close(self, grace: float = 10.0) -> None:
        """Let finished islands exit by themselves, then stop whatever still runs."""
        deadline = time.monotonic() + grace
        for i, p in enumerate(self.procs):
            if self._final_seen(i):
                try:
                    p.wait(timeout=max(0.1, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
        stop_processes(self.procs)
        if self.draws_folder is not None:
            shutil.rmtree(self.draws_folder, ignore_errors=True)
            self.draws_folder = None
        for s in self.subs:
            s.undeclare()
        self.subs = []
        if self.session is not None:
            self.session.close()
            self.session = None

    # --- watching --------------------------------------------------------------------------

    def _queue(self, kind: str) -> Callable[[zenoh.Sample], None]:
        return lambda sample: self.inbox.put((kind, sample.payload.to_bytes(), time.time()))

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
        """Take in one message; only what an island of this run signed counts."""
        try:
            if kind == keys.MIGRANTS:
                blob = self.credentials[0].open_migrants(blob)
            else:
                env = open_hmac(blob, self.secrets)
                blob = env.body
            if kind == keys.STATS:
                m = GenerationMessage.decode(blob)
                if m.job == self.job and self.signers[env.signer] == m.island:
                    self.reports[m.island][m.generation] = m  # a replayed generation replaces
            elif kind == keys.STATUS:
                st = StatusMessage.decode(blob)
                if st.job == self.job and self.signers[env.signer] == st.island:
                    self.status[st.island] = st
            elif kind == keys.CHECKPOINTS:
                cp = CheckpointMessage.decode(blob)
                if cp.job == self.job and self.signers[env.signer] == cp.island:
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
        return (st is not None and st.state in ISLAND_DONE) or self.procs[i].poll() is not None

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
        """The final status is in, and a finished island's last report and last checkpoint
        too (stats, status and checkpoints arrive on separate subscriber threads, in any
        order; a finished island always checkpoints its final generation)."""
        st = self.status.get(i)
        if st is None or st.state not in ISLAND_DONE:
            return self.procs[i].poll() is not None and not self.procs[i].returncode == 0
        if st.state != IslandStatus.FINISHED:
            return True
        cp = self.checkpoints.get(i)
        final_checkpoint = cp is not None and cp.generation == st.generation
        return st.generation in self.reports[i] and final_checkpoint

    # --- results ---------------------------------------------------------------------------

    def best(self) -> BestProgram | None:
        """The best over all islands (ties: fewer steps, then the lower island): a
        finished island's result, else its latest report's champion (or best)."""
        cands = []
        for i in range(self.spec.islands):
            st = self.status.get(i)
            last = self.latest(i)
            reported = report_best(last, i) if last is not None else None
            if (
                st is not None
                and st.state == IslandStatus.FINISHED
                and st.best_program
                and not (reported is not None and reported.program == st.best_program)
            ):
                # the status names the result; its last report (with the champion's
                # learning score and generation) is used when it names the same program
                cands.append(
                    BestProgram(
                        program=st.best_program,
                        score=st.best_score or 0.0,
                        steps=st.best_steps or 0,
                        island=i,
                        generation=st.generation,
                        validated=st.validated,
                    )
                )
            elif reported is not None:
                cands.append(reported)
        return best_of(cands)

    def migrations(self) -> list[dict]:
        return migrations(self.reports)

    def combined_history(self) -> list[ArchipelagoReport]:
        return combine(self.reports)

    def island_history(self, i: int) -> list[dict]:
        return island_history(self.reports, i)

    def _end_state(self, i: int) -> str:
        """The final status's state; without one `failed` for a process that exited with
        an error (it failed at start, say), else `lost`."""
        if i in self.status:
            return self.status[i].state
        code = self.procs[i].returncode if i < len(self.procs) else None
        return IslandStatus.FAILED if code not in (None, 0) else IslandStatus.LOST

    def cause(self, i: int) -> str:
        """Why island i ended without a final status: its process's exit and the last
        error line of its log (`islandgp: error: ...`, or a traceback's last line)."""
        code = self.procs[i].returncode if i < len(self.procs) else None
        exited = f"exited {code}" if code is not None else "still running"
        try:
            lines = (self.out / "logs" / f"island-{i}.log").read_text(errors="replace")
        except OSError:
            return f"{exited}, no final status"
        tail = [line.strip() for line in lines.splitlines() if line.strip()]
        errors = [line for line in tail if line.startswith("islandgp: error:")]
        last = errors[-1].removeprefix("islandgp: error:").strip() if errors else None
        if last is None and tail and code not in (None, 0):
            last = tail[-1]
        return f"{exited}, no final status: {last}" if last else f"{exited}, no final status"

    def write_folder(self, grids: list[RoomGrid]) -> ArchipelagoResult:
        """The run folder of this archipelago (see `islandgp.island.job_folder`)."""
        statuses = {i: self._end_state(i) for i in range(self.spec.islands)}
        ends = {
            i: IslandEnd(
                statuses[i],
                self.status[i].error if i in self.status else self.cause(i),
                self.procs[i].returncode,
            )
            for i in range(self.spec.islands)
        }
        best = self.best()
        folder, pictures = write_job_folder(
            self.out,
            self.spec,
            self.job,
            self.reports,
            ends,
            {i: cp.state for i, cp in self.checkpoints.items()},
            best,
            grids,
        )
        errors = {i: end.error for i, end in ends.items() if end.error}
        return ArchipelagoResult(self.job, best, statuses, folder, pictures, errors)


def run_local(
    spec: JobSpec, out: str | Path, *, quiet: bool = False, job: str | None = None
) -> ArchipelagoResult:
    """Run a whole job as local island processes, with a combined live view (unless
    `quiet`), and write its run folder."""
    from rich.live import Live  # noqa: PLC0415 (rich: only for the live view)
    from rich.table import Table  # noqa: PLC0415

    grids = grids_for(spec)
    # compile the kernels here, once, so that the islands load numba's cache instead of
    # all compiling at the same time (minutes on a small machine, on a first run)
    compile_kernels(spec.world, spec.behaviour, on_compile=lambda msg: log.info("%s", msg))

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
            if arch.procs[i].poll() not in (None, 0) and state not in ISLAND_DONE:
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
    result = arch.write_folder(grids)
    if result.best is None:
        causes = "; ".join(f"island {i}: {why}" for i, why in sorted(result.errors.items()))
        raise IslandsFailed(
            f"no island reported a generation ({causes or 'no cause reported'}); "
            f"the logs are in {Path(out) / 'logs'}"
        )
    return result


def report_best(report: GenerationReport, island: int) -> BestProgram:
    """A report's result: its champion (validated) when it has one, else its best."""
    if report.champion_program is not None:
        return BestProgram(
            program=report.champion_program,
            score=report.champion_score or 0.0,
            steps=report.champion_steps or 0,
            island=island,
            generation=report.champion_generation or 0,
            learning_score=report.champion_learning_score,
            validated=True,
        )
    return BestProgram(
        program=report.best_program,
        score=report.best_score,
        steps=report.best_steps,
        island=island,
        generation=report.generation,
        learning_score=report.best_score,
    )
