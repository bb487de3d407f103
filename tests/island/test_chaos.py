"""Chaos, seeded (`make verify`): several jobs at once through a router of their own,
while workers are killed and frozen, the coordinator is killed and restarted, a third of
the workers is cut off for 10 s, and an attacker forges messages all along. Every job
ends, every island has generations 0..G exactly once, and every stored report is one that
a real island published (checked against the secrets the coordinator gave out)."""

from __future__ import annotations

import os
import random
import signal
import sqlite3
import subprocess
import threading
import time

import pytest
from cluster import ISLANDGP, Cluster, small_job
from tcp_proxy import TcpProxy

from islandgp.island.local_processes import free_ports, stop_processes
from islandgp.wire.keys import island_key
from islandgp.wire.messages import GenerationMessage, HistoryMessage, StatusMessage
from islandgp.wire.session import ZenohSettings, open_session
from islandgp.wire.trust import TrustError, open_hmac, seal_hmac

pytestmark = pytest.mark.slow
SEED = 20261215
G = 40


def secrets_of(db_path, jobs) -> dict[str, bytes]:
    with sqlite3.connect(db_path) as db:
        rows = db.execute("SELECT aid, secret FROM assignments WHERE aid IS NOT NULL").fetchall()
    return {aid: bytes(s) for aid, s in rows}


def test_jobs_survive_a_seeded_schedule_of_faults_and_forgeries(tmp_path):
    rng = random.Random(SEED)
    (router_port,) = free_ports(1)
    router = f"tcp/127.0.0.1:{router_port}"
    router_log = open(tmp_path / "router.log", "w")  # noqa: SIM115
    router_proc = subprocess.Popen(
        [ISLANDGP, "router", "--listen", router], stdout=router_log, stderr=subprocess.STDOUT
    )
    proxy = TcpProxy(("127.0.0.1", router_port))
    c = Cluster(tmp_path, extra=["--connect", router])
    c.router = router
    seen: list[bytes] = []
    stop = threading.Event()
    try:
        time.sleep(1.0)
        c.start_coordinator()
        c.start_workers(3)  # host A: straight to the router
        c.router = proxy.endpoint
        c.start_workers(3)  # host B: through the proxy that the partition cuts
        c.router = router
        c.wait_workers(6)
        with open_session(ZenohSettings(mode="client", connect=[router])) as observer:
            sub = observer.declare_subscriber(
                "islandgp/*/stats/*", lambda s: seen.append(s.payload.to_bytes())
            )
            jobs = [
                c.submit(
                    small_job(islands=2, generations=G, population=40, seed=k, checkpoint_every=3)
                )
                for k in range(3)
            ]

            def forge():
                pubs = {}
                while not stop.is_set():
                    for job in jobs:
                        for island in (0, 1):
                            for kind, blob in (
                                (
                                    "stats",
                                    GenerationMessage(
                                        job=job,
                                        island=island,
                                        generation=rng.randrange(G + 5),
                                        best_score=100.0,
                                        mean_score=1.0,
                                        median_score=1.0,
                                        best_steps=1,
                                        mean_size=1.0,
                                        max_size=1,
                                        distinct=1,
                                        evaluations=1,
                                        seconds=0.0,
                                        best_program="MF",
                                    ).encode(),
                                ),
                                (
                                    "status",
                                    StatusMessage(job=job, island=island, state="failed").encode(),
                                ),
                            ):
                                key = island_key(job, kind, island)
                                pubs.setdefault(key, observer.declare_publisher(key))
                                pubs[key].put(seal_hmac(os.urandom(32), "0" * 16, blob))
                                pubs[key].put(blob)
                    time.sleep(0.2)
                for p in pubs.values():
                    p.undeclare()

            attacker = threading.Thread(target=forge)
            attacker.start()

            def busy_worker():
                workers = [
                    w
                    for w in c.get("/api/v1/workers").json()["data"]
                    if w["state"] == "busy" and w["alive"]
                ]
                return rng.choice(workers)["id"] if workers else None

            def pid_of(wid):
                return int(wid.split("-")[-3])

            events = []
            t0 = time.monotonic()
            schedule = [(3, "kill"), (6, "freeze"), (11, "restart"), (15, "cut"), (28, "kill")]
            for at, what in schedule:
                time.sleep(max(0.0, t0 + at + rng.uniform(0, 1) - time.monotonic()))
                if what == "kill" and (wid := busy_worker()):
                    os.kill(pid_of(wid), signal.SIGKILL)
                    c.start_workers(1)
                elif what == "freeze" and (wid := busy_worker()):
                    os.kill(pid_of(wid), signal.SIGSTOP)
                    threading.Timer(4.0, os.kill, (pid_of(wid), signal.SIGCONT)).start()
                elif what == "restart":
                    c.kill_coordinator()
                    time.sleep(1.0)
                    c.start_coordinator()
                elif what == "cut":
                    proxy.cut(10.0)
                events.append((round(time.monotonic() - t0, 1), what))
            done = {job: c.wait_job(job, timeout=600) for job in jobs}
            stop.set()
            attacker.join()
            # what the workers still alive kept (reports they sent while cut off, say)
            for r in observer.get("islandgp/*/history/*", timeout=5):
                if r.ok is not None:
                    seen += HistoryMessage.decode(r.ok.payload.to_bytes()).reports
            sub.undeclare()
        keys = secrets_of(c.db, jobs)
        real: dict[tuple, list] = {}
        for blob in seen:
            try:
                m = GenerationMessage.decode(open_hmac(blob, keys).body).model_dump(mode="json")
            except TrustError:
                continue  # a forgery the observer saw too
            real.setdefault((m["job"], m["island"], m["generation"]), []).append(m)
        print("schedule:", events)
        for job in jobs:
            assert done[job]["status"] == "finished", (job, done[job])
            gens = c.get(f"/api/v1/jobs/{job}/generations").json()
            assert sorted((g["island"], g["generation"]) for g in gens) == [
                (i, g) for i in range(2) for g in range(G + 1)
            ], job
            for g in gens:
                assert g in real[(job, g["island"], g["generation"])], (
                    job,
                    g["island"],
                    g["generation"],
                )
            assert done[job]["best"]["program"] != "MF"
        metrics = c.get("/metrics").text
        assert 'islandgp_refused_messages_total{channel="stats",reason="signer"}' in metrics
    finally:
        stop.set()
        proxy.close()
        c.close()
        stop_processes([router_proc])
        router_log.close()
