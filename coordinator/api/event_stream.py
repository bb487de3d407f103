"""A job's live events as Server-Sent Events, cheap enough for hundreds of open streams.

Each event reaches every stream of its job, so the cost per event per stream is what
decides how many streams the coordinator can hold beside `/health`. Here it is one
dictionary look and one socket write:
- the store is read once for all the streams of a job (its *tail*: the job's latest
  events, formatted once, kept in memory); only a stream that starts or falls behind
  the tail reads the store for itself, a page at a time;
- a stream sends everything it has not sent as one write, and is a plain ASGI response
  (one task; a second one only waits for the client to leave), not a generator behind
  memory streams and timers;
- streams look at the store's in-memory latest event id of their job every `POLL`
  seconds, so an idle stream costs no query and no thread.
"""

from __future__ import annotations

import asyncio
import bisect
import time
from dataclasses import dataclass, field

from fastapi.sse import KEEPALIVE_COMMENT, format_sse_event
from starlette.responses import Response
from starlette.types import Receive, Scope, Send

from islandgp.coordinator.store import Store
from islandgp.wire.status import JOB_TERMINAL

POLL = 0.25  # seconds between a stream's looks at its job's latest event id
STATUS_EVERY = 2.0  # seconds between reads of a job's status (has it ended?)
PAGE = 500  # events read from the store at once (Store.events' limit), and sent at once
TAIL = 500  # events a job's tail keeps in memory for the streams that follow it live
PING_EVERY = 15.0  # seconds of silence before a keep-alive comment
LOOKS_AFTER_END = 2  # looks for late events once the job has ended


def _format(row) -> bytes:
    return format_sse_event(data_str=row["data"], event=row["kind"], id=str(row["id"]))


@dataclass
class JobTail:
    """Every event of one job with an id in (`start`, `upto`], formatted, read once for
    all the job's streams; at most `TAIL` of them (older ones drop off and `start`
    moves on)."""

    start: int
    upto: int
    ids: list[int] = field(default_factory=list)
    chunks: list[bytes] = field(default_factory=list)
    streams: int = 0
    ended: bool = False
    status_read: float = 0.0
    lock: asyncio.Lock = field(default_factory=asyncio.Lock)

    def after(self, cursor: int) -> tuple[int, bytes]:
        """The formatted events after `cursor` (at most `PAGE`) and the last one's id."""
        i = bisect.bisect_right(self.ids, cursor)
        j = min(len(self.ids), i + PAGE)
        if i == j:
            return cursor, b""
        return self.ids[j - 1], b"".join(self.chunks[i:j])

    def add(self, rows) -> None:
        for r in rows:
            self.ids.append(r["id"])
            self.chunks.append(_format(r))
            self.upto = r["id"]
        drop = len(self.ids) - TAIL
        if drop > 0:
            self.start = self.ids[drop - 1]
            del self.ids[:drop], self.chunks[:drop]


class JobTails:
    """The tails of the jobs that have open streams (one per job, gone with its last
    stream, so their number is bounded by the open connections)."""

    def __init__(self, store: Store):
        self.store = store
        self.tails: dict[str, JobTail] = {}

    def join(self, job_id: str, cursor: int) -> JobTail:
        tail = self.tails.get(job_id)
        if tail is None:
            tail = self.tails[job_id] = JobTail(start=cursor, upto=cursor)
        tail.streams += 1
        return tail

    def leave(self, job_id: str, tail: JobTail) -> None:
        tail.streams -= 1
        if tail.streams <= 0 and self.tails.get(job_id) is tail:
            del self.tails[job_id]

    async def refresh(self, job_id: str, tail: JobTail) -> None:
        """Read the job's new events into its tail (one reader; the others wait for it),
        and now and then its status."""
        async with tail.lock:
            if self.store.last_event.get(job_id, 0) > tail.upto:
                rows = await asyncio.to_thread(self.store.events, job_id, tail.upto, PAGE)
                tail.add(rows)
            now = time.monotonic()
            if not tail.ended and now - tail.status_read >= STATUS_EVERY:
                tail.status_read = now
                job = await asyncio.to_thread(self.store.job, job_id)
                tail.ended = job is None or job["status"] in JOB_TERMINAL


class JobEventStream(Response):
    """The events of `job_id` after `cursor`, as they come, until the job has ended."""

    media_type = "text/event-stream"

    def __init__(self, tails: JobTails, job_id: str, cursor: int):
        # as starlette's StreamingResponse sets itself up: no body, so no content-length
        self.status_code, self.background = 200, None
        self.init_headers({"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})
        self.tails, self.job_id, self.cursor = tails, job_id, cursor

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        gone = asyncio.Event()

        async def watch() -> None:  # the only message left to come is the client leaving
            while (await receive())["type"] != "http.disconnect":
                pass
            gone.set()

        watcher = asyncio.create_task(watch())
        await send({"type": "http.response.start", "status": 200, "headers": self.raw_headers})
        try:
            await self._stream(send, gone)
            await send({"type": "http.response.body", "body": b"", "more_body": False})
        finally:
            watcher.cancel()

    async def _page(self, cursor: int) -> tuple[int, bytes, bool]:
        """The job's events after `cursor` read from the store (at most `PAGE`),
        formatted: the last one's id, the bytes, and whether the page was full."""
        rows = await asyncio.to_thread(self.tails.store.events, self.job_id, cursor, PAGE)
        upto = rows[-1]["id"] if rows else cursor
        return upto, b"".join(map(_format, rows)), len(rows) >= PAGE

    async def _stream(self, send: Send, gone: asyncio.Event) -> None:
        store, job_id, cursor = self.tails.store, self.job_id, self.cursor
        # catch up from the store alone, page by page, until at the job's latest event
        while not gone.is_set():
            upto, chunk, full = await self._page(cursor)
            if chunk:
                cursor = upto
                await send(_body(chunk))
            if not full:
                break
        tail = self.tails.join(job_id, cursor)
        try:
            silent_since, looks_after_end = time.monotonic(), 0
            while not gone.is_set():
                if store.last_event.get(job_id, 0) > tail.upto or (
                    not tail.ended and time.monotonic() - tail.status_read >= STATUS_EVERY
                ):
                    await self.tails.refresh(job_id, tail)
                if cursor < tail.start:  # behind the tail (or came before it): the store
                    upto, chunk, _ = await self._page(cursor)
                else:
                    upto, chunk = tail.after(cursor)
                now = time.monotonic()
                if chunk:
                    cursor, silent_since, looks_after_end = upto, now, 0
                    await send(_body(chunk))
                    continue
                if tail.ended:  # its last events may come just after it ends
                    looks_after_end += 1
                    if looks_after_end > LOOKS_AFTER_END:
                        return
                elif now - silent_since >= PING_EVERY:
                    silent_since = now
                    await send(_body(KEEPALIVE_COMMENT))
                await asyncio.sleep(POLL)
        finally:
            self.tails.leave(job_id, tail)


def _body(chunk: bytes) -> dict:
    return {"type": "http.response.body", "body": chunk, "more_body": True}
