"""Lines the commands print about a result, and what a wait is for."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator


def scores_line(doc: dict) -> str:
    """A best program's scores side by side: where it learnt, where it was chosen, and on
    rooms it never met. `doc` is a run folder's best.json or the API's job best."""
    validation = doc.get("validation_score")
    if validation is None and doc.get("validated"):
        validation = doc["score"]
    parts = []
    if doc.get("learning_score") is not None:
        parts.append(f"learning rooms {doc['learning_score']:.1f}%")
    if validation is not None:
        parts.append(f"validation rooms {validation:.1f}%")
    if doc.get("test_score") is not None:
        parts.append(f"held-out rooms ({doc['test_rooms']}) {doc['test_score']:.1f}%")
    return "targets visited: " + (", ".join(parts) or f"{doc['score']:.1f}%")


@contextlib.contextmanager
def waiting(message: str) -> Iterator[None]:
    """Say what a wait of more than a moment is for, on stderr: a spinner on a terminal,
    else one line (a log or a pipe shows it too)."""
    if sys.stderr.isatty():
        from rich.console import Console

        with Console(stderr=True).status(message):
            yield
    else:
        print(f"{message} ...", file=sys.stderr, flush=True)
        yield
