"""Shared Hypothesis strategies: random valid programs (as text and arrays) and seeds."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from islandgp.common.program import FUNCTION_SETS, MOTORS, NAMES, TERMINALS

FUNCTION_SET_NAMES = sorted(FUNCTION_SETS)
TERMINAL_NAMES = [NAMES[t] for t in TERMINALS]
MOTOR_NAMES = [NAMES[m] for m in MOTORS]
ARITY_BY_NAME = {"PROGN2": 2, "IFLTE": 4, "IMEM1": 2, "IMEM2": 3}

seeds = st.integers(min_value=0, max_value=2**32 - 1)
function_sets = st.sampled_from(FUNCTION_SET_NAMES)


def program_texts(functions: str = "MEM3", max_depth: int = 5) -> st.SearchStrategy[str]:
    """Canonical program texts built independently of the engine's generators."""
    names = [NAMES[f] for f in FUNCTION_SETS[functions]]

    def build(depth: int) -> st.SearchStrategy[str]:
        terminal = st.sampled_from(TERMINAL_NAMES)
        if depth == 0:
            return terminal

        def node(name: str) -> st.SearchStrategy[str]:
            k = ARITY_BY_NAME[name]
            if name == "IMEM2":
                parts = st.tuples(st.sampled_from(MOTOR_NAMES), build(depth - 1), build(depth - 1))
            else:
                parts = st.tuples(*[build(depth - 1)] * k)
            return parts.map(lambda xs, n=name: f"({n} {' '.join(xs)})")

        return st.one_of(terminal, st.sampled_from(names).flatmap(node))

    return build(max_depth)


def rng_from(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)
