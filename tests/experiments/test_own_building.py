"""A user's own rooms get the recommended protocol (`islandgp evolve --rooms DIR/` with
no other flag): validation on held-out rooms and start poses of theirs, followers
searched on theirs, the real buildings' test split held out; `--protocol study` gives
the source study's protocol back."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from islandgp.experiments.followers import template
from islandgp.experiments.own_building import own_building, split
from islandgp.rooms.catalog import resolve_rooms
from islandgp.rooms.occupancy import write_room

ISLANDGP = shutil.which("islandgp", path=str(Path(sys.executable).parent))
NAMES = ["rect-01", "doors-04", "l-shape-03", "u-shape-02", "free-walls-02"]


def building(tmp_path: Path) -> Path:
    folder = tmp_path / "my-building"
    folder.mkdir()
    for room in resolve_rooms(NAMES):
        write_room(room, folder / f"{room.name}.json")
    return folder


def test_every_fourth_room_validates_and_a_lone_room_validates_from_other_poses(tmp_path):
    rooms = resolve_rooms(NAMES)
    learning, held = split(rooms)
    assert [r.name for r in held] == [rooms[3].name]
    assert len(learning) == 4
    assert split(rooms[:3])[1] == rooms[2:3]
    spec = own_building({"rooms": "rect-01", "seed": 3}, tmp_path / "one")
    assert len(spec["rooms"]) == 1 and len(spec["learning"]["validation"]) == 4
    poses = resolve_rooms(spec["learning"]["validation"])
    assert {(r.start_x, r.start_y, r.start_heading) for r in poses} != {
        (rooms[0].start_x, rooms[0].start_y, rooms[0].start_heading)
    }
    assert all(p in set(template()) for p in spec["gp"]["initial"])
    # the same spec twice: the same files and programs
    again = own_building({"rooms": "rect-01", "seed": 3}, tmp_path / "two")
    assert again["gp"] == spec["gp"]
    assert resolve_rooms(again["learning"]["validation"])[2].digest == poses[2].digest


def test_coverage_opens_with_the_template_programs_that_cover_the_rooms_best(tmp_path):
    """The followers are searched for the run's own behaviour: for coverage, the template's
    best at covering the user's learning rooms (not its best wall followers)."""
    from islandgp.experiments.followers import search

    cover = own_building({"rooms": NAMES, "behaviour": "coverage"}, tmp_path / "c")
    wall = own_building({"rooms": NAMES}, tmp_path / "w")
    learning = (list(cover["rooms"]),)
    best = [s.program for s in search(learning, "coverage")[:8]]  # type: ignore[arg-type]
    assert cover["gp"]["initial"] == best
    assert wall["gp"]["initial"] == [s.program for s in search(learning)[:8]]  # type: ignore[arg-type]
    assert cover["gp"]["initial"] != wall["gp"]["initial"]
    plugin = own_building({"rooms": NAMES, "behaviour": "corners"}, tmp_path / "p")
    assert "initial" not in plugin["gp"]


def test_evolve_on_my_building_gets_the_recommended_protocol_and_reports_held_out(tmp_path):
    folder = building(tmp_path)
    out = tmp_path / "run"
    args = [ISLANDGP, "evolve", "--rooms", f"{folder}/", "--population", "30"]
    proc = subprocess.run(
        [*args, "--generations", "2", "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert "recommended protocol for your rooms: 4 learning, 3 validation" in proc.stderr
    settings = json.loads((out / "settings.json").read_text())["settings"]
    assert settings["learning"]["resample"] == 1 and settings["learning"]["test"] == "real:test"
    assert len(settings["gp"]["initial"]) == 8
    doc = json.loads((out / "best.json").read_text())
    assert doc["validation_score"] is not None
    assert doc["test_rooms"] == len(resolve_rooms("real:test"))
    assert doc["gain"]["validation"] >= 0 and "test" in doc["gain"]
    assert "gain over the best initial program" in proc.stdout


def test_protocol_study_learns_on_the_rooms_as_named(tmp_path):
    folder = building(tmp_path)
    out = tmp_path / "run"
    args = [ISLANDGP, "evolve", "--rooms", f"{folder}/", "--protocol", "study"]
    proc = subprocess.run(
        [*args, "--population", "20", "--generations", "1", "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert "recommended protocol" not in proc.stderr
    settings = json.loads((out / "settings.json").read_text())["settings"]
    assert settings["learning"]["resample"] == 0 and settings["learning"]["validation"] is None
    assert settings["gp"]["initial"] == []


def test_python_runs_that_name_rooms_say_they_get_the_studys_protocol(tmp_path):
    """Issue 25: `ig.RunSettings(rooms=my_maps, ...)` got the study's protocol (random
    trees, nothing held out; 1.5% on a fourth map) and nothing said so. `ig.evolve` now
    warns, naming the way to the recommended protocol; settings that give `learning`,
    or name no rooms, or come from the CLI (which chooses the protocol itself), do not."""
    import warnings

    import pytest

    import islandgp as ig

    folder = building(tmp_path)
    implicit = ig.RunSettings(rooms=str(folder) + "/", population=10, generations=0, seed=1)
    with pytest.warns(ig.StudyProtocolWarning, match="own_building") as caught:
        ig.evolve(implicit)
    assert "study's protocol" in str(caught[0].message)
    assert caught[0].filename == __file__  # it points at the caller's line
    chosen = [
        ig.RunSettings(rooms="rect-01", learning={"resample": 0}, population=10, generations=0),
        ig.JobSpec(rooms="rect-01", population=10, generations=0).run_settings(),
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("error", ig.StudyProtocolWarning)
        for settings in chosen:
            ig.evolve(settings)
