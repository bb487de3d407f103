"""A Zenoh listener for the tests and benchmarks: one JSON line per sample it receives,
with its arrival time, so latency and message volume can be read from the wire itself.

Each line is `{"at", "key", "kind", "island", "bytes"}`, plus for a migrant batch its
`source`, `generation` and `sent_at` and for a generation report its `generation` and
`sent_at` (read from the signed envelope, whose body is in clear; the proof is not
checked: a tap only looks). `at` is `time.time()` when the sample reached the callback,
on the same clock as every process on this machine.

In-process: `with Tap(settings, "islandgp/*/migrants/*") as tap: ... tap.lines`. As a
process of its own (how the multi-host test puts it inside a host's network namespace):

    ISLANDGP_PASSWORD=... python tests/support/zenoh_tap.py --connect tcp/10.231.7.13:7447 \
        --user worker --key 'islandgp/*/migrants/*' --out tap.jsonl

SIGTERM ends it (the file is complete then).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time

from islandgp.wire import keys
from islandgp.wire.messages import GenerationMessage, MigrantBatch
from islandgp.wire.session import ZenohSettings, open_session
from islandgp.wire.trust import Envelope


def describe(key: str, payload: bytes, at: float) -> dict:
    """What a tap line says of one sample."""
    parts = key.split("/")
    line: dict = {"at": at, "key": key, "bytes": len(payload)}
    if len(parts) >= 2 and parts[1] == "workers":  # islandgp/workers/W[/state|/assign]
        line["kind"] = "worker-" + (parts[3] if len(parts) > 3 else "presence")
    elif len(parts) == 4:  # islandgp/J/<channel>/<island>
        line["kind"] = parts[2]
        line["island"] = int(parts[3]) if parts[3].isdigit() else parts[3]
    else:
        line["kind"] = key
    try:
        body = Envelope.decode(payload).body
    except Exception:  # unsigned (an island started by hand) or not an envelope
        body = payload
    try:
        if line["kind"] == keys.MIGRANTS:
            b = MigrantBatch.decode(body)
            line.update(source=b.source, generation=b.generation, sent_at=b.sent_at)
            line["programs"] = len(b.programs)
        elif line["kind"] == keys.STATS:
            m = GenerationMessage.decode(body)
            line.update(generation=m.generation, sent_at=m.sent_at)
    except Exception:  # a tap never fails on what it hears
        line["undecoded"] = True
    return line


class Tap:
    """Subscribes to `key` on its own session and keeps a line per sample."""

    def __init__(self, settings: ZenohSettings, key: str = "islandgp/**"):
        self.settings = settings
        self.key = key
        self.lines: list[dict] = []
        self.lock = threading.Lock()

    def _on(self, sample) -> None:
        at = time.time()
        line = describe(str(sample.key_expr), sample.payload.to_bytes(), at)
        with self.lock:
            self.lines.append(line)

    def __enter__(self) -> Tap:
        self.session = open_session(self.settings)
        self.sub = self.session.declare_subscriber(self.key, self._on)
        return self

    def __exit__(self, *exc) -> None:
        self.sub.undeclare()
        self.session.close()

    def take(self) -> list[dict]:
        with self.lock:
            lines, self.lines = self.lines, []
        return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="log every Zenoh sample on a key, one JSON line each")
    ap.add_argument("--connect", action="append", required=True)
    ap.add_argument("--user")
    ap.add_argument("--key", default="islandgp/**")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    password = os.environ.get("ISLANDGP_PASSWORD") if args.user else None
    settings = ZenohSettings(mode="client", connect=args.connect, user=args.user, password=password)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    signal.signal(signal.SIGINT, lambda *_: done.set())
    with open(args.out, "w", encoding="utf-8") as fh, Tap(settings, args.key) as tap:
        print(f"tap on {args.key} via {', '.join(args.connect)}", flush=True)
        while not done.wait(0.5):
            for line in tap.take():
                fh.write(json.dumps(line) + "\n")
            fh.flush()
        for line in tap.take():
            fh.write(json.dumps(line) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
