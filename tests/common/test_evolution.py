"""The evolution loop: seeded, pure, with migration hooks and bit-identical checkpoints."""

from __future__ import annotations

import numpy as np
import pytest

from islandgp.common.codec import MessageError
from islandgp.common.gp.evolution import Evolution
from islandgp.common.program import to_text
from islandgp.common.settings import RunSettings
from islandgp.common.world.room import build_grid
from islandgp.rooms.catalog import resolve_rooms


@pytest.fixture(scope="module")
def grids():
    return [build_grid(r) for r in resolve_rooms("learning")[:3]]


def small(**kw) -> RunSettings:
    base = {"population": 60, "generations": 4, "seed": 7, "rooms": "learning"}
    base.update(kw)
    return RunSettings(**base)


def run(engine: Evolution, generations: int):
    state, report = engine.init()
    reports = [report]
    for _ in range(generations):
        state, report = engine.step(state)
        reports.append(report)
    return state, reports


def strip_time(reports, drop=("seconds",)):
    return [{k: v for k, v in r.model_dump().items() if k not in drop} for r in reports]


def test_report_fields(grids):
    """Each generation report holds the figures a user tracks."""
    state, reports = run(Evolution(small(), grids), 2)
    r = reports[-1]
    assert r.generation == 2 == state.generation
    assert 0 <= r.mean_score <= r.best_score <= 100
    assert r.best_steps > 0 and r.max_size >= r.mean_size >= 1
    assert 1 <= r.distinct <= 60 and 0 <= r.evaluations <= 60 and r.seconds >= 0
    assert r.best_program == to_text(state.population[state.best_index()])
    assert [x.generation for x in reports] == [0, 1, 2]


def test_same_seed_same_run_and_other_seed_differs(grids):
    """The same seed gives the same run; another seed gives another run."""
    _, a = run(Evolution(small(), grids), 4)
    _, b = run(Evolution(small(), grids), 4)
    _, c = run(Evolution(small(seed=8), grids), 4)
    assert strip_time(a) == strip_time(b)
    assert strip_time(a) != strip_time(c)


def test_step_leaves_its_input_untouched(grids):
    """step returns a new state; the old one (population, scores, RNG) is unchanged."""
    engine = Evolution(small(), grids)
    state, _ = engine.init()
    pop = [p.copy() for p in state.population]
    scores = state.scores.copy()
    rng_state = state.rng.bit_generator.state
    engine.step(state)
    assert all(np.array_equal(x, y) for x, y in zip(pop, state.population, strict=True))
    assert np.array_equal(scores, state.scores)
    assert state.rng.bit_generator.state == rng_state


def test_point_mutation_alone_breeds_same_shaped_children(grids):
    """With point mutation as the only operator, every child has the shape (the arity at
    every position) of a program of the generation before, and most differ from all of
    them; the job id says point mutation is on, and is the old one while it is off."""
    from islandgp.common.program import ARITY
    from islandgp.common.settings import JobSpec

    gp = {"crossover_rate": 0, "mutation_rate": 0, "point_mutation_rate": 1, "elitism": 0}
    engine = Evolution(small(gp=gp), grids)
    state, _ = engine.init()
    shapes = {ARITY[p].tobytes() for p in state.population}
    before = {p.tobytes() for p in state.population}
    nxt, _ = engine.step(state)
    assert all(ARITY[p].tobytes() in shapes for p in nxt.population)
    assert sum(p.tobytes() not in before for p in nxt.population) > 50
    off = JobSpec(rooms="learning").job_id()
    assert JobSpec(rooms="learning", gp={"point_node_rate": 0.2}).job_id() == off
    assert JobSpec(rooms="learning", gp=gp).job_id() != off


def test_checkpoint_resume_is_bit_identical(grids):
    """A run restored from a checkpoint continues exactly like one that never stopped."""
    settings = small(generations=6)
    engine = Evolution(settings, grids)
    straight, reports = run(engine, 6)

    engine2 = Evolution(settings, grids)  # a fresh engine: empty cache, as after a crash
    state, _ = engine2.init()
    for _ in range(3):
        state, _ = engine2.step(state)
    blob = engine2.checkpoint(state)
    engine3 = Evolution(settings, grids)
    resumed = engine3.restore(blob)
    later = []
    for _ in range(3):
        resumed, rep = engine3.step(resumed)
        later.append(rep)
    # `evaluations` counts cache misses, and the restored engine starts with an empty
    # cache: it is a speed figure, everything else must match exactly.
    perf = ("seconds", "evaluations")
    assert strip_time(later, perf) == strip_time(reports[4:], perf)
    assert all(
        np.array_equal(x, y) for x, y in zip(resumed.population, straight.population, strict=True)
    )
    assert np.array_equal(resumed.scores, straight.scores)
    assert resumed.rng.bit_generator.state == straight.rng.bit_generator.state


def test_checkpoint_from_before_point_mutation_still_restores(grids):
    """A checkpoint whose settings predate the point-mutation fields (written without
    them) restores while point mutation is off, and is refused by a run with it on."""
    from islandgp.common.gp.checkpoint import encode_checkpoint

    settings = small()
    engine = Evolution(settings, grids)
    state, _ = engine.init()
    old = settings.model_dump(mode="json")
    for later in ("point_mutation_rate", "point_node_rate"):
        old["gp"].pop(later)
    blob = encode_checkpoint(
        generation=state.generation,
        population=state.population,
        scores=state.scores,
        steps=state.steps,
        rng_state=dict(state.rng.bit_generator.state),
        evaluations=state.evaluations,
        settings=old,
        seed=state.seed,
        island=state.island,
    )
    assert Evolution(settings, grids).restore(blob).generation == state.generation
    on = small(gp={"crossover_rate": 0.8, "point_mutation_rate": 0.1})
    with pytest.raises(MessageError, match="other settings"):
        Evolution(on, grids).restore(blob)


def test_checkpoint_refuses_other_settings_and_garbage(grids):
    """A checkpoint made with other settings, or corrupt bytes, is refused with a clear error."""
    engine = Evolution(small(), grids)
    state, _ = engine.init()
    blob = engine.checkpoint(state)
    with pytest.raises(MessageError, match="other settings"):
        Evolution(small(seed=99), grids).restore(blob)
    with pytest.raises(MessageError):
        engine.restore(b"\x00garbage")


def test_emigrants_are_the_best_and_immigrants_replace_the_worst(grids):
    """emigrants(k) are the k best; immigrate() replaces the worst and keeps the size."""
    engine = Evolution(small(), grids)
    a, _ = engine.init(seed=1)
    b, _ = engine.init(seed=2)
    out = engine.emigrants(a, 5)
    assert [s for _, s, _ in out] == sorted((s for _, s, _ in out), reverse=True)
    assert out[0][1] == a.scores.max()
    worst_before = float(np.sort(b.scores)[:5].sum())
    c = engine.immigrate(b, [p for p, _, _ in out])
    assert len(c.population) == len(b.population)
    keys = {p.tobytes() for p in c.population}
    assert all(p.tobytes() in keys for p, _, _ in out)
    assert float(np.sort(c.scores)[:5].sum()) >= worst_before
    best = engine.emigrants(c, 1)[0]
    assert best[1] >= out[0][1]
