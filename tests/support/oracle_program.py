"""The oracle's reading of the program text form (/work/shared/spec/robot-world.md):
terminals, functions and their arities, and a recursive-descent parser to nested tuples.
Part of the test oracle (`oracle`), and like it independent of the project's code."""

from __future__ import annotations

SENSORS = tuple(f"S{k:02d}" for k in range(32))  # S00 .. S31 (a robot has the first n)
MOTORS = ("MF", "MB", "TL", "TR")
TERMINALS = SENSORS + ("SS",) + MOTORS
FUNCTIONS = {"PROGN2": 2, "IFLTE": 4, "IMEM1": 2, "IMEM2": 3}

WHITESPACE = " \t\r\n\f\v"


# --------------------------------------------------------------------------------------
# Program text form
# --------------------------------------------------------------------------------------


class OracleParseError(ValueError):
    """A bad program text; `offset` is the 0-based offset of the offending character."""

    def __init__(self, offset, reason):
        super().__init__(f"at offset {offset}: {reason}")
        self.offset = offset
        self.reason = reason


def _tokenize(text):
    """Split into tokens (kind, value, offset); kind is '(', ')' or 'name'."""
    tokens = []
    i = 0
    n = len(text)
    while i < n:
        ch = text[i]
        if ch in WHITESPACE:
            i += 1
        elif ch == "(" or ch == ")":
            tokens.append((ch, ch, i))
            i += 1
        else:
            start = i
            while i < n and text[i] not in WHITESPACE and text[i] not in "()":
                i += 1
            tokens.append(("name", text[start:i], start))
    return tokens


def parse_program(text):
    """Parse the S-expression text form into a tree of nested tuples.

    Every node is a tuple whose first item is its name and whose other items are its
    children: a terminal is `("MF",)`, a function is e.g. `("PROGN2", ("MF",), ("TL",))`.
    IMEM2's first child is the motor terminal's node, e.g. `("IMEM2", ("MF",), a, b)`;
    it is never evaluated. Raises OracleParseError (a ValueError) on bad input.
    """
    if not isinstance(text, str):
        raise TypeError("program text must be a str")
    tokens = _tokenize(text)
    if not tokens:
        raise OracleParseError(len(text), "empty program")
    position = [0]  # index of the next token

    def parse_node():
        if position[0] >= len(tokens):
            raise OracleParseError(len(text), "unexpected end of program")
        kind, value, offset = tokens[position[0]]
        if kind == ")":
            raise OracleParseError(offset, "unexpected ')'")
        if kind == "name":
            position[0] += 1
            if value in TERMINALS:
                return (value,)
            if value in FUNCTIONS:
                raise OracleParseError(offset, f"function {value} must be written in (...)")
            raise OracleParseError(offset, f"unknown name {value!r}")
        # kind == "(": a function application
        position[0] += 1
        if position[0] >= len(tokens):
            raise OracleParseError(len(text), "unexpected end of program after '('")
        kind, name, name_offset = tokens[position[0]]
        if kind != "name":
            raise OracleParseError(name_offset, "expected a function name after '('")
        if name in TERMINALS:
            raise OracleParseError(name_offset, f"terminal {name} cannot be applied")
        if name not in FUNCTIONS:
            raise OracleParseError(name_offset, f"unknown name {name!r}")
        position[0] += 1
        arity = FUNCTIONS[name]
        children = []
        while True:
            if position[0] >= len(tokens):
                raise OracleParseError(len(text), f"unclosed '(' of {name}")
            kind, value, offset = tokens[position[0]]
            if kind == ")":
                if len(children) < arity:
                    raise OracleParseError(
                        offset, f"{name} needs {arity} arguments, got {len(children)}"
                    )
                position[0] += 1
                break
            if len(children) == arity:
                raise OracleParseError(offset, f"{name} takes {arity} arguments, got more")
            if name == "IMEM2" and not children and not (kind == "name" and value in MOTORS):
                raise OracleParseError(
                    offset, "the first argument of IMEM2 must be a motor terminal"
                )
            children.append(parse_node())
        return (name, *children)

    tree = parse_node()
    if position[0] != len(tokens):
        raise OracleParseError(tokens[position[0]][2], "text after the end of the program")
    return tree


def format_program(tree):
    """Print a tree in the canonical text form (single spaces, nothing else)."""
    if len(tree) == 1:
        return tree[0]
    return "(" + " ".join([tree[0]] + [format_program(child) for child in tree[1:]]) + ")"
