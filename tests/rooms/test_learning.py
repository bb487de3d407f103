"""The learning protocol: fresh rooms every few generations, start poses, a validation
set that picks the result, a test set that only reports, parsimony, and islands that
learn on different rooms."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from islandgp.common.gp.evolution import Evolution, lexicase_cases, selection_order
from islandgp.common.program import parse
from islandgp.common.settings import JobSpec, RunSettings
from islandgp.rooms.catalog import resolve_rooms
from islandgp.rooms.learning import LearningRooms, grids_for

ISLANDGP = shutil.which("islandgp", path=str(Path(sys.executable).parent))
SMALL = {
    "resample": 2,
    "draw": 2,
    "validation": "gen:indoor?count=2&seed=5&size=5-7",
    "test": "gen:indoor?count=2&seed=6&size=5-7",
    "hall_of_fame": 4,
}


def small(**over) -> RunSettings:
    data = {
        "rooms": "gen:indoor?size=5-8",
        "learning": SMALL,
        "population": 24,
        "generations": 6,
        "seed": 3,
        "world": {"budget": 150},
        **over,
    }
    return RunSettings.model_validate(data)


def digests(grids) -> list[str]:
    return [g.room.digest for g in grids]


def test_named_rooms_learn_as_the_study_did_and_no_rooms_gets_the_default():
    assert RunSettings(rooms="learning").learning.resample == 0
    default = RunSettings()
    assert default.learning.resample == 1 and default.learning.validation is not None
    assert default.rooms.startswith("real:learning,gen:indoor")
    assert default.learning.validation == "real:validation"
    # a spec that sets some learning fields keeps the default protocol's others
    assert RunSettings(learning={"starts": 2}).learning.resample == 1
    with pytest.raises(ValueError, match="is a pool"):
        RunSettings(rooms="gen:indoor?size=5-8")


def test_draws_are_seeded_by_job_and_draw_not_by_island_or_run():
    s = small()
    a, b = LearningRooms(s), LearningRooms(s)
    assert digests(a.at(0)) == digests(b.at(1))  # resample every 2: generations 0, 1 share
    assert digests(a.at(0)) != digests(a.at(2))
    assert digests(a.at(4)) == digests(b.at(5))
    assert len(a.at(0)) == 2
    other = LearningRooms(small(seed=4))
    assert digests(other.at(0)) != digests(a.at(0))


def test_a_pool_of_several_generators_draws_from_each_in_turn():
    """A mixture pool, as a list (job spec) or comma-separated (the command line): the
    same draws either way, rooms of both generators in each."""
    pools = ["gen:indoor?size=5-8", "gen:indoor?size=5-8&rough=0.1"]
    listed = LearningRooms(small(rooms=pools, learning={**SMALL, "draw": 4}))
    joined = LearningRooms(small(rooms=",".join(pools), learning={**SMALL, "draw": 4}))
    assert digests(listed.at(0)) == digests(joined.at(0))
    walls = [len(g.room.walls) for g in joined.at(0)]
    assert len(walls) == 4 and max(walls[2:]) > 4 * max(walls[:2])  # 2 smooth, then 2 rough


def test_a_pool_of_named_rooms_and_generators_draws_from_each_in_turn():
    """Named rooms are one source and each generator another: a draw of 5 from the
    learning set and two generators is 2 named rooms, 2 + 1 generated ones."""
    pool = "learning,gen:indoor?size=5-8,gen:indoor?size=5-8&rough=0.1"
    s = small(rooms=pool, learning={**SMALL, "draw": 5, "validation": "rect-01"})
    rooms = LearningRooms(s)
    named = {r.digest for r in resolve_rooms("learning")}
    for g in (0, 2, 4):
        drawn = rooms.at(g)
        assert len(drawn) == 5
        assert [d in named for d in digests(drawn)] == [True, True, False, False, False]
        assert not set(digests(drawn)) & set(digests(rooms.validation))
    assert digests(rooms.at(0)) != digests(rooms.at(2))
    assert digests(LearningRooms(s).at(4)) == digests(rooms.at(4))
    assert RunSettings(rooms=pool, learning={"resample": 1}).learning.resample == 1


def test_held_out_rooms_are_never_drawn():
    s = small(rooms="learning", learning={**SMALL, "draw": 3, "validation": "rect-01,u-shape-02"})
    rooms = LearningRooms(s)
    held = set(digests(rooms.validation))
    drawn = {d for g in range(0, 40, 2) for d in digests(rooms.at(g))}
    assert drawn and not drawn & held
    assert len(drawn) == 8  # the rest of the learning set


def test_start_poses_are_valid_and_seeded():
    s = small(learning={**SMALL, "starts": 3})
    grids = LearningRooms(s).at(0)
    assert len(grids) == 2 * 3 and len(set(digests(grids))) == 6
    for g in grids:
        i, j = g.cell_of(g.room.start_x, g.room.start_y)
        assert g.reachable[j * g.ncols + i]
    assert digests(LearningRooms(s).at(0)) == digests(grids)


def test_validation_start_poses_are_fixed_seeded_and_the_pick_is_their_mean(tmp_path):
    from islandgp.common.evaluate.evaluator import Evaluator
    from islandgp.island.population import evolve

    s = small(learning={**SMALL, "validation_starts": 3})
    one = LearningRooms(small()).validation
    three = LearningRooms(s).validation
    assert [g.room.name for g in three] == [
        f"{g.room.name}{at}" for g in one for at in ("", "@1", "@2")
    ]
    assert digests(three[::3]) == digests(one) and len(set(digests(three))) == 6
    for g in three:
        i, j = g.cell_of(g.room.start_x, g.room.start_y)
        assert g.reachable[j * g.ncols + i]
    assert digests(LearningRooms(s).validation) == digests(three)  # fixed for the run
    other = LearningRooms(s.model_copy(update={"seed": 4})).validation
    assert digests(other[::3]) == digests(one) and digests(other) != digests(three)
    # the learning poses are another stream: the same room's poses differ
    assert digests(LearningRooms(small(learning={**SMALL, "starts": 3})).at(0)[1:3]) != digests(
        three[1:3]
    )
    result = evolve(s, out=tmp_path / "run")
    doc = json.loads((tmp_path / "run" / "best.json").read_text())
    ev = Evaluator(three, s.behaviour, s.world, seed=s.seed)
    assert doc["validation_score"] == pytest.approx(ev.fitness([parse(result.best.program)])[0][0])
    assert len(doc["rooms"]) == 6
    # a setting at its default leaves the run's identity as it was
    assert (
        small().identity()
        == RunSettings.model_validate(
            {**small().model_dump(mode="json"), "learning": {**SMALL, "validation_starts": 1}}
        ).identity()
    )


def test_every_program_of_a_generation_meets_the_same_rooms_elites_rescored():
    s = small(gp={"elitism": 2})
    engine = Evolution(s, learning=LearningRooms(s))
    state, _ = engine.init()
    state, _ = engine.step(state)  # generation 1: rooms of draw 0
    state2, _ = engine.step(state)  # generation 2: a new draw
    assert digests(engine.evaluator_at(2).grids) == digests(LearningRooms(s).at(2))
    # the elites are the previous best, scored again on generation 2's rooms
    elite = state.population[state.best_index()]
    fresh = engine.evaluator_at(2).fitness([elite])[0][0]
    assert state2.scores[0] == fresh


def test_the_champion_is_picked_on_validation_and_reported(tmp_path):
    from islandgp.island.population import evolve

    result = evolve(small(), out=tmp_path / "run")
    best = result.best
    assert best.validated
    reports = [r.champion_score for r in result.history]
    assert all(r is not None for r in reports) and reports == sorted(reports)
    assert best.score == result.history[-1].champion_score
    doc = json.loads((tmp_path / "run" / "best.json").read_text())
    assert doc["validation_score"] == best.score and "test_score" in doc
    assert doc["test_rooms"] == 2
    # best.json's rooms are the validation rooms, where the champion was chosen
    val = LearningRooms(small()).validation
    assert [r["room"] for r in doc["rooms"]] == [g.room.name for g in val]
    assert doc["score"] == pytest.approx(best.score)


def test_a_resampled_run_resumes_bit_identically(tmp_path):
    import threading

    from islandgp.island.population import evolve, resume

    whole = evolve(small(), out=tmp_path / "a", pictures=False)
    stop = threading.Event()

    def stop_at_3(report):
        if report.generation == 3:
            stop.set()

    part = evolve(small(), out=tmp_path / "b", stop=stop, on_generation=stop_at_3, pictures=False)
    assert part.interrupted
    again = resume(tmp_path / "b", pictures=False)

    def same(h):
        return [
            {k: v for k, v in r.model_dump().items() if k not in ("seconds", "evaluations")}
            for r in h
        ]

    assert same(again.history) == same(whole.history)
    assert again.best == whole.best


def test_parsimony_ranks_smaller_programs_first_on_equal_scores():
    s = small(gp={"parsimony": 0.5})
    engine = Evolution(s, learning=LearningRooms(s))
    state, _ = engine.init()
    order = selection_order(state, 0.5)
    sizes = np.array([p.shape[0] for p in state.population])
    adjusted = state.scores - 0.5 * sizes
    assert list(adjusted[order]) == sorted(adjusted, reverse=True)
    assert list(selection_order(state, 0.0)) == list(np.lexsort((state.steps, -state.scores)))


def test_lexicase_takes_parsimony_off_every_case():
    from islandgp.common.gp.operators import sel_lexicase

    # programs 0 and 1 visit the same share of both rooms; 0 has 3 nodes, 1 has 30
    shares = np.array([[0.5, 0.5], [0.5, 0.5]] + [[0.0, 0.0]] * 4)
    population = [np.zeros(n, dtype=np.int8) for n in (3, 30, 1, 1, 1, 1)]
    assert lexicase_cases(shares, population, 0.0) is shares
    cases = lexicase_cases(shares, population, 1.0)  # 1 point, 0.01 of a share, a node
    assert np.allclose(cases[:2], [[0.47, 0.47], [0.2, 0.2]])
    plain = np.bincount(sel_lexicase(np.random.default_rng(4), shares, 200), minlength=6)
    lean = np.bincount(sel_lexicase(np.random.default_rng(4), cases, 200), minlength=6)
    assert plain[0] > 50 and plain[1] > 50  # a tie, drawn at random
    assert lean[0] == 200  # the smaller program wins every selection


def test_parsimony_keeps_a_lexicase_population_smaller():
    def mean_size(parsimony: float) -> float:
        s = small(gp={"selection": "lexicase", "parsimony": parsimony}, generations=8)
        engine = Evolution(s, learning=LearningRooms(s))
        state, _ = engine.init()
        for _ in range(s.generations):
            state, _ = engine.step(state)
        return float(np.mean([p.shape[0] for p in state.population]))

    assert mean_size(2.0) < 0.7 * mean_size(0.0)


def test_islands_can_learn_on_other_room_families(tmp_path):
    """Per-island overrides: island 1 learns on other rooms with another function set;
    the job runs, and immigrants between the two worlds are scored again on arrival."""
    from islandgp.island.archipelago import run_local

    spec = JobSpec.model_validate(
        {
            "rooms": "gen:indoor?size=5-8",
            "learning": SMALL,
            "islands": 2,
            "population": 20,
            "generations": 4,
            "seed": 2,
            "world": {"budget": 150},
            "migration": {"interval": 2, "mode": "sync", "sync_timeout": 60},
            "overrides": [
                {"islands": [1], "rooms": "gen:rect?count=3&seed=1", "gp": {"functions": "MEM2"}}
            ],
        }
    )
    assert spec.run_settings(1).gp.functions == "MEM2"
    assert spec.run_settings(0).gp.functions == "MEM3"
    assert LearningRooms(spec.run_settings(1)).at(0)[0].room.name.startswith("rect-")
    result = run_local(spec, tmp_path / "run", quiet=True)
    assert result.finished
    islands = {
        i: json.loads((tmp_path / "run" / "islands" / f"island-{i}.json").read_text())
        for i in (0, 1)
    }
    assert sum(h["migrants_in"] for h in islands[0][-1:]) > 0
    assert all(not h["rejected"] for i in (0, 1) for h in islands[i])
    # the islands' result says where its champion was found and what it scored there
    best = json.loads((tmp_path / "run" / "best.json").read_text())
    found = islands[best["island"]][-1]
    assert best["learning_score"] == found["champion_learning_score"] is not None
    assert best["generation"] == found["champion_generation"]


def test_island_draws_give_each_island_rooms_of_its_own(tmp_path):
    """`learning.island_draws`: island k learns on draws of stream k, island 0 on the
    job's; the same island draws the same rooms again; off, nothing changes, job ids
    included; and a job of islands drawing their own rooms runs, migrants and all."""
    from islandgp.island.archipelago import run_local

    base = {
        "rooms": "gen:indoor?size=5-8",
        "learning": SMALL,
        "islands": 3,
        "population": 20,
        "generations": 4,
        "seed": 2,
        "world": {"budget": 150},
        "migration": {"interval": 2, "mode": "sync", "sync_timeout": 60},
    }
    shared = JobSpec.model_validate(base)
    own = JobSpec.model_validate({**base, "learning": {**SMALL, "island_draws": True}})

    def drawn(spec: JobSpec, island: int, generation: int = 0) -> list[str]:
        return digests(LearningRooms(spec.run_settings(island)).at(generation))

    assert drawn(shared, 0) == drawn(shared, 1) == drawn(shared, 2)
    assert drawn(own, 0) == drawn(shared, 0)  # island 0 keeps the job's stream
    assert len({tuple(drawn(own, i)) for i in range(3)}) == 3
    assert len({tuple(drawn(own, i, 2)) for i in range(3)}) == 3  # every draw, not the first
    assert drawn(own, 2) == drawn(own, 2) and own.run_settings(2).learning.draw_stream == 2
    named = {**base, "rooms": ["rect-01", "doors-04", "rect-02", "doors-05", "rect-03"]}
    named_own = JobSpec.model_validate({**named, "learning": {**SMALL, "island_draws": True}})
    assert drawn(named_own, 1) != drawn(named_own, 0) == drawn(JobSpec.model_validate(named), 0)
    off = {**SMALL, "island_draws": False, "draw_stream": 0}
    assert JobSpec.model_validate({**base, "learning": off}).job_id() == shared.job_id()
    assert own.job_id() != shared.job_id()

    result = run_local(own.model_copy(update={"islands": 2}), tmp_path / "run", quiet=True)
    assert result.finished
    islands = [
        json.loads((tmp_path / "run" / "islands" / f"island-{i}.json").read_text()) for i in (0, 1)
    ]
    assert sum(h["migrants_in"] for h in islands[0]) > 0
    assert all(not h["rejected"] for h in islands[0] + islands[1])


def test_overrides_name_islands_of_the_job():
    with pytest.raises(ValueError, match="outside"):
        JobSpec(islands=2, overrides=[{"islands": [3], "gp": {"functions": "MEM2"}}])
    with pytest.raises(ValueError, match="twice"):
        JobSpec(islands=3, overrides=[{"islands": [1]}, {"islands": [1]}])


def test_the_shown_rooms_are_the_validation_rooms_of_a_resampled_run():
    assert digests(grids_for(small())) == digests(LearningRooms(small()).validation)
    assert [g.room.name for g in grids_for(RunSettings(rooms="rect-01"))] == ["rect-01"]


def test_rooms_import_writes_a_room_file(tmp_path):
    from islandgp.experiments.maps import write_map
    from islandgp.rooms.indoor import indoor_room

    floor = indoor_room(4, size=(6, 8))
    yaml = write_map(floor, tmp_path / "maps", np.random.default_rng(1))
    out = tmp_path / "floor.json"
    proc = subprocess.run(
        [ISLANDGP, "rooms", "import", str(yaml), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert "wall targets" in proc.stdout
    proc = subprocess.run(
        [ISLANDGP, "eval", "--program", "(PROGN2 MF TL)", "--rooms", str(out), "--json"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0 and json.loads(proc.stdout)["targets"] > 0
    bad = subprocess.run(
        [ISLANDGP, "rooms", "import", str(tmp_path / "nope.yaml")], capture_output=True, text=True
    )
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


def test_lexicase_picks_specialists_and_never_a_generalist_beaten_on_every_case():
    from islandgp.common.gp.operators import lexicase_epsilons, sel_lexicase

    # a is best in room 0, b in room 1; c is second in both (the best mean of the three),
    # d is worst everywhere; the rest of the population ties low so that epsilon is 0
    cases = np.array([[1.0, 0.0], [0.0, 1.0], [0.6, 0.6], [0.0, 0.0]] + [[0.0, 0.0]] * 6)
    assert lexicase_epsilons(cases).tolist() == [0.0, 0.0]
    picked = sel_lexicase(np.random.default_rng(1), cases, 400)
    counts = np.bincount(picked, minlength=len(cases))
    assert counts[2] == 0 and counts[3:].sum() == 0
    assert 150 < counts[0] < 250 and counts[0] + counts[1] == 400
    # within epsilon of the best, candidates survive: with a wide spread c is kept too
    wide = np.array([[1.0, 0.9], [0.95, 1.0], [0.97, 0.97], [0.0, 0.0], [0.1, 0.1]])
    eps = lexicase_epsilons(wide)
    assert (eps > 0.03).all()
    assert 2 in set(sel_lexicase(np.random.default_rng(2), wide, 200).tolist())


def test_lexicase_runs_are_seeded_and_resume_bit_identically(tmp_path):
    import threading

    from islandgp.island.population import evolve, resume

    lex = small(gp={"selection": "lexicase"})
    whole = evolve(lex, out=tmp_path / "a", pictures=False)
    twice = evolve(lex, out=tmp_path / "c", pictures=False)
    assert twice.best == whole.best
    # lexicase is a different search from the tournament on the same seed
    tour = evolve(small(), out=tmp_path / "t", pictures=False)
    assert [r.best_score for r in tour.history] != [r.best_score for r in whole.history]
    stop = threading.Event()

    def stop_at_3(report):
        if report.generation == 3:
            stop.set()

    evolve(lex, out=tmp_path / "b", stop=stop, on_generation=stop_at_3, pictures=False)
    again = resume(tmp_path / "b", pictures=False)
    assert [r.best_score for r in again.history] == [r.best_score for r in whole.history]
    assert again.best == whole.best
