"""GP operators on flat prefix arrays, by family: `init_*`, `cx_*`, `mut_*`, `sel_*`.

Every random draw comes from the explicit `numpy.random.Generator` passed in. Every
operator keeps IMEM2's first argument a motor terminal (no crossover or mutation point
is ever placed there, and generated IMEM2 nodes get a motor) and keeps depth within
`max_depth` (an offspring that would exceed it is replaced by a copy of its parent, as
in Koza's subtree crossover).
"""

from __future__ import annotations

import numpy as np

from islandgp.common.program import (
    ARITY,
    FUNCTION_SETS,
    IMEM2,
    MOTORS,
    TERMINALS,
    node_depths,
    subtree_ends,
    tree_depth,
)
from islandgp.common.settings import GPSettings

_MOTORS = np.array(MOTORS, dtype=np.int8)
_TERMINALS = np.array(TERMINALS, dtype=np.int8)


def _terminal_array(terminals: tuple[int, ...] | None) -> np.ndarray:
    """The terminals to draw from: the spec's robot's by default, else a robot's
    (`program.terminals_for`), in that order."""
    return _TERMINALS if terminals is None else np.array(terminals, dtype=np.int8)


def _gen_tree(
    rng: np.random.Generator,
    functions: tuple[int, ...],
    depth: int,
    full: bool,
    function_rate: float,
    terminals: tuple[int, ...] | None = None,
) -> np.ndarray:
    """A random tree of depth at most `depth` (exactly `depth` for full trees)."""
    funcs = np.array(functions, dtype=np.int8)
    _TERMINALS = _terminal_array(terminals)
    out: list[int] = []
    pending = [0]  # depths of the slots still to fill, last first
    while pending:
        d = pending.pop()
        if d >= depth:
            op = int(_TERMINALS[rng.integers(len(_TERMINALS))])
        elif full or rng.random() < function_rate:
            op = int(funcs[rng.integers(len(funcs))])
        else:
            op = int(_TERMINALS[rng.integers(len(_TERMINALS))])
        out.append(op)
        a = int(ARITY[op])
        if op == IMEM2:
            out.append(int(_MOTORS[rng.integers(len(_MOTORS))]))
            pending.extend([d + 1] * (a - 1))
        else:
            pending.extend([d + 1] * a)
    return np.array(out, dtype=np.int8)


def init_full(
    rng: np.random.Generator,
    functions: str,
    depth: int,
    terminals: tuple[int, ...] | None = None,
) -> np.ndarray:
    return _gen_tree(rng, FUNCTION_SETS[functions], depth, True, 1.0, terminals)


def init_grow(
    rng: np.random.Generator,
    functions: str,
    depth: int,
    function_rate: float = 0.5,
    terminals: tuple[int, ...] | None = None,
) -> np.ndarray:
    return _gen_tree(rng, FUNCTION_SETS[functions], depth, False, function_rate, terminals)


def init_ramped(
    rng: np.random.Generator,
    gp: GPSettings,
    count: int,
    terminals: tuple[int, ...] | None = None,
) -> list[np.ndarray]:
    """Ramped half-and-half: depths cycle over gp.init_depth, methods alternate full/grow.
    `terminals`: a robot's terminal set (default: the spec's robot's)."""
    low, high = gp.init_depth
    depths = list(range(low, high + 1))
    out = []
    for k in range(count):
        depth = depths[(k // 2) % len(depths)]
        if k % 2 == 0:
            out.append(init_full(rng, gp.functions, depth, terminals))
        else:
            out.append(init_grow(rng, gp.functions, depth, gp.grow_function_rate, terminals))
    return out


def _motor_slots(code: np.ndarray) -> np.ndarray:
    """True at IMEM2's first-argument positions (never a crossover or mutation point)."""
    slots = np.zeros(code.shape[0], dtype=np.bool_)
    idx = np.flatnonzero(code == IMEM2)
    slots[idx + 1] = True
    return slots


def _pick_point(rng: np.random.Generator, code: np.ndarray, internal_rate: float) -> int:
    """A node index: an internal node with probability internal_rate (if any), else a leaf."""
    allowed = ~_motor_slots(code)
    internal = (ARITY[code] > 0) & allowed
    leaves = (ARITY[code] == 0) & allowed
    pool = internal if internal.any() and rng.random() < internal_rate else leaves
    choices = np.flatnonzero(pool)
    return int(choices[rng.integers(len(choices))])


def _replace(code: np.ndarray, point: int, end: int, donor: np.ndarray) -> np.ndarray:
    return np.concatenate([code[:point], donor, code[end:]])


def cx_subtree(
    rng: np.random.Generator, parent1: np.ndarray, parent2: np.ndarray, gp: GPSettings
) -> np.ndarray:
    """Subtree crossover: a subtree of parent2 replaces one of parent1 (one child).

    Points are internal nodes with probability gp.internal_node_rate. A child deeper
    than gp.max_depth is discarded and parent1 returned unchanged.
    """
    p1 = _pick_point(rng, parent1, gp.internal_node_rate)
    p2 = _pick_point(rng, parent2, gp.internal_node_rate)
    e1 = int(subtree_ends(parent1)[p1])
    e2 = int(subtree_ends(parent2)[p2])
    donor = parent2[p2:e2]
    depth_at = int(node_depths(parent1)[p1])
    if depth_at + int(tree_depth(donor)) > gp.max_depth:
        return parent1.copy()
    return _replace(parent1, p1, e1, donor)


def mut_subtree(
    rng: np.random.Generator,
    parent: np.ndarray,
    gp: GPSettings,
    terminals: tuple[int, ...] | None = None,
) -> np.ndarray:
    """Subtree mutation: a random node's subtree is replaced by a new grow tree.

    The new subtree's depth is at most gp.mutation_depth and never takes the whole
    tree past gp.max_depth.
    """
    allowed = np.flatnonzero(~_motor_slots(parent))
    point = int(allowed[rng.integers(len(allowed))])
    end = int(subtree_ends(parent)[point])
    room = gp.max_depth - int(node_depths(parent)[point])
    depth = min(gp.mutation_depth, room)
    donor = init_grow(rng, gp.functions, depth, gp.grow_function_rate, terminals)
    return _replace(parent, point, end, donor)


def mut_point(
    rng: np.random.Generator,
    parent: np.ndarray,
    gp: GPSettings,
    terminals: tuple[int, ...] | None = None,
) -> np.ndarray:
    """Point mutation: each node changes with probability gp.point_node_rate (at least
    one node that can change does) into another node of the same arity: a terminal into
    another terminal (IMEM2's first argument into another motor), a function into
    another of the function set with as many arguments (a node with no other of its
    kind stays). Shape and size stay."""
    child = parent.copy()
    slots = _motor_slots(child)
    leaves = _terminal_array(terminals)
    funcs = np.array(FUNCTION_SETS[gp.functions], dtype=np.int8)
    kinds = [
        _MOTORS if slots[i] else leaves if ARITY[op] == 0 else funcs[ARITY[funcs] == ARITY[op]]
        for i, op in enumerate(child)
    ]
    changeable = np.array([k.shape[0] > 1 for k in kinds], dtype=np.bool_)
    hit = (rng.random(child.shape[0]) < gp.point_node_rate) & changeable
    if changeable.any():
        choices = np.flatnonzero(changeable)
        hit[choices[rng.integers(choices.shape[0])]] = True
    for i in np.flatnonzero(hit):
        others = kinds[i][kinds[i] != child[i]]
        child[i] = others[rng.integers(others.shape[0])]
    return child


def sel_tournament(rng: np.random.Generator, rank: np.ndarray, size: int, count: int) -> np.ndarray:
    """`count` tournament winners; rank[i] is i's place (0 = best), so a winner is the
    entrant with the smallest rank."""
    entrants = rng.integers(rank.shape[0], size=(count, size))
    best = np.argmin(rank[entrants], axis=1)
    return entrants[np.arange(count), best]


def lexicase_epsilons(cases: np.ndarray) -> np.ndarray:
    """Each case's epsilon: the median absolute deviation of the population's values."""
    median = np.median(cases, axis=0)
    return np.median(np.abs(cases - median), axis=0)


def sel_lexicase(rng: np.random.Generator, cases: np.ndarray, count: int) -> np.ndarray:
    """`count` epsilon-lexicase winners over `cases` (P programs x C cases, higher is
    better): for each winner the cases are taken in a fresh random order, and each keeps
    the candidates within that case's epsilon (`lexicase_epsilons`) of the best among
    them; the winner is drawn uniformly from those left."""
    n, c = cases.shape
    eps = lexicase_epsilons(cases)
    winners = np.empty(count, dtype=np.int64)
    everyone = np.arange(n)
    for w in range(count):
        pool = everyone
        for case in rng.permutation(c):
            values = cases[pool, case]
            pool = pool[values >= values.max() - eps[case]]
            if pool.shape[0] == 1:
                break
        winners[w] = pool[rng.integers(pool.shape[0])]
    return winners
