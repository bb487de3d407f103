"""Hand-worked cases of the robot-world spec, checked against the test oracle.

Every expected value here was worked out by hand from /work/shared/spec/robot-world.md
(the working is in each docstring), not by running the oracle. They pin the oracle to
the spec, so that the oracle can then be trusted to check the fast evaluator.

Rooms used:
- SQUARE: 4 m x 4 m, walls on x = 0, x = 4, y = 0, y = 4; an 8 x 8 grid of 0.5 m cells,
  centres at 0.25, 0.75, ..., 3.75 on each axis.
- CORRIDOR: 1.5 m x 0.5 m; a 3 x 1 grid, centres (0.25, 0.25), (0.75, 0.25), (1.25, 0.25).
- CELL: 0.5 m x 0.5 m; a single cell.
"""

import pytest
from oracle import (
    C,
    OracleWorld,
    RoomRun,
    format_program,
    parse_program,
    room_targets,
    run_room,
    run_rooms,
)

SQUARE_WALLS = [[0, 0, 4, 0], [4, 0, 4, 4], [4, 4, 0, 4], [0, 4, 0, 0]]
CORRIDOR_WALLS = [[0, 0, 1.5, 0], [1.5, 0, 1.5, 0.5], [1.5, 0.5, 0, 0.5], [0, 0.5, 0, 0]]
CELL_WALLS = [[0, 0, 0.5, 0], [0.5, 0, 0.5, 0.5], [0.5, 0.5, 0, 0.5], [0, 0.5, 0, 0]]
BOX_1X05 = [[0, 0, 1, 0], [1, 0, 1, 0.5], [1, 0.5, 0, 0.5], [0, 0.5, 0, 0]]


def room(walls, x, y, heading, name="test"):
    return {"name": name, "walls": walls, "start": {"x": x, "y": y, "heading": heading}}


def square(x=1.25, y=1.75, heading=0):
    return room(SQUARE_WALLS, x, y, heading, "square")


def headings(result):
    return [h for _, _, h in result["trajectory"]]


# --------------------------------------------------------------------------------------
# Text form
# --------------------------------------------------------------------------------------


def test_parse_spec_example_and_round_trip():
    """The spec's example parses into nested tuples (IMEM2's motor kept as a node) and
    prints back unchanged."""
    text = "(IFLTE S00 SS (PROGN2 MF TL) (IMEM2 MF TR MF))"
    tree = parse_program(text)
    assert tree == (
        "IFLTE",
        ("S00",),
        ("SS",),
        ("PROGN2", ("MF",), ("TL",)),
        ("IMEM2", ("MF",), ("TR",), ("MF",)),
    )
    assert format_program(tree) == text
    assert parse_program("MF") == ("MF",)


def test_parse_accepts_white_space_around_items():
    """Space, tab, CR, LF, FF and VT are accepted around any item; white space is needed
    only between two names."""
    text = " \t( PROGN2\r\nMF\f(IMEM1\vTL TR) )\n"
    assert parse_program(text) == ("PROGN2", ("MF",), ("IMEM1", ("TL",), ("TR",)))
    assert parse_program("(PROGN2 MF(PROGN2 TL TR))") == (
        "PROGN2",
        ("MF",),
        ("PROGN2", ("TL",), ("TR",)),
    )


@pytest.mark.parametrize(
    "text",
    ["(MF)", "(PROGN2 MF)", "(PROGN2 MF TL TR)", "(IMEM2 S00 TL TR)", "FOO", "(PROGN2 MF TL", ""],
)
def test_parse_rejects_bad_programs(text):
    """Unknown names, wrong arity, (MF), a non-motor first argument of IMEM2, an unclosed
    list and an empty text are errors (ValueError)."""
    with pytest.raises(ValueError):
        parse_program(text)


# --------------------------------------------------------------------------------------
# Sensors
# --------------------------------------------------------------------------------------


def test_sensor_readings_in_square_room():
    """From (1.25, 1.75) heading 0: S00 (+x) meets x = 4 at 2.75, S03 (+y) meets y = 4 at
    2.25, S06 (-x) meets x = 0 at 1.25, S09 (-y) meets y = 0 at 1.75. The diagonal S01
    (c, 0.5) meets x = 4 first: t = cross(a - p, e) / den = 11 / (4c), which is the float
    2.75 / c (4c is exact) ~ 3.1754; it would reach y = 4 only at 4.5. S02 (0.5, c) meets
    y = 4 at 9 / (4c) = 2.25 / c ~ 2.598. S05 (-c, 0.5) meets x = 0 at 5 / (4c) = 1.25 / c.
    SS is the smallest reading, 1.25."""
    run = RoomRun("TL", square(), "wall")
    s = run.readings
    assert s[0] == 2.75
    assert s[3] == 2.25
    assert s[6] == 1.25
    assert s[9] == 1.75
    assert s[1] == 2.75 / C
    assert s[1] == pytest.approx(3.1754264805, abs=1e-9)
    assert s[2] == 2.25 / C
    assert s[5] == 1.25 / C
    assert min(s) == 1.25
    assert all(run.hits)


def test_sensor_index_follows_heading():
    """Sk points at heading (h + k) mod 12: with heading 3 (+y) S00 looks up (2.25),
    S03 left (-x, 1.25), S06 down (1.75), S09 right (+x, 2.75)."""
    s = RoomRun("TL", square(heading=3), "wall").readings
    assert (s[0], s[3], s[6], s[9]) == (2.25, 1.25, 1.75, 2.75)


def test_no_hit_reads_100():
    """In a square whose right wall is missing, the ray S00 from (3.25, 1.75) heading 0
    meets nothing and reads 100.0 (and counts as not hit); S06 still reads 3.25."""
    open_room = room(SQUARE_WALLS[:1] + SQUARE_WALLS[2:], 3.25, 1.75, 0)
    run = RoomRun("TL", open_room, "coverage")
    assert run.readings[0] == 100.0
    assert run.hits[0] is False
    assert run.readings[6] == 3.25


def test_sensor_tie_goes_to_the_then_branch():
    """IFLTE(S06, SS, TL, MF) from (1.25, 1.75) heading 0: S06 = 1.25 = SS, and a <= b
    holds on equality, so TL is taken (heading 0 -> 1, position unchanged)."""
    r = run_room("(IFLTE S06 SS TL MF)", square(), "wall", budget=1)
    assert r["trajectory"] == [(1.25, 1.75, 0), (1.25, 1.75, 1)]
    assert r["nodes"] == 4


def test_motor_returns_min_front_readings_of_new_state():
    """A motor terminal returns min(S11, S00, S01) after its action: TL from heading 0 at
    (1.25, 1.75) gives heading 1, whose S11 (dir 0) = 2.75, S00 (dir 1) = 2.75/c ~ 3.18 and
    S01 (dir 2) = 2.25/c ~ 2.60, so 2.25/c (the old state would have given 2.75). After the
    room has ended a motor terminal does nothing and returns the same for the current
    state."""
    run = RoomRun("TL", square(), "wall", OracleWorld(budget=1))
    assert run.evaluate(("TL",)) == 2.25 / C
    assert run.ended and run.steps == 1 and run.h == 1
    assert run.evaluate(("TL",)) == 2.25 / C
    assert run.h == 1 and run.steps == 1


# --------------------------------------------------------------------------------------
# Actions
# --------------------------------------------------------------------------------------


def test_move_forward_and_back():
    """MF from (1.25, 1.75) heading 0 moves L = 0.3 along +x to (1.55, 1.75); MB moves to
    (0.95, 1.75); MF at heading 1 moves by (0.3c, 0.15)."""
    r = run_room("MF", square(), "wall", budget=1)
    assert r["trajectory"][1] == (1.25 + 0.3, 1.75, 0)
    r = run_room("MB", square(), "wall", budget=1)
    assert r["trajectory"][1] == (1.25 - 0.3, 1.75, 0)
    r = run_room("MF", square(heading=1), "wall", budget=1)
    assert r["trajectory"][1] == (1.25 + 0.3 * C, 1.75 + 0.3 * 0.5, 1)


def test_blocked_move_stays_and_spends_steps():
    """MF from (0.25, 0.25) heading 6 has candidate (-0.05, 0.25), 0.05 < r from the wall
    x = 0: blocked. The robot never moves, each try still spends a step, so the budget
    of 600 runs out: 600 steps, 600 nodes, 601 identical trajectory entries. Only the
    start cell (0, 0) (a wall target, centre 0.25 from two walls) is visited."""
    r = run_room("MF", square(0.25, 0.25, 6), "wall")
    assert r["steps"] == 600
    assert r["nodes"] == 600
    assert r["trajectory"] == [(0.25, 0.25, 6)] * 601
    assert r["visited"] == 1 and r["targets"] == 28
    assert r["visited_cells"] == [[0, 0]]


def test_blocked_move_back():
    """MB from (0.25, 1.75) heading 0 has candidate (-0.05, 1.75): blocked, step spent."""
    r = run_room("MB", square(0.25, 1.75, 0), "wall", budget=3)
    assert r["steps"] == 3
    assert r["trajectory"] == [(0.25, 1.75, 0)] * 4


def test_heading_wraps_around():
    """TL from heading 11 gives 0; TR from heading 0 gives 11."""
    assert headings(run_room("TL", square(heading=11), "wall", budget=1)) == [11, 0]
    assert headings(run_room("TR", square(heading=0), "wall", budget=1)) == [0, 11]


def test_turning_forever_spends_the_budget():
    """TL alone turns in place: 600 steps, 600 nodes, headings k mod 12. The start cell
    (2, 3) (centre 1.25 from the nearest wall) is no wall target, so nothing is visited for
    wall following; for coverage the start cell counts (1 of 64)."""
    r = run_room("TL", square(), "wall")
    assert r["steps"] == 600 and r["nodes"] == 600
    assert headings(r) == [k % 12 for k in range(601)]
    assert r["visited"] == 0 and r["targets"] == 28
    r = run_room("TL", square(), "coverage")
    assert r["visited"] == 1 and r["targets"] == 64
    assert r["visited_cells"] == [[2, 3]]


# --------------------------------------------------------------------------------------
# Visits, end of a room
# --------------------------------------------------------------------------------------


def test_visits_along_a_row():
    """MF from (0.25, 0.25) heading 0 visits x = 0.25 + 0.3k: cells 0,1,1,2,2,3,4,4,5,5,6,7
    for k = 0..11 (never within 0.05 of a cell edge); at x = 3.55 the candidate 3.85 is
    0.15 from x = 4, blocked, until the budget ends. All 8 cells of row 0 are visited:
    8 of 64 for coverage, 8 of 28 for wall following."""
    r = run_room("MF", square(0.25, 0.25, 0), "coverage")
    assert r["steps"] == 600
    assert r["visited"] == 8 and r["targets"] == 64
    assert r["visited_cells"] == [[i, 0] for i in range(8)]
    assert r["trajectory"][11][0] == pytest.approx(3.55, abs=1e-12)
    assert r["trajectory"][12] == r["trajectory"][11] == r["trajectory"][600]
    r = run_room("MF", square(0.25, 0.25, 0), "wall")
    assert r["visited"] == 8 and r["targets"] == 28


def test_room_ends_when_all_targets_visited():
    """In the 3-cell corridor, MF from (0.25, 0.25) heading 0 reaches x = 0.55 (cell 1),
    0.85 (cell 1), 1.15 (cell 2): all 3 targets visited after 3 steps, then it stops."""
    r = run_room("MF", room(CORRIDOR_WALLS, 0.25, 0.25, 0), "coverage")
    assert r["steps"] == 3 and r["nodes"] == 3
    assert r["visited"] == 3 and r["targets"] == 3
    assert len(r["trajectory"]) == 4


def test_interrupted_evaluation_finishes_its_walk():
    """(PROGN2 MF MF) in the corridor: evaluation 1 moves to 0.55 then 0.85; evaluation 2
    moves to 1.15, which visits the last target and ends the room; its second MF is still
    walked (counted) but does nothing. Steps 3, nodes 3 + 3 = 6, final x ~ 1.15."""
    r = run_room("(PROGN2 MF MF)", room(CORRIDOR_WALLS, 0.25, 0.25, 0), "coverage")
    assert r["steps"] == 3 and r["nodes"] == 6
    assert len(r["trajectory"]) == 4
    assert r["trajectory"][-1][0] == pytest.approx(1.15, abs=1e-12)


def test_budget_end_mid_walk():
    """(PROGN2 MF (PROGN2 TL S00)) with B = 1: MF spends the budget; TL and S00 are still
    walked, TL does nothing. Nodes 5 (PROGN2, MF, PROGN2, TL, S00), steps 1, heading 0."""
    r = run_room("(PROGN2 MF (PROGN2 TL S00))", square(), "wall", budget=1)
    assert r["steps"] == 1 and r["nodes"] == 5
    assert r["trajectory"] == [(1.25, 1.75, 0), (1.55, 1.75, 0)]


def test_start_cell_visited_at_time_zero_ends_room():
    """A single-cell room: its one target is the start cell, visited at time 0, so the room
    ends at once: no evaluation, 0 steps, 0 nodes, 1 of 1 visited."""
    for behaviour in ("coverage", "wall"):
        r = run_room("MF", room(CELL_WALLS, 0.25, 0.25, 0), behaviour)
        assert r["steps"] == 0 and r["nodes"] == 0
        assert r["visited"] == 1 and r["targets"] == 1
        assert r["visited_cells"] == [[0, 0]]
        assert r["trajectory"] == [(0.25, 0.25, 0)]


def test_inert_program_ends_at_once():
    """S00 performs no action in a whole evaluation, so the room ends after it: 0 steps,
    1 node. The start cell (0, 0) is a wall target, visited at time 0."""
    r = run_room("S00", square(0.25, 0.25, 0), "wall")
    assert r["steps"] == 0 and r["nodes"] == 1
    assert r["visited"] == 1 and r["targets"] == 28
    r = run_room("(PROGN2 S00 (IFLTE S01 S02 SS S03))", square(), "wall")
    assert r["steps"] == 0 and r["nodes"] == 6  # PROGN2 S00 IFLTE S01 S02 + one branch


# --------------------------------------------------------------------------------------
# IFLTE laziness and node counting
# --------------------------------------------------------------------------------------


def test_iflte_evaluates_only_the_taken_branch():
    """From (1.25, 1.75) heading 0, S00 = 2.75 and S06 = 1.25. (IFLTE S00 S06 MF TL):
    2.75 <= 1.25 fails, so TL only (heading 1, no move). (IFLTE S06 S00 MF TL): MF only
    (x 1.55, heading 0). B = 1; either way 4 nodes (IFLTE, a, b, one branch)."""
    r = run_room("(IFLTE S00 S06 MF TL)", square(), "wall", budget=1)
    assert r["trajectory"] == [(1.25, 1.75, 0), (1.25, 1.75, 1)]
    assert r["nodes"] == 4 and r["steps"] == 1
    r = run_room("(IFLTE S06 S00 MF TL)", square(), "wall", budget=1)
    assert r["trajectory"] == [(1.25, 1.75, 0), (1.55, 1.75, 0)]
    assert r["nodes"] == 4 and r["steps"] == 1


def test_iflte_untaken_motor_branch_does_not_act():
    """(IFLTE S00 S06 MF TL) with B = 3: every evaluation takes one branch and performs
    exactly one action, so 3 evaluations, 3 steps and 12 nodes. From heading 0: S00 2.75 >
    S06 1.25 -> TL (h 1); h 1: S00 = 2.75/c ~ 3.18 > S06 (dir 7) = 1.25/c ~ 1.44 -> TL
    (h 2); h 2: S00 = 2.25/c ~ 2.60 > S06 (dir 8) = 1.75/c ~ 2.02 -> TL (h 3)."""
    r = run_room("(IFLTE S00 S06 MF TL)", square(), "wall", budget=3)
    assert headings(r) == [0, 1, 2, 3]
    assert r["nodes"] == 12 and r["steps"] == 3


# --------------------------------------------------------------------------------------
# Wall memory (IMEM1)
# --------------------------------------------------------------------------------------


def test_imem1_true_after_marking():
    """(IMEM1 TR TL) from (0.25, 1.75) heading 6 with B = 3. Evaluation 1: the memory is
    empty (time 0 marks nothing), so TL (h 7). After it, readings <= 0.7 are dir 6 (0.25),
    dirs 5, 7 (0.25/c ~ 0.289) and dirs 4, 8 (0.5); the points just short of the hits,
    x ~ 1e-6 and y ~ 1.75, 1.894, 1.606, 2.183, 1.317, mark cells (0, 3), (0, 4), (0, 2).
    Evaluation 2: S00 (dir 7) points into (0, 3): known, TR (h 6). Evaluation 3: S00
    (dir 6) points into (0, 3): TR (h 5). Nodes 2 per evaluation."""
    r = run_room("(IMEM1 TR TL)", square(0.25, 1.75, 6), "wall", budget=3)
    assert headings(r) == [6, 7, 6, 5]
    assert r["nodes"] == 6
    run = RoomRun("(IMEM1 TR TL)", square(0.25, 1.75, 6), "wall", OracleWorld(budget=3))
    assert run.wall_memory == set()  # nothing is marked at time 0
    run.run()
    assert run.wall_memory == {(0, 2), (0, 3), (0, 4)}


def test_imem1_false_when_wall_beyond_range():
    """(IMEM1 TR TL) from (0.75, 1.75) heading 6: the nearest readings are 0.75 (dir 6),
    0.75/c ~ 0.866 (dirs 5, 7) and 1.5 (dirs 4, 8), all > r + g = 0.7, so nothing is ever
    marked and the robot keeps turning left: headings 6, 7, 8, 9."""
    run = RoomRun("(IMEM1 TR TL)", square(0.75, 1.75, 6), "wall", OracleWorld(budget=3))
    r = run.run()
    assert headings(r) == [6, 7, 8, 9]
    assert run.wall_memory == set()


def test_imem1_ray_that_met_no_wall_is_unknown():
    """With no_hit_reading = 0.5 (<= r + g), in the square without its right wall, from
    (3.25, 1.75) heading 0: dirs 11, 0, 1 meet no wall and read 0.5, every real hit is
    farther than 0.7. A ray that met no wall marks nothing and is unknown for IMEM1, so
    (IMEM1 TR TL) turns left twice: headings 0, 1, 2 (a reading-based memory would have
    marked (7, 3) through dir 1 and turned right back to 0)."""
    open_room = room(SQUARE_WALLS[:1] + SQUARE_WALLS[2:], 3.25, 1.75, 0)
    world = OracleWorld(budget=2, no_hit_reading=0.5)
    run = RoomRun("(IMEM1 TR TL)", open_room, "coverage", world)
    r = run.run()
    assert headings(r) == [0, 1, 2]
    assert run.wall_memory == set()


# --------------------------------------------------------------------------------------
# Action memory (IMEM2)
# --------------------------------------------------------------------------------------


def test_imem2_true_and_false():
    """(IMEM2 TL TR TL) from (1.25, 1.75) heading 0, turning in one cell with B = 3:
    evaluation 1, no TL recorded yet -> TL (h 1); then TL is recorded for the cell ->
    TR (h 0), TR (h 11). Nodes: IMEM2 + one branch = 2 per evaluation, 6 in all (the first
    argument TL is neither performed nor counted)."""
    r = run_room("(IMEM2 TL TR TL)", square(), "wall", budget=3)
    assert headings(r) == [0, 1, 0, 11]
    assert r["nodes"] == 6 and r["steps"] == 3


def test_imem2_records_against_the_starting_cell():
    """(IMEM2 MF TL MF) from (0.25, 1.75) heading 0, B = 3: evaluation 1 in cell (0, 3),
    no MF there -> MF to x 0.55 (cell (1, 3)); MF is recorded for (0, 3), not (1, 3), so
    evaluation 2 moves again to 0.85 (still cell (1, 3)), recorded for (1, 3); evaluation 3
    finds it -> TL."""
    r = run_room("(IMEM2 MF TL MF)", square(0.25, 1.75, 0), "wall", budget=3)
    xs = [x for x, _, _ in r["trajectory"]]
    assert xs == pytest.approx([0.25, 0.55, 0.85, 0.85], abs=1e-12)
    assert headings(r) == [0, 0, 0, 1]
    assert r["nodes"] == 6


def test_imem2_records_blocked_moves():
    """(IMEM2 MF TL MF) from (0.25, 0.25) heading 6: the MF is blocked but still recorded
    for cell (0, 0), so evaluation 2 turns left."""
    r = run_room("(IMEM2 MF TL MF)", square(0.25, 0.25, 6), "wall", budget=2)
    assert r["trajectory"] == [(0.25, 0.25, 6), (0.25, 0.25, 6), (0.25, 0.25, 7)]


def test_imem2_first_argument_not_entered():
    """(IMEM2 MF S00 S01): the MF is not executed (no step, so the program is inert) and
    not counted: 2 nodes (IMEM2 and S01), 0 steps."""
    r = run_room("(IMEM2 MF S00 S01)", square(), "wall")
    assert r["steps"] == 0 and r["nodes"] == 2
    assert r["trajectory"] == [(1.25, 1.75, 0)]


# --------------------------------------------------------------------------------------
# Grid, links, targets
# --------------------------------------------------------------------------------------


def test_square_room_targets():
    """The square has an 8 x 8 grid from (0, 0); every centre is >= 0.25 from the walls, so
    all 64 cells are free, linked and reachable: 64 coverage targets. Wall targets are
    the centres at most r + g = 0.7 from a wall: only those 0.25 from a wall (the next ring
    is 0.75 away), i.e. the outer ring of 64 - 36 = 28 cells."""
    wall = room_targets(square(), "wall")
    cover = room_targets(square(), "coverage")
    assert (wall["xmin"], wall["ymin"], wall["ncols"], wall["nrows"]) == (0, 0, 8, 8)
    assert len(wall["free"]) == 64 and len(wall["reachable"]) == 64
    ring = {(i, j) for i in range(8) for j in range(8) if i in (0, 7) or j in (0, 7)}
    assert wall["targets"] == ring and len(ring) == 28
    assert len(cover["targets"]) == 64


def test_thin_wall_crossing_a_link_cuts_it():
    """A 1 x 0.5 box split by a thin wall (0.5, 0)-(0.5, 0.5). Both centres are 0.25 from
    it (free), and every end-point distance is 0.25 >= r, but the link (0.25, 0.25)-
    (0.75, 0.25) and the wall each have their end points strictly on opposite sides of
    the other's line: distance 0, no link. Only the start cell is reachable, so the
    single coverage target is visited at time 0."""
    walls = BOX_1X05 + [[0.5, 0, 0.5, 0.5]]
    t = room_targets(room(walls, 0.25, 0.25, 0), "coverage")
    assert t["free"] == {(0, 0), (1, 0)}
    assert t["reachable"] == {(0, 0)} and t["targets"] == {(0, 0)}
    r = run_room("MF", room(walls, 0.25, 0.25, 0), "coverage")
    assert r["steps"] == 0 and r["visited"] == 1


def test_wall_tip_near_a_link():
    """A stub (0.5, 0)-(0.5, 0.1) in the 1 x 0.5 box: the centres are ~0.29 from it (free),
    but its tip is 0.15 < r from the link at y = 0.25: no link. A stub up to y = 0.04
    leaves 0.21 >= r: linked, both cells reachable."""
    t = room_targets(room(BOX_1X05 + [[0.5, 0, 0.5, 0.1]], 0.25, 0.25, 0), "coverage")
    assert t["free"] == {(0, 0), (1, 0)} and t["reachable"] == {(0, 0)}
    t = room_targets(room(BOX_1X05 + [[0.5, 0, 0.5, 0.04]], 0.25, 0.25, 0), "coverage")
    assert t["reachable"] == {(0, 0), (1, 0)}


# --------------------------------------------------------------------------------------
# Score over rooms
# --------------------------------------------------------------------------------------


def test_score_over_two_rooms():
    """MF for coverage in the corridor (3 of 3 in 3 steps) and in the square from
    (0.25, 0.25) heading 0 (8 of 64 in 600 steps): score = 100 * 11 / 67, steps 603,
    nodes 603; each room's memories start empty."""
    rooms = [room(CORRIDOR_WALLS, 0.25, 0.25, 0), square(0.25, 0.25, 0)]
    r = run_rooms("MF", rooms, "coverage")
    assert r["score"] == 100 * 11 / 67
    assert (r["visited"], r["targets"], r["steps"], r["nodes"]) == (11, 67, 603, 603)
    assert [x["visited"] for x in r["rooms"]] == [3, 8]
    assert [x["steps"] for x in r["rooms"]] == [3, 600]
