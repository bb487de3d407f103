"""Scale smoke: a 50-island fully connected job of tiny populations, on one coordinator
and 50 worker processes on this machine, finishes with every generation of every island
stored, and migrants flowed between many pairs of islands. (`benchmarks/scale.py`
measures what such jobs cost at 5, 20 and 50 islands.)"""

from __future__ import annotations

import os
import sqlite3
import subprocess

import pytest
from cluster import ISLANDGP, Cluster, environ_ok, small_job

from islandgp.island.local_processes import free_ports, stop_processes

pytestmark = [
    pytest.mark.slow,  # 50 worker processes take about 3 minutes to start on 2 cores
    pytest.mark.skipif(not environ_ok(), reason="the islandgp command is not installed"),
]
ISLANDS = 50
G = 6


def test_fifty_fully_connected_islands_finish_on_one_machine(tmp_path):
    """50 islands x 10 programs, migration every 2 generations to every other island."""
    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        c.start_workers(
            ISLANDS, env={**os.environ, "NUMBA_NUM_THREADS": "1"}, extra=["--threads", "1"]
        )
        c.wait_workers(ISLANDS, timeout=900)
        job = c.submit(
            small_job(
                islands=ISLANDS,
                population=10,
                generations=G,
                checkpoint_every=2,
                migration={"interval": 2, "fraction": 0.1, "topology": "fully_connected"},
            )
        )
        done = c.wait_job(job, timeout=300)
    finally:
        c.close()
    assert done["status"] == "finished", done
    with sqlite3.connect(c.db) as db:
        stored = db.execute(
            "SELECT island, generation FROM generations WHERE job = ? ORDER BY 1, 2", (job,)
        ).fetchall()
        pairs = db.execute(
            "SELECT DISTINCT source, destination FROM migrations WHERE job = ?", (job,)
        ).fetchall()
    assert stored == [(i, g) for i in range(ISLANDS) for g in range(G + 1)]
    # every island took migrants in, and the batches crossed many of the 2,450 pairs
    assert {d for _, d in pairs} == set(range(ISLANDS)), pairs
    assert len(pairs) >= ISLANDS * (ISLANDS - 1) // 4, len(pairs)


def test_workers_behind_a_second_router_take_part(tmp_path):
    """A router mesh: the coordinator's router, and an edge router connected to it (as a
    machine or rack would run one for its workers). Two workers on each; a 4-island fully
    connected job finishes, and migrants crossed between the islands of the two routers
    both ways. The central router then holds one link per edge router, not per slot."""
    c = Cluster(tmp_path)
    (edge_port,) = free_ports(1)
    edge = f"tcp/127.0.0.1:{edge_port}"
    router = None
    try:
        c.start_coordinator()
        central = c.router
        router = subprocess.Popen(
            [ISLANDGP, "router", "--mode", "router", "--listen", edge, "--connect", central],
            stdout=c._log("edge-router"),
            stderr=subprocess.STDOUT,
        )
        for i in range(2):  # two on the coordinator's router
            c.start_workers(1, extra=["--id", f"central-{i}"])
        c.router = edge
        for i in range(2):  # two behind the edge router
            c.start_workers(1, extra=["--id", f"edge-{i}"])
        c.router = central
        c.wait_workers(4, timeout=300)
        job = c.submit(small_job(islands=4, generations=8, checkpoint_every=2))
        done = c.wait_job(job, timeout=300)
        assignments = c.get(f"/api/v1/jobs/{job}", headers=c.headers()).json()["islands"]
    finally:
        c.close()
        if router is not None:
            stop_processes([router])
    assert done["status"] == "finished", done
    behind = {a["island"] for a in assignments if (a["worker"] or "").startswith("edge-")}
    assert behind and len(behind) < 4, (behind, assignments)
    with sqlite3.connect(c.db) as db:
        pairs = set(
            db.execute("SELECT DISTINCT source, destination FROM migrations WHERE job = ?", (job,))
        )
    across = {(s, d) for s, d in pairs if (s in behind) != (d in behind)}
    assert any(s in behind for s, _ in across) and any(d in behind for _, d in across), pairs
