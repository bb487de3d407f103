"""The compiled engine behind the oracle's `run_room` / `run_rooms` interface.

Lets the hand-worked spec cases of test_oracle_spec.py run unchanged against the engine.
"""

from __future__ import annotations

import numpy as np

from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.program import parse
from islandgp.common.world.room import build_grid, parse_room
from islandgp.common.world.world_settings import WorldSettings


def _world(world: dict) -> WorldSettings:
    return WorldSettings(**world)


def run_room(program_text: str, room: dict, behaviour: str, **world) -> dict:
    grid = build_grid(parse_room(room, room.get("name", "room")), _world(world))
    trace = Evaluator([grid], behaviour).trace(parse(program_text), 0)
    cells = sorted(
        [int(c % grid.ncols), int(c // grid.ncols)] for c in np.flatnonzero(trace.visited_mask)
    )
    return {
        "steps": trace.steps,
        "visited": trace.visited,
        "targets": trace.targets,
        "visited_cells": cells,
        "nodes": trace.nodes,
        "trajectory": [
            (float(x), float(y), int(h))
            for x, y, h in zip(trace.x, trace.y, trace.heading, strict=True)
        ],
    }


def run_rooms(program_text: str, rooms: list[dict], behaviour: str, **world) -> dict:
    ws = _world(world)
    grids = [build_grid(parse_room(r, r.get("name", "room")), ws) for r in rooms]
    res = Evaluator(grids, behaviour).evaluate([parse(program_text)])
    per = [run_room(program_text, r, behaviour, **world) for r in rooms]
    return {
        "score": float(res.score[0]),
        "steps": int(res.steps[0]),
        "visited": int(res.visited[0].sum()),
        "targets": int(res.targets.sum()),
        "nodes": int(res.nodes[0].sum()),
        "rooms": per,
    }
