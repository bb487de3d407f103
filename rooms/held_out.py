"""A run's result beside the programs it started from, on every set of rooms it did not
learn on: what evolution added, and whether the pick can be trusted.

    report = held_out_report(settings, program, best, rooms, candidates)
    report["gain"]["test"]          # result minus the best initial program, held-out rooms
    report["spearman"]["rho"]       # validation against held-out, over the hall of fame

- `initial`: on each set (`validation`, `test`), the best score of the run's initial
  programs (`gp.initial`), each scored alone, the best taken with hindsight on that
  set: the strictest program to beat.
- `gain`: the result's score minus that, on each set. On the validation rooms it is
  never below 0, since generation 0's hall of fame holds every initial program, unless
  `learning.pick_with` adds rooms to the pick (`pick_score`: the mean of the two scores,
  which is never below the initial programs' own).
- `spearman`: the rank correlation between the validation and the held-out (test)
  scores over the hall of fame (the result, the initial programs and the `candidates`
  the caller gives: the final generation's best distinct programs, or the islands'
  results), so a user can see whether the validation rooms rank programs the way the
  held-out rooms do (near 1: the pick is trustworthy).

Scores here are computed, never taken from a report; nothing here chooses anything.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.gp.generation_report import BestProgram
from islandgp.common.program import key as program_key
from islandgp.common.program import parse
from islandgp.common.settings import RunSettings
from islandgp.common.world.room import RoomGrid
from islandgp.rooms.learning import LearningRooms

MIN_RANKED = 3  # programs a rank correlation needs


def _scores(settings: RunSettings, grids: list[RoomGrid], programs: list[np.ndarray]) -> np.ndarray:
    ev = Evaluator(grids, settings.behaviour, settings.world, seed=settings.seed)
    return ev.fitness(programs)[0]


def spearman(a: np.ndarray, b: np.ndarray) -> float | None:
    """Spearman's rho of two score lists (ties share their mean rank); None when either
    list is constant or shorter than MIN_RANKED."""
    if len(a) < MIN_RANKED or np.ptp(a) == 0 or np.ptp(b) == 0:
        return None
    from scipy.stats import spearmanr  # noqa: PLC0415 (scipy costs 0.3 s to import)

    rho = float(spearmanr(a, b).statistic)
    return rho if math.isfinite(rho) else None


def _distinct(programs: list[np.ndarray]) -> list[np.ndarray]:
    seen: set[bytes] = set()
    out = []
    for p in programs:
        key = program_key(p)
        if key not in seen:
            seen.add(key)
            out.append(p)
    return out


def held_out_report(
    settings: RunSettings,
    program: np.ndarray,
    best: BestProgram,
    rooms: LearningRooms | None = None,
    candidates: Sequence[np.ndarray] = (),
) -> dict:
    """The result's scores beside each other (learning, validation, held-out test), with
    the initial programs' best, the gain over it and the rank correlation (see the
    module docstring)."""
    rooms = rooms or LearningRooms(settings)
    out: dict = {"learning_score": best.learning_score}
    sets: dict[str, list[RoomGrid]] = {}
    if best.validated:
        out["validation_score"] = best.score
        if settings.learning.pick_with:
            out["pick_score"] = best.score  # the mean with the pick_with rooms' score
        if rooms.validation:
            sets["validation"] = rooms.validation
    if rooms.test:
        sets["test"] = rooms.test
    initial = [parse(t) for t in settings.gp.initial]
    pool = _distinct([program, *initial, *candidates])
    scored = {name: _scores(settings, grids, pool) for name, grids in sets.items()}
    if "validation" in scored:
        out["validation_score"] = float(scored["validation"][0])
    if "test" in scored:
        out["test_score"] = float(scored["test"][0])
        out["test_rooms"] = len(sets["test"])
    if initial:
        keys = {program_key(p) for p in initial}
        mine = [k for k, p in enumerate(pool) if program_key(p) in keys]
        result = {"validation": out.get("validation_score"), "test": out.get("test_score")}
        out["initial"] = {name: float(s[mine].max()) for name, s in scored.items()}
        out["gain"] = {
            name: float(result[name]) - top  # type: ignore[arg-type]
            for name, top in out["initial"].items()
        }
    if "validation" in scored and "test" in scored:
        out["spearman"] = {
            "rho": spearman(scored["validation"], scored["test"]),
            "programs": len(pool),
        }
    return out


def gain_lines(doc: dict) -> list[str]:
    """What a result document (best.json, the API's job best) says of its gain over the
    best initial program and of its rank correlation, as lines for a person."""
    lines = []
    if doc.get("gain"):
        named = {"validation": "validation rooms", "test": "held-out rooms"}
        gains = ", ".join(f"{named.get(k, k)} {v:+.1f}" for k, v in doc["gain"].items())
        lines.append(f"gain over the best initial program: {gains}")
    rho = (doc.get("spearman") or {}).get("rho")
    if rho is not None:
        n = doc["spearman"]["programs"]
        lines.append(f"validation vs held-out rank correlation (Spearman, {n} programs): {rho:.2f}")
    return lines
