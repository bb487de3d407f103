"""A slow, lossy TCP link for the tests: `tcp_proxy.TcpProxy` with latency and loss (this
kernel has no `netem`, so the multi-host test puts one of these on each host's uplink).

- **Latency.** Each chunk read on one side is written to the other `delay` seconds after
  it was read: one delay line per direction, so chunks keep their order and each waits
  only for its own time, not for the one ahead of it to be sent (a long cable, not a
  slow one). At most `buffer` bytes (256 KiB) are in flight each way, a TCP window:
  beyond it the reader waits, so a stalled or dead link pushes back on the sender as
  TCP's socket buffers do (its writes block).
- **Loss, as a TCP stream sees it.** A proxy cannot drop bytes without breaking the
  stream, and neither does a real network: when a segment is lost, TCP sends it again
  and the receiver gets everything behind it late (head-of-line blocking). So every
  `MSS` bytes of a chunk are "lost" with probability `loss`, and a chunk with a lost
  segment is held `rto` seconds longer (Linux's minimum retransmission timeout, 200 ms:
  the sparse small messages of this protocol rarely trigger fast retransmit), and
  everything behind it waits too. Nothing is ever dropped from a stream; what loss does
  here is what it does to TCP, namely delay. A lost *connection* is `cut` (or a link
  taken down under the proxy), not loss.

In-process: `LossyProxy(target, listen=("127.0.0.1", 0), delay=0.025, loss=0.01)`. As a
process of its own (how the multi-host test runs one inside each network namespace):

    python tests/support/lossy_proxy.py --listen 10.231.7.11:7447 --target 10.231.7.2:7447 \
        --delay 0.025 --loss 0.01 --seed 3 --stats proxy.json

`--listen unix:PATH` listens on a Unix socket instead (a file, reachable from every
network namespace: the test's way to the coordinator's HTTP port). SIGTERM ends it and
writes what it did (connections, chunks and bytes each way, chunks stalled) to `--stats`.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import socket
import sys
import threading
import time
from collections import Counter, deque

from tcp_proxy import TcpProxy

MSS = 1448  # bytes of payload in one TCP segment on a 1500-byte Ethernet link
RTO = 0.2  # seconds: Linux's minimum retransmission timeout
BUFFER = 256 * 1024  # bytes in flight each way at most, about what a socket buffer holds


class _Line:
    """One direction's delay line: chunks with the times they are due, at most `limit`
    bytes held. Beyond that the reader waits, so a stalled or dead link pushes back on
    the sender as TCP's own buffers would (the sender's writes then block)."""

    def __init__(self, limit: int):
        self.items: deque[tuple[float, bytes | None]] = deque()
        self.held = 0
        self.limit = limit
        self.closed = False
        self.cv = threading.Condition()

    def put(self, due: float, data: bytes | None) -> None:
        with self.cv:
            while data is not None and self.held >= self.limit and not self.closed:
                self.cv.wait()
            if self.closed:
                return
            self.items.append((due, data))
            self.held += len(data or b"")
            self.cv.notify_all()

    def get(self) -> tuple[float, bytes | None]:
        with self.cv:
            while not self.items:
                self.cv.wait()
            due, data = self.items.popleft()
            self.held -= len(data or b"")
            self.cv.notify_all()
            return due, data

    def close(self) -> None:
        with self.cv:
            self.closed = True
            self.cv.notify_all()


class LossyProxy(TcpProxy):
    def __init__(
        self,
        target: tuple[str, int],
        listen: tuple[str, int] | str = ("127.0.0.1", 0),
        delay: float = 0.0,
        loss: float = 0.0,
        rto: float = RTO,
        seed: int = 0,
        buffer: int = BUFFER,
    ):
        """`listen`: (host, port), or the path of a Unix socket; `buffer`: bytes held in
        flight each way before the sender is made to wait. Not TcpProxy.__init__, which
        listens on loopback only."""
        if not 0.0 <= loss < 1.0:
            raise ValueError(f"loss {loss} is not a probability below 1")
        self.target = target
        self.delay = delay
        self.loss = loss
        self.rto = rto
        self.buffer = buffer
        self.rng = random.Random(seed)
        self.listen = listen
        if isinstance(listen, str):
            self.server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            self.server.bind(listen)
            self.server.listen(64)
            self.port = 0
        else:
            self.server = socket.create_server(listen)
            self.port = self.server.getsockname()[1]
        self.cut_until = 0.0
        self.lock = threading.Lock()
        self.conns: list[socket.socket] = []
        self.stopped = threading.Event()
        self.stats: Counter[str] = Counter()
        threading.Thread(target=self._accept, daemon=True).start()

    @property
    def endpoint(self) -> str:
        if isinstance(self.listen, str):
            return f"unix:{self.listen}"
        return f"tcp/{self.listen[0]}:{self.port}"

    def _count(self, **figures: int) -> None:
        with self.lock:
            self.stats.update(figures)

    def _held(self, size: int) -> bool:
        """Whether a chunk of `size` bytes lost a segment on the way."""
        if not self.loss:
            return False
        segments = -(-size // MSS)
        with self.lock:
            return self.rng.random() < 1.0 - (1.0 - self.loss) ** segments

    def _pipe(self, src: socket.socket, dst: socket.socket) -> None:
        """One direction: read chunks now, hand them to a writer that sends each at its
        time (never before the chunk ahead of it)."""
        # TcpProxy connects upstream with a 5 s timeout, which would also end a quiet read
        src.settimeout(None)
        line = _Line(self.buffer)
        threading.Thread(target=self._deliver, args=(line, src, dst), daemon=True).start()
        way = "down" if _peer(src) == self.target else "up"  # down: from the target
        self._count(pipes=1)
        due = 0.0
        try:
            while True:
                data = src.recv(65536)
                if not data:
                    break
                at = time.monotonic() + self.delay
                if self._held(len(data)):
                    at += self.rto
                    self._count(stalled=1)
                due = max(due, at)
                line.put(due, data)
                self._count(**{f"chunks_{way}": 1, f"bytes_{way}": len(data)})
        except OSError:
            pass
        line.put(due, None)

    def _deliver(self, line: _Line, src: socket.socket, dst: socket.socket) -> None:
        try:
            while True:
                due, data = line.get()
                wait = due - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                if data is None:
                    break
                dst.sendall(data)
        except OSError:
            pass
        finally:
            line.close()
            for s in (src, dst):
                try:
                    s.close()
                except OSError:
                    pass

    def close(self) -> None:
        super().close()
        if isinstance(self.listen, str) and os.path.exists(self.listen):
            os.remove(self.listen)


def _peer(s: socket.socket) -> tuple | None:
    try:
        return tuple(s.getpeername()[:2]) if s.family != socket.AF_UNIX else None
    except OSError:
        return None


def _address(text: str) -> tuple[str, int] | str:
    if text.startswith("unix:"):
        return text[len("unix:") :]
    host, _, port = text.rpartition(":")
    return host, int(port)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="a TCP proxy that delays and stalls (see above)")
    ap.add_argument("--listen", required=True, help="HOST:PORT or unix:PATH")
    ap.add_argument("--target", required=True, help="HOST:PORT")
    ap.add_argument("--delay", type=float, default=0.0, help="seconds each way")
    ap.add_argument("--loss", type=float, default=0.0, help="chance a segment is lost")
    ap.add_argument("--rto", type=float, default=RTO, help="seconds a lost segment costs")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--stats", help="JSON file written at SIGTERM")
    args = ap.parse_args(argv)
    target = _address(args.target)
    assert isinstance(target, tuple), "the target is HOST:PORT"
    proxy = LossyProxy(target, _address(args.listen), args.delay, args.loss, args.rto, args.seed)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    signal.signal(signal.SIGINT, lambda *_: done.set())
    print(f"proxy {proxy.endpoint} -> {args.target}", flush=True)
    done.wait()
    proxy.close()
    if args.stats:
        with proxy.lock:
            figures = dict(proxy.stats)
        with open(args.stats, "w", encoding="utf-8") as fh:
            json.dump(figures, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
