"""Log lines with their context: the job and island a line is about, said once.

Every process logs with `LOG_FORMAT` (timestamp, level, logger) through handlers that
carry a `ContextFilter`; code that runs an island wraps the run in `island_context`,
and every line logged meanwhile, on that thread, reads `... job j123 island 2: ...`
without each call repeating it:

    with island_context("j123", 2):
        log.info("assigned")        # ... INFO islandgp.island.worker: job j123 island 2: assigned
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(context)s%(message)s"

_context: ContextVar[str] = ContextVar("islandgp_log_context", default="")


class ContextFilter(logging.Filter):
    """Gives every record a `context` attribute: "job J island I: " inside an
    `island_context`, else empty."""

    def filter(self, record: logging.LogRecord) -> bool:
        record.context = _context.get()
        return True


@contextmanager
def island_context(job: str, island: int) -> Iterator[None]:
    """Lines logged inside (on this thread) name the job and the island."""
    token = _context.set(f"job {job} island {island}: ")
    try:
        yield
    finally:
        _context.reset(token)


def configure_logging(level: int | str = logging.INFO) -> None:
    """Timestamped, levelled lines with their context on stderr (a process's root
    logger; a no-op where the root logger already has handlers)."""
    if isinstance(level, str):
        level = getattr(logging, level.upper(), logging.INFO)
    root = logging.getLogger()
    had = bool(root.handlers)
    logging.basicConfig(level=level, format=LOG_FORMAT, stream=sys.stderr)
    if not had:
        for handler in root.handlers:
            handler.addFilter(ContextFilter())
