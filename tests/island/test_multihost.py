"""Many machines, tested: a router, a coordinator and three hosts of workers, each in a
network namespace of its own on a private LAN (see `netns.py`), with Zenoh
authentication on (every process leaves loopback), over a slow and lossy network.

The network: every machine but the router reaches the router through a proxy on its own
uplink (`lossy_proxy.py`; this kernel has no netem) that adds 25 ms each way and loses
1% of TCP segments, which for a TCP stream means a 200 ms stall of everything behind the
lost segment (a retransmission), never a broken stream. Host to host (a migrant batch:
island -> router -> island) is then 50 ms each way, and so is host to coordinator.

A 6-island job runs to completion with migration between hosts; one host is cut off for
10 s (its cable pulled: `ip link set eth0 down`) mid-job, its islands are resumed
elsewhere from their checkpoints, and the job still ends with every generation of every
island stored. Measured and printed (and written to test-artifacts/multihost.json):
migration latency, publish to receipt (a tap on the coordinator's machine, across two
uplinks) and publish to apply (the stored migration log); ingest, reports stored per
second and the lag from a report's sending to its storage.

Skips, saying why, where network namespaces cannot be made (not root, no `ip`, or `ip
netns add` refused). About 80-100 s on the 2 loaded cores it was written on.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import sqlite3
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import httpx
import numpy as np
import pytest
from cluster import ISLANDGP
from netns import Lan, LanError, unavailable

from islandgp.island.local_processes import stop_processes

pytestmark = pytest.mark.slow

TESTS = Path(__file__).resolve().parents[1] / "support"  # the proxies and the tap
ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts"
HOSTS = 3
WORKERS_PER_HOST = 3  # 9 slots for 6 islands: the other hosts can take a cut host's
ISLANDS = 6
G = 500
DELAY = 0.025  # seconds each way on each uplink
LOSS = 0.01  # share of TCP segments lost (each costs a 200 ms stall)
CUT_AT = 20  # generation every island has reached when the host is cut
CUT_SECONDS = 10.0
ZENOH_PORT, HTTP_PORT = 7447, 8080
PRESENCE = re.compile(r"(?P<at>\S+ \S+) INFO \S+: worker (?P<worker>\S+) (?P<what>gone|connected)$")


@pytest.fixture
def lan():
    reason = unavailable()
    if reason:
        pytest.skip(reason)
    try:
        net = Lan()
    except (LanError, OSError) as exc:
        pytest.skip(f"cannot make network namespaces here: {exc}")
    try:
        yield net
    finally:
        net.close()


class Api:
    """The coordinator's REST API, through a Unix socket that a forwarder inside the
    coordinator's namespace serves (the test itself stays in the root namespace)."""

    def __init__(self, sock: Path, token: str):
        self.http = httpx.Client(
            transport=httpx.HTTPTransport(uds=str(sock)),
            base_url="http://coordinator",
            timeout=30,
            headers={"Authorization": f"Bearer {token}"},
        )

    def get(self, path: str, **kw):
        r = self.http.get(path, **kw)
        r.raise_for_status()
        return r.json()

    def wait(self, what, timeout: float, every: float = 0.2):
        deadline = time.monotonic() + timeout
        last = None
        while time.monotonic() < deadline:
            try:
                last = what()
                if last:
                    return last
            except (httpx.HTTPError, OSError):
                pass
            time.sleep(every)
        raise AssertionError(f"timed out after {timeout} s (last: {last!r})")


def quantiles(values: list[float]) -> dict:
    if not values:
        return {"n": 0}
    a = np.asarray(values)
    return {
        "n": len(values),
        "median": float(np.median(a)),
        "p90": float(np.percentile(a, 90)),
        "max": float(a.max()),
    }


def presence(log: Path, host: str, since: float) -> dict[str, list[str]]:
    """When the coordinator saw each of `host`'s workers go and come back (its log),
    in seconds after `since`."""
    seen: dict[str, list[str]] = {}
    for line in log.read_text().splitlines():
        m = PRESENCE.match(line)
        if m and host_of(m["worker"]) == host:
            at = datetime.strptime(m["at"], "%Y-%m-%d %H:%M:%S,%f").timestamp() - since
            if at > 0:
                seen.setdefault(m["worker"], []).append(f"{m['what']} at +{at:.1f} s")
    return seen


def host_of(worker: str) -> str:
    """Workers are started as `--id mh-h<k>-<j>`: the id's second part is the host."""
    return worker.split("-")[1]


def test_a_job_over_three_slow_lossy_hosts_survives_one_cut_off(lan, tmp_path):
    """6 islands over 3 hosts (25 ms + 1% segment loss on every uplink, auth on): the
    job finishes, migrants crossed hosts, one host cut off for 10 s mid-job had its
    islands resumed elsewhere, and every generation of every island is stored."""
    started = time.monotonic()
    pw_coordinator, pw_worker = secrets.token_urlsafe(18), secrets.token_urlsafe(18)
    token = secrets.token_urlsafe(24)
    router = lan.machine("rt", 2)
    coord = lan.machine("co", 3)
    hosts = {f"h{k}": lan.machine(f"h{k}", 10 + k) for k in range(1, HOSTS + 1)}
    base_env = {k: v for k, v in os.environ.items() if not k.startswith("ISLANDGP_")}
    base_env["NUMBA_NUM_THREADS"] = "1"
    procs: list[subprocess.Popen] = []
    logs = []

    def start(machine: str, name: str, argv: list[str], **env) -> subprocess.Popen:
        log = open(tmp_path / f"{name}.log", "w")  # noqa: SIM115
        logs.append(log)
        p = lan.run(machine, argv, stdout=log, stderr=subprocess.STDOUT, env={**base_env, **env})
        procs.append(p)
        return p

    uplinks = ["co", *hosts]
    stats = {m: tmp_path / f"uplink-{m}.json" for m in uplinks}
    tap_file = tmp_path / "tap.jsonl"
    sock = tmp_path / "http.sock"
    job = None
    try:
        start(
            "rt",
            "router",
            [ISLANDGP, "router", "--listen", f"tcp/{router}:{ZENOH_PORT}"],
            ISLANDGP_ZENOH_USERS=f"coordinator:{pw_coordinator},worker:{pw_worker}",
        )
        for seed, m in enumerate(uplinks):
            start(
                m,
                f"uplink-{m}",
                [
                    sys.executable,
                    str(TESTS / "lossy_proxy.py"),
                    "--listen",
                    f"{lan.address(m)}:{ZENOH_PORT}",
                    "--target",
                    f"{router}:{ZENOH_PORT}",
                    "--delay",
                    str(DELAY),
                    "--loss",
                    str(LOSS),
                    "--seed",
                    str(seed),
                    "--stats",
                    str(stats[m]),
                ],
            )
        # the test's own way to the REST API (no delay: the test is not on the network)
        start(
            "co",
            "http-forward",
            [
                sys.executable,
                str(TESTS / "lossy_proxy.py"),
                "--listen",
                f"unix:{sock}",
                "--target",
                f"{coord}:{HTTP_PORT}",
            ],
        )
        zenoh_via = {m: f"tcp/{lan.address(m)}:{ZENOH_PORT}" for m in uplinks}
        coordinator = start(
            "co",
            "coordinator",
            [
                ISLANDGP,
                "coordinator",
                "--host",
                coord,
                "--port",
                str(HTTP_PORT),
                "--db",
                str(tmp_path / "coordinator.db"),
                "--connect",
                zenoh_via["co"],
                "--user",
                "coordinator",
            ],
            ISLANDGP_PASSWORD=pw_coordinator,
            ISLANDGP_TOKEN=token,
        )
        for h in hosts:
            for j in range(WORKERS_PER_HOST):
                start(
                    h,
                    f"worker-{h}-{j}",
                    [
                        ISLANDGP,
                        "worker",
                        "--connect",
                        zenoh_via[h],
                        "--user",
                        "worker",
                        "--slots",
                        "1",
                        "--threads",
                        "1",
                        "--id",
                        f"mh-{h}-{j}",
                    ],
                    ISLANDGP_PASSWORD=pw_worker,
                )
        api = Api(sock, token)

        def health():
            assert coordinator.poll() is None, (tmp_path / "coordinator.log").read_text()
            return api.get("/health")

        api.wait(health, 90)
        # what the coordinator's machine hears of the migrants, as they arrive (once the
        # coordinator is up, the router is too)
        tap = start(
            "co",
            "tap",
            [
                sys.executable,
                str(TESTS / "zenoh_tap.py"),
                "--connect",
                zenoh_via["co"],
                "--user",
                "worker",
                "--key",
                "islandgp/*/migrants/*",
                "--out",
                str(tap_file),
            ],
            ISLANDGP_PASSWORD=pw_worker,
        )
        n_workers = HOSTS * WORKERS_PER_HOST

        def idle():
            ws = api.get("/api/v1/workers")["data"]
            return sum(1 for w in ws if w["alive"] and w["state"] == "idle") >= n_workers

        api.wait(idle, 180)
        ready = time.monotonic()
        spec = {
            "name": "multihost",
            "behaviour": "wall",
            "rooms": ["rect-01", "doors-04"],
            "islands": ISLANDS,
            "population": 20,
            "generations": G,
            "seed": 7,
            "checkpoint_every": 5,
            "migration": {"interval": 2, "fraction": 0.1, "topology": "fully_connected"},
        }
        r = api.http.post("/api/v1/jobs", json=spec)
        assert r.status_code == 201, r.text
        job = r.json()["id"]

        def reached():
            j = api.get(f"/api/v1/jobs/{job}")
            assert j["status"] in ("queued", "running"), j  # not over before the cut
            gens = [i["generation"] for i in j["islands"]]
            return j if j["status"] == "running" and min(gens) >= CUT_AT else None

        before = api.wait(reached, 180, every=0.05)
        on_host: dict[str, list[int]] = {h: [] for h in hosts}
        for isl in before["islands"]:
            on_host[host_of(isl["worker"])].append(isl["island"])
        cut = max(hosts, key=lambda h: len(on_host[h]))
        cut_from = time.time()
        lan.link(cut, up=False)
        time.sleep(CUT_SECONDS)
        lan.link(cut, up=True)
        cut_to = time.time()

        def done():
            j = api.get(f"/api/v1/jobs/{job}")
            return j if j["status"] in ("finished", "failed", "cancelled") else None

        final = api.wait(done, 300)
        job_seconds = time.monotonic() - ready
        time.sleep(1.0)  # the tap's last lines
        stop_processes([tap])
    finally:
        stop_processes(procs)
        for log in logs:
            log.close()

    assert final["status"] == "finished", final
    figures, checks = analyse(tmp_path, job, cut, on_host, (cut_from, cut_to), stats)
    figures["job"]["seconds_from_submit"] = round(job_seconds, 1)
    figures["test_seconds"] = round(time.monotonic() - started, 1)
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / "multihost.json").write_text(json.dumps(figures, indent=2) + "\n")
    print(json.dumps(figures, indent=2))
    tr, ap = (
        figures["migration"]["publish_to_receipt_s"],
        figures["migration"]["publish_to_apply_s"],
    )
    ing = figures["ingest"]
    nan = float("nan")
    print(
        f"migration publish->receipt median {1000 * tr.get('median', nan):.0f} ms, p90 "
        f"{1000 * tr.get('p90', nan):.0f} ms ({tr['n']} batches); publish->apply median "
        f"{ap.get('median', nan):.2f} s, p90 {ap.get('p90', nan):.2f} s; ingest "
        f"{ing['reports_per_s']:.0f} reports/s, lag median "
        f"{1000 * ing['lag_s']['median']:.0f} ms, p90 {1000 * ing['lag_s']['p90']:.0f} ms"
    )

    # every generation of every island, exactly once
    assert checks["stored"] == [(i, g) for i in range(ISLANDS) for g in range(G + 1)]
    # the cut host's islands were taken over by the other hosts
    assert figures["job"]["resumed"], (cut, on_host, checks["assignments"])
    # migrants crossed hosts
    assert figures["migration"]["batches_between_hosts"] > 0, checks["migrations"]
    assert tr["n"] > 0 and tr["median"] >= 2 * DELAY, "the uplinks' latency is missing"


def analyse(tmp_path: Path, job: str, cut: str, on_host: dict, window, stats) -> tuple:
    """The figures of the run (from the coordinator's store, the tap and the uplinks),
    and what the checks need."""
    with sqlite3.connect(tmp_path / "coordinator.db") as db:
        stored = db.execute(
            "SELECT island, generation FROM generations WHERE job = ? ORDER BY island, generation",
            (job,),
        ).fetchall()
        assignments = db.execute(
            "SELECT island, worker, from_generation FROM assignments WHERE job = ? ORDER BY id",
            (job,),
        ).fetchall()
        migrations = db.execute(
            "SELECT source, destination, generation, applied_generation, sent_at, applied_at "
            "FROM migrations WHERE job = ?",
            (job,),
        ).fetchall()
        events = [
            (json.loads(data)["sent_at"], at)
            for data, at in db.execute(
                "SELECT data, at FROM events WHERE job = ? AND kind = 'generation'", (job,)
            )
        ]

    def placed(island: int, generation: int) -> str:
        """The host whose assignment owned this generation of this island."""
        owner = [w for i, w, first in assignments if i == island and first <= generation]
        return host_of(owner[-1])

    moved = [
        {"island": i, "from_generation": first, "on": host_of(w)}
        for i, w, first in assignments
        if i in on_host[cut] and host_of(w) != cut
    ]
    crossed = [m for m in migrations if placed(m[0], m[2]) != placed(m[1], m[3])]
    tap = [json.loads(ln) for ln in (tmp_path / "tap.jsonl").read_text().splitlines()]
    transit = [t["at"] - t["sent_at"] for t in tap if t.get("sent_at") and f"/{job}/" in t["key"]]
    to_apply = [m[5] - m[4] for m in migrations if m[4] is not None and m[5] is not None]
    times = sorted(at for _, at in events)
    cut_from, cut_to = window
    figures = {
        "network": {
            "delay_each_way_per_uplink_s": DELAY,
            "host_to_host_one_way_s": 2 * DELAY,
            "segment_loss": LOSS,
            "loss_model": "a lost 1448-byte segment stalls its chunk and all behind it 0.2 s",
            "uplinks": {
                m: json.loads(f.read_text()) if f.exists() else None for m, f in stats.items()
            },
        },
        "job": {
            "islands": ISLANDS,
            "population": 20,
            "generations": G,
            "migration_interval": 2,
            "placement_at_cut": on_host,
            "cut_host": cut,
            "cut_seconds": round(cut_to - cut_from, 1),
            "resumed": moved,
        },
        "migration": {
            "batches_stored": len(migrations),
            "batches_between_hosts": len(crossed),
            "publish_to_receipt_s": quantiles(transit),
            "publish_to_apply_s": quantiles(to_apply),
        },
        "ingest": {
            "reports_stored": len(events),
            "reports_per_s": len(events) / (times[-1] - times[0]) if len(times) > 1 else None,
            "lag_s": quantiles([at - sent for sent, at in events]),
            "lag_of_reports_sent_during_cut_s": quantiles(
                [at - sent for sent, at in events if cut_from <= sent <= cut_to]
            ),
        },
    }
    figures["job"]["cut_host_workers"] = presence(tmp_path / "coordinator.log", cut, cut_from)
    checks = {"stored": stored, "assignments": assignments, "migrations": migrations}
    return figures, checks
