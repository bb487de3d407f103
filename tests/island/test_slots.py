"""Workers of several slots, for real: a supervisor and its slot processes, Zenoh, HTTP.

A worker started with `--slots N` runs up to N islands at once, one process per slot,
each island with `--threads` evaluator threads; a queued job says why it waits; the
API's times come with ISO 8601 twins; /metrics follows Prometheus's naming."""

from __future__ import annotations

import json
import os
import re
import signal
import sqlite3
import subprocess
import threading
import time
from datetime import datetime

import pytest
from cluster import ISLANDGP, Cluster, small_job

from islandgp.common.codec import encode
from islandgp.coordinator.scheduler import placement_text
from islandgp.coordinator.store import MIGRATIONS, Store
from islandgp.wire.messages import WorkerStateMessage

LOG_LINE = re.compile(
    r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3} (DEBUG|INFO|WARNING|ERROR|CRITICAL) [\w.]+: \S"
)


def wait_for(what, check, timeout: float = 60.0, every: float = 0.2):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = check()
        if got:
            return got
        time.sleep(every)
    raise AssertionError(f"{what}: not within {timeout} s")


def metric(text: str, name: str) -> float | None:
    """The value of one sample (`name` with its labels, exactly as exposed)."""
    for line in text.splitlines():
        if line.startswith(name + " "):
            return float(line.rsplit(" ", 1)[1])
    return None


def same_instant(iso: str | None, t: float | None) -> bool:
    if t is None:
        return iso is None
    parsed = datetime.fromisoformat(iso)
    return (
        parsed.tzinfo is not None
        and parsed.utcoffset().total_seconds() == 0
        and abs(parsed.timestamp() - t) < 1e-6
    )


def alive_slots(c: Cluster) -> list[dict]:
    return [w for w in c.get("/api/v1/workers").json()["data"] if w["alive"]]


def slot_pid(worker_id: str) -> int:
    """A slot's worker id is `w-HOST-PID-RANDOM-FINGERPRINT`, PID its own process's."""
    return int(worker_id.split("-")[-3])


def test_placement_reasons_say_what_the_slots_are_doing():
    """The reason names the slots needed, the free ones and their hosts, and what the
    other connected slots do; no slot at all is said so."""
    none = {"busy": 0, "suspect": 0, "resting": 0, "starting": 0}
    assert placement_text(4, 3, 1, none) == "needs 4 slots, 3 free on 1 worker"
    assert placement_text(1, 0, 0, none) == "needs 1 slot, 0 free (no workers connected)"
    busy = {**none, "busy": 4, "suspect": 1, "resting": 2}
    assert (
        placement_text(5, 3, 2, busy)
        == "needs 5 slots, 3 free on 2 workers (4 busy, 1 suspect, 2 resting)"
    )


def test_worker_states_of_workers_without_slots_still_decode():
    """A state message of a worker that predates slots decodes: a host of one slot."""
    old = encode(
        WorkerStateMessage.TYPE,
        {"worker": "w-a-1-b-c", "state": "idle", "public_key": b"k" * 32, "at": 1.0},
    )
    msg = WorkerStateMessage.decode(old)
    assert (msg.host, msg.slot, msg.slots, msg.threads) == (None, 0, 1, None)


def test_a_store_of_the_previous_schema_is_migrated(tmp_path):
    """A database of schema 2 opens as schema 3: jobs get their placement, workers their
    host and slot columns, and what was stored stays."""
    path = tmp_path / "old.db"
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE schema_version (version INTEGER)")
    for version in (1, 2):
        for statement in MIGRATIONS[version].split(";"):
            if statement.strip():
                db.execute(statement)
    db.execute("INSERT INTO schema_version VALUES (2)")
    db.execute(
        "INSERT INTO jobs (id, name, spec, status, created_at, seq) "
        "VALUES ('j1', 'old', '{}', 'queued', 1.0, 1)"
    )
    db.commit()
    db.close()
    store = Store(path)
    try:
        assert store.version == 3
        assert store.job("j1")["placement"] is None
        assert store.set_placement("j1", "needs 2 slots, 0 free (no workers connected)")
        store.worker_seen("w1", True)
        store.set_worker("w1", "idle", None, None, ("h", 1, 2, 1))
        (row,) = store.workers()
        assert (row["host"], row["slot"], row["slots"], row["threads"]) == ("h", 1, 2, 1)
    finally:
        store.close()


def test_three_slots_run_a_three_island_job_at_once(tmp_path):
    """One worker of 3 slots runs a 3-island job by itself, the islands at the same time
    (their reports interleave), each with the --threads it was given; the workers
    document shows the host and its slots; times have ISO twins; /metrics has the
    counters, the request histogram by route template and the slot gauges."""
    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        c.start_workers(1, slots=3, extra=["--threads", "1"])
        c.wait_workers(3)
        doc = c.get("/api/v1/workers").json()
        hosts = {w["host"] for w in doc["data"]}
        assert len(hosts) == 1 and doc["count"] == 3
        (host,) = hosts
        assert sorted(w["slot"] for w in doc["data"]) == [0, 1, 2]
        assert {(w["slots"], w["threads"]) for w in doc["data"]} == {(3, 1)}
        assert doc["hosts"] == [{"host": host, "slots": 3, "connected": 3, "busy": 0, "idle": 3}]
        for w in doc["data"]:
            assert same_instant(w["first_seen_iso"], w["first_seen"])
            assert same_instant(w["last_seen_iso"], w["last_seen"])

        job = c.submit(small_job(islands=3, generations=8, population=40))
        done = c.wait_job(job)
        assert done["status"] == "finished", done
        assert len({i["worker"] for i in done["islands"]}) == 3
        for field in ("created_at", "started_at", "finished_at"):
            assert same_instant(done[f"{field}_iso"], done[field]), field
        assert done["placement"] is None

        # concurrent: every island reported before every other one ended
        gens = c.get(f"/api/v1/jobs/{job}/generations").json()
        spans = [
            (
                min(g["sent_at"] for g in gens if g["island"] == i),
                max(g["sent_at"] for g in gens if g["island"] == i),
            )
            for i in range(3)
        ]
        assert max(s for s, _ in spans) < min(e for _, e in spans), spans
        # --threads reached the islands: each says how many threads it runs with
        log = (tmp_path / "worker-0.log").read_text()
        assert (
            len(re.findall(r"island \d: assigned to \S+, running with 1 evaluator thread\b", log))
            == 3
        ), log
        # the slots made the job's one learning draw once between them
        draws = re.findall(r"island \d: learning draws made (\d+), shared (\d+)", log)
        assert sorted(draws) == [("0", "1"), ("0", "1"), ("1", "0")], log
        for m in c.get(f"/api/v1/jobs/{job}/migrations").json():
            assert same_instant(m["sent_at_iso"], m["sent_at"])
            assert same_instant(m["applied_at_iso"], m["applied_at"])

        c.wait_workers(3)

        def idle_metrics():
            t = c.get("/metrics").text
            return t if metric(t, 'islandgp_slots{state="idle"}') == 3.0 else None

        text = wait_for("all slots idle in /metrics", idle_metrics)
        assert metric(text, 'islandgp_slots{state="busy"}') == 0.0
        assert metric(text, f'islandgp_host_slots{{host="{host}",state="idle"}}') == 3.0
        assert metric(text, "islandgp_reports_ingested_total") == 27.0
        assert metric(text, "islandgp_generation_reports") == 27.0
        assert metric(text, "islandgp_migrants_total") == sum(
            m["count"] for m in c.get(f"/api/v1/jobs/{job}/migrations").json()
        )
        assert metric(text, "islandgp_ingest_lag_seconds_count") == 27.0
        assert metric(text, 'islandgp_jobs{status="finished"}') == 1.0
        route = 'method="GET",route="/api/v1/jobs/{job_id}",status="200"'
        assert metric(text, f"islandgp_http_request_duration_seconds_count{{{route}}}") >= 1
        assert f'islandgp_http_request_duration_seconds_bucket{{le="+Inf",{route}}}' in text
        assert "/api/v1/jobs/j" not in text  # never the raw path
        assert metric(text, "process_resident_memory_bytes") > 0
        assert "python_info{" in text
    finally:
        c.close()


@pytest.mark.slow  # a long end-to-end run: make verify (CI runs it too)
def test_a_job_too_big_waits_with_its_reason_until_a_worker_comes(tmp_path):
    """A 4-island job with 3 free slots stays queued and says why, in the API, in
    `islandgp jobs` and in `islandgp watch` (logged once); it starts when another worker
    connects. A worker that stops shows as gone in /metrics."""
    c = Cluster(tmp_path)
    watch = None
    try:
        c.start_coordinator()
        c.start_workers(1, slots=3, extra=["--threads", "1"])
        c.wait_workers(3)
        job = c.submit(small_job(islands=4, generations=4))
        want = "needs 4 slots, 3 free on 1 worker"
        wait_for("the placement", lambda: c.get(f"/api/v1/jobs/{job}").json()["placement"] == want)
        assert c.get(f"/api/v1/jobs/{job}").json()["status"] == "queued"
        listed = subprocess.run(
            [ISLANDGP, "jobs", "--url", c.url], capture_output=True, text=True, timeout=60
        )
        assert listed.returncode == 0 and want in listed.stdout, listed.stdout
        # `jobs --json` is the API's document: the placement, and ISO twins of the times
        listed = subprocess.run(
            [ISLANDGP, "jobs", "--json", "--url", c.url],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert listed.returncode == 0, listed.stderr
        (doc,) = [j for j in json.loads(listed.stdout)["data"] if j["id"] == job]
        assert doc["placement"] == want and doc["status"] == "queued"
        assert same_instant(doc["created_at_iso"], doc["created_at"])
        assert doc["started_at"] is None and doc["started_at_iso"] is None

        # `islandgp cancel`: refused without the token, done with it
        other = c.submit(small_job(islands=4, generations=4, name="to-cancel"))
        bare = {k: v for k, v in os.environ.items() if not k.startswith("ISLANDGP_")}
        refused = subprocess.run(
            [ISLANDGP, "cancel", other, "--url", c.url],
            capture_output=True,
            text=True,
            timeout=60,
            env=bare,
        )
        assert refused.returncode != 0, refused.stdout
        assert c.get(f"/api/v1/jobs/{other}").json()["status"] == "queued"
        cancelled = subprocess.run(
            [ISLANDGP, "cancel", other, "--url", c.url, "--token", c.token],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert cancelled.returncode == 0, cancelled.stderr
        assert cancelled.stdout.strip() == f"job {other} cancelled"
        assert c.get(f"/api/v1/jobs/{other}").json()["status"] == "cancelled"

        watch = subprocess.Popen(
            [ISLANDGP, "watch", job, "--url", c.url],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(watch.stdout), daemon=True)
        reader.start()
        wait_for("watch saying why", lambda: any(f"queued: {want}" in ln for ln in lines), 30)

        (second,) = c.start_workers(1)
        done = c.wait_job(job)
        assert done["status"] == "finished" and done["placement"] is None
        assert watch.wait(timeout=120) == 0
        reader.join(timeout=10)
        assert any(f"job {job} finished" in ln for ln in lines), lines
        log = (tmp_path / "coordinator.log").read_text()
        said = [ln for ln in log.splitlines() if ln.endswith(f"job {job} queued: {want}")]
        assert len(said) == 1, log  # once per change, not once per scheduling pass

        second.send_signal(signal.SIGTERM)
        assert second.wait(timeout=60) == 0
        wait_for(
            "a gone worker in /metrics",
            lambda: metric(c.get("/metrics").text, 'islandgp_workers{state="gone"}') == 1.0,
        )
    finally:
        if watch is not None and watch.poll() is None:
            watch.kill()
        c.close()


# slow: a slot restart and a reassignment (about 40 s)
@pytest.mark.slow
def test_a_killed_slot_comes_back_and_its_island_moves(tmp_path):
    """SIGKILL of a busy slot process: the supervisor starts the slot again (a new
    worker id, same host and slot), its island resumes elsewhere, the job ends with every
    generation; SIGTERM to the supervisor then stops every slot, and it exits 0."""
    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        (sup,) = c.start_workers(1, slots=3, extra=["--threads", "1"])
        c.wait_workers(3)
        job = c.submit(small_job(islands=2, generations=30, population=60, checkpoint_every=5))

        def running_island():
            j = c.get(f"/api/v1/jobs/{job}").json()
            isl = [i for i in j["islands"] if i["generation"] >= 8 and i["status"] == "running"]
            return isl[0] if isl else None

        victim = wait_for("an island at generation 8", running_island, 120, 0.05)
        before = {w["id"]: w for w in alive_slots(c)}
        host, index = before[victim["worker"]]["host"], before[victim["worker"]]["slot"]
        os.kill(slot_pid(victim["worker"]), signal.SIGKILL)

        def restarted():
            now = alive_slots(c)
            new = [w for w in now if w["id"] not in before and w["slot"] == index]
            return new[0] if new and victim["worker"] not in {w["id"] for w in now} else None

        again = wait_for("the slot started again", restarted, 60)
        assert again["host"] == host
        done = c.wait_job(job)
        assert done["status"] == "finished", done
        gens = c.get(f"/api/v1/jobs/{job}/generations").json()
        for i in range(2):
            assert sorted(g["generation"] for g in gens if g["island"] == i) == list(range(31))
        moved = [i for i in done["islands"] if i["island"] == victim["island"]][0]
        assert moved["worker"] != victim["worker"]
        log = (tmp_path / "worker-0.log").read_text()
        assert "died (signal SIGKILL)" in log and f"started again as {again['id']}" in log
        # every line of the worker (supervisor and slots) and of the coordinator is a
        # timestamped, levelled log line; the island's lines name the job and island
        # (but the coordinator command's one printed line, where it serves)
        coordinator = (tmp_path / "coordinator.log").read_text()
        banner, *logged = coordinator.splitlines()
        assert banner.startswith(f"islandgp coordinator on {c.url}/"), banner
        for line in [*log.splitlines(), *logged]:
            assert LOG_LINE.match(line), line
        v = victim["island"]
        assert re.search(rf" INFO \S+: job {job} island {v}: finished at generation 30$", log, re.M)
        # the coordinator logged the placement, the loss and the reassignment
        assert f"job {job} started: 2 of 2 islands placed on " in coordinator
        assert f"worker {victim['worker']} gone" in coordinator
        assert f"job {job} island {v}: lost with worker {victim['worker']}" in coordinator
        assert re.search(
            rf"job {job} island {v}: assigned to {moved['worker']} from generation \d+$",
            coordinator,
            re.M,
        ), coordinator

        c.wait_workers(3)
        pids = [slot_pid(w["id"]) for w in alive_slots(c)]
        assert len(pids) == 3
        sup.send_signal(signal.SIGTERM)
        assert sup.wait(timeout=90) == 0
        for pid in pids:
            with pytest.raises(ProcessLookupError):
                os.kill(pid, 0)
        wait_for("every slot gone", lambda: not alive_slots(c), 30)
    finally:
        c.close()
