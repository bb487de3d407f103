"""The pick rules of real-buildings.md ("Choosing the pick"), compared on the validation
split alone, halved by building. Run on the run folders of the criterion command:

    .venv/bin/python docs/results/real-buildings/pick_rules.py [--out NAME] RUN1 RUN2 ...

Prints each rule's gain over the best initial program on the other half, for every
(run, half), and writes NAME (pick_rules.json) beside this file. Never reads the test
split.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.program import key as program_key
from islandgp.common.program import parse
from islandgp.common.settings import RunSettings
from islandgp.common.world.room import build_grid
from islandgp.rooms.buildings import building_rooms, prepared_dir

RULES = ("P0", "P1", "P2", "P3")


def visited(settings: RunSettings, split: str, programs: list) -> tuple[np.ndarray, np.ndarray]:
    """(programs x floors) targets visited, and each floor's targets, on a real split."""
    grids = [build_grid(r, settings.world) for r in building_rooms(split)]
    res = Evaluator(grids, settings.behaviour, settings.world, seed=settings.seed).evaluate(
        programs
    )
    return res.visited.astype(float), res.targets.astype(float)


def scores_on(sets: dict[str, list], settings: RunSettings, programs: list) -> dict:
    """Each program's score on each named set of episodes (name -> array)."""
    return {
        name: Evaluator(grids, settings.behaviour, settings.world, seed=0).fitness(programs)[0]
        for name, grids in sets.items()
    }


def candidates(run: Path, initial: list) -> tuple[list, np.ndarray, int]:
    """The initial programs and every generation's best and champion of each island
    (distinct), each with the generation it was first reported in, or the latest in
    which it was a generation's best (P1's final generation is that of the reports)."""
    progs, gens, index = [], [], {}
    for p in initial:
        if program_key(p) not in index:
            index[program_key(p)] = len(progs)
            progs.append(p)
            gens.append(-1)
    last = 0
    for f in sorted((run / "islands").glob("island-*.json")):
        for m in json.loads(f.read_text()):
            last = max(last, m["generation"])
            for field in ("best_program", "champion_program"):
                if not m.get(field):
                    continue
                p = parse(m[field])
                k = program_key(p)
                if k not in index:
                    index[k] = len(progs)
                    progs.append(p)
                    gens.append(m["generation"])
                elif field == "best_program":
                    gens[index[k]] = max(gens[index[k]], m["generation"])
    return progs, np.array(gens), last


def run_and_write(main: Callable[[list[str]], dict], default_name: str) -> dict:
    """`main` on the command line's run folders (`[--out NAME] RUN1 RUN2 ...`), its
    result written as NAME (`default_name` unless given) beside these scripts."""
    args = sys.argv[1:]
    name = default_name
    if args[:1] == ["--out"]:
        name, args = args[1], args[2:]
    result = main(args)
    (Path(__file__).parent / name).write_text(json.dumps(result, indent=1) + "\n")
    return result


def main(runs: list[str]) -> dict:
    settings = RunSettings()
    floors = json.loads((prepared_dir() / "floors.json").read_text())
    building = {f["name"]: f["building"] for f in floors}
    names = sorted({f["building"] for f in floors if f["split"] == "validation"})
    half = {b: "AB"[i % 2] for i, b in enumerate(names)}  # sorted by name, alternately
    floor_building = [building[r.name] for r in building_rooms("validation")]
    initial = [parse(t) for t in settings.gp.initial]
    out: dict = {}
    for run in map(Path, runs):
        progs, gens, last = candidates(run, initial)
        n_init = len(initial)
        vv, vt = visited(settings, "validation", progs)
        lv, lt = visited(settings, "learning", progs)
        learning = 100 * lv.sum(1) / lt.sum()
        out[run.name] = {}
        for pick_half in "AB":
            mine = np.array([half[b] == pick_half for b in floor_building])
            on_pick = 100 * vv[:, mine].sum(1) / vt[mine].sum()
            on_other = 100 * vv[:, ~mine].sum(1) / vt[~mine].sum()
            best_initial = int(np.argmax(on_pick[:n_init]))
            final = np.where((gens == last) | (np.arange(len(progs)) < n_init))[0]
            p0 = int(np.argmax(on_pick))
            # P3: P0's gain over the best initial program, per building, its standard error
            bs = sorted({b for b, m in zip(floor_building, mine, strict=True) if m})
            d, w = [], []
            for b in bs:
                idx = [q for q, bb in enumerate(floor_building) if mine[q] and bb == b]
                t = vt[idx].sum()
                d.append(100 * (vv[p0, idx].sum() - vv[best_initial, idx].sum()) / t)
                w.append(t / vt[mine].sum())
            d_, w_ = np.array(d), np.array(w)
            gain = float((w_ * d_).sum())
            se = float(np.sqrt((w_**2 * (d_ - gain) ** 2).sum() * len(d_) / (len(d_) - 1)))
            picks = {
                "P0": p0,
                "P1": int(final[np.argmax(on_pick[final])]),
                "P2": int(np.argmax((on_pick + learning) / 2)),
                "P3": p0 if gain >= 2 * se else best_initial,
            }
            top_other = on_other[:n_init].max()
            out[run.name][pick_half] = {
                "candidates": len(progs),
                "p3_gain_and_se": [gain, se],
                **{r: float(on_other[i] - top_other) for r, i in picks.items()},
            }
    return out


if __name__ == "__main__":
    result = run_and_write(main, "pick_rules.json")
    for rule in RULES:
        gains = [h[rule] for run in result.values() for h in run.values()]
        sys.stdout.write(
            f"{rule}: mean {np.mean(gains):+.2f}, worst {min(gains):+.1f}: "
            + " ".join(f"{g:+.1f}" for g in gains)
            + "\n"
        )
