"""The hand-worked spec cases of test_oracle_spec.py, run against the compiled engine.

Every case there that goes through `run_room` / `run_rooms` (and not the oracle's
internals) runs here again with those two names bound to the engine (engine_adapter).
"""

from __future__ import annotations

import inspect

import engine_adapter
import pytest
import test_oracle_spec as spec

ORACLE_INTERNALS = ("RoomRun", "room_targets", "parse_program", "format_program")


def _engine_cases():
    for name, fn in inspect.getmembers(spec, inspect.isfunction):
        if not name.startswith("test_") or fn.__module__ != spec.__name__:
            continue
        source = inspect.getsource(fn)
        if ("run_room" in source) and not any(x in source for x in ORACLE_INTERNALS):
            yield name


CASES = sorted(_engine_cases())


def test_most_hand_worked_cases_apply_to_the_engine():
    """Guard: the selection below must not silently shrink to nothing."""
    assert len(CASES) >= 18, CASES


@pytest.mark.nojit
@pytest.mark.parametrize("name", CASES)
def test_engine_hand_worked_case(name, monkeypatch):
    """The engine gives the hand-worked result of the named spec case."""
    monkeypatch.setattr(spec, "run_room", engine_adapter.run_room)
    monkeypatch.setattr(spec, "run_rooms", engine_adapter.run_rooms)
    fn = getattr(spec, name)
    params = getattr(fn, "pytestmark", [])
    if any(m.name == "parametrize" for m in params):
        for mark in params:
            if mark.name == "parametrize":
                argnames, values = mark.args[0], mark.args[1]
                names = (
                    [a.strip() for a in argnames.split(",")]
                    if isinstance(argnames, str)
                    else argnames
                )
                for value in values:
                    value = value if len(names) > 1 else (value,)
                    fn(**dict(zip(names, value, strict=True)))
    else:
        fn()


@pytest.mark.nojit
def test_engine_sensor_readings_in_square_room():
    """The engine's ray cast gives the hand-worked readings from (1.25, 1.75) in the 4 m
    square (see test_oracle_spec.test_sensor_readings_in_square_room): per absolute
    direction 0, 3, 6, 9: 2.75, 2.25, 1.25, 1.75; diagonals 2.75/c, 2.25/c, 1.25/c; and
    the IMEM1 cell of direction 6 is (0, 3), just short of the wall x = 0."""
    import numpy as np

    from islandgp.common.evaluate.packing import pack_rooms
    from islandgp.common.evaluate.spec_robot_kernel import _sense
    from islandgp.common.world.geometry import C
    from islandgp.common.world.room import build_grid, parse_room
    from islandgp.common.world.world_settings import WorldSettings

    grid = build_grid(parse_room(spec.square()))
    packed = pack_rooms([grid], "wall", WorldSettings())
    dist = np.empty(12)
    hit = np.zeros(12, dtype=np.bool_)
    mark = np.empty(12, dtype=np.int64)
    _sense(
        1.25,
        1.75,
        packed.walls,
        packed.dens,
        dist,
        hit,
        mark,
        0.0,
        0.0,
        0.5,
        8,
        8,
        100.0,
        1e-6,
    )
    assert (dist[0], dist[3], dist[6], dist[9]) == (2.75, 2.25, 1.25, 1.75)
    assert (dist[1], dist[2], dist[5]) == (2.75 / C, 2.25 / C, 1.25 / C)
    assert hit.all()
    assert mark[6] == 3 * 8 + 0
