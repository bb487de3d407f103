"""A look, on the validation split alone, at program size and the pick
(real-buildings.md, "Size and the pick"). Run on run folders of the criterion command:

    .venv/bin/python docs/results/real-buildings/size_look.py [--out NAME] RUN1 ...

Candidates: pick_rules.py's (the initial programs and every generation's best and
champion of each island). Each is scored on the validation floors from their own starts
(the run's pick episodes) and from the judge's poses (pose_judge.py, seed 2026). Prints,
per run: how size goes with the loss from own starts to the judge's poses (Spearman over
all candidates and over the 20 best on own starts), and the judge gain of picks made on
own starts with LAMBDAS points per node taken off. Writes NAME (size_look.json) beside
this file. Never reads the test split.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from pick_rules import candidates, run_and_write, scores_on
from pose_judge import judge_rooms
from scipy.stats import spearmanr

from islandgp.common.program import parse
from islandgp.common.settings import RunSettings
from islandgp.rooms.learning import LearningRooms

LAMBDAS = (0.0, 0.01, 0.02, 0.05, 0.1)
TOP = 20


def main(runs: list[str]) -> dict:
    settings = RunSettings()
    initial = [parse(t) for t in settings.gp.initial]
    sets = {"own": LearningRooms(settings).validation or [], "judge": judge_rooms(settings)}
    out: dict = {}
    for run in map(Path, runs):
        progs, _, _ = candidates(run, initial)
        n = len(initial)
        s = scores_on(sets, settings, progs)
        size = np.array([len(p) for p in progs], dtype=float)
        loss = s["own"] - s["judge"]
        top = np.argsort(-s["own"], kind="stable")[:TOP]
        base = float(s["judge"][:n].max())
        picks = {f"lambda {lam}": int(np.argmax(s["own"] - lam * size)) for lam in LAMBDAS}
        out[run.name] = {
            "candidates": len(progs),
            "rho_size_loss_all": round(float(spearmanr(size, loss)[0]), 3),
            "rho_size_loss_top": round(float(spearmanr(size[top], loss[top])[0]), 3),
            "rho_size_judge_top": round(float(spearmanr(size[top], s["judge"][top])[0]), 3),
            "nodes_top": [int(size[i]) for i in top],
            **{
                name: {
                    "nodes": int(size[i]),
                    "own": round(float(s["own"][i]), 3),
                    "judge_gain": round(float(s["judge"][i]) - base, 3),
                }
                for name, i in picks.items()
            },
        }
        r = out[run.name]
        sys.stdout.write(
            f"{run.name}: {len(progs)} candidates; rho(size, own-judge) all "
            f"{r['rho_size_loss_all']:+.2f}, top {TOP} {r['rho_size_loss_top']:+.2f}; "
            f"rho(size, judge) top {r['rho_size_judge_top']:+.2f}\n"
        )
        for name in picks:
            sys.stdout.write(f"  {name}: {r[name]}\n")
    return out


if __name__ == "__main__":
    result = run_and_write(main, "size_look.json")
    for pick in (f"lambda {lam}" for lam in LAMBDAS):
        gains = [r[pick]["judge_gain"] for r in result.values()]
        sys.stdout.write(f"{pick}: mean {np.mean(gains):+.2f}, worst {min(gains):+.2f}\n")
