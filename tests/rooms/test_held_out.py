"""A run's result against the programs it started from: generation 0's hall of fame holds
every initial program, and the result reports its gain over the best of them on every
set it did not learn on, with the rank correlation of validation and held-out scores."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import spearmanr

from islandgp.common.errors import RoomSetError
from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.gp.evolution import Evolution
from islandgp.common.learning_protocol import DEFAULT_INITIAL
from islandgp.common.program import parse
from islandgp.common.settings import RunSettings
from islandgp.island.population import evolve
from islandgp.rooms.held_out import held_out_report, spearman
from islandgp.rooms.learning import LearningRooms

VALIDATION = "doors-01"  # an initial program other than the learning-best is best here
TEST = "doors-02,free-walls-03,u-shape-01,pillars-01,rect-03"


def _settings(learning: dict | None = None, **more) -> RunSettings:
    return RunSettings(
        rooms="learning",
        population=24,
        generations=3,
        seed=5,
        learning={"validation": VALIDATION, "test": TEST, "hall_of_fame": 1, **(learning or {})},
        gp={"initial": list(DEFAULT_INITIAL)},
        **more,
    )


def _scores(settings: RunSettings, spec: str, programs: list[str]) -> np.ndarray:
    grids = LearningRooms(settings)._fixed(spec)
    ev = Evaluator(grids, settings.behaviour, settings.world, seed=settings.seed)
    return ev.fitness([parse(p) for p in programs])[0]


def test_generation_0_validates_every_initial_program_so_the_result_is_never_below_them():
    """With a hall of fame of one, only the learning-best program used to be validated:
    an initial program better on the validation rooms could be lost."""
    settings = _settings()
    engine = Evolution(settings, learning=LearningRooms(settings))
    state, report = engine.init()
    top = _scores(settings, VALIDATION, list(DEFAULT_INITIAL)).max()
    assert report.validation_score is not None and report.validation_score >= top
    # the learning-best program alone scores below the best initial program here, so the
    # check above fails if the initial programs are left out of the hall of fame
    learning_best = _scores(settings, VALIDATION, [report.best_program])[0]
    assert learning_best < top
    for _ in range(settings.generations):
        state, report = engine.step(state)
        assert state.champion is not None and state.champion.score >= top


def test_the_result_reports_its_gain_over_the_best_initial_program_and_the_rank_correlation(
    tmp_path,
):
    settings = _settings()
    result = evolve(settings, out=tmp_path / "run", pictures=False)
    doc = json.loads((tmp_path / "run" / "best.json").read_text())
    initial_val = _scores(settings, VALIDATION, list(DEFAULT_INITIAL))
    initial_test = _scores(settings, TEST, list(DEFAULT_INITIAL))
    (mine,) = _scores(settings, TEST, [result.best.program])
    top = {"validation": initial_val.max(), "test": initial_test.max()}
    assert doc["initial"] == pytest.approx(top)
    assert doc["test_score"] == pytest.approx(mine)
    assert doc["gain"]["test"] == pytest.approx(mine - initial_test.max())
    assert doc["gain"]["validation"] == pytest.approx(result.best.score - initial_val.max())
    assert doc["gain"]["validation"] >= 0
    rho = doc["spearman"]["rho"]
    assert doc["spearman"]["programs"] >= len(DEFAULT_INITIAL)
    assert rho is None or -1.0 <= rho <= 1.0


def test_the_rank_correlation_is_spearmans_rho_over_the_programs_given():
    settings = _settings()
    rooms = LearningRooms(settings)
    best = Evolution(settings, learning=LearningRooms(settings)).init()[0].result()
    programs = list(DEFAULT_INITIAL) + ["(PROGN2 MF TR)", "MF", "(IFLTE S00 S03 MF TL)"]
    doc = held_out_report(settings, parse(best.program), best, rooms, [parse(p) for p in programs])
    pool = list(dict.fromkeys([best.program, *programs]))
    v, t = _scores(settings, VALIDATION, pool), _scores(settings, TEST, pool)
    assert doc["spearman"]["programs"] == len(pool)
    assert doc["spearman"]["rho"] == pytest.approx(spearmanr(v, t).statistic)


def test_a_constant_or_short_list_has_no_rank_correlation():
    assert spearman(np.array([1.0, 2.0]), np.array([2.0, 1.0])) is None
    assert spearman(np.array([1.0, 1.0, 1.0]), np.array([2.0, 1.0, 3.0])) is None
    assert spearman(np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0, 3.0])) == pytest.approx(1.0)


def test_a_run_without_initial_programs_or_held_out_rooms_reports_no_gain(tmp_path):
    settings = RunSettings(
        rooms="learning", learning={"resample": 0}, population=12, generations=1, seed=2
    )
    evolve(settings, out=tmp_path / "run", pictures=False)
    doc = json.loads((tmp_path / "run" / "best.json").read_text())
    assert "gain" not in doc and "initial" not in doc and "spearman" not in doc


PICK_WITH = "l-shape-01,pillars-02,rect-05"  # rooms scored beside the validation rooms


def test_with_pick_with_the_champion_is_the_best_by_the_mean_of_its_two_scores(tmp_path):
    """`learning.pick_with`: each generation's hall of fame is ranked by the mean of its
    validation score and its score on the pick_with rooms; the champion's score is that
    mean, recomputed here from each set alone, and best.json keeps the validation score
    apart from the pick score."""
    settings = _settings(learning={"pick_with": PICK_WITH})
    engine = Evolution(settings, learning=LearningRooms(settings))
    state, report = engine.init()
    pool = list(DEFAULT_INITIAL)
    mean = (_scores(settings, VALIDATION, pool) + _scores(settings, PICK_WITH, pool)) / 2
    assert state.champion is not None and state.champion.score >= mean.max()
    for _ in range(settings.generations):
        state, report = engine.step(state)
        text = report.champion_program
        (v,) = _scores(settings, VALIDATION, [text])
        (w,) = _scores(settings, PICK_WITH, [text])
        assert report.champion_score == pytest.approx((v + w) / 2)
        assert v != w  # so a pick on either set alone would claim another score
    result = evolve(settings, out=tmp_path / "run", pictures=False)
    doc = json.loads((tmp_path / "run" / "best.json").read_text())
    (v,) = _scores(settings, VALIDATION, [result.best.program])
    (w,) = _scores(settings, PICK_WITH, [result.best.program])
    assert doc["validation_score"] == pytest.approx(v)
    assert doc["pick_score"] == pytest.approx((v + w) / 2)
    assert doc["gain"]["validation"] == pytest.approx(v - doc["initial"]["validation"])


def test_pick_with_may_not_hold_a_test_room():
    settings = _settings(learning={"pick_with": "rect-03"})
    with pytest.raises(RoomSetError, match="learning.pick_with holds 'rect-03', a room of"):
        LearningRooms(settings)
