"""Which noise hurts: the best programs of docs/results/noise scored with one kind of
noise at a time (20 trials per learning room, the scoring seed of the study).

    .venv/bin/python docs/results/noise/ablation.py > docs/results/noise/ablation.txt
"""

import glob
import json
import sys

from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.program import parse
from islandgp.common.world.room import build_grid
from islandgp.common.world.world_settings import WorldSettings
from islandgp.experiments.plan import NOISE_SEED
from islandgp.rooms.catalog import resolve_rooms

rooms = resolve_rooms("learning")
runs = [json.load(open(f)) for f in sorted(glob.glob("docs/results/noise/runs/*.json"))]
kinds = {
    "none": {},
    "sensor 5%": {"sensor_relative": 0.05},
    "turn 5%": {"turn": 0.05},
    "step 5%": {"step": 0.05},
    "slip 2.5%": {"slip": 0.025},
}
out = ["| noise | configuration | score (avg over runs) | steps per room and trial |"]
out.append("| --- | --- | --- | --- |")
for kind, noise in kinds.items():
    world = WorldSettings.model_validate({"robot": {"noise": noise}, "trials": 20 if noise else 1})
    ev = Evaluator([build_grid(r, world) for r in rooms], "wall", world, seed=NOISE_SEED)
    for config in ("evolved noise-free", "evolved with 10% noise"):
        res = ev.evaluate([parse(r["best_program"]) for r in runs if r["config"] == config])
        per = res.steps.mean() / (len(rooms) * world.trials)
        out.append(f"| {kind} | {config} | {res.score.mean():.2f} | {per:.1f} |")
sys.stdout.write("\n".join(out) + "\n")
