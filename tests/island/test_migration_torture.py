"""Every combination of topology, selection, replacement and mode, run for real.

Islands run as threads of this process on one real Zenoh session (so 54 jobs fit in
the test budget); each checks population size, score consistency and the migration
log's invariants. Also here: scores from a batch with another settings hash are not
trusted.
"""

from __future__ import annotations

import itertools
import threading
import time

import numpy as np
import pytest

from islandgp.common.gp.evolution import Evolution
from islandgp.common.migration import replacements, selections, senders, topologies
from islandgp.common.program import parse, to_text
from islandgp.common.settings import JobSpec
from islandgp.island.runner import IslandRunner, IslandSummary, settings_hash
from islandgp.rooms.learning import grids_for
from islandgp.wire.keys import key
from islandgp.wire.messages import MigrantBatch
from islandgp.wire.session import ZenohSettings, open_session

COMBOS = list(
    itertools.product(
        topologies.names(), selections.names(), replacements.names(), ("async", "sync")
    )
)


@pytest.fixture(scope="module")
def session():
    with open_session(ZenohSettings(mode="peer", listen=["tcp/127.0.0.1:0"])) as s:
        yield s


@pytest.fixture(scope="module")
def grids():
    return grids_for(JobSpec(rooms="rect-01"))


def run_threads(
    spec: JobSpec, session, grids, job: str, kinds: dict[int, type[IslandRunner]] | None = None
) -> list[IslandRunner]:
    """Run the job's islands as threads (island i of `kinds[i]`, else IslandRunner) and
    check that every one finished."""
    kinds = kinds or {}
    runners = [
        kinds.get(i, IslandRunner)(spec, i, session, job, grids) for i in range(spec.islands)
    ]
    results: dict[int, object] = {}

    def go(r: IslandRunner):
        try:
            results[r.island] = r.run()
        except BaseException as exc:  # reported below
            results[r.island] = exc

    threads = [threading.Thread(target=go, args=(r,)) for r in runners]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    for r in runners:
        res = results.get(r.island)
        assert isinstance(res, IslandSummary) and res.state == "finished", res
        r.summary = res
    return runners


def test_every_combination_keeps_its_invariants(session, grids):
    """Every combination (54 built in, more with plugins): sizes stay, stored scores are
    true scores, and the migration log only holds batches from accepted senders, at
    migration points, of the right size."""
    assert len(COMBOS) >= 3 * 3 * 3 * 2
    applied_async = 0
    for topology, selection, replacement, mode in COMBOS:
        spec = JobSpec(
            rooms="rect-01",
            islands=3,
            population=16,
            generations=4,
            seed=2,
            migration={
                "topology": topology,
                "selection": selection,
                "replacement": replacement,
                "mode": mode,
                "interval": 2,
                "fraction": 0.2,
                "k": 1,
                "sync_timeout": 20,
            },
        )
        job = f"torture-{topology}-{selection}-{replacement}-{mode}"
        runners = run_threads(spec, session, grids, job)
        applied_async += mode == "async" and any(r.migrants_in for r in runners)
        k = spec.migration.emigrant_count(spec.population)
        for r in runners:
            state = r.summary.final_state
            assert len(state.population) == spec.population, job
            assert state.generation == spec.generations
            scores, steps, _ = Evolution(spec.run_settings(), grids).evaluator.fitness(
                state.population
            )
            assert np.array_equal(scores, state.scores), job
            assert np.array_equal(steps, state.steps), job
            accepted = senders(topology, r.island, 3, 1, spec.seed)
            recs = [a.model_dump() for h in r.history for a in h.applied]
            for rec in recs:
                assert rec["destination"] == r.island
                assert rec["source"] in accepted, (job, rec)
                assert rec["count"] == k
                assert rec["applied_generation"] % 2 == 0
                assert rec["sent_at"] <= rec["applied_at"]
            if mode == "sync":
                for point in (2, 4):
                    got = sorted(
                        rec["source"] for rec in recs if rec["applied_generation"] == point
                    )
                    assert got == sorted(accepted), (job, point, got)
                    assert all(rec["generation"] == rec["applied_generation"] for rec in recs)
            assert r.summary.rejected == {}, job
            assert sum(rec["count"] for rec in recs) == r.migrants_in
    assert applied_async >= 5, "async runs should usually see some migrants"


def test_immigrant_scores_are_never_trusted(session, grids):
    """A batch's scores are its sender's claim: the receiving island scores immigrants
    itself, whether the batch's settings hash is another world's or its own (a peer
    that holds the job key claims 99.5 for a poor program: it gets its true score)."""
    spec = JobSpec(
        rooms="rect-01",
        islands=2,
        population=20,
        generations=2,
        seed=3,
        migration={"interval": 2, "start_timeout": 20},
    )
    real = Evolution(spec.run_settings(), grids).evaluator
    texts = {
        "other": "(PROGN2 MF (IFLTE S00 S03 TL TR))",
        "same": "(PROGN2 MB (IFLTE S00 S03 TR TL))",
    }
    true_scores = {n: float(real.fitness([parse(t)])[0][0]) for n, t in texts.items()}
    found = {}
    for name, hash_ in (("other", "not-our-world"), ("same", settings_hash(spec, grids))):
        job = f"trust-{name}"
        batch = MigrantBatch(
            job=job,
            source=1,
            generation=2,
            sent_at=time.time(),
            settings_hash=hash_,
            programs=[parse(texts[name]).tobytes()],
            scores=[99.5],
            steps=[1],
        )
        pub = session.declare_publisher(key(job, "migrants", 1))
        stop = threading.Event()

        def spam(pub=pub, batch=batch, stop=stop):
            while not stop.is_set():
                pub.put(batch.encode())
                time.sleep(0.01)

        t = threading.Thread(target=spam)
        t.start()
        runner = IslandRunner(spec, 0, session, job, grids)
        out = {}
        island0 = threading.Thread(target=lambda r=runner, o=out: o.update(summary=r.run()))
        try:
            island0.start()
            time.sleep(0.3)  # island 0 is subscribed and waits for island 1 to be present
            token = session.liveliness().declare_token(key(job, "islands", 1))
            island0.join(timeout=60)
            token.undeclare()
        finally:
            stop.set()
            t.join()
            pub.undeclare()
        state = out["summary"].final_state
        idx = [i for i, p in enumerate(state.population) if to_text(p) == texts[name]]
        assert idx, f"{name}: the immigrant is not in the population"
        found[name] = float(state.scores[idx[0]])
    assert found["other"] == true_scores["other"] != 99.5
    assert found["same"] == true_scores["same"] != 99.5


class SlowChecker(IslandRunner):
    """An island whose batch check takes a second, as on a loaded machine: its Zenoh
    thread hands it a neighbour's batch well after the neighbour's token has ended."""

    def _on_batch(self, sample) -> None:
        time.sleep(1.0)
        super()._on_batch(sample)


def test_a_sync_island_applies_the_last_batch_of_a_neighbour_that_finished(session, grids):
    """The last migration point is the last generation: a neighbour sends its batch and
    ends its token at once. The end arrives first; the batch still counts."""
    spec = JobSpec(
        rooms="rect-01",
        islands=2,
        population=16,
        generations=2,
        seed=3,
        migration={"mode": "sync", "interval": 2, "fraction": 0.2, "sync_timeout": 30},
    )
    runners = run_threads(spec, session, grids, "torture-slow-check", {0: SlowChecker})
    applied = [a for h in runners[0].history for a in h.applied]
    assert [(a.source, a.applied_generation) for a in applied] == [(1, 2)]
    assert runners[0].sync_timeouts == 0
