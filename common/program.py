"""Programs as flat prefix arrays: one int8 opcode per node, children follow their parent.

A subtree is a contiguous slice found by counting arities, so crossover is a slice swap.
This module holds the primitive set, the text form (parse and print) and the structural
checks (arity, depth, IMEM2's motor argument) used everywhere a program enters.
"""

from __future__ import annotations

import numpy as np

from islandgp.common.errors import ProgramError
from islandgp.common.jit import jit

# --- the primitive set ---------------------------------------------------------------------
# The spec's robot has S00..S11. A robot of more sensors (docs/robot-world.md, robot
# settings) reads S12..S31, whose opcodes follow IMEM2 so that every program of the
# spec's robot keeps its encoding (checkpoints, the wire).
MAX_SENSORS = 32
SENSORS = tuple(f"S{k:02d}" for k in range(12))
MORE_SENSORS = tuple(f"S{k:02d}" for k in range(12, MAX_SENSORS))
NAMES = (
    *SENSORS,
    "SS",
    "MF",
    "MB",
    "TL",
    "TR",
    "PROGN2",
    "IFLTE",
    "IMEM1",
    "IMEM2",
    *MORE_SENSORS,
)
OPCODE = {name: code for code, name in enumerate(NAMES)}
SS = OPCODE["SS"]
MF, MB, TL, TR = OPCODE["MF"], OPCODE["MB"], OPCODE["TL"], OPCODE["TR"]
PROGN2, IFLTE, IMEM1, IMEM2 = OPCODE["PROGN2"], OPCODE["IFLTE"], OPCODE["IMEM1"], OPCODE["IMEM2"]
S12 = OPCODE["S12"]
MOTORS = (MF, MB, TL, TR)
TERMINALS = tuple(range(IMEM2 - 3))  # the spec's robot: S00..S11, SS, MF, MB, TL, TR (17)
ARITY = np.array([0] * len(TERMINALS) + [2, 4, 2, 3] + [0] * len(MORE_SENSORS), dtype=np.int64)
N_OPCODES = len(NAMES)


def sensor_opcode(k: int) -> int:
    """The opcode of terminal Sk (k = 0..31)."""
    return k if k < 12 else S12 + k - 12


def sensor_of(op: int) -> int:
    """The sensor index k of a sensor opcode, or -1 for any other opcode."""
    if op < SS:
        return op
    if op >= S12:
        return op - S12 + 12
    return -1


def terminals_for(sensors: int = 12) -> tuple[int, ...]:
    """The terminals of a robot with `sensors` sensors: S00.., then SS and the motors
    (for 12, exactly `TERMINALS`, so the spec's runs draw the same programs)."""
    return (*(sensor_opcode(k) for k in range(sensors)), SS, *MOTORS)


FUNCTION_SETS = {
    "MEM0": (PROGN2, IFLTE),
    "MEM1": (PROGN2, IFLTE, IMEM1),
    "MEM2": (PROGN2, IFLTE, IMEM2),
    "MEM3": (PROGN2, IFLTE, IMEM1, IMEM2),
}

WHITESPACE = " \t\r\n\f\v"
MAX_TEXT = 1_000_000


# --- structure (compiled; used by GP operators and the evaluator) -------------------------


@jit
def subtree_ends(code):
    """ends[i] = index one past the last node of the subtree rooted at i."""
    n = code.shape[0]
    ends = np.empty(n, dtype=np.int32)
    stack = np.empty(n + 1, dtype=np.int64)  # pending node indexes
    need = np.empty(n + 1, dtype=np.int64)  # children still to see
    sp = 0
    for i in range(n):
        a = ARITY[code[i]]
        if a == 0:
            ends[i] = i + 1
            # close finished parents
            while sp > 0:
                need[sp - 1] -= 1
                if need[sp - 1] == 0:
                    ends[stack[sp - 1]] = i + 1
                    sp -= 1
                else:
                    break
        else:
            stack[sp] = i
            need[sp] = a
            sp += 1
    return ends


@jit
def node_depths(code):
    """depths[i] = number of edges from the root to node i."""
    n = code.shape[0]
    depths = np.empty(n, dtype=np.int32)
    need = np.empty(n + 1, dtype=np.int64)
    level = np.empty(n + 1, dtype=np.int64)
    sp = 0
    for i in range(n):
        d = level[sp - 1] + 1 if sp > 0 else 0
        depths[i] = d
        # consume one child slot of the parent
        if sp > 0:
            need[sp - 1] -= 1
            if need[sp - 1] == 0:
                sp -= 1
        a = ARITY[code[i]]
        if a > 0:
            need[sp] = a
            level[sp] = d
            sp += 1
    return depths


@jit
def tree_depth(code):
    d = 0
    depths = node_depths(code)
    for i in range(depths.shape[0]):
        if depths[i] > d:
            d = depths[i]
    return d


@jit
def _check_prefix(code, n_opcodes):
    """-1 when code is one well-formed tree, else the index of the first bad node (or n)."""
    n = code.shape[0]
    open_slots = 1
    for i in range(n):
        op = code[i]
        if op < 0 or op >= n_opcodes:
            return i
        if open_slots == 0:
            return i  # extra nodes after a complete tree
        open_slots += ARITY[op] - 1
    if open_slots != 0:
        return n
    return -1


def check_program(
    code: np.ndarray,
    *,
    functions: str | None = None,
    max_depth: int | None = None,
    max_nodes: int | None = None,
    sensors: int | None = None,
) -> np.ndarray:
    """Validate an opcode array (from the wire, a checkpoint or an operator).

    `sensors`: the robot's sensor count; a sensor terminal it lacks is an error.
    Raises ProgramError whose offset is the index of the first offending node.
    Returns the array as contiguous int8.
    """
    code = _as_opcodes(np.ascontiguousarray(code))
    if max_nodes is not None and code.shape[0] > max_nodes:
        raise ProgramError(max_nodes, f"program has {code.shape[0]} nodes, more than {max_nodes}")
    bad = _check_prefix(code, N_OPCODES)
    if bad >= 0:
        if bad == code.shape[0]:
            raise ProgramError(bad, "incomplete tree: a function lacks arguments")
        if not 0 <= int(code[bad]) < N_OPCODES:
            raise ProgramError(bad, f"unknown opcode {int(code[bad])}")
        raise ProgramError(bad, "extra nodes after a complete tree")
    _check_typing(code, functions, max_depth)
    if sensors is not None:
        check_sensors(code, sensors)
    return code


def check_sensors(code: np.ndarray, sensors: int) -> None:
    """ProgramError at the first sensor terminal that a robot of `sensors` sensors lacks;
    its offset is the node's index (check_sensors_text gives the character offset)."""
    k = np.where(code < SS, code, np.where(code >= S12, code.astype(np.int64) - S12 + 12, -1))
    bad = np.flatnonzero(k >= sensors)
    if bad.size:
        i = int(bad[0])
        raise ProgramError(
            i, f"{NAMES[code[i]]}: the robot has {sensors} sensors (S00..S{sensors - 1:02d})"
        )


def node_offsets(text: str) -> list[int]:
    """The character offset of each node of a program text, in prefix order (the order
    of `parse(text)`'s opcodes): a terminal's name, a function's '('."""
    offsets, after_open = [], False
    for off, tok in _tokens(text):
        if tok == "(":
            offsets.append(off)
            after_open = True
        elif tok != ")":
            if not after_open:
                offsets.append(off)
            after_open = False
    return offsets


def check_sensors_text(text: str, sensors: int) -> None:
    """check_sensors on a program text: ProgramError at the character offset of the first
    sensor terminal the robot lacks (check_sensors gives a node index)."""
    code = parse(text)
    try:
        check_sensors(code, sensors)
    except ProgramError as exc:
        raise ProgramError(node_offsets(text)[exc.offset], exc.reason, text) from None


def _as_opcodes(code: np.ndarray) -> np.ndarray:
    """A non-empty 1-D int8 array of known opcodes (ProgramError otherwise)."""
    if code.ndim != 1 or code.shape[0] == 0:
        raise ProgramError(0, "a program must be a non-empty 1-D opcode array")
    if code.dtype == np.int8:
        return code
    if not np.issubdtype(code.dtype, np.integer):
        raise ProgramError(0, f"opcodes must be integers, got {code.dtype}")
    if code.min() < 0 or code.max() >= N_OPCODES:
        bad = int(np.flatnonzero((code < 0) | (code >= N_OPCODES))[0])
        raise ProgramError(bad, f"unknown opcode {int(code[bad])}")
    return code.astype(np.int8)


def _check_typing(code: np.ndarray, functions: str | None, max_depth: int | None) -> None:
    """IMEM2's first argument is a motor; functions are in the set; depth is in bounds."""
    for i in np.flatnonzero(code == IMEM2):
        if int(code[i + 1]) not in MOTORS:
            raise ProgramError(int(i) + 1, "the first argument of IMEM2 must be MF, MB, TL or TR")
    if functions is not None:
        allowed = set(FUNCTION_SETS[functions])
        for i in np.flatnonzero((code >= PROGN2) & (code <= IMEM2)):
            if int(code[i]) not in allowed:
                raise ProgramError(int(i), f"{NAMES[code[i]]} is not in function set {functions}")
    if max_depth is not None:
        depth = int(tree_depth(code))
        if depth > max_depth:
            raise ProgramError(0, f"depth {depth} exceeds the maximum {max_depth}")


# --- text form -----------------------------------------------------------------------------


def _tokens(text: str):
    """Yield (offset, token) with token '(' , ')' or a name."""
    i, n = 0, len(text)
    while i < n:
        ch = text[i]
        if ch in WHITESPACE:
            i += 1
        elif ch in "()":
            yield i, ch
            i += 1
        else:
            j = i
            while j < n and text[j] not in WHITESPACE and text[j] not in "()":
                j += 1
            yield i, text[i:j]
            i = j


def parse(text: str) -> np.ndarray:
    """Parse the S-expression text form into an opcode array (see spec: Text form).

    Errors carry the 0-based offset of the first offending character and the reason.
    """
    if not isinstance(text, str):
        raise ProgramError(0, "program text must be a string")
    if len(text) > MAX_TEXT:
        raise ProgramError(MAX_TEXT, f"program text longer than {MAX_TEXT} characters")
    parser = _Parser(text)
    try:
        parser.node()
    except RecursionError:
        raise ProgramError(0, "program nested too deeply to parse") from None
    if parser.pos < len(parser.tokens):
        raise ProgramError(
            parser.tokens[parser.pos][0], "unexpected text after the end of the program"
        )
    return np.array(parser.out, dtype=np.int8)


class _Parser:
    """Recursive descent over the tokens; `out` collects the opcodes in prefix order."""

    def __init__(self, text: str):
        self.text = text
        self.tokens = list(_tokens(text))
        self.out: list[int] = []
        self.pos = 0

    def _end(self, what: str) -> ProgramError:
        return ProgramError(len(self.text), f"unexpected end of text: {what} was expected")

    def node(self) -> None:
        if self.pos >= len(self.tokens):
            raise self._end("a program")
        off, tok = self.tokens[self.pos]
        if tok == ")":
            raise ProgramError(off, "unexpected ')': a program was expected")
        if tok == "(":
            self.pos += 1
            self._function()
        else:
            self._terminal(off, tok)

    def _terminal(self, off: int, tok: str) -> None:
        op = OPCODE.get(tok)
        if op is None:
            raise ProgramError(off, f"unknown name {tok!r}")
        if ARITY[op] > 0:
            raise ProgramError(
                off, f"{tok} takes {ARITY[op]} arguments and must be written ({tok} ...)"
            )
        self.out.append(op)
        self.pos += 1

    def _function(self) -> None:
        """After '(': a function name, its arguments, then ')'."""
        if self.pos >= len(self.tokens):
            raise self._end("a function name")
        noff, name = self.tokens[self.pos]
        if name in "()":
            raise ProgramError(noff, f"a function name was expected after '(', got {name!r}")
        op = OPCODE.get(name)
        if op is None:
            raise ProgramError(noff, f"unknown name {name!r}")
        arity = int(ARITY[op])
        if arity == 0:
            raise ProgramError(
                noff, f"terminal {name} takes no arguments and cannot be written ({name})"
            )
        self.out.append(op)
        self.pos += 1
        for k in range(arity):
            if self.pos < len(self.tokens) and self.tokens[self.pos][1] == ")":
                raise ProgramError(
                    self.tokens[self.pos][0], f"{name} takes {arity} arguments, got {k}"
                )
            if op == IMEM2 and k == 0 and self.pos < len(self.tokens):
                aoff, arg = self.tokens[self.pos]
                if OPCODE.get(arg) not in MOTORS:
                    raise ProgramError(aoff, "the first argument of IMEM2 must be MF, MB, TL or TR")
            self.node()
        if self.pos >= len(self.tokens):
            raise ProgramError(len(self.text), f"missing ')' to close {name}")
        eoff, end = self.tokens[self.pos]
        if end != ")":
            raise ProgramError(eoff, f"{name} takes {arity} arguments, got more")
        self.pos += 1


def to_text(code: np.ndarray) -> str:
    """Print an opcode array in the canonical text form (single spaces, no other space)."""
    parts: list[str] = []
    closes: list[int] = []  # remaining children per open parenthesis
    for op in code.tolist():
        if parts and parts[-1] != "(":
            parts.append(" ")
        name = NAMES[op]
        a = int(ARITY[op])
        if a:
            parts.append("(")
            parts.append(name)
            closes.append(a)
            continue
        parts.append(name)
        while closes:
            closes[-1] -= 1
            if closes[-1]:
                break
            closes.pop()
            parts.append(")")
    return "".join(parts).replace("( ", "(")


def key(code: np.ndarray) -> bytes:
    """The program's encoding, used as a cache key and on the wire."""
    return np.ascontiguousarray(code, dtype=np.int8).tobytes()


def from_key(blob: bytes) -> np.ndarray:
    return np.frombuffer(blob, dtype=np.int8).copy()
