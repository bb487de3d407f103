"""Running a study's runs: local processes (one per core) or jobs on a coordinator.

Finished runs are kept as `runs/<config>-r<k>.json` and never redone, so an interrupted
experiment resumes.
"""

from __future__ import annotations

import functools
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from islandgp.common.errors import SettingsError
from islandgp.experiments.plan import Run, plan


def _local_single(run_json: str) -> dict:
    """One single-population run in this (spawned, single-threaded) process."""
    from islandgp.common.jit import set_threads
    from islandgp.common.settings import JobSpec
    from islandgp.island.population import evolve

    set_threads(1)
    run = Run(**json.loads(run_json))
    spec = JobSpec.model_validate(run.spec)
    t0 = time.perf_counter()
    result = evolve(spec.run_settings())
    history = [h.model_dump() for h in result.history]
    b = result.best
    return _result(run, history, b.program, b.score, b.steps, 0, time.perf_counter() - t0)


def _local_islands(run: Run, out: Path) -> dict:
    from islandgp.common.settings import JobSpec
    from islandgp.island.archipelago import run_local

    spec = JobSpec.model_validate(run.spec)
    t0 = time.perf_counter()
    result = run_local(spec, out / "islands" / run.key, quiet=True)
    if result.best is None:
        raise RuntimeError(f"run {run.key}: no island reported any generation")
    b = result.best
    hist = result.folder.history
    return _result(run, hist, b.program, b.score, b.steps, b.island, time.perf_counter() - t0)


def _remote(run: Run, url: str, token: str | None) -> dict:
    from islandgp.coordinator.client import Client

    t0 = time.perf_counter()
    with Client(url, token, timeout=120) as client:
        job = client.submit(run.spec)["id"]
        j = client.wait(job)
        if j["status"] != "finished":
            raise RuntimeError(f"job {job} ({run.key}) ended {j['status']}: {j.get('error')}")
        gens = client.generations(job)
    by_gen: dict[int, list] = {}
    for rep in gens:
        by_gen.setdefault(rep["generation"], []).append(rep)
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
    if run.noise_trials:
        doc["robustness"] = robustness(run.spec, program, run.noise_trials)
    return doc


def robustness(spec_doc: dict, program: str, trials: int) -> list[dict]:
    """The noise study's measure: the program scored on its learning rooms at every
    level of NOISE_LEVELS, over `trials` trials per room, all with the noise of
    NOISE_SEED (every controller meets the same noise). Per level: the mean trial score,
    the worst trial's, the spread (standard deviation) of the trial scores, the steps."""
    from islandgp.common.evaluate.evaluator import Evaluator
    from islandgp.common.program import parse
    from islandgp.common.settings import JobSpec
    from islandgp.common.world.world_settings import WorldSettings
    from islandgp.experiments.plan import NOISE_LEVELS, NOISE_SEED, noise_world
    from islandgp.rooms.learning import grids_for

    spec = JobSpec.model_validate(spec_doc)
    base = spec.world.model_dump(exclude={"robot", "trials", "sensor_count"})
    tree = parse(program)
    out = []
    for level in NOISE_LEVELS:
        world = WorldSettings.model_validate(
            {**base, **noise_world(level), "trials": trials if level > 0 else 1}
        )
        settings = spec.run_settings().model_copy(update={"world": world})
        (r,) = Evaluator(grids_for(settings), spec.behaviour, world, seed=NOISE_SEED).results(
            [tree]
        )
        out.append(
            {
                "level": level,
                "trials": r.trials,
                "score": r.score,
                "score_min": r.score if r.score_min is None else r.score_min,
                "score_spread": 0.0 if r.score_spread is None else r.score_spread,
                "steps": r.steps / r.trials,
            }
        )
    return out


def _unseen(run: Run, program: str) -> dict:
    """Score the best program on the room that was not in its learning set (the study's
    measure), and on every pool room it did not learn on (a steadier measure: one drawn
    room says as much about the room as about the program). The drawn room is one of
    those, so one compiled batch over them gives both."""
    from islandgp.common.evaluate.evaluator import Evaluator
    from islandgp.common.program import parse
    from islandgp.common.settings import JobSpec
    from islandgp.common.world.room import build_grid
    from islandgp.rooms.catalog import read_set, resolve_rooms

    spec = JobSpec.model_validate(run.spec)

    def items(rooms) -> set[str]:
        return set(rooms) if isinstance(rooms, list) else {rooms} if rooms else set()

    met = items(spec.rooms) | items(spec.learning.validation)
    others = [r for r in read_set("pool") if r not in met]
    grids = [build_grid(r, spec.world) for r in resolve_rooms(others)]
    (result,) = Evaluator(grids, spec.behaviour, spec.world).results([parse(program)])
    by_room = {r.room: r for r in result.rooms}
    every = [r.score for r in result.rooms]
    test = by_room[str(run.test_room)]
    return {
        "test_score": test.score,
        "test_steps": test.steps,
        "unseen_rooms": len(others),
        "unseen_mean_score": float(np.mean(every)),
        "unseen_min_score": float(np.min(every)),
        **held_out(spec, parse(program)),
    }


def _claim(out: Path, what: dict) -> None:
    record = out / "study.json"
    if record.is_file():
        held = json.loads(record.read_text())
        if held != what:
            have = ", ".join(f"{k} {v}" for k, v in held.items())
            raise SettingsError(f"{out} holds another experiment ({have}); use another --out")
    else:
        record.write_text(json.dumps(what) + "\n")


HELD_OUT_INDOOR = "gen:indoor?count=24&seed=4242&size=7-15"  # no run learns or picks on it
HELD_OUT_MAPS = (12, 9001)  # noisy occupancy maps: count, seed (islandgp.experiments.maps)


@functools.lru_cache(maxsize=1)
def _held_out_grids() -> tuple[list, list]:
    import tempfile

    from islandgp.common.world.room import build_grid
    from islandgp.experiments.maps import noisy_maps
    from islandgp.rooms.catalog import resolve_rooms

    indoor = [build_grid(r) for r in resolve_rooms(HELD_OUT_INDOOR)]
    with tempfile.TemporaryDirectory() as tmp:
        maps = [build_grid(r) for r in noisy_maps(*HELD_OUT_MAPS, Path(tmp))]
    return indoor, maps


def held_out(spec, program) -> dict:
    """Scores (the run's behaviour) on realistic rooms no run learns on or is picked on: generated
    indoor layouts, and the same kind of floors as rough imported occupancy maps."""
    from islandgp.common.evaluate.evaluator import Evaluator

    if spec.world != type(spec.world)():
        return {}
    indoor, maps = _held_out_grids()
    return {
        "indoor_score": float(Evaluator(indoor, spec.behaviour).evaluate([program]).score[0]),
        "maps_score": float(Evaluator(maps, spec.behaviour).evaluate([program]).score[0]),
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
    behaviour: str = "wall",
) -> list[dict]:
    """Run (or resume) every run of a study; returns all results, in plan order. The
    folder remembers what it holds (study.json): resuming it as another study, scale or
    behaviour is refused rather than mixed."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "runs").mkdir(exist_ok=True)
    _claim(out, {"study": study, "scale": scale, "behaviour": behaviour})
    runs = plan(study, scale, repetitions, behaviour)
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
            with ProcessPoolExecutor(max_workers=cores, mp_context=get_context("spawn")) as procs:
                futures = {procs.submit(_local_single, json.dumps(r.__dict__)): r for r in singles}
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
