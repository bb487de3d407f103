"""Initial programs (`gp.initial`): what a population starts from, and the default
protocol's wall followers (docs/results/followers.md)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from islandgp.common.errors import SettingsError
from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.gp.evolution import Evolution
from islandgp.common.learning_protocol import DEFAULT_COVERAGE_INITIAL, DEFAULT_INITIAL
from islandgp.common.program import parse, to_text, tree_depth
from islandgp.common.settings import JobSpec, RunSettings, parse_settings
from islandgp.common.world.room import build_grid
from islandgp.experiments.followers import search, template
from islandgp.rooms.catalog import resolve_rooms

ISLANDGP = shutil.which("islandgp", path=str(Path(sys.executable).parent))
FOLLOWER = "(IFLTE S00 (PROGN2 MF S00) (PROGN2 TR TR) (IFLTE S03 S04 S00 TL))"


def cli(*args: str) -> subprocess.CompletedProcess:
    """The `islandgp` console script, run as a user would."""
    assert ISLANDGP, "the islandgp console script is not installed"
    return subprocess.run([ISLANDGP, *args], capture_output=True, text=True, timeout=300)


def test_the_default_protocol_starts_from_the_followers_and_named_rooms_from_random_trees():
    assert RunSettings().gp.initial == DEFAULT_INITIAL
    assert JobSpec(learning={"draw": 4}).gp.initial == DEFAULT_INITIAL
    assert JobSpec(gp={"tournament": 4}).gp.initial == DEFAULT_INITIAL
    assert RunSettings(behaviour="wall-following").gp.initial == DEFAULT_INITIAL
    # coverage opens with the template's best for coverage (a plugin's behaviour,
    # which has no followers, starts from random trees)
    assert RunSettings(behaviour="coverage").gp.initial == DEFAULT_COVERAGE_INITIAL
    assert RunSettings(behaviour="coverage", rooms="learning").gp.initial == ()
    # the study's protocol (named rooms) is untouched, and so are its job ids
    assert RunSettings(rooms="learning").gp.initial == ()
    # (the old default migration, async with 60 s waits, spelled out: the sync default
    # gives new ids, since the same spec now means a reproducible run)
    old_migration = {"mode": "async", "sync_timeout": 60}
    assert JobSpec(rooms="learning", migration=old_migration).job_id() == "j72cb27fe3858"
    assert "initial" not in JobSpec(rooms="learning").gp.identity()
    # a spec may turn them off or give its own
    assert RunSettings(gp={"initial": []}).gp.initial == ()
    assert RunSettings(gp={"initial": [FOLLOWER]}).gp.initial == (FOLLOWER,)


def test_default_followers_that_a_robot_or_depth_limit_cannot_hold_are_left_out():
    eight = RunSettings(
        world={"sensor_count": 8, "robot": {"sensors": [0, 45, 90, 135, 180, 225, 270, 315]}}
    )
    assert 0 < len(eight.gp.initial) < len(DEFAULT_INITIAL)
    assert all("S08" not in p and "S09" not in p and "S10" not in p for p in eight.gp.initial)
    shallow = RunSettings(gp={"max_depth": 2, "init_depth": [1, 2], "mutation_depth": 2})
    assert 0 < len(shallow.gp.initial) < len(DEFAULT_INITIAL)
    assert all(tree_depth(parse(p)) <= 2 for p in shallow.gp.initial)


@pytest.mark.parametrize(
    "gp, fault",
    [
        ({"initial": ["(IFLTE S00)"]}, "initial program 0: at offset 10"),
        ({"initial": [FOLLOWER, "(MF)"]}, "initial program 1"),
        ({"functions": "MEM0", "initial": ["(IMEM1 MF TL)"]}, "IMEM1 is not in function set MEM0"),
        (
            {
                "max_depth": 2,
                "init_depth": [1, 2],
                "mutation_depth": 2,
                "initial": [DEFAULT_INITIAL[1]],
            },
            "depth 3 exceeds the maximum 2",
        ),
    ],
)
def test_a_bad_initial_program_is_one_line_naming_it(gp, fault):
    with pytest.raises(SettingsError) as err:
        parse_settings(RunSettings, {"rooms": "learning", "gp": gp})
    assert fault in str(err.value) and "\n" not in str(err.value)


def test_a_program_for_sensors_the_robot_lacks_is_refused():
    with pytest.raises(SettingsError, match="S13: the robot has 12 sensors"):
        parse_settings(RunSettings, {"rooms": "learning", "gp": {"initial": ["(PROGN2 S13 MF)"]}})
    with pytest.raises(SettingsError, match="S09: the robot has 8 sensors"):
        parse_settings(
            RunSettings,
            {
                "rooms": "learning",
                "gp": {"initial": [FOLLOWER.replace("S03", "S09")]},
                "world": {
                    "sensor_count": 8,
                    "robot": {"sensors": [0, 45, 90, 135, 180, 225, 270, 315]},
                },
            },
        )


def test_the_population_opens_with_the_initial_programs_in_their_canonical_text():
    spaced = "(IFLTE  S00\t(PROGN2 MF S00) (PROGN2 TR TR)\n(IFLTE S03 S04 S00 TL))"
    settings = RunSettings(
        rooms="learning", population=30, seed=3, gp={"initial": [spaced, "MF", "TL"]}
    )
    assert settings.gp.initial[0] == FOLLOWER
    grids = [build_grid(r) for r in resolve_rooms("learning")[:2]]
    state, _ = Evolution(settings, grids).init()
    assert [to_text(p) for p in state.population[:3]] == [FOLLOWER, "MF", "TL"]
    assert len(state.population) == 30
    # the rest is ramped half-and-half, as without initial programs
    plain, _ = Evolution(
        settings.model_copy(update={"gp": settings.gp.model_copy(update={"initial": ()})}), grids
    ).init()
    assert [to_text(p) for p in state.population[3:]] == [to_text(p) for p in plain.population[:27]]
    # more programs than the population: the first ones
    few = RunSettings(rooms="learning", population=2, gp={"initial": [FOLLOWER, "MF", "TL"]})
    state, _ = Evolution(few, grids).init()
    assert [to_text(p) for p in state.population] == [FOLLOWER, "MF"]


def test_the_default_followers_score_far_above_random_trees_on_fresh_floors():
    """What a user would check: on floors no search saw, each default program follows
    walls well enough to collect a fifth of the wall targets, and together they beat
    the best of as many random trees of the default's initial depths."""
    grids = [build_grid(r) for r in resolve_rooms("gen:indoor?count=6&seed=424242&size=7-15")]
    ev = Evaluator(grids, "wall")
    followers = ev.evaluate([parse(p) for p in DEFAULT_INITIAL]).score
    assert followers.min() > 20
    random_start, _ = Evolution(
        RunSettings(rooms="learning", population=200, seed=1, gp={"initial": []}), grids
    ).init()
    randoms = ev.evaluate(random_start.population).score
    assert followers.mean() > randoms.max()


def test_evolve_takes_initial_programs_from_a_file(tmp_path):
    programs = tmp_path / "start.txt"
    programs.write_text(f"# two followers\n\n{FOLLOWER}\n  {DEFAULT_INITIAL[0]}  \n")
    out = tmp_path / "run"
    small = "evolve --rooms learning --population 20 --generations 1 --quiet".split()
    proc = cli(*small, "--initial", str(programs), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    settings = json.loads((out / "settings.json").read_text())
    assert settings["settings"]["gp"]["initial"] == [FOLLOWER, DEFAULT_INITIAL[0]]


@pytest.mark.parametrize(
    "text, fault",
    [
        ("(IFLTE S00 MF)\n", "initial program 0: at offset 13"),
        ("# nothing here\n", "holds no program"),
    ],
)
def test_evolve_refuses_a_bad_initial_file_in_one_line(tmp_path, text, fault):
    programs = tmp_path / "start.txt"
    programs.write_text(text)
    proc = cli(
        "evolve", "--rooms", "learning", "--initial", str(programs), "--out", str(tmp_path / "run")
    )
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert fault in err


def test_the_followers_template_holds_every_default_program():
    programs = list(template())
    assert len(programs) == len(set(programs)) == 4680
    assert set(DEFAULT_INITIAL) <= set(programs)
    best = search(("gen:indoor?count=2&seed=7001&size=6-16",))
    assert len(best) == 4680
    assert [s.mean for s in best] == sorted((s.mean for s in best), reverse=True)


@pytest.mark.slow
def test_the_followers_search_gives_the_default_initial_programs():
    """The provenance of DEFAULT_INITIAL: the search it documents picks exactly them."""
    assert tuple(s.program for s in search()[: len(DEFAULT_INITIAL)]) == DEFAULT_INITIAL


# slow: 4,680 programs on 281 floors (about 5 minutes on 2 cores)
@pytest.mark.slow
def test_the_coverage_search_gives_the_default_coverage_programs():
    """The provenance of DEFAULT_COVERAGE_INITIAL, as its comment gives it."""
    rooms = ("real:learning", "gen:indoor?count=40&seed=7002&size=6-16&rough=0.15")
    best = search(rooms, "coverage")[: len(DEFAULT_COVERAGE_INITIAL)]
    assert tuple(s.program for s in best) == DEFAULT_COVERAGE_INITIAL


def test_the_followers_command_prints_and_writes_the_best_of_the_template(tmp_path):
    out = tmp_path / "start.txt"
    rooms = "gen:indoor?count=2&seed=7001&size=6-16"
    proc = cli("followers", "--rooms", rooms, "--rooms", "rect-01", "--top", "3", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    kept = out.read_text().splitlines()
    assert len(kept) == 3 and all(p.startswith("(IFLTE S00 (PROGN2 MF S00) ") for p in kept)
    lines = proc.stdout.splitlines()
    assert lines[0].split()[:4] == ["set", "1", "set", "2"]
    assert [line.split(None, 3)[3] for line in lines[1:]] == kept
    # what it wrote starts an evolution
    run = tmp_path / "run"
    small = "evolve --rooms rect-01 --population 10 --generations 0 --quiet".split()
    proc = cli(*small, "--initial", str(out), "--out", str(run))
    assert proc.returncode == 0, proc.stderr


def test_the_followers_command_names_an_unknown_room_set_in_one_line():
    proc = cli("followers", "--rooms", "no-such-set")
    assert proc.returncode == 2
    assert "no-such-set" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_a_default_protocol_run_folder_resumes_with_its_followers(tmp_path):
    """The run folder records the followers; a run stopped after generation 1 resumes
    (the checkpoint's settings must match) and ends exactly as the whole run did."""
    import threading

    from islandgp.island.population import evolve, resume

    settings = RunSettings(
        population=16,
        generations=3,
        seed=5,
        learning={"draw": 2, "validation": "rect-01", "test": "rect-01"},
    )
    assert settings.gp.initial == DEFAULT_INITIAL
    whole = evolve(settings, out=tmp_path / "whole", pictures=False)
    stop = threading.Event()
    part = evolve(
        settings,
        out=tmp_path / "part",
        checkpoint_every=1,
        stop=stop,
        on_generation=lambda report: stop.set() if report.generation == 1 else None,
        pictures=False,
    )
    assert part.interrupted
    stored = json.loads((tmp_path / "part" / "settings.json").read_text())
    assert stored["settings"]["gp"]["initial"] == list(DEFAULT_INITIAL)
    again = resume(tmp_path / "part", pictures=False)
    assert (again.best.program, again.best.score, again.best.steps) == (
        whole.best.program,
        whole.best.score,
        whole.best.steps,
    )


def test_the_default_protocol_selects_wall_parents_by_lexicase():
    """Lexicase is the default protocol's parent selection for wall following only,
    where its rule was run (docs/results/real-buildings.md); coverage, named rooms and
    a spec that names its selection keep theirs."""
    assert RunSettings().gp.selection == "lexicase"
    assert JobSpec(learning={"draw": 4}).gp.selection == "lexicase"
    assert RunSettings(behaviour="coverage").gp.selection == "tournament"
    assert RunSettings(rooms="learning").gp.selection == "tournament"
    assert RunSettings(gp={"selection": "tournament"}).gp.selection == "tournament"
