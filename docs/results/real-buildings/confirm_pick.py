"""A look, on the validation split alone, at picks that confirm a shortlist on start
poses they did not shortlist on (real-buildings.md, "Validation from more start
poses"). Run on run folders of the criterion command:

    .venv/bin/python docs/results/real-buildings/confirm_pick.py [--out NAME] RUN1 ...

Candidates: the initial programs and every generation's best and champion of each
island (pick_rules.py's). Each is scored on the validation floors from their own
starts (the run's pick episodes), from CONFIRM_POSES poses drawn from CONFIRM_SEED (the
confirmation episodes) and from the judge's poses (pose_judge.py, seed 2026). Picks:
- `own`: the best on the own starts (the run's pick, over these candidates);
- `confirm`: the best on the confirmation episodes alone;
- `top K`: the K best on the own starts, then the best of them on the confirmation
  episodes.
Each pick's measure is its judge score minus the best initial program's there. Prints
them per run and on average, and writes NAME (confirm_pick.json) beside this file.
Never reads the test split.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from pick_rules import candidates, run_and_write, scores_on
from pose_judge import JUDGE_POSES, judge_rooms

from islandgp.common.program import parse
from islandgp.common.settings import RunSettings
from islandgp.rooms.learning import LearningRooms

CONFIRM_SEED = 2027  # neither a run's seed nor the judge's
CONFIRM_POSES = 4
SHORTLISTS = (3, 5, 10, 20)


def confirm_rooms(settings: RunSettings) -> list:
    """The validation floors from CONFIRM_POSES poses each, their own starts left out."""
    more = settings.model_copy(
        update={
            "seed": CONFIRM_SEED,
            "learning": settings.learning.model_copy(
                update={"validation_starts": CONFIRM_POSES + 1}
            ),
        }
    )
    grids = LearningRooms(more).validation or []
    return [g for k, g in enumerate(grids) if k % (CONFIRM_POSES + 1)]


def main(runs: list[str]) -> dict:
    settings = RunSettings()
    initial = [parse(t) for t in settings.gp.initial]
    rooms = LearningRooms(settings)
    sets = {
        "own": rooms.validation or [],
        "confirm": confirm_rooms(settings),
        "judge": judge_rooms(settings),
    }
    assert JUDGE_POSES == CONFIRM_POSES
    out: dict = {}
    for run in map(Path, runs):
        progs, _, _ = candidates(run, initial)
        n = len(initial)
        s = scores_on(sets, settings, progs)
        base = float(s["judge"][:n].max())
        order = np.argsort(-s["own"], kind="stable")
        picks = {"own": int(order[0]), "confirm": int(np.argmax(s["confirm"]))}
        for k in SHORTLISTS:
            short = order[:k]
            picks[f"top {k}"] = int(short[np.argmax(s["confirm"][short])])
        out[run.name] = {
            "candidates": len(progs),
            **{name: round(float(s["judge"][i]) - base, 3) for name, i in picks.items()},
        }
        sys.stdout.write(f"{run.name}: {out[run.name]}\n")
    return out


if __name__ == "__main__":
    result = run_and_write(main, "confirm_pick.json")
    for pick in ["own", "confirm", *(f"top {k}" for k in SHORTLISTS)]:
        gains = [r[pick] for r in result.values()]
        sys.stdout.write(f"{pick}: mean {np.mean(gains):+.2f}, worst {min(gains):+.2f}\n")
