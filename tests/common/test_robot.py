"""The robot as settings, and noise: the engine agrees exactly with the oracle's reading
of docs/robot-world.md on non-default robots (sensors at any angles, ranges, any turn,
noise, trials), and the noise is reproducible, fair within a generation and independent
of threads; the defaults are the spec's robot, bit for bit."""

from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import numpy as np
import oracle
import pytest
from robots import (
    ROBOTS,
    bundled,
    generated_room,
    oracle_world,
    programs_for,
    room_doc,
    world_of,
)

from islandgp.common.errors import ProgramError, SettingsError
from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.jit import set_threads
from islandgp.common.program import parse
from islandgp.common.settings import JobSpec, RunSettings, evaluation_hash, parse_settings
from islandgp.common.world import robot as exact
from islandgp.common.world.room import build_grid
from islandgp.common.world.world_settings import WorldSettings

NOJIT = os.environ.get("NUMBA_DISABLE_JIT") == "1"
SEED, GENERATION = 7, 3


def _oracle_job(args):
    text, docs, behaviour, kwargs = args
    world = oracle.OracleWorld(**kwargs)
    runs = []
    for j in range(world.trials):
        for q, doc in enumerate(docs):
            runs.append(oracle.RoomRun(text, doc, behaviour, world, q, j).run())
    return runs


def compare_robot(name, texts, rooms, behaviour="wall", budget=200, workers=2):
    """Every program in every room and trial, engine against oracle: visited targets and
    cells, steps, node counts, the score, and the whole path (x, y, heading in degrees)."""
    world = world_of(name, budget)
    grids = [build_grid(r, world) for r in rooms]
    ev = Evaluator(grids, behaviour, world, seed=SEED)
    kwargs = oracle_world(world, SEED, GENERATION)
    docs = [room_doc(r) for r in rooms]
    jobs = [(t, docs, behaviour, kwargs) for t in texts]
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            expected = list(pool.map(_oracle_job, jobs))
    else:
        expected = [_oracle_job(j) for j in jobs]
    programs = [parse(t) for t in texts]
    res = ev.evaluate(programs, record_visits=True, generation=GENERATION)
    trials = world.trials
    bad = []
    for k, text in enumerate(texts):
        runs = expected[k]
        for j in range(trials):
            for q, grid in enumerate(grids):
                e = runs[j * len(rooms) + q]
                tv = res.trial_visited[k, j, q] if trials > 1 else res.visited[k, q]
                ts = res.trial_steps[k, j, q] if trials > 1 else res.room_steps[k, q]
                if (int(tv), int(ts), int(res.targets[q])) != (
                    e["visited"],
                    e["steps"],
                    e["targets"],
                ):
                    bad.append((name, text, q, j, (tv, ts), (e["visited"], e["steps"])))
                    continue
                tr = ev.trace(programs[k], q, generation=GENERATION, trial=j)
                poses = list(zip(tr.x.tolist(), tr.y.tolist(), tr.angle.tolist(), strict=True))
                if poses != [tuple(p) for p in e["poses"]] or tr.nodes != e["nodes"]:
                    bad.append((name, text, q, j, "path or nodes differ"))
                if j == 0:
                    cells = sorted(
                        [int(c % grid.ncols), int(c // grid.ncols)]
                        for c in np.flatnonzero(res.visit_masks[k][q])
                    )
                    if cells != e["visited_cells"]:
                        bad.append((name, text, q, j, "visited cells differ"))
        visited = sum(e["visited"] for e in runs)
        targets = sum(e["targets"] for e in runs)
        if res.score[k] != 100 * visited / targets:
            bad.append((name, text, "score", res.score[k], 100 * visited / targets))
        if int(res.nodes[k].sum()) != sum(e["nodes"] for e in runs):
            bad.append((name, text, "nodes"))
    assert not bad, f"{len(bad)} mismatches, first: {bad[:3]}"
    return res


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_non_default_robot_matches_oracle(name):
    """Programs of every function set (and three that act several times a pass) on two
    bundled rooms and a generated floor (read through the wall index): the engine gives
    the oracle's visited targets and cells, steps, node counts, score and every pose, in
    every trial."""
    if NOJIT:
        pytest.skip("compiled only (the nojit pass runs a subset)")
    world = world_of(name, 200)
    texts = programs_for(world, 8, seed=len(name))
    rooms = [bundled("rect-01"), bundled("free-walls-07"), generated_room()]
    res = compare_robot(name, texts, rooms)
    assert res.room_steps.sum() > 1000  # the programs do move about


@pytest.mark.nojit
@pytest.mark.parametrize("name", ["noisy-odd", "sixteen"])
def test_robot_kernel_logic_matches_oracle(name):
    """The same check on a few programs at a small budget; under NUMBA_DISABLE_JIT=1 it
    runs the general kernel's Python source."""
    world = world_of(name, 40)
    texts = programs_for(world, 4, seed=3)
    compare_robot(name, texts, [bundled("doors-04"), generated_room()], budget=40, workers=1)


@pytest.mark.nojit
def test_general_kernel_on_the_spec_robot_is_the_fast_kernel():
    """At the defaults the general kernel's rules (degrees, the table, no noise) are the
    spec's: it gives the fast kernel's results and paths, bit for bit."""
    from test_evaluator_oracle import VARIED_ROOMS, random_programs

    budget = 120 if NOJIT else 600
    world = WorldSettings(budget=budget)
    grids = [build_grid(bundled(n), world) for n in VARIED_ROOMS] + [
        build_grid(generated_room(), world)
    ]
    texts = random_programs(12 if NOJIT else 80, seed=5)
    programs = [parse(t) for t in texts]
    ev = Evaluator(grids, "coverage", world)
    fast = ev.evaluate(programs)
    ev.general = True
    general = ev.evaluate(programs)
    for a, b in [(fast.visited, general.visited), (fast.room_steps, general.room_steps)]:
        assert np.array_equal(a, b)
    assert np.array_equal(fast.nodes, general.nodes)
    for p in programs[:6]:
        for q in range(len(grids)):
            a = ev.trace(p, q, general=False)
            b = ev.trace(p, q, general=True)
            assert np.array_equal(a.x, b.x) and np.array_equal(a.y, b.y)
            assert np.array_equal(a.angle, b.angle) and np.array_equal(a.heading, b.heading)


# --- the noise: reproducible, fair, and independent of threads -------------------------------


def _noisy_evaluator(seed=SEED, threads_name="noisy-odd"):
    world = world_of(threads_name, 300)
    grids = [build_grid(bundled(n), world) for n in ("rect-01", "doors-04")]
    grids.append(build_grid(generated_room(), world))
    return Evaluator(grids, "wall", world, seed=seed), world


@pytest.mark.nojit
def test_noise_is_reproducible_and_the_same_for_every_program_of_a_generation():
    """A program scores the same alone, in a batch, twice in one batch and on a second
    evaluator; another seed or generation meets other noise."""
    ev, world = _noisy_evaluator()
    texts = programs_for(world, 6, seed=1)
    programs = [parse(t) for t in texts]
    batch = ev.evaluate(programs + programs[:2], generation=4)
    again = Evaluator(ev.grids, "wall", world, seed=SEED).evaluate(programs, generation=4)
    assert np.array_equal(batch.trial_visited[: len(programs)], again.trial_visited)
    assert np.array_equal(batch.trial_visited[:2], batch.trial_visited[-2:])
    alone = ev.evaluate(programs[-1:], generation=4)
    assert np.array_equal(alone.trial_steps[0], batch.trial_steps[len(programs) - 1])
    other_seed = Evaluator(ev.grids, "wall", world, seed=SEED + 1).evaluate(programs, generation=4)
    other_gen = ev.evaluate(programs, generation=5)
    assert not np.array_equal(other_seed.trial_steps, again.trial_steps)
    assert not np.array_equal(other_gen.trial_steps, again.trial_steps)
    # the two trials of a room meet different noise
    assert not np.array_equal(again.trial_steps[:, 0], again.trial_steps[:, 1])


def test_noise_does_not_depend_on_threads():
    """One thread or two: the same figures, trial by trial."""
    if NOJIT:
        pytest.skip("threads exist only compiled")
    ev, world = _noisy_evaluator()
    programs = [parse(t) for t in programs_for(world, 8, seed=2)]
    try:
        set_threads(1)
        one = ev.evaluate(programs, generation=2)
        set_threads(2)
        two = ev.evaluate(programs, generation=2)
    finally:
        set_threads(None)
    assert np.array_equal(one.trial_visited, two.trial_visited)
    assert np.array_equal(one.trial_steps, two.trial_steps)


@pytest.mark.nojit
def test_trials_give_the_mean_the_minimum_and_the_spread():
    """score = the mean trial score (100 * visited / (K * targets)); score_min and
    score_spread are the minimum and the standard deviation of the trial scores; the
    per-program and per-room results add up every trial."""
    ev, world = _noisy_evaluator()
    programs = [parse(t) for t in programs_for(world, 4, seed=4)]
    res = ev.evaluate(programs, generation=1)
    per_trial = 100.0 * res.trial_visited.sum(axis=2) / res.targets.sum()
    assert np.allclose(res.score, per_trial.mean(axis=1), rtol=0, atol=1e-12)
    assert np.array_equal(res.score_min, per_trial.min(axis=1))
    assert np.array_equal(res.score_spread, per_trial.std(axis=1))
    (r,) = ev.results(programs[-1:], generation=1)
    assert r.trials == 2 and r.targets == 2 * int(res.targets.sum())
    assert r.score == 100 * r.visited / r.targets
    assert r.score_min == float(res.score_min[-1]) and r.score_spread is not None
    doc = r.to_json()
    assert {"trials", "score_min", "score_spread"} <= set(doc)


@pytest.mark.nojit
def test_noise_free_trials_are_one_run_counted_k_times():
    """Without noise every trial is the same run; one trial's JSON has no trial fields."""
    world1 = WorldSettings(budget=100)
    world3 = WorldSettings(budget=100, trials=3)
    grids = [build_grid(bundled("rect-01"), world1)]
    p = [parse("(IFLTE S00 S03 (PROGN2 MF TL) MF)")]
    one = Evaluator(grids, "wall", world1).results(p)[0]
    three = Evaluator([build_grid(bundled("rect-01"), world3)], "wall", world3).results(p)[0]
    assert three.score == one.score and three.steps == 3 * one.steps
    assert three.score_min == one.score and three.score_spread == 0.0
    assert "trials" not in one.to_json()


@pytest.mark.nojit
def test_evolution_with_noise_is_seeded_and_resumes_exactly():
    """A noisy evolution runs the same twice; restored from a checkpoint it continues
    identically; each generation meets its own noise (the elite is scored again)."""
    from islandgp.common.gp.evolution import Evolution

    world = world_of("noisy", 80)
    settings = RunSettings(
        rooms="rect-01", population=12, generations=3, seed=5, world=world.model_dump()
    )
    grids = [build_grid(bundled("rect-01"), world)]

    def run(engine, state, k):
        reports = []
        for _ in range(k):
            state, rep = engine.step(state)
            reports.append((rep.best_score, rep.best_steps, rep.mean_score))
        return state, reports

    engine = Evolution(settings, grids)
    state, _ = engine.init()
    blob = engine.checkpoint(state)
    _, first = run(engine, state, 2)
    again = Evolution(settings, grids)
    _, second = run(again, again.restore(blob), 2)
    assert first == second
    h0, h1 = engine.rooms_hash(0), engine.rooms_hash(1)
    assert h0 != h1  # immigrants from another generation are scored again


# --- the settings -------------------------------------------------------------------------


def test_the_default_world_is_the_spec_and_hashes_as_before():
    """Defaults: 12 sensors 30 degrees apart, no range, 30-degree turns, no noise, one
    trial; the evaluation hash and job id of a default world are what they were before
    the robot was a setting (they leave the default robot out)."""
    w = WorldSettings()
    assert w.robot.sensors == tuple(30.0 * k for k in range(12))
    assert w.robot.range is None and w.robot.turn == 30.0 and not w.noisy
    assert w.default_robot and w.trials == 1 and w.sensor_count == 12
    old = {
        "radius": 0.2,
        "step_length": 0.3,
        "cell_size": 0.5,
        "budget": 600,
        "sensor_count": 12,
        "no_hit_reading": 100.0,
        "memory_offset": 1e-6,
    }
    assert w.identity() == old
    import hashlib
    import json

    blob = json.dumps({"behaviour": "wall", "rooms": ["d"], "world": old}, sort_keys=True)
    assert evaluation_hash("wall", ["d"], w) == hashlib.sha256(blob.encode()).hexdigest()[:16]
    spec = JobSpec(rooms="rect-01")
    doc = spec.model_dump(mode="json")
    doc["world"] = old
    # added since; while off (empty), not hashed
    for later in ("point_mutation_rate", "point_node_rate", "initial"):
        doc["gp"].pop(later)
    for later in ("pick_with", "validation_starts", "draw_stream", "island_draws"):
        doc["learning"].pop(later)
    want = "j" + hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:12]
    assert spec.job_id() == want


@pytest.mark.parametrize(
    "world, fault",
    [
        ({"robot": {"sensors": []}}, "1 to 32 sensors"),
        ({"robot": {"sensors": [0.0] * 33}}, "1 to 32 sensors"),
        ({"robot": {"sensors": [0, 400]}}, "outside -360..360"),
        ({"robot": {"sensors": [0, 90]}, "sensor_count": 12}, "sensor_count"),
        ({"robot": {"turn": 0}}, "turn"),
        ({"robot": {"range": -1}}, "range"),
        ({"robot": {"noise": {"slip": 1.5}}}, "slip"),
        ({"robot": {"noise": {"wobble": 1}}}, "wobble"),
        ({"trials": 0}, "trials"),
    ],
)
def test_bad_robot_settings_are_one_line_errors(world, fault):
    with pytest.raises(SettingsError, match=fault):
        parse_settings(WorldSettings, world)


def test_sensor_count_follows_the_robot_and_programs_use_only_its_terminals():
    """robot.sensors sets sensor_count; a program reading a sensor the robot lacks is an
    error naming the terminal; S12..S31 exist for robots of more sensors."""
    w = WorldSettings.model_validate({"robot": {"sensors": [0, 90, 180, 270]}})
    assert w.sensor_count == 4
    grids = [build_grid(bundled("rect-01"), w)]
    ev = Evaluator(grids, "wall", w)
    with pytest.raises(ProgramError, match="S04: the robot has 4 sensors"):
        ev.evaluate([parse("(IFLTE S04 S00 MF TL)")])
    ev.evaluate([parse("(IFLTE S03 S00 MF TL)")])
    with pytest.raises(ProgramError, match="S12"):
        Evaluator([build_grid(bundled("rect-01"))], "wall").evaluate([parse("(PROGN2 S12 MF)")])
    big = world_of("sixteen", 50)
    Evaluator([build_grid(bundled("rect-01"), big)], "wall", big).evaluate(
        [parse("(IFLTE S15 S12 MF TL)")]
    )


# --- the exact arithmetic ---------------------------------------------------------------------


@pytest.mark.nojit
def test_directions_logarithm_and_random_numbers():
    """direction(): the table on multiples of 30 degrees, unit vectors within 1e-15 of
    cos/sin elsewhere; ln within 2 ulp of math.log; the hash gives the oracle's integers
    (compiled and plain), uniforms in (0, 1) and normals of mean 0 and variance 1."""
    for k in range(12):
        dx, dy, lat = exact.direction(30.0 * k)
        assert lat == k and (dx, dy) == oracle.DIRECTIONS[k]
    rng = np.random.default_rng(0)
    for phi in rng.uniform(0, 360, 2000).tolist() + [45.0, 90.0 - 1e-12, 359.99999999]:
        dx, dy, lat = exact.direction(exact.norm_angle(phi))
        assert (dx, dy) == oracle.direction_of(exact.norm_angle(phi))
        if lat < 0:
            assert abs(dx - math.cos(math.radians(phi))) < 1e-15
            assert abs(dy - math.sin(math.radians(phi))) < 1e-15
    assert exact.norm_angle(-360.0) == 0.0 and math.copysign(1, exact.norm_angle(-360.0)) == 1
    assert exact.norm_angle(-1e-20) == 0.0 and exact.norm_angle(-30.0) == 330.0
    for u in rng.uniform(0, 1, 2000).tolist() + [1e-300, 2.0**-53, 0.5, 1 - 2.0**-53]:
        assert abs(exact.ln(u) - math.log(u)) <= 2 * math.ulp(math.log(u)) + 1e-300
        assert exact.ln(u) == oracle.written_log(u)
    key = exact.noise_key(SEED, 2, 1, 0)
    assert int(key) == exact.key_int(SEED, 2, 1, 0) == oracle.run_key(SEED, 2, 1, 0)
    draws = [exact.normal(key, s, 0) for s in range(4000)]
    assert draws[:50] == [oracle.normal_at(int(key), s, 0) for s in range(50)]
    assert abs(np.mean(draws)) < 0.06 and abs(np.var(draws) - 1) < 0.08
    u = [exact.draw(key, s, 3) for s in range(4000)]
    assert 0 < min(u) and max(u) < 1 and abs(np.mean(u) - 0.5) < 0.02


def test_eval_seed_reproduces_a_noisy_evaluation(tmp_path):
    """`islandgp eval --world FILE --seed S --generation G` prints the figures of the
    evaluator with that seed and generation (a run's scores), with trial fields."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    world = world_of("noisy", 150)
    path = tmp_path / "world.json"
    path.write_text(json.dumps({"world": world.model_dump(mode="json")}))
    exe = str(Path(sys.executable).parent / "islandgp")
    text = "(IFLTE S00 S03 (PROGN2 MF TL) (PROGN2 MF TR))"
    out = subprocess.run(
        [exe, "eval", "--program", text, "--rooms", "rect-01,doors-04", "--world", str(path)]
        + ["--seed", "9", "--generation", "2", "--json"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    doc = json.loads(out)
    grids = [build_grid(bundled(n), world) for n in ("rect-01", "doors-04")]
    (r,) = Evaluator(grids, "wall", world, seed=9).results([parse(text)], generation=2)
    assert doc == json.loads(json.dumps(r.to_json()))
    assert doc["trials"] == 2 and doc["score_min"] <= doc["score"]


def test_the_api_takes_a_robot_in_the_job_spec(tmp_path):
    """POST /api/v1/jobs accepts `world.robot` and `world.trials` (sensor_count follows
    the sensors) and echoes them in the stored spec; a bad robot is a 422 naming the field."""
    from cluster import Cluster

    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        robot = ROBOTS["noisy-odd"]["robot"]
        body = {"rooms": "rect-01", "islands": 1, "population": 10, "generations": 1}
        r = c.post("/api/v1/jobs", {**body, "world": {"robot": robot, "trials": 2}})
        assert r.status_code == 201, r.text
        world = r.json()["spec"]["world"]
        assert world["robot"]["sensors"] == [float(a) for a in robot["sensors"]]
        assert world["robot"]["noise"]["slip"] == 0.02 and world["trials"] == 2
        assert world["sensor_count"] == len(robot["sensors"])
        bad = c.post("/api/v1/jobs", {**body, "world": {"robot": {"turn": -5}}})
        assert bad.status_code == 422 and "turn" in bad.text
    finally:
        c.close()


def test_a_noisy_runs_best_json_has_the_score_the_run_reported(tmp_path):
    """In a noisy world best.json's score is the one the run reports (the generation that
    scored the best, with the run's seed), not generation 0's noise draw."""
    import json

    from islandgp.island.population import evolve

    world = world_of("noisy", 150)
    settings = RunSettings(
        rooms="rect-01,doors-04",
        learning={"resample": 0},
        population=16,
        generations=4,
        seed=3,
        world=world.model_dump(),
    )
    result = evolve(settings, out=tmp_path / "run", pictures=False)
    doc = json.loads((tmp_path / "run" / "best.json").read_text())
    assert result.best.generation > 0
    assert doc["generation"] == result.best.generation
    assert doc["score"] == result.best.score and doc["steps"] == result.best.steps
    grids = [build_grid(bundled(n), world) for n in ("rect-01", "doors-04")]
    ev = Evaluator(grids, "wall", world, seed=3)
    (again,) = ev.results([parse(result.best.program)], generation=result.best.generation)
    assert again.score == doc["score"]
