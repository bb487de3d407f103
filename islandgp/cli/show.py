"""Lines the commands print about a result, and what a wait is for."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator

from islandgp.rooms.held_out import gain_lines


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
    if doc.get("pick_score") is not None:
        parts.append(f"picked on {doc['pick_score']:.1f}% (validation and learning.pick_with)")
    line = "targets visited: " + (", ".join(parts) or f"{doc['score']:.1f}%")
    return "\n".join([line, *gain_lines(doc)])


def best_lines(doc: dict) -> str:
    """The result of a run, each score named by what it is: which island and generation
    found it, its scores on the learning, validation and held-out rooms, its steps, and
    the program (folded as a tree when it is long)."""
    where = f"island {doc['island']}, " if "island" in doc else ""
    head = f"best program ({where}generation {doc.get('generation', 0)}, {doc['steps']} steps)"
    return f"{head}\n{scores_line(doc)}\n{folded(doc['program'])}"


def folded(text: str, width: int = 88, indent: str = "  ") -> str:
    """A program's text folded as a tree: a subtree that fits in `width` stays on one
    line, a longer one puts each argument on a line of its own, indented (consecutive
    terminals together)."""
    from islandgp.common.program import parse, to_text

    canonical = to_text(parse(text))
    if len(canonical) <= width:
        return canonical
    tree = _tree(canonical)
    lines: list[str] = []
    _fold(tree, 0, width, indent, lines)
    return "\n".join(lines)


def _tree(text: str):
    """The canonical text as nested lists: [name, child, ...], a terminal as its name."""
    stack: list[list] = [[]]
    for token in text.replace("(", " ( ").replace(")", " ) ").split():
        if token == "(":
            stack.append([])
        elif token == ")":
            node = stack.pop()
            stack[-1].append(node)
        else:
            stack[-1].append(token)
    return stack[0][0]


def _flat(node) -> str:
    return node if isinstance(node, str) else "(" + " ".join(_flat(c) for c in node) + ")"


def _fold(node, depth: int, width: int, indent: str, lines: list[str]) -> None:
    pad = indent * depth
    flat = _flat(node)
    if isinstance(node, str) or len(pad) + len(flat) <= width:
        lines.append(pad + flat)
        return
    lines.append(f"{pad}({node[0]}")
    run: list[str] = []  # consecutive terminals share a line
    for child in node[1:]:
        if isinstance(child, str):
            run.append(child)
            continue
        if run:
            lines.append(indent * (depth + 1) + " ".join(run))
            run = []
        _fold(child, depth + 1, width, indent, lines)
    if run:
        lines.append(indent * (depth + 1) + " ".join(run))
    lines[-1] += ")"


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
