"""A seeded run ends with the same champion on any machine (issue 25, point 5): sync
migration removes timing, and what is left are the numbers themselves. This test
compares, bit for bit, each ingredient of a default-protocol run with the figures
recorded on the machine that wrote it: the rough generated floors of a learning draw,
the real buildings' validation split as this machine prepared it, the wall followers'
scores and steps on both (the compiled kernel), and a short seeded evolution on the
fixed learning rooms (the GP operators). A CPU whose maths differ in the last bit
(fused multiply-add, another libm, vector code in numpy) shows up here as a named
ingredient, where a whole run would only end with another champion.

To record new figures after a change that is meant to change them, run this file
with `ISLANDGP_RECORD=1` and paste what it prints."""

from __future__ import annotations

import hashlib
import os

import numpy as np
import pytest

from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.gp.evolution import Evolution
from islandgp.common.learning_protocol import DEFAULT_INITIAL
from islandgp.common.program import parse
from islandgp.common.settings import RunSettings
from islandgp.common.world.room import build_grid
from islandgp.rooms.catalog import resolve_rooms

GENERATED = "gen:indoor?count=4&seed=5&size=6-16&rough=0.15"
REAL = "real:validation"

# recorded 2026-12-25 on an AMD EPYC (Zen 5, AVX-512), numpy 2.4.6, numba 0.68.1, glibc 2.36
RECORDED = {
    "generated floors": "3e382fdc53c9a2a5463f9669",
    "real validation floors": "bb82607f253efa2651d43531",
    "followers on the generated floors": "3c904e64cc93124e06c37cf1",
    "followers on the real validation floors": "7f317a98e4cfdb3a2ac6c351",
    "evolution on the learning rooms": "272dbb853400bd716731198b",
}


def _digest(parts) -> str:
    h = hashlib.sha256()
    for part in parts:
        h.update(part if isinstance(part, bytes) else repr(part).encode())
    return h.hexdigest()[:24]


def _walls(rooms) -> str:
    return _digest(np.ascontiguousarray(r.walls, dtype=np.float64).tobytes() for r in rooms)


def _scores(rooms) -> str:
    evaluator = Evaluator([build_grid(r) for r in rooms], "wall")
    results = evaluator.results([parse(text) for text in DEFAULT_INITIAL])
    return _digest((r.score, r.steps, [(x.visited, x.steps) for x in r.rooms]) for r in results)


def _evolution() -> str:
    rooms = resolve_rooms("learning")
    engine = Evolution(
        RunSettings(rooms="learning", population=30, generations=2, seed=1),
        [build_grid(r) for r in rooms],
    )
    state, report = engine.init()
    reports = [report]
    for _ in range(2):
        state, report = engine.step(state)
        reports.append(report)
    return _digest((r.best_score, r.best_steps, r.best_program, r.mean_score) for r in reports)


@pytest.fixture(scope="module")
def measured() -> dict[str, str]:
    generated, real = resolve_rooms(GENERATED), resolve_rooms(REAL)
    return {
        "generated floors": _walls(generated),
        "real validation floors": _walls(real),
        "followers on the generated floors": _scores(generated),
        "followers on the real validation floors": _scores(real),
        "evolution on the learning rooms": _evolution(),
    }


def test_every_ingredient_of_a_seeded_run_is_the_recorded_one(measured):
    if os.environ.get("ISLANDGP_RECORD"):
        print("\nRECORDED = {")
        for name, value in measured.items():
            print(f'    "{name}": "{value}",')
        print("}")
    differ = [name for name, value in measured.items() if value != RECORDED[name]]
    assert not differ, (
        f"differ from the figures recorded with this test: {', '.join(differ)}; "
        "a seeded run would end with another champion on this machine"
    )
