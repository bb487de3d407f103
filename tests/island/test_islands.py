"""Islands over real Zenoh on loopback: real island processes, real sessions, no mocks."""

from __future__ import annotations

import os
import signal
import threading
import time

import msgpack
import numpy as np
import pytest
import zenoh

from islandgp.common.program import parse
from islandgp.common.settings import JobSpec
from islandgp.island.archipelago import Archipelago
from islandgp.island.local_processes import free_ports
from islandgp.wire.keys import key
from islandgp.wire.session import ZenohSettings, open_session

ROOMS = "rect-01,doors-04"


def spec(**kw) -> JobSpec:
    base = {
        "rooms": ROOMS,
        "islands": 3,
        "population": 30,
        "generations": 10,
        "seed": 4,
        "checkpoint_every": 2,
        "migration": {"interval": 2, "fraction": 0.1},
    }
    migration = {**base["migration"], **kw.pop("migration", {})}
    return JobSpec(**{**base, **kw, "migration": migration})


def run_job(tmp_path, s: JobSpec, name="run", timeout=180, **kw) -> Archipelago:
    arch = Archipelago(s, tmp_path / name, watch_migrants=True, **kw)
    try:
        arch.start()
        assert arch.wait(timeout=timeout), "the job did not finish in time"
    finally:
        arch.close()
    return arch


def records(arch: Archipelago) -> list[dict]:
    return arch.migrations()


def test_fully_connected_islands_hear_every_other_and_migrants_enter(tmp_path):
    """Fully connected: each island applies batches from every other island, and the best
    program of each applied batch is in the receiver's population right after that point.
    Sync mode, so that what is heard does not hang on how the cores are shared: async, an
    island that runs ahead may finish before a starved neighbour sends anything."""
    s = spec(islands=3, generations=10, migration={"mode": "sync"})
    arch = run_job(tmp_path, s)
    assert all(arch.status[i].state == "finished" for i in range(3))
    rows = records(arch)
    for d in range(3):
        sources = {r["source"] for r in rows if r["destination"] == d}
        assert sources == {0, 1, 2} - {d}
    from islandgp.common.gp.checkpoint import decode_checkpoint

    checked = 0
    for r in rows:
        batch = arch.batches[(r["source"], r["generation"])]
        assert r["count"] == len(batch.programs) == 3  # 10% of 30
        cp = arch.all_checkpoints[(r["destination"], r["applied_generation"])]
        population = {p.tobytes() for p in decode_checkpoint(cp.state)["population"]}
        assert batch.programs[0] in population
        checked += 1
    assert checked >= 6


def test_ring_islands_hear_only_their_neighbour(tmp_path):
    """Ring topology: island d applies batches only from island d - 1 (mod n), one at each
    migration point (sync, so the test does not hang on how the cores are shared)."""
    arch = run_job(tmp_path, spec(islands=4, migration={"topology": "ring", "mode": "sync"}))
    rows = records(arch)
    for d in range(4):
        heard = sorted((r["source"], r["generation"]) for r in rows if r["destination"] == d)
        assert heard == [((d - 1) % 4, g) for g in (2, 4, 6, 8, 10)]


def test_a_ring_island_is_sent_only_its_senders_batches():
    """With a ring topology an island subscribes to its sender's key alone, so Zenoh never
    delivers it the other islands' batches (the router's fan-out is one per batch, not
    N - 1); a fully connected island still hears every island."""
    from islandgp.island.runner import IslandRunner
    from islandgp.rooms.learning import grids_for

    (port,) = free_ports(1)
    ep = f"tcp/127.0.0.1:{port}"
    ring = spec(islands=5, migration={"topology": "ring"})
    full = spec(islands=5)
    grids = grids_for(ring)
    with (
        open_session(ZenohSettings(mode="peer", listen=[ep])) as mine,
        open_session(ZenohSettings(mode="peer", connect=[ep])) as others,
    ):
        r = IslandRunner(ring, 2, mine, "jr", grids)
        f = IslandRunner(full, 2, mine, "jr", grids)
        delivered: dict = {r: [], f: []}  # the key of every sample Zenoh hands each island
        for runner in (r, f):
            runner._accept = lambda sample, got=delivered[runner]: got.append(  # type: ignore[method-assign]
                int(str(sample.key_expr).rsplit("/", 1)[1])
            )
        r._declare()
        f._declare()
        try:
            assert [str(s.key_expr) for s in r.subs] == [key("jr", "migrants", 1)]
            time.sleep(1.0)  # the subscriptions reach the other session
            for src in (0, 1, 3, 4):
                others.put(key("jr", "migrants", src), msgpack.packb({"src": src}))
            time.sleep(1.0)
            assert sorted(delivered[r]) == [1]
            assert sorted(delivered[f]) == [0, 1, 3, 4]
        finally:
            r._undeclare()
            f._undeclare()


def test_sync_mode_is_bit_identical(tmp_path):
    """Synchronous mode, the default: a seeded 3-island run gives identical results twice."""
    s = spec(islands=3, generations=8)
    assert s.migration.mode == "sync"

    # Clock readings differ between runs, and so does `batches_in`: it counts the batches
    # received by the time of a report, and a neighbour that is ahead may already have
    # sent the next migration point's batch. What was applied (`applied`, `migrants_in`)
    # and everything evolved must be identical.
    transport = ("seconds", "sent_at", "migration_seconds", "batches_in")

    def result(arch):
        hist = {
            i: [{k: v for k, v in h.items() if k not in transport} for h in arch.island_history(i)]
            for i in range(3)
        }
        migs = [
            {k: v for k, v in r.items() if k not in ("sent_at", "applied_at")}
            for r in arch.migrations()
        ]
        return hist, migs, arch.best()

    a = result(run_job(tmp_path, s, "a"))
    b = result(run_job(tmp_path, s, "b"))
    assert a == b
    # every island got exactly one batch from each other island at each migration point
    assert len(a[1]) == 3 * 2 * (8 // 2)


def wait_for_generation(arch: Archipelago, island: int, generation: int, timeout=120):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        arch.poll(0.05)
        last = arch.latest(island)
        if last is not None and last.generation >= generation:
            return
    raise AssertionError(f"island {island} never reached generation {generation}")


def test_stopped_island_does_not_stall_the_others(tmp_path):
    """Asynchronous mode: with one island frozen by SIGSTOP the others still finish."""
    s = spec(islands=3, generations=30, population=40, migration={"mode": "async"})
    arch = Archipelago(s, tmp_path / "run")
    try:
        arch.start()
        wait_for_generation(arch, 2, 2)
        os.kill(arch.procs[2].pid, signal.SIGSTOP)
        frozen_at = arch.latest(2).generation
        deadline = time.monotonic() + 120
        while not all(arch._final_seen(i) for i in (0, 1)):
            assert time.monotonic() < deadline, "islands 0 and 1 stalled"
            arch.poll(0.1)
        assert arch.latest(2).generation == frozen_at < 30
        for i in (0, 1):
            assert arch.status[i].state == "finished"
            assert sorted(arch.reports[i]) == list(range(31))
        os.kill(arch.procs[2].pid, signal.SIGCONT)
        assert arch.wait(timeout=120)
        assert arch.status[2].state == "finished"
    finally:
        os.kill(arch.procs[2].pid, signal.SIGCONT) if arch.procs[2].poll() is None else None
        arch.close()


@pytest.mark.parametrize("mode", ["async", "sync"])
def test_killed_island_does_not_stop_the_others(tmp_path, mode):
    """After SIGKILL of one island the others finish every generation: in sync mode too,
    where they stop waiting for it when its presence token goes (long before the
    sync_timeout of 600 s)."""
    s = spec(islands=3, generations=30, population=40, migration={"mode": mode})
    assert s.migration.sync_timeout == 600
    arch = Archipelago(s, tmp_path / "run")
    try:
        arch.start()
        wait_for_generation(arch, 1, 2)
        arch.procs[1].kill()
        assert arch.wait(timeout=120)
    finally:
        arch.close()
    for i in (0, 2):
        assert arch.status[i].state == "finished"
        assert sorted(arch.reports[i]) == list(range(31))
    assert arch.procs[1].returncode == -signal.SIGKILL
    best = arch.best()
    assert best is not None and best.island in (0, 1, 2)


def test_liveliness_token_vanishes_soon_after_sigkill(tmp_path):
    """The island's liveliness token is deleted within a few seconds of SIGKILL."""
    s = spec(islands=2, generations=200, population=40)
    arch = Archipelago(s, tmp_path / "run")
    events: list[tuple[str, str, float]] = []
    try:
        arch.start()
        sub = arch.session.liveliness().declare_subscriber(
            key(arch.job, "islands", "*"),
            lambda smp: events.append((str(smp.key_expr), str(smp.kind), time.monotonic())),
            history=True,
        )
        try:
            wait_for_generation(arch, 0, 1)
            deadline = time.monotonic() + 10
            while not any(e[0].endswith("/0") and "PUT" in e[1] for e in events):
                assert time.monotonic() < deadline
                time.sleep(0.01)
            killed = time.monotonic()
            arch.procs[0].kill()
            while not any(e[0].endswith("/0") and "DELETE" in e[1] for e in events):
                assert time.monotonic() < killed + 10, "token still there 10 s after SIGKILL"
                time.sleep(0.005)
            gone = next(e[2] for e in events if e[0].endswith("/0") and "DELETE" in e[1])
            print(f"liveliness DELETE seen {1000 * (gone - killed):.1f} ms after SIGKILL")
            assert gone - killed < 5.0
        finally:
            sub.undeclare()
    finally:
        arch.close()


def hostile_payloads(job: str, source: int) -> dict[str, tuple[str, bytes]]:
    """(key suffix, payload) for each kind of bad batch, claiming to come from `source`."""
    good = {
        "job": job,
        "source": source,
        "generation": 2,
        "sent_at": 0.0,
        "settings_hash": "x",
        "programs": [parse("MF").tobytes()],
        "scores": [1.0],
        "steps": [1],
    }

    def pack(**over):
        return msgpack.packb({"v": 1, "type": "migrants", **good, **over}, use_bin_type=True)

    return {
        "garbage": (f"{source}", b"\xc1\xff not msgpack at all"),
        "version": (f"{source}", msgpack.packb({"v": 99, "type": "migrants", **good})),
        "oversized": (f"{source}", pack(programs=[b"\x0d" * 9_000_000], scores=[1.0], steps=[1])),
        "program": (f"{source}", pack(programs=[bytes([20, 0, 13, 13])])),  # IMEM2 S00 MF MF
        "job": (f"{source}", pack(job="another-job")),
        "schema": (f"{source}", pack(scores="high")),
        "source": ("evil", pack()),
    }


@pytest.mark.slow  # a long end-to-end run: make verify (CI runs it too)
def test_hostile_batches_are_dropped_and_counted(tmp_path):
    """Batches without the job key's proof are refused (`auth`); batches that carry it
    (an island of the job gone wrong) are still checked: garbage bytes, a wrong version,
    an oversized batch, an invalid program, another job, a bad shape and a false sender
    are each dropped and counted. Sync migration (the default): the flood takes no place
    from an honest batch, so no island waits out its sync timeout, and the job ends
    with exactly the result of the same run without the flood. (Before, a flood pushed
    honest batches out of the subscriber's ring, and the island waited for them.)"""
    ports = free_ports(1)
    router = f"tcp/127.0.0.1:{ports[0]}"
    s = spec(islands=2, generations=40, population=40, migration={"sync_timeout": 30})
    with open_session(ZenohSettings(mode="router", listen=[router])) as attacker:
        arch = Archipelago(s, tmp_path / "run", connect=[router])
        stop = threading.Event()
        try:
            arch.start()
            insider = arch.credentials[0]  # holds the job key, as every island of the job
            bad = [p for src in (0, 1) for p in hostile_payloads(arch.job, src).values()]
            bad += [(suffix, insider.sign_migrants(payload)) for suffix, payload in bad]

            def attack():
                pubs = {}
                while not stop.is_set():
                    for suffix, payload in bad:
                        if suffix not in pubs:
                            pubs[suffix] = attacker.declare_publisher(
                                key(arch.job, "migrants", suffix),
                                congestion_control=zenoh.CongestionControl.BLOCK,
                            )
                        pubs[suffix].put(payload)
                    time.sleep(0.05)
                for p in pubs.values():
                    p.undeclare()

            thread = threading.Thread(target=attack)
            thread.start()
            try:
                assert arch.wait(timeout=180)
            finally:
                stop.set()
                thread.join()
        finally:
            arch.close()
    for i in range(2):
        assert arch.status[i].state == "finished"
        assert sorted(arch.reports[i]) == list(range(41))
        rejected = arch.latest(i).rejected
        for reason in ("auth", "garbage", "version", "oversized", "program", "job", "schema"):
            assert rejected.get(reason, 0) >= 1, (i, reason, rejected)
        assert rejected.get("source", 0) >= 1, (i, rejected)
        assert "sync_timeout" not in rejected, (i, rejected)
    assert arch.best() == run_job(tmp_path, s, "quiet").best()


def test_two_jobs_on_one_network_do_not_mix(tmp_path):
    """Two jobs at once on one Zenoh network exchange no migrants: each island gets
    exactly its own job's batches and refuses nothing."""
    ports = free_ports(1)
    router = f"tcp/127.0.0.1:{ports[0]}"
    a = spec(islands=2, generations=8, migration={"mode": "sync"})
    b = spec(islands=2, generations=8, seed=5, migration={"mode": "sync"})
    with open_session(ZenohSettings(mode="router", listen=[router])):
        arch_a = Archipelago(a, tmp_path / "a", job="job-a", connect=[router], watch_migrants=True)
        arch_b = Archipelago(b, tmp_path / "b", job="job-b", connect=[router], watch_migrants=True)
        try:
            arch_a.start()
            arch_b.start()
            assert arch_a.wait(timeout=180) and arch_b.wait(timeout=180)
        finally:
            arch_a.close()
            arch_b.close()
    for arch in (arch_a, arch_b):
        for i in range(2):
            last = arch.latest(i)
            assert last.batches_in == 8 // 2 and last.migrants_in == 3 * (8 // 2)
            assert last.rejected == {} and last.dropped == 0
        assert {(r["source"], r["generation"]) for r in arch.migrations()} <= set(arch.batches)
    assert np.all([b.job == "job-a" for b in arch_a.batches.values()])


def test_islands_that_fail_at_start_report_their_cause_to_the_caller(tmp_path):
    """A behaviour registered only in the script is unknown to the island processes: they
    fail at start. run_archipelago raises IslandsFailed naming the cause (not a result
    whose best is None), and islands.json carries it from the islands' logs."""
    import json
    import subprocess
    import sys

    script = tmp_path / "middle.py"
    script.write_text(
        "import islandgp as ig\n"
        "@ig.register_behaviour('middle')\n"
        "def middle(grid):\n"
        "    return grid.targets('coverage')\n"
        "spec = ig.JobSpec(behaviour='middle', rooms='rect-01', islands=2, population=10,\n"
        "                  generations=1, migration={'start_timeout': 5})\n"
        "try:\n"
        "    ig.run_archipelago(spec, 'run')\n"
        "except ig.IslandsFailed as exc:\n"
        "    print('failed:', exc)\n"
    )
    proc = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.startswith("failed: no island reported a generation"), proc.stdout
    assert "island 0: exited 2" in proc.stdout and "middle" in proc.stdout, proc.stdout
    islands = json.loads((tmp_path / "run" / "islands.json").read_text())["islands"]
    for island in islands:
        assert island["state"] == "failed" and "middle" in island["error"], island
