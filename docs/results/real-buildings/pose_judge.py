"""The judge of real-buildings.md ("Validation from more start poses"): each run's
champion and the run's initial programs, scored on the validation split's floors from
JUDGE_POSES start poses each that no run picks on (drawn from JUDGE_SEED, never a
floor's own start). Run on run folders of the criterion command:

    .venv/bin/python docs/results/real-buildings/pose_judge.py [--out NAME] RUN1 RUN2 ...

Prints each run's judge score, the best initial program's and the gain, and writes NAME
(pose_judge.json) beside this file. Never reads the test split.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.program import parse
from islandgp.common.settings import RunSettings
from islandgp.rooms.learning import LearningRooms

JUDGE_SEED = 2026  # no run of the rule uses it
JUDGE_POSES = 4  # start poses per validation floor, besides its own start


def judge_rooms(settings: RunSettings) -> list:
    """The validation floors from JUDGE_POSES poses each, their own starts left out."""
    judged = settings.model_copy(
        update={
            "seed": JUDGE_SEED,
            "learning": settings.learning.model_copy(update={"validation_starts": JUDGE_POSES + 1}),
        }
    )
    grids = LearningRooms(judged).validation or []
    return [g for k, g in enumerate(grids) if k % (JUDGE_POSES + 1)]


def main(argv: list[str]) -> int:
    out_name = "pose_judge.json"
    if argv[:1] == ["--out"]:
        out_name, argv = argv[1], argv[2:]
    rows = []
    for run in map(Path, argv):
        best = json.loads((run / "best.json").read_text())
        settings = RunSettings.model_validate(
            json.loads((run / "settings.json").read_text())["settings"]
        )
        rooms = judge_rooms(settings)
        initial = [parse(t) for t in settings.gp.initial]
        ev = Evaluator(rooms, settings.behaviour, settings.world, seed=JUDGE_SEED)
        scores = ev.fitness([parse(best["program"]), *initial])[0]
        row = {
            "run": str(run),
            "seed": settings.seed,
            "validation_starts": settings.learning.validation_starts,
            "episodes": len(rooms),
            "champion": round(float(scores[0]), 3),
            "best_initial": round(float(scores[1:].max()), 3),
            "gain": round(float(scores[0] - scores[1:].max()), 3),
            "program": best["program"],
        }
        rows.append(row)
        sys.stdout.write(
            f"{run}: seed {row['seed']}, validation_starts {row['validation_starts']}: "
            f"judge {row['champion']:.2f} (best initial {row['best_initial']:.2f}, "
            f"gain {row['gain']:+.2f}) on {row['episodes']} episodes\n"
        )
    (Path(__file__).parent / out_name).write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
