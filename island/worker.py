"""An idle worker: announces itself, waits for an assignment, runs that island, repeats.

- liveliness token `islandgp/workers/<id>` while it runs;
- its state (`idle`, `busy`) on `islandgp/workers/<id>/state` on every change;
- assignments arrive as queries on `islandgp/workers/<id>/assign` (an `Assignment`),
  answered `accepted` or an error, so the coordinator knows for sure;
- it keeps the reports, status and latest checkpoint of the islands it ran and answers
  `islandgp/<job>/history/<island>` queries with them, so a coordinator that was down
  can backfill what it missed.

One island at a time per worker process. SIGTERM or Ctrl-C stops the island in progress
after its current generation and exits.
"""

from __future__ import annotations

import os
import queue
import signal
import socket
import threading
import time
import uuid
from collections import OrderedDict

import msgpack
import zenoh
from islandgp.common.errors import IslandGPError
from islandgp.common.settings import JobSpec, ZenohSettings
from islandgp.island.process import load_grids
from islandgp.island.runner import IslandRunner
from islandgp.wire.messages import Assignment, MessageError
from islandgp.wire.session import open_session

KEEP_HISTORIES = 32


def worker_id() -> str:
    return f"w-{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:6]}"


class Worker:
    def __init__(
        self,
        zenoh_settings: ZenohSettings,
        ident: str | None = None,
        max_islands: int | None = None,
    ):
        self.settings = zenoh_settings
        self.id = ident or worker_id()
        self.stop = threading.Event()
        self.island_stop = threading.Event()
        self.assignments: queue.Queue[Assignment] = queue.Queue(maxsize=1)
        self.busy = threading.Event()
        self.histories: OrderedDict[tuple[str, int], dict] = OrderedDict()
        self.lock = threading.Lock()
        self.max_islands = max_islands
        self.done = 0

    # --- queries -------------------------------------------------------------------------

    def _on_assign(self, query) -> None:
        with query:
            try:
                payload = query.payload.to_bytes() if query.payload is not None else b""
                a = Assignment.decode(payload)
            except MessageError as exc:
                query.reply_err(f"bad assignment: {exc}".encode())
                return
            if a.worker != self.id:
                query.reply_err(b"assignment for another worker")
                return
            if self.busy.is_set() or self.stop.is_set():
                query.reply_err(b"busy")
                return
            try:
                self.assignments.put_nowait(a)
            except queue.Full:
                query.reply_err(b"busy")
                return
            self.busy.set()
            query.reply(str(query.key_expr), b"accepted")

    def _on_history(self, query) -> None:
        with query:
            with self.lock:
                items = list(self.histories.items())
            for (job, island), h in items:
                k = f"islandgp/{job}/history/{island}"
                if zenoh.KeyExpr(k).intersects(query.key_expr):
                    blob = msgpack.packb(
                        {
                            "reports": list(h["reports"].values()),
                            "status": h.get("status"),
                            "checkpoint": h.get("checkpoint"),
                        },
                        use_bin_type=True,
                    )
                    query.reply(k, blob)

    def _record(self, job: str, island: int):
        with self.lock:
            self.histories[(job, island)] = h = {"reports": {}, "status": None, "checkpoint": None}
            while len(self.histories) > KEEP_HISTORIES:
                self.histories.popitem(last=False)

        def on_publish(kind: str, blob: bytes) -> None:
            with self.lock:
                if kind == "stats":
                    gen = msgpack.unpackb(blob, raw=False)["generation"]
                    h["reports"][gen] = blob
                elif kind == "status":
                    h["status"] = blob
                else:
                    h["checkpoint"] = blob

        return on_publish

    # --- the loop --------------------------------------------------------------------------

    def _state(self, pub, state: str, a: Assignment | None = None) -> None:
        pub.put(
            msgpack.packb(
                {
                    "v": 1,
                    "type": "worker-state",
                    "worker": self.id,
                    "state": state,
                    "job": a.job if a else None,
                    "island": a.island if a else None,
                    "at": time.time(),
                }
            )
        )

    def run(self, log=print) -> int:
        with open_session(self.settings) as session:
            token = session.liveliness().declare_token(f"islandgp/workers/{self.id}")
            state_pub = session.declare_publisher(
                f"islandgp/workers/{self.id}/state",
                congestion_control=zenoh.CongestionControl.BLOCK,
            )
            assign_q = session.declare_queryable(
                f"islandgp/workers/{self.id}/assign", self._on_assign, complete=True
            )
            history_q = session.declare_queryable("islandgp/*/history/*", self._on_history)
            try:
                log(f"worker {self.id} ready")
                self._state(state_pub, "idle")
                while not self.stop.is_set():
                    try:
                        a = self.assignments.get(timeout=0.2)
                    except queue.Empty:
                        continue
                    self._state(state_pub, "busy", a)
                    log(
                        f"worker {self.id}: job {a.job} island {a.island}"
                        + (" (resuming)" if a.checkpoint else "")
                    )
                    try:
                        self._run_island(session, a)
                    except IslandGPError as exc:
                        log(f"worker {self.id}: island failed: {exc}")
                    except Exception as exc:  # reported as the island's failed status
                        log(f"worker {self.id}: island failed: {type(exc).__name__}: {exc}")
                    self.done += 1
                    self.busy.clear()
                    if self.stop.is_set():
                        break
                    self._state(state_pub, "idle")
                    if self.max_islands is not None and self.done >= self.max_islands:
                        break
            finally:
                for obj in (history_q, assign_q, state_pub, token):
                    try:
                        obj.undeclare()
                    except Exception:
                        pass
        return 0

    def _run_island(self, session, a: Assignment) -> None:
        spec = JobSpec.model_validate_json(a.spec)
        grids = load_grids(spec, allow_paths=False)
        runner = IslandRunner(
            spec,
            a.island,
            session,
            a.job,
            grids,
            resume=a.checkpoint,
            worker=self.id,
            stop=self.island_stop,
            on_publish=self._record(a.job, a.island),
        )
        self.island_stop.clear()
        summary = runner.run()
        print(
            f"worker {self.id}: job {a.job} island {a.island} {summary['state']} at "
            f"generation {summary['generation']}"
        )


def run_worker(
    settings: ZenohSettings, ident: str | None = None, max_islands: int | None = None
) -> int:
    w = Worker(settings, ident, max_islands)

    def handler(signum, frame):
        w.stop.set()
        w.island_stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return w.run()
