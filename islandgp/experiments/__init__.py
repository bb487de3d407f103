"""`islandgp experiment`: the source study's four experiments, with reports and figures.

    islandgp experiment depth|memory|islands|generalisation --scale smoke|standard|paper \\
        [--repetitions N] [--coordinator URL --token T] --out DIR

Each run is a JobSpec (the same JSON as `POST /api/v1/jobs`). Without `--coordinator`
runs go to local processes using every core (one single-threaded population each; an
island run is a local archipelago over Zenoh); with it every run is a job submitted
over REST, and the runs spread over all of the coordinator's workers. Finished runs are
kept as `runs/<config>-r<k>.json` and never redone, so an interrupted experiment resumes.
"""

from __future__ import annotations

import json
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from islandgp.common.version import __version__

STUDIES = ("depth", "memory", "islands", "generalisation")

# population, generations, repetitions, rooms used for learning
SCALES = {
    "smoke": {
        "population": 16,
        "generations": 3,
        "repetitions": 2,
        "rooms": ["rect-01", "doors-04"],
    },
    "standard": {"population": 300, "generations": 100, "repetitions": 10, "rooms": "learning"},
    "paper": {"population": 1000, "generations": 500, "repetitions": 10, "rooms": "learning"},
}

# the study's averages of the best score (or steps), for the report
REFERENCE = {
    "depth": {"depth 3": 82.5, "depth 4": 95.8, "depth 5": 96.5, "depth 6": 97.3, "depth 7": 97.8},
    "memory": {"MEM0": 95.8, "MEM1": 93.6, "MEM2": 98.7, "MEM3": 98.6},
    "islands": {"1 x 2000": 536.95, "5 x 400": 359.55},
    "generalisation": {"1 room": 68.2, "2 rooms": 83.9, "5 rooms": 85.7, "10 rooms": 86.4},
}

# what the study's figure in REFERENCE measures
REFERENCE_OF = {
    "depth": "best score",
    "memory": "best score",
    "islands": "steps of the best",
    "generalisation": "unseen-room score",
}


@dataclass(frozen=True)
class Run:
    config: str
    repetition: int
    spec: dict  # a JobSpec as JSON
    test_room: str | None = None  # generalisation: the unseen room

    @property
    def key(self) -> str:
        return f"{self.config.replace(' ', '_')}-r{self.repetition}"


def plan(study: str, scale: str, repetitions: int | None) -> list[Run]:
    """Every run of a study at a scale (deterministic: seeds come from the repetition)."""
    from islandgp.common.roomsets import read_set

    sc = SCALES[scale]
    reps = repetitions or sc["repetitions"]
    base = {
        "behaviour": "wall",
        "rooms": sc["rooms"],
        "islands": 1,
        "population": sc["population"],
        "generations": sc["generations"],
        "checkpoint_every": max(1, sc["generations"]),
    }
    runs: list[Run] = []
    for k in range(reps):
        seed = 1000 + k
        if study == "depth":
            for d in (3, 4, 5, 6, 7):
                runs.append(
                    Run(
                        f"depth {d}",
                        k,
                        {**base, "seed": seed, "name": f"depth {d}", "gp": {"init_depth": [2, d]}},
                    )
                )
        elif study == "memory":
            for f in ("MEM0", "MEM1", "MEM2", "MEM3"):
                runs.append(Run(f, k, {**base, "seed": seed, "name": f, "gp": {"functions": f}}))
        elif study == "islands":
            total = 2 * sc["population"] if scale != "paper" else 2000
            runs.append(
                Run("1 x 2000", k, {**base, "seed": seed, "name": "1 x 2000", "population": total})
            )
            runs.append(
                Run(
                    "5 x 400",
                    k,
                    {
                        **base,
                        "seed": seed,
                        "name": "5 x 400",
                        "islands": 5,
                        "population": total // 5,
                        "migration": {
                            "interval": 5,
                            "fraction": 0.1,
                            "topology": "fully_connected",
                        },
                    },
                )
            )
        elif study == "generalisation":
            pool = read_set("pool")
            rng = np.random.default_rng([seed, 7])
            for n in (1, 2, 5, 10):
                picked = [pool[int(i)] for i in rng.choice(len(pool), size=n + 1, replace=False)]
                learn, test = picked[:n], picked[n]
                label = f"{n} room" + ("s" if n > 1 else "")
                runs.append(
                    Run(
                        label,
                        k,
                        {**base, "seed": seed, "name": label, "rooms": learn},
                        test_room=test,
                    )
                )
        else:
            raise ValueError(f"unknown study {study!r}; known: {', '.join(STUDIES)}")
    return runs


# --- running ----------------------------------------------------------------------------


def _local_single(run_json: str) -> dict:
    """One single-population run in this (spawned, single-threaded) process."""
    from islandgp.common.evolution import Evolution
    from islandgp.common.jit import set_threads
    from islandgp.common.settings import JobSpec
    from islandgp.island.process import load_grids

    set_threads(1)
    run = Run(**json.loads(run_json))
    spec = JobSpec.model_validate(run.spec)
    engine = Evolution(spec.run_settings(), load_grids(spec))
    t0 = time.perf_counter()
    state, rep = engine.init(spec.seed, 0)
    history = [rep.to_dict()]
    for _ in range(spec.generations):
        state, rep = engine.step(state)
        history.append(rep.to_dict())
    i = state.best_index()
    from islandgp.common.program import to_text

    return _result(
        run,
        history,
        to_text(state.population[i]),
        float(state.scores[i]),
        int(state.steps[i]),
        0,
        time.perf_counter() - t0,
    )


def _local_islands(run: Run, out: Path) -> dict:
    from islandgp.common.settings import JobSpec
    from islandgp.island.archipelago import run_local

    spec = JobSpec.model_validate(run.spec)
    t0 = time.perf_counter()
    summary = run_local(spec, out / "islands" / run.key, quiet=True)
    island, text, score, steps = summary["best"]
    hist = json.loads((out / "islands" / run.key / "history.json").read_text())
    return _result(run, hist, text, score, steps, island, time.perf_counter() - t0)


def _remote(run: Run, url: str, token: str | None) -> dict:
    import httpx

    headers = {"Authorization": f"Bearer {token}"} if token else {}
    t0 = time.perf_counter()
    r = httpx.post(f"{url}/api/v1/jobs", json=run.spec, headers=headers, timeout=60)
    r.raise_for_status()
    job = r.json()["id"]
    while True:
        j = httpx.get(f"{url}/api/v1/jobs/{job}", headers=headers, timeout=60).json()
        if j["status"] in ("finished", "failed", "cancelled"):
            break
        time.sleep(1.0)
    if j["status"] != "finished":
        raise RuntimeError(f"job {job} ({run.key}) ended {j['status']}: {j.get('error')}")
    gens = httpx.get(f"{url}/api/v1/jobs/{job}/generations", headers=headers, timeout=120)
    gens.raise_for_status()
    gens = gens.json()
    by_gen: dict[int, list] = {}
    for g in gens:
        by_gen.setdefault(g["generation"], []).append(g)
    hist = []
    for g, reps in sorted(by_gen.items()):
        b = min(reps, key=lambda m: (-m["best_score"], m["best_steps"]))
        hist.append(
            {
                "generation": g,
                "best_score": b["best_score"],
                "best_steps": b["best_steps"],
                "mean_size": sum(m["mean_size"] for m in reps) / len(reps),
            }
        )
    best = j["best"]
    return _result(
        run,
        hist,
        best["program"],
        best["score"],
        best["steps"],
        best["island"],
        time.perf_counter() - t0,
        job=job,
    )


def _result(
    run: Run,
    history: list[dict],
    program: str,
    score: float,
    steps: int,
    island: int,
    seconds: float,
    job: str | None = None,
) -> dict:
    doc = {
        "config": run.config,
        "repetition": run.repetition,
        "spec": run.spec,
        "best_program": program,
        "best_score": score,
        "best_steps": steps,
        "best_island": island,
        "seconds": seconds,
        "job": job,
        "history": [
            {k: h[k] for k in ("generation", "best_score", "best_steps", "mean_size")}
            for h in history
        ],
    }
    if run.test_room:
        doc["test_room"] = run.test_room
        doc.update(_unseen(run, program))
    return doc


def _unseen(run: Run, program: str) -> dict:
    """Score the best program on the room that was not in its learning set (the study's
    measure), and on every pool room it did not learn on (a steadier measure: one drawn
    room says as much about the room as about the program). The drawn room is one of
    those, so one compiled batch over them gives both."""
    from islandgp.common.evaluator import Evaluator
    from islandgp.common.program import parse
    from islandgp.common.room import build_grid
    from islandgp.common.roomsets import read_set, resolve_rooms
    from islandgp.common.settings import JobSpec
    from islandgp.island.run_folder import program_results

    spec = JobSpec.model_validate(run.spec)
    others = [r for r in read_set("pool") if r not in spec.rooms]
    grids = [build_grid(r, spec.world) for r in resolve_rooms(others)]
    (doc,) = program_results(Evaluator(grids, spec.behaviour, spec.world), [parse(program)])
    by_room = {r["room"]: r for r in doc["rooms"]}
    every = [r["score"] for r in doc["rooms"]]
    return {
        "test_score": by_room[run.test_room]["score"],
        "test_steps": by_room[run.test_room]["steps"],
        "unseen_rooms": len(others),
        "unseen_mean_score": float(np.mean(every)),
        "unseen_min_score": float(np.min(every)),
    }


def run_study(
    study: str,
    scale: str,
    out: Path,
    repetitions: int | None = None,
    coordinator: str | None = None,
    token: str | None = None,
    workers: int | None = None,
    progress=None,
) -> list[dict]:
    """Run (or resume) every run of a study; returns all results, in plan order."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "runs").mkdir(exist_ok=True)
    runs = plan(study, scale, repetitions)
    todo = [r for r in runs if not (out / "runs" / f"{r.key}.json").is_file()]
    done_before = len(runs) - len(todo)
    if progress:
        progress(done_before, len(runs))

    def keep(run: Run, doc: dict) -> None:
        tmp = out / "runs" / f"{run.key}.json.tmp"
        tmp.write_text(json.dumps(doc, indent=1))
        tmp.replace(out / "runs" / f"{run.key}.json")  # a run is there whole or not at all

    count = done_before
    if coordinator:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=max(1, workers or 8)) as pool:
            futures = {pool.submit(_remote, r, coordinator.rstrip("/"), token): r for r in todo}
            for f in as_completed(futures):
                keep(futures[f], f.result())
                count += 1
                if progress:
                    progress(count, len(runs))
    else:
        singles = [r for r in todo if r.spec.get("islands", 1) == 1]
        multis = [r for r in todo if r.spec.get("islands", 1) > 1]
        cores = workers or os.cpu_count() or 1
        if singles:
            with ProcessPoolExecutor(max_workers=cores, mp_context=get_context("spawn")) as pool:
                futures = {pool.submit(_local_single, json.dumps(r.__dict__)): r for r in singles}
                for f in as_completed(futures):
                    keep(futures[f], f.result())
                    count += 1
                    if progress:
                        progress(count, len(runs))
        for r in multis:
            keep(r, _local_islands(r, out))
            count += 1
            if progress:
                progress(count, len(runs))
    return [json.loads((out / "runs" / f"{r.key}.json").read_text()) for r in runs]


# --- report -----------------------------------------------------------------------------


def write_report(study: str, scale: str, results: list[dict], out: Path) -> Path:
    """report.md (the table laid out like the study's, with p-values), figures, settings."""
    from islandgp.experiments.render_study import render_curves, render_unseen
    from islandgp.experiments.stats import mann_whitney, summary

    configs = list(dict.fromkeys(r["config"] for r in results))
    by = {c: [r for r in results if r["config"] == c] for c in configs}
    metric = "test_score" if study == "generalisation" else "best_score"
    lines = [
        f"# Experiment: {study} ({scale} scale)",
        "",
        f"{len(results)} runs; {len(by[configs[0]])} repetitions per configuration. "
        f"islandgp {__version__}, Python {platform.python_version()}, "
        f"{platform.machine()}, {os.cpu_count()} cores.",
        "",
    ]
    head = "unseen-room score" if study == "generalisation" else "best score"
    general = study == "generalisation" and all("unseen_mean_score" in r for r in results)
    extra = " all unseen pool rooms: avg | worst room (avg) |" if general else ""
    lines += [
        f"| configuration | runs as | {head} min | avg | max | steps of the best (avg) | "
        f"mean size (final, avg) |{extra} study's average ({REFERENCE_OF[study]}) |",
        "| --- " * (8 + 2 * general) + "|",
    ]
    # what each row ran as (below paper scale the islands rows keep the study's names)
    shapes = {
        c: f"{by[c][0]['spec'].get('islands', 1)} x {by[c][0]['spec']['population']}"
        for c in configs
    }
    for c in configs:
        s = summary([r[metric] for r in by[c]])
        steps = summary(
            [r["test_steps" if study == "generalisation" else "best_steps"] for r in by[c]]
        )
        size = summary([r["history"][-1]["mean_size"] for r in by[c]])
        ref = REFERENCE[study].get(c, "")
        shape = f"{shapes[c]}, {by[c][0]['spec']['generations']} gen."
        cells = ""
        if general:
            every = summary([r["unseen_mean_score"] for r in by[c]])
            worst = summary([r["unseen_min_score"] for r in by[c]])
            cells = f" {every['mean']:.2f} | {worst['mean']:.2f} |"
        lines.append(
            f"| {c} | {shape} | {s['min']:.2f} | {s['mean']:.2f} | {s['max']:.2f} | "
            f"{steps['mean']:.1f} | {size['mean']:.1f} |{cells} {ref} |"
        )
    lines += [
        "",
        "Mann-Whitney U (two-sided) between consecutive configurations"
        + (" and between the first and the last" if len(configs) > 2 else "")
        + f", on {head}"
        + (" and on steps of the best" if study == "islands" else "")
        + (" and on the average over all unseen pool rooms" if general else "")
        + ":",
        "",
        "| A | B | U | p |",
        "| --- | --- | --- | --- |",
    ]
    pairs = list(zip(configs, configs[1:], strict=False))
    if len(configs) > 2:
        pairs.append((configs[0], configs[-1]))
    for a, b in pairs:
        t = mann_whitney([r[metric] for r in by[a]], [r[metric] for r in by[b]])
        lines.append(f"| {a} | {b} | {t['u']:.1f} | {t['p']:.4f} |")
        if study == "islands":
            t = mann_whitney([r["best_steps"] for r in by[a]], [r["best_steps"] for r in by[b]])
            lines.append(f"| {a} (steps) | {b} (steps) | {t['u']:.1f} | {t['p']:.4f} |")
        if general:
            t = mann_whitney(
                [r["unseen_mean_score"] for r in by[a]], [r["unseen_mean_score"] for r in by[b]]
            )
            lines.append(f"| {a} (all unseen) | {b} (all unseen) | {t['u']:.1f} | {t['p']:.4f} |")
    labels = {}
    if study == "islands":
        labels = {c: f"{c} (ran as {shapes[c]})" for c in configs if shapes[c] != c}
    figures = render_curves(by, out, labels)
    if general:
        figures.append(render_unseen(by, out))
    lines += ["", "Figures (average over repetitions, band from min to max):", ""]
    lines += [f"![{f.stem}]({f.name})" for f in figures]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    (out / "settings.json").write_text(
        json.dumps(
            {
                "study": study,
                "scale": scale,
                "runs": [r["spec"] for r in results],
                "software": {"islandgp": __version__, "python": platform.python_version()},
            },
            indent=1,
        )
        + "\n"
    )
    return out / "report.md"
