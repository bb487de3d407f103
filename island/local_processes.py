"""Starting and stopping local processes: free loopback ports, clean stops, signals."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import threading
import uuid
from collections.abc import Iterable


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def worker_prefix() -> str:
    """A fresh worker id's prefix, `w-HOST-PID-RANDOM` (the id adds the fingerprint of
    the worker's key)."""
    return f"w-{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:4]}"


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


def stop_processes(procs: Iterable[subprocess.Popen], timeout: float = 20.0) -> None:
    """SIGTERM every process still running (they stop cleanly), then SIGKILL any that
    has not exited within `timeout` seconds."""
    procs = list(procs)
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def stop_on_signals(stop: threading.Event) -> None:
    """SIGTERM and SIGINT set `stop` (the work then ends after its current step)."""

    def handler(signum, frame):
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
