"""Programs: the text form parses and prints back identically; errors give offset and reason."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from strategies import function_sets, program_texts

from islandgp.common.errors import ProgramError
from islandgp.common.program import (
    FUNCTION_SETS,
    IMEM2,
    OPCODE,
    PROGN2,
    check_program,
    node_depths,
    parse,
    subtree_ends,
    to_text,
    tree_depth,
)


@given(program_texts(max_depth=6))
@settings(max_examples=300, deadline=None)
def test_text_round_trips(text):
    """Printing a parsed program gives the same text back, and parsing that gives the same array."""
    code = parse(text)
    assert to_text(code) == text
    assert np.array_equal(parse(to_text(code)), code)


def test_lone_terminal_is_bare_and_depth_zero():
    """A lone terminal is written bare and has depth 0."""
    code = parse("MF")
    assert to_text(code) == "MF" and tree_depth(code) == 0


def test_spec_example_prints_canonically():
    """The spec's example prints with single spaces and no other white space."""
    text = "(IFLTE S00 SS (PROGN2 MF TL) (IMEM2 MF TR MF))"
    assert to_text(parse(text)) == text


@pytest.mark.parametrize(
    "messy",
    [
        " (PROGN2\tMF\nTL) ",
        "(PROGN2(PROGN2 MF TL)MF)",
        "\r\n(IFLTE\fS00\vSS MF TL)\n",
    ],
)
def test_white_space_accepted_around_items(messy):
    """White space (space, tab, CR, LF, FF, VT) is accepted around any item."""
    again = to_text(parse(messy))
    assert parse(again).tolist() == parse(messy).tolist()
    assert "\t" not in again and "\n" not in again and "  " not in again


@pytest.mark.parametrize(
    "text, offset, reason",
    [
        ("FOO", 0, "unknown name"),
        ("(PROGN2 MF XX)", 11, "unknown name"),
        ("(MF)", 1, "terminal MF"),
        ("(PROGN2 MF)", 10, "takes 2 arguments, got 1"),
        ("(IFLTE S00 SS MF)", 16, "takes 4 arguments, got 3"),
        ("(PROGN2 MF TL TR)", 14, "got more"),
        ("(IMEM2 S00 MF TL)", 7, "first argument of IMEM2"),
        ("(IMEM2 (PROGN2 MF TL) MF TL)", 7, "first argument of IMEM2"),
        ("(PROGN2 MF TL", 13, "missing ')'"),
        ("", 0, "unexpected end"),
        (")", 0, "unexpected ')'"),
        ("MF TL", 3, "after the end"),
        ("PROGN2", 0, "must be written"),
        ("()", 1, "function name was expected"),
        ("(progn2 MF TL)", 1, "unknown name"),
    ],
)
def test_parse_errors_give_offset_and_reason(text, offset, reason):
    """Each parse error names the 0-based offset of the first offending character and why."""
    with pytest.raises(ProgramError) as info:
        parse(text)
    assert info.value.offset == offset, str(info.value)
    assert reason in info.value.reason
    assert isinstance(info.value, ValueError)


def test_deeply_nested_text_is_an_error_not_a_crash():
    """A hostile, absurdly deep program gives a ProgramError, not a RecursionError."""
    text = "(PROGN2 " * 50_000 + "MF" + " MF)" * 50_000
    with pytest.raises(ProgramError):
        parse(text)


def test_structure_helpers():
    """Subtree ends and node depths follow arities in prefix order."""
    code = parse("(IFLTE S00 SS (PROGN2 MF TL) (IMEM2 MF TR MF))")
    assert subtree_ends(code).tolist() == [10, 2, 3, 6, 5, 6, 10, 8, 9, 10]
    assert node_depths(code).tolist() == [0, 1, 1, 1, 2, 2, 1, 2, 2, 2]
    assert tree_depth(code) == 2


def test_full_depth_4_ifelte_tree_has_341_nodes():
    """Depth counts edges: a full depth-4 tree of IFLTE nodes has 341 nodes."""

    def full(d):
        return "S00" if d == 0 else "(IFLTE " + " ".join([full(d - 1)] * 4) + ")"

    code = parse(full(4))
    assert code.shape[0] == 341 and tree_depth(code) == 4


@pytest.mark.parametrize(
    "array, offset, reason",
    [
        ([], 0, "non-empty"),
        ([99], 0, "unknown opcode"),
        ([OPCODE["PROGN2"], OPCODE["MF"]], 2, "incomplete"),
        ([OPCODE["MF"], OPCODE["TL"]], 1, "extra nodes"),
        ([IMEM2, OPCODE["S00"], OPCODE["MF"], OPCODE["TL"]], 1, "IMEM2"),
    ],
)
def test_array_validation(array, offset, reason):
    """Arrays from the wire are checked: opcodes, arity, IMEM2 typing."""
    with pytest.raises(ProgramError) as info:
        check_program(np.array(array, dtype=np.int8))
    assert info.value.offset == offset and reason in info.value.reason


@given(program_texts(max_depth=4), function_sets)
@settings(max_examples=100, deadline=None)
def test_function_set_and_depth_limits_are_checked(text, functions):
    """check_program refuses functions outside the set and trees deeper than the limit."""
    code = parse(text)
    used = set(code.tolist())
    allowed = set(FUNCTION_SETS[functions])
    ok_set = all(op < PROGN2 or op in allowed for op in used)
    if ok_set:
        check_program(code, functions=functions)
    else:
        with pytest.raises(ProgramError):
            check_program(code, functions=functions)
    depth = int(tree_depth(code))
    if depth > 0:
        with pytest.raises(ProgramError, match="exceeds"):
            check_program(code, max_depth=depth - 1)
    check_program(code, max_depth=depth)
