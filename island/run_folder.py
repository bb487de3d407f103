"""A run folder: what `islandgp evolve` leaves behind for a person to read and reuse."""

from __future__ import annotations

import csv
import json
import platform
from pathlib import Path

from islandgp.common.evaluator import Evaluator
from islandgp.common.program import to_text
from islandgp.common.room import RoomGrid
from islandgp.common.settings import RunSettings
from islandgp.common.version import __version__

HISTORY_FIELDS = [
    "generation",
    "best_score",
    "mean_score",
    "median_score",
    "best_steps",
    "mean_size",
    "max_size",
    "distinct",
    "evaluations",
    "seconds",
]


def software_versions() -> dict:
    import numba
    import numpy

    return {
        "islandgp": __version__,
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "numba": numba.__version__,
    }


def write_settings(out: Path, settings: RunSettings, grids: list[RoomGrid], extra: dict) -> None:
    doc = {
        "settings": settings.model_dump(mode="json"),
        "rooms": [
            {
                "name": g.room.name,
                "source": g.room.source,
                "digest": g.room.digest,
                "targets": int(g.targets(settings.behaviour).sum()),
            }
            for g in grids
        ],
        "software": software_versions(),
        **extra,
    }
    (out / "settings.json").write_text(json.dumps(doc, indent=2) + "\n")


def write_history(out: Path, history: list[dict], stem: str = "history") -> None:
    (out / f"{stem}.json").write_text(json.dumps(history, indent=1) + "\n")
    with (out / f"{stem}.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=HISTORY_FIELDS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(history)


def program_results(evaluator: Evaluator, programs: list) -> list[dict]:
    """Score, steps and per-room figures of each program, in one compiled batch
    (the `islandgp eval --json` shape)."""
    res = evaluator.evaluate(programs)
    docs = []
    for k, program in enumerate(programs):
        rooms = []
        for q, grid in enumerate(evaluator.grids):
            t, v = int(res.targets[q]), int(res.visited[k, q])
            rooms.append(
                {
                    "room": grid.room.name,
                    "score": 100.0 * v / t,
                    "steps": int(res.room_steps[k, q]),
                    "visited": v,
                    "targets": t,
                    "node_evaluations": int(res.nodes[k, q]),
                }
            )
        docs.append(
            {
                "program": to_text(program),
                "score": float(res.score[k]),
                "steps": int(res.steps[k]),
                "visited": int(res.visited[k].sum()),
                "targets": int(res.targets.sum()),
                "node_evaluations": int(res.nodes[k].sum()),
                "rooms": rooms,
            }
        )
    return docs


def write_best(
    out: Path, evaluator: Evaluator, program, settings: RunSettings, extra: dict | None = None
) -> list[Path]:
    """best.txt, best.json and a path picture per room; returns the picture paths."""
    from islandgp.common.render import render_trace

    (out / "best.txt").write_text(to_text(program) + "\n")
    (doc,) = program_results(evaluator, [program])
    doc.update({"behaviour": settings.behaviour, "world": settings.world.model_dump(mode="json")})
    doc.update(extra or {})
    (out / "best.json").write_text(json.dumps(doc, indent=2) + "\n")
    pictures = []
    for q, grid in enumerate(evaluator.grids):
        trace = evaluator.trace(program, q)
        pictures.append(render_trace(trace, grid, out / "paths" / f"{grid.room.name}.png"))
    return pictures
