"""Results of a job: the best program over its islands, per-room figures, paths, pictures."""

from __future__ import annotations

import functools
import json
import tempfile
from pathlib import Path

from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.gp.generation_report import BestProgram
from islandgp.common.program import parse
from islandgp.common.ranking import rank_key
from islandgp.common.settings import JobSpec
from islandgp.coordinator.store import Store
from islandgp.coordinator.verify import ClaimError, Verifier
from islandgp.rooms.held_out import held_out_report
from islandgp.rooms.learning import LearningRooms, grids_for

_VERIFIER = Verifier()  # results computed here re-score with their own evaluators


@functools.lru_cache(maxsize=32)
def _evaluator(spec_json: str) -> Evaluator:
    spec = JobSpec.model_validate_json(spec_json)
    return Evaluator(grids_for(spec, allow_paths=False), spec.behaviour, spec.world)


def evaluator_for(spec: JobSpec) -> Evaluator:
    return _evaluator(spec.model_dump_json())


def _candidates(islands: list) -> list[dict]:
    """The islands' latest results, best first (ties: fewer steps, lower island)."""
    rows = [r for r in islands if r["best_program"]]
    rows.sort(key=lambda r: rank_key(r["best_score"], r["best_steps"], r["island"]))
    return [
        {
            "program": r["best_program"],
            "score": r["best_score"],
            "steps": r["best_steps"],
            "island": r["island"],
            "generation": r["generation"],
        }
        for r in rows
    ]


def best_so_far(islands: list) -> dict | None:
    """The best program over the islands' latest reports (ties: fewer steps, lower island);
    `islands` are the job's island rows."""
    found = _candidates(islands)
    return found[0] if found else None


def computed_best(store: Store, job_id: str, spec: JobSpec) -> dict | None:
    """The best island result whose figures this coordinator computes itself: each
    candidate's stored report is scored again (its best, and its champion, on that
    island's rooms) and one whose claim fails is passed over (the gate refuses such
    reports as they come; this holds for whatever a store holds)."""
    for best in _candidates(store.islands(job_id)):
        doc = json.loads(store.generations_json(job_id, best["island"], best["generation"], 1, 0))
        if not doc or doc[0]["generation"] != best["generation"]:
            continue
        report = doc[0]
        result = (
            (report["champion_program"], report["champion_score"], report["champion_steps"])
            if report.get("champion_program") is not None
            else (report["best_program"], report["best_score"], report["best_steps"])
        )
        if result != (best["program"], best["score"], best["steps"]):
            continue
        try:
            _VERIFIER.report(spec, best["island"], report)
        except ClaimError:
            continue
        return best
    return None


def job_best(store: Store, job_id: str, spec: JobSpec, held_out: bool = False) -> dict | None:
    """The job's best program (its score computed here, see `computed_best`) with its
    figures on the rooms it is shown on (its validation rooms, when it has them);
    `held_out` adds its score on the job's test rooms (scored here, never used to choose
    it) and its gain over the best initial program on each held-out set
    (`islandgp.rooms.held_out`)."""
    best = computed_best(store, job_id, spec)
    if best is None:
        return None
    program = parse(best["program"])
    (result,) = evaluator_for(spec).results([program])
    doc = result.to_json()
    out = {
        **best,
        "rooms": doc["rooms"],
        "visited": doc["visited"],
        "targets": doc["targets"],
        "node_evaluations": doc["node_evaluations"],
        "behaviour": spec.behaviour,
        "world": spec.world.model_dump(mode="json"),
        "validated": spec.learning.validation is not None,
        "learning_score": _learning_score(store, job_id, best),
    }
    if held_out:
        settings = spec.run_settings()
        chosen = BestProgram(
            program=best["program"],
            score=best["score"],
            steps=best["steps"],
            island=best["island"],
            learning_score=out["learning_score"],
            validated=out["validated"],
        )
        hall = [parse(r["best_program"]) for r in store.islands(job_id) if r["best_program"]]
        report = held_out_report(
            settings, program, chosen, LearningRooms(settings, allow_paths=False), hall
        )
        out |= {k: v for k, v in report.items() if k not in ("learning_score",)}
    return out


def room_index(spec: JobSpec, room: str | None) -> int:
    names = [g.room.name for g in evaluator_for(spec).grids]
    if room is None:
        return 0
    if room not in names:
        raise KeyError(f"room {room!r} is not in this job (rooms: {', '.join(names)})")
    return names.index(room)


def best_path(spec: JobSpec, program: str, room: str | None) -> dict:
    ev = evaluator_for(spec)
    q = room_index(spec, room)
    tr = ev.trace(parse(program), q)
    angle = tr.angle if tr.angle is not None else 30.0 * tr.heading
    grid = ev.grids[q]
    cells = [[int(c % grid.ncols), int(c // grid.ncols)] for c in range(grid.cells)]
    return {
        "room": grid.room.name,
        "program": program,
        "steps": tr.steps,
        "visited": tr.visited,
        "targets": tr.targets,
        # [x, y, heading in degrees counter-clockwise from +x], one per time step
        "path": [[float(x), float(y), float(a)] for x, y, a in zip(tr.x, tr.y, angle, strict=True)],
        "walls": grid.room.walls.tolist(),
        "grid": {
            "xmin": grid.xmin,
            "ymin": grid.ymin,
            "cell": grid.world.cell_size,
            "ncols": grid.ncols,
            "nrows": grid.nrows,
        },
        "target_cells": [cells[c] for c in range(grid.cells) if tr.targets_mask[c]],
        "visited_cells": [cells[c] for c in range(grid.cells) if tr.visited_mask[c]],
    }


def best_render(spec: JobSpec, program: str, room: str | None, fmt: str) -> bytes:
    from islandgp.common.render import render_trace  # noqa: PLC0415 (matplotlib: only when drawing)

    ev = evaluator_for(spec)
    q = room_index(spec, room)
    tr = ev.trace(parse(program), q)
    with tempfile.TemporaryDirectory() as tmp:
        out = render_trace(tr, ev.grids[q], Path(tmp) / f"path.{fmt}")
        return out.read_bytes()


def _learning_score(store: Store, job_id: str, best: dict) -> float | None:
    """The best program's score on the rooms it learnt on (from its island's report)."""
    doc = json.loads(store.generations_json(job_id, best["island"], best["generation"], 1, 0))
    if not doc:
        return None
    report = doc[0]
    if report.get("champion_program") == best["program"]:
        return report.get("champion_learning_score")
    return report["best_score"] if report["best_program"] == best["program"] else None
