"""A worker of several slots: one worker process per slot, kept running.

`islandgp worker --slots N` runs a `Supervisor`. It starts N slot processes
(`islandgp.island.slot`), each a full `Worker` with its own identity and Zenoh session,
so the coordinator places islands on slots exactly as it places them on workers (one
island per slot at a time), and every slot says in its state which host it belongs to.
One process per running island, not one thread each: numba's thread pool is not safe
for parallel launches from several Python threads of one process, and a process per
island also keeps a crash or a leak to that island. Each slot's islands evaluate with
`threads` numba threads (by default the cores divided among the slots), so a worker
never runs more threads than its machine has cores.

A slot process that dies (a crash, SIGKILL, the out-of-memory killer) is started again,
after a pause that doubles while it keeps dying young (1 s up to 30 s); the coordinator
sees the dead slot's worker id vanish and assigns its island again. A slot that ends
by itself (after `max_islands` islands) stays ended, and the supervisor exits once
every slot has. SIGTERM or SIGINT stops every slot (each after the generation in
progress) and then the supervisor.
"""

from __future__ import annotations

import logging
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from islandgp.common.errors import IslandGPError
from islandgp.island.draw_share import new_folder
from islandgp.island.local_processes import cores, worker_prefix
from islandgp.island.slot import ERROR, READY, SlotConfig
from islandgp.wire.session import ZenohSettings

log = logging.getLogger(__name__)

RESTART_DELAY = 1.0  # seconds before a dead slot is started again (doubling, see above)
RESTART_DELAY_MAX = 30.0
YOUNG = 30.0  # a slot that dies within this many seconds of its start died young
POLL = 0.2


def default_threads(slots: int) -> int:
    """Evaluator threads per island when `slots` islands share this machine's cores."""
    return max(1, cores() // slots)


class SupervisorError(IslandGPError):
    """A slot could not start (the message is the slot's own, e.g. an unreachable router)."""


@dataclass
class _Slot:
    index: int
    proc: subprocess.Popen | None = None
    started: float = 0.0
    answers: queue.Queue = field(default_factory=queue.Queue)
    worker: str | None = None
    deaths: int = 0  # deaths in a row, each young
    restart_at: float | None = None
    ended: bool = False


class Supervisor:
    def __init__(
        self,
        settings: ZenohSettings,
        slots: int,
        threads: int | None = None,
        ident: str | None = None,
        max_islands: int | None = None,
        start_timeout: float = 60.0,
        stop_timeout: float = 60.0,
    ):
        """`ident`: the host id (default `w-HOST-PID-RANDOM`), and the prefix of every
        slot's worker id (`<ident>-s<slot>`; without it each slot draws its own);
        `max_islands`: per slot."""
        self.settings = settings
        self.count = slots
        self.threads = threads or default_threads(slots)
        self.ident = ident
        self.host = ident or worker_prefix()
        self.max_islands = max_islands
        self.start_timeout = start_timeout
        self.stop_timeout = stop_timeout
        self.stop = threading.Event()
        self.ready = False  # every slot answered ready once
        self.slots = [_Slot(i) for i in range(slots)]
        self.draws_folder: Path | None = None

    # --- one slot -------------------------------------------------------------------------

    def _spawn(self, slot: _Slot) -> None:
        config = SlotConfig(
            zenoh=self.settings,
            host=self.host,
            slot=slot.index,
            slots=self.count,
            threads=self.threads,
            ident=f"{self.ident}-s{slot.index}" if self.ident else None,
            max_islands=self.max_islands,
            parent=os.getpid(),
            log_level=logging.getLogger().getEffectiveLevel(),
            shared_draws=str(self.draws_folder) if self.draws_folder else None,
        )
        # the pool numba makes is the island's threads, not every core of the machine
        env = {**os.environ, "NUMBA_NUM_THREADS": str(self.threads)}
        proc = subprocess.Popen(
            [sys.executable, "-m", "islandgp.island.slot"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
            text=True,
        )
        assert proc.stdin is not None
        try:
            proc.stdin.write(config.model_dump_json())
            proc.stdin.close()
        except BrokenPipeError:  # it died at once: seen as a death below
            pass
        slot.proc, slot.started, slot.worker, slot.restart_at = proc, time.monotonic(), None, None
        slot.answers = queue.Queue()
        threading.Thread(target=self._read, args=(slot, proc), daemon=True).start()

    @staticmethod
    def _read(slot: _Slot, proc: subprocess.Popen) -> None:
        """The slot's first line is its answer (ready or error); anything else it prints
        is logged. At its end, an empty answer."""
        assert proc.stdout is not None
        answers = slot.answers
        for line in proc.stdout:
            text = line.strip()
            if text.startswith((READY + " ", ERROR + " ")):
                answers.put(text)
            elif text:
                log.info("slot %d: %s", slot.index, text)
        answers.put("")

    def _answer(self, slot: _Slot, timeout: float) -> str:
        try:
            return str(slot.answers.get(timeout=timeout))
        except queue.Empty:
            return ""

    # --- the life of the slots ------------------------------------------------------------

    def run(self) -> int:
        """Start every slot, keep them running until stopped (or all ended); 0 when they
        were, SupervisorError when a slot cannot start at all."""
        # the slots make each learning draw once between them (island.draw_share)
        self.draws_folder = new_folder() if self.count > 1 else None
        for slot in self.slots:
            self._spawn(slot)
        try:
            self._started()
            if self.stop.is_set():
                return 0
            self.ready = True
            log.info(
                "worker %s ready: %d slots, %d evaluator thread%s per island",
                self.host,
                self.count,
                self.threads,
                "" if self.threads == 1 else "s",
            )
            while not self.stop.is_set():
                if self._tend():
                    break  # every slot ended by itself
                self.stop.wait(POLL)
        finally:
            self._stop_all()
            if self.draws_folder is not None:
                shutil.rmtree(self.draws_folder, ignore_errors=True)
        return 0

    def _started(self) -> None:
        """Every slot answered ready, or SupervisorError with the first slot's error."""
        deadline = time.monotonic() + self.start_timeout
        for slot in self.slots:
            answer = ""
            while not self.stop.is_set() and time.monotonic() < deadline:
                answer = self._answer(slot, POLL)
                if answer:
                    break
                if slot.proc is not None and slot.proc.poll() is not None:
                    answer = self._answer(slot, 5.0)  # what it said before it ended
                    break
            if self.stop.is_set():
                return
            if answer.startswith(READY + " "):
                slot.worker = answer.split(" ", 1)[1]
                continue
            if answer.startswith(ERROR + " "):
                raise SupervisorError(answer.split(" ", 1)[1])
            rc = slot.proc.poll() if slot.proc is not None else None
            raise SupervisorError(
                f"slot {slot.index} did not start"
                + (f" (exit status {rc})" if rc is not None else f" in {self.start_timeout:g} s")
            )

    def _tend(self) -> bool:
        """Restart dead slots (their answers are logged); True when every slot ended."""
        now = time.monotonic()
        for slot in self.slots:
            if slot.ended:
                continue
            if slot.restart_at is not None:
                if now >= slot.restart_at:
                    self._spawn(slot)
                continue
            assert slot.proc is not None
            while not slot.answers.empty():
                self._note(slot, slot.answers.get_nowait())
            rc = slot.proc.poll()
            if rc is None:
                continue
            if rc == 0:
                log.info("slot %d (%s) ended", slot.index, slot.worker or "not started")
                slot.ended = True
                continue
            young = now - slot.started < YOUNG
            slot.deaths = slot.deaths + 1 if young else 1
            delay = min(RESTART_DELAY_MAX, RESTART_DELAY * 2 ** (slot.deaths - 1))
            log.warning(
                "slot %d (%s, process %d) died (%s); starting it again in %g s",
                slot.index,
                slot.worker or "not started",
                slot.proc.pid,
                _exit(rc),
                delay,
            )
            slot.restart_at = now + delay
        return all(s.ended for s in self.slots)

    def _note(self, slot: _Slot, answer: str) -> None:
        if answer.startswith(READY + " "):
            slot.worker = answer.split(" ", 1)[1]
            log.info("slot %d started again as %s", slot.index, slot.worker)
        elif answer.startswith(ERROR + " "):
            log.warning("slot %d cannot start: %s", slot.index, answer.split(" ", 1)[1])

    def _stop_all(self) -> None:
        """SIGTERM every slot still running, SIGKILL those still there after
        `stop_timeout` seconds."""
        procs = [s.proc for s in self.slots if s.proc is not None and s.proc.poll() is None]
        if procs and self.ready:  # a start that failed says only why (one line)
            log.info("worker %s: stopping %d slots", self.host, len(procs))
        for p in procs:
            try:
                p.send_signal(signal.SIGTERM)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + self.stop_timeout
        for p in procs:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("slot process %d did not stop: killing it", p.pid)
                p.kill()
                p.wait()


def _exit(rc: int) -> str:
    if rc < 0:
        try:
            return f"signal {signal.Signals(-rc).name}"
        except ValueError:
            return f"signal {-rc}"
    return f"exit status {rc}"


def run_supervisor(
    settings: ZenohSettings,
    slots: int,
    threads: int | None = None,
    ident: str | None = None,
    max_islands: int | None = None,
) -> int:
    """A worker of `slots` slots until SIGTERM or Ctrl-C (or every slot's `max_islands`)."""
    sup = Supervisor(settings, slots, threads, ident, max_islands)

    def handler(signum, frame):
        sup.stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return sup.run()
