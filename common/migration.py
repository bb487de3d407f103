"""Migration policies: topology, emigrant selection and immigrant replacement.

Small, pure, swappable functions in three public registries (as pagmo's topology,
s_policy and r_policy) that plugins add to (see `islandgp.common.registry`). Random
draws come from a generator seeded from (job seed, island, generation, purpose), so
migration never disturbs the evolution's own random stream and a synchronous run stays
reproducible.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from islandgp.common.ranking import rank_order
from islandgp.common.registry import Registry

Topology = Callable[[int, int, int, int], frozenset[int]]
Selection = Callable[[np.random.Generator, np.ndarray, np.ndarray, int, int], np.ndarray]
Replacement = Callable[[np.random.Generator, np.ndarray, np.ndarray, int, int, int], np.ndarray]

topologies: Registry[Topology] = Registry("topology")
selections: Registry[Selection] = Registry("emigrant selection")
replacements: Registry[Replacement] = Registry("immigrant replacement")

# --- topologies: which senders an island accepts ------------------------------------------


@topologies.register("fully_connected")
def topo_fully_connected(island: int, islands: int, k: int, seed: int) -> frozenset[int]:
    """Every other island."""
    return frozenset(j for j in range(islands) if j != island)


@topologies.register("ring")
def topo_ring(island: int, islands: int, k: int, seed: int) -> frozenset[int]:
    """Only the previous island on the ring (i - 1 mod n) sends to island i."""
    return frozenset() if islands < 2 else frozenset({(island - 1) % islands})


@topologies.register("random_k")
def topo_random_k(island: int, islands: int, k: int, seed: int) -> frozenset[int]:
    """k other islands drawn once per job from (seed, island)."""
    others = [j for j in range(islands) if j != island]
    rng = np.random.default_rng([seed, island, 0x70])
    pick: Sequence[int] = (
        rng.choice(len(others), size=min(k, len(others)), replace=False).tolist() if others else []
    )
    return frozenset(others[int(i)] for i in pick)


def senders(topology: str, island: int, islands: int, k: int, seed: int) -> frozenset[int]:
    """The islands whose batches `island` accepts."""
    found = topologies.get(topology)(island, islands, k, seed)
    if not all(isinstance(j, int) and 0 <= j < islands and j != island for j in found):
        raise ValueError(
            f"topology {topology!r} gave island {island} senders {sorted(found)}, "
            f"not other islands of 0..{islands - 1}"
        )
    return frozenset(found)


def receivers(topology: str, island: int, islands: int, k: int, seed: int) -> frozenset[int]:
    """The islands that accept batches from `island`."""
    return frozenset(j for j in range(islands) if island in senders(topology, j, islands, k, seed))


# --- emigrant selection -------------------------------------------------------------------


@selections.register("best")
def sel_best(rng, scores, steps, k: int, tournament: int) -> np.ndarray:
    """The k best (score, then fewer steps)."""
    return rank_order(scores, steps)[:k]


@selections.register("tournament")
def sel_tournament(rng, scores, steps, k: int, tournament: int) -> np.ndarray:
    """k distinct winners of tournaments of the GP tournament size."""
    order = rank_order(scores, steps)
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    chosen: list[int] = []
    taken = np.zeros(len(order), dtype=np.bool_)
    while len(chosen) < k:
        entrants = rng.integers(len(order), size=tournament)
        win = int(entrants[np.argmin(rank[entrants])])
        if not taken[win]:
            taken[win] = True
            chosen.append(win)
    return np.array(chosen, dtype=np.int64)


@selections.register("random")
def sel_random(rng, scores, steps, k: int, tournament: int) -> np.ndarray:
    """k distinct programs at random."""
    return rng.choice(len(scores), size=k, replace=False)


# --- immigrant replacement ----------------------------------------------------------------


def _candidates(scores, steps, protect: int) -> np.ndarray:
    """Indexes that may be replaced: all but the `protect` best (the elites)."""
    return rank_order(scores, steps)[protect:]


@replacements.register("worst")
def rep_worst(rng, scores, steps, k: int, protect: int, tournament: int) -> np.ndarray:
    """The k worst."""
    return _candidates(scores, steps, protect)[::-1][:k]


@replacements.register("random")
def rep_random(rng, scores, steps, k: int, protect: int, tournament: int) -> np.ndarray:
    """k distinct non-elite programs at random."""
    cand = _candidates(scores, steps, protect)
    return cand[rng.choice(len(cand), size=k, replace=False)]


@replacements.register("tournament_worst")
def rep_tournament_worst(rng, scores, steps, k: int, protect: int, tournament: int) -> np.ndarray:
    """k distinct losers of inverse tournaments among the non-elites."""
    cand = _candidates(scores, steps, protect)  # best first
    chosen: list[int] = []
    taken = np.zeros(len(cand), dtype=np.bool_)
    while len(chosen) < k:
        entrants = rng.integers(len(cand), size=tournament)
        lose = int(entrants.max())  # the highest position in best-first order is the worst
        if not taken[lose]:
            taken[lose] = True
            chosen.append(int(cand[lose]))
    return np.array(chosen, dtype=np.int64)


def migration_rng(seed: int, island: int, generation: int, purpose: int) -> np.random.Generator:
    """A generator for one migration decision, independent of the evolution stream."""
    return np.random.Generator(
        np.random.PCG64(np.random.SeedSequence([seed, island, generation, purpose]))
    )
