"""The coordinator's HTTP server: uvicorn, with a cap on connections and a deadline
for every request, so that silent or trickling sockets can neither exhaust the
process's file descriptors nor hold connections forever (issue 27, item 6).

uvicorn times out idle keep-alive connections, but not a connection that never sends
a request, nor one that sends it a byte at a time, and it accepts connections until
the process runs out of descriptors. The router the coordinator runs in the same
process then cannot accept workers, and `/health` is refused. Here:

- **Request deadline.** From a connection's start, and from the first byte of each
  later request, a client has `limits.request_timeout` seconds to send the whole
  request (headers and body); then the server answers 408 (when no response has
  begun) and closes. A response that takes long (an event stream) is not limited:
  the deadline ends when the request has been read.
- **Connection cap.** At most `limits.max_connections` connections at once, fewer
  where the descriptor limit needs it (a quarter of the descriptors, at least 256,
  stay free for the router, the store and logs). A connection over the cap closes
  the oldest connection that is waiting for a request (a silent socket, an idle
  keep-alive); when every connection has a request in progress, the new one gets 503
  and is closed at once.
- **Descriptors.** The soft limit on open files is raised to the hard limit first.
"""

from __future__ import annotations

import asyncio
import logging
import resource
from collections import OrderedDict
from typing import Any

import uvicorn
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from islandgp.coordinator.config import Limits

log = logging.getLogger(__name__)

FD_RESERVE_MIN = 256  # descriptors kept for everything but HTTP connections
BUSY_503 = (
    b"HTTP/1.1 503 Service Unavailable\r\ncontent-type: text/plain\r\n"
    b"retry-after: 2\r\nconnection: close\r\ncontent-length: 34\r\n\r\n"
    b"too many connections; retry later\n"
)
SLOW_408 = (
    b"HTTP/1.1 408 Request Timeout\r\ncontent-type: text/plain\r\n"
    b"connection: close\r\ncontent-length: 42\r\n\r\n"
    b"the request was not sent in time; closing\n"
)


def raise_descriptor_limit() -> int:
    """The soft limit on open files, raised to the hard limit where it is lower."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    target = hard if hard != resource.RLIM_INFINITY else max(soft, 1 << 20)
    if soft != resource.RLIM_INFINITY and soft < target:
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
            soft = target
        except (ValueError, OSError):
            pass
    return soft if soft != resource.RLIM_INFINITY else 1 << 20


def connection_cap(wanted: int, descriptors: int) -> int:
    """At most `wanted`, leaving a quarter of `descriptors` (256 at least) free."""
    reserve = max(FD_RESERVE_MIN, descriptors // 4)
    return max(1, min(wanted, descriptors - reserve))


class GuardedHttp(HttpToolsProtocol):
    """uvicorn's HTTP protocol with the cap and the request deadline above; a subclass
    per server sets the class attributes (`guarded_protocol`)."""

    max_connections: int
    request_timeout: float
    waiting: OrderedDict[GuardedHttp, None]  # waiting for a request, oldest first
    _deadline: asyncio.TimerHandle | None = None

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        if len(self.connections) > self.max_connections and not self._evict():
            transport.write(BUSY_503)
            transport.close()
            return
        self.waiting[self] = None
        self._arm()

    def _evict(self) -> bool:
        """Close the oldest connection that waits for a request; False if none."""
        while self.waiting:
            oldest, _ = self.waiting.popitem(last=False)
            if not oldest.transport.is_closing():
                oldest._cancel()
                oldest.transport.close()
                return True
        return False

    def _arm(self) -> None:
        self._cancel()
        self._deadline = self.loop.call_later(self.request_timeout, self._too_slow)

    def _cancel(self) -> None:
        if self._deadline is not None:
            self._deadline.cancel()
            self._deadline = None

    def _idle(self) -> bool:
        return self.cycle is None or self.cycle.response_complete

    def _too_slow(self) -> None:
        self._deadline = None
        if self.transport.is_closing():
            return
        if self._idle():
            self.transport.write(SLOW_408)
        self.transport.close()

    def on_message_begin(self) -> None:
        self.waiting.pop(self, None)
        if self._idle():
            self._arm()  # a later request on a kept-alive connection: a new deadline
        super().on_message_begin()

    def on_message_complete(self) -> None:
        self._cancel()
        super().on_message_complete()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing() and not self.pipeline:
            self.waiting[self] = None  # kept alive, waiting for the next request

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel()
        self.waiting.pop(self, None)
        super().connection_lost(exc)


def guarded_protocol(max_connections: int, request_timeout: float) -> type[GuardedHttp]:
    """The protocol class of one server: its cap, its deadline, its own waiting list."""
    return type(
        "GuardedHttp",
        (GuardedHttp,),
        {
            "max_connections": max_connections,
            "request_timeout": request_timeout,
            "waiting": OrderedDict(),
        },
    )


def serve(app: Any, host: str, port: int, limits: Limits) -> None:
    """Run `app` until SIGINT or SIGTERM, with the limits above."""
    descriptors = raise_descriptor_limit()
    cap = connection_cap(limits.max_connections, descriptors)
    if cap < limits.max_connections:
        log.warning(
            "at most %d HTTP connections (not %d): this process may open %d files",
            cap,
            limits.max_connections,
            descriptors,
        )
    config = uvicorn.Config(
        app,
        host=host,
        port=port,
        http=guarded_protocol(cap, limits.request_timeout),
        timeout_keep_alive=limits.keep_alive,
        log_level="warning",
        log_config=None,
    )
    uvicorn.Server(config).run()
