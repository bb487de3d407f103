"""GP operators keep every invariant: well-formed trees, depth limits, IMEM2's motor argument."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import function_sets, rng_from, seeds

from islandgp.common.gp import operators
from islandgp.common.program import (
    ARITY,
    FUNCTION_SETS,
    IMEM2,
    MOTORS,
    PROGN2,
    check_program,
    tree_depth,
)
from islandgp.common.settings import GPSettings


def assert_valid(code, gp: GPSettings):
    """Well-formed, within depth, functions from the set, IMEM2 typed."""
    check_program(code, functions=gp.functions, max_depth=gp.max_depth)
    for i in np.flatnonzero(code == IMEM2):
        assert int(code[i + 1]) in MOTORS


@given(seeds, function_sets, st.integers(0, 7), st.integers(0, 3))
@settings(max_examples=150, deadline=None)
def test_ramped_half_and_half_depths(seed, functions, low, span):
    """Full trees have exactly the ramp's depth, grow trees at most; all depths are used
    (up to the largest initial depth a spec may ask for, 8)."""
    high = min(low + span, 8)
    span = high - low
    gp = GPSettings(functions=functions, init_depth=(low, high))
    pop = operators.init_ramped(rng_from(seed), gp, 4 * (span + 1))
    for k, code in enumerate(pop):
        assert_valid(code, gp)
        want = list(range(low, high + 1))[(k // 2) % (span + 1)]
        depth = int(tree_depth(code))
        if k % 2 == 0:
            assert depth == want
        else:
            assert depth <= want


@given(seeds, function_sets, st.integers(2, 17))
@settings(max_examples=150, deadline=None)
def test_crossover_and_mutation_keep_invariants(seed, functions, max_depth):
    """Offspring stay well-formed, typed and within max_depth over many generations."""
    gp = GPSettings(
        functions=functions,
        max_depth=max_depth,
        init_depth=(2, min(4, max_depth)),
        mutation_depth=min(4, max_depth),
    )
    rng = rng_from(seed)
    pop = operators.init_ramped(rng, gp, 12)
    for _ in range(10):
        nxt = []
        for _ in range(len(pop)):
            a, b = rng.integers(len(pop), size=2)
            child = (
                operators.cx_subtree(rng, pop[a], pop[b], gp)
                if rng.random() < 0.7
                else operators.mut_subtree(rng, pop[a], gp)
            )
            assert_valid(child, gp)
            nxt.append(child)
        pop = nxt


@given(seeds, function_sets, st.floats(0.01, 1.0))
@settings(max_examples=150, deadline=None)
def test_point_mutation_keeps_shape_and_types(seed, functions, node_rate):
    """A point mutant has its parent's shape (same arity at every position), stays in
    the function set with IMEM2 typed, and differs wherever a node had another of its
    kind to become."""
    gp = GPSettings(functions=functions, point_node_rate=node_rate)
    rng = rng_from(seed)
    for parent in operators.init_ramped(rng, gp, 8):
        child = operators.mut_point(rng, parent, gp)
        assert_valid(child, gp)
        assert child.shape == parent.shape
        assert (ARITY[child] == ARITY[parent]).all()
        # every terminal has 16 others, so a tree with a leaf always changes somewhere
        assert (child != parent).any()


def test_point_mutation_changes_about_the_node_rate():
    """With point_node_rate 0.2 about a fifth of a large tree's nodes change."""
    gp = GPSettings(functions="MEM3", point_node_rate=0.2)
    rng = np.random.default_rng(3)
    tree = operators.init_full(rng, "MEM0", 4)  # 341 nodes
    changed = np.mean([(operators.mut_point(rng, tree, gp) != tree).mean() for _ in range(200)])
    # IFLTE has no other 4-argument function, so its 85 nodes never change
    assert abs(changed - 0.2 * 256 / 341) < 0.02


def test_crossover_picks_internal_nodes_ninety_percent():
    """With internal_node_rate 0.9, about 90% of crossover points are internal nodes."""
    gp = GPSettings()
    rng = np.random.default_rng(5)
    tree = operators.init_full(rng, "MEM0", 3)
    internal = 0
    n = 4000
    for _ in range(n):
        point = operators._pick_point(rng, tree, gp.internal_node_rate)
        internal += ARITY[tree[point]] > 0
    assert 0.87 < internal / n < 0.93


def test_points_never_land_on_imem2_motor_argument():
    """No crossover or mutation point is IMEM2's first argument."""
    from islandgp.common.program import parse

    tree = parse("(IMEM2 MF (IMEM2 TL MB TR) (IMEM2 MB MF TL))")
    rng = np.random.default_rng(1)
    slots = {1, 3, 7}
    for rate in (0.0, 0.5, 1.0):
        for _ in range(500):
            assert operators._pick_point(rng, tree, rate) not in slots


def test_function_sets_only_use_their_functions():
    """MEM0 trees have no memory functions; MEM1 no IMEM2; MEM2 no IMEM1."""
    rng = np.random.default_rng(2)
    for name, allowed in FUNCTION_SETS.items():
        gp = GPSettings(functions=name)
        for code in operators.init_ramped(rng, gp, 50):
            assert all(op < PROGN2 or op in allowed for op in code.tolist())


def test_tournament_returns_best_entrant():
    """A tournament winner is the entrant with the best rank; size 1 is uniform choice."""
    rng = np.random.default_rng(3)
    rank = np.arange(100)
    wins = operators.sel_tournament(rng, rank, 7, 2000)
    # the winner of 7 uniform draws from 100 has expected rank about 100/8
    assert 8 < wins.mean() < 17
    wins1 = operators.sel_tournament(rng, rank, 1, 2000)
    assert 40 < wins1.mean() < 60
    full = operators.sel_tournament(rng, rank, 100_000, 1)
    assert full[0] == 0


def test_same_seed_same_programs():
    """Every random draw comes from the explicit generator: same seed, same population."""
    gp = GPSettings()
    a = operators.init_ramped(np.random.default_rng(9), gp, 30)
    b = operators.init_ramped(np.random.default_rng(9), gp, 30)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
