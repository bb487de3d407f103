"""The coordinator for real: a uvicorn process, its SQLite file, Zenoh, worker processes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import httpx
import pytest
from cluster import TOKEN, Cluster, small_job
from httpx_sse import connect_sse

from islandgp.coordinator.schemas import EXAMPLE_JOB as EXAMPLE


@pytest.fixture(scope="module")
def api(tmp_path_factory):
    """A coordinator with no workers: jobs stay queued (for API contract checks)."""
    c = Cluster(tmp_path_factory.mktemp("api"), extra=["--max-queued-jobs", "5"])
    c.start_coordinator()
    yield c
    c.close()


def sse_events(cluster: Cluster, job: str, last_id: str | None = None, limit: int = 10_000):
    """The job's events as {"id", "event", "data"} dicts, read with a kept SSE client
    (keep-alive comments are not events)."""
    headers = {"Last-Event-ID": last_id} if last_id else {}
    out = []
    with (
        httpx.Client(timeout=120) as client,
        connect_sse(
            client, "GET", f"{cluster.url}/api/v1/jobs/{job}/events", headers=headers
        ) as source,
    ):
        assert source.response.status_code == 200
        assert source.response.headers["content-type"].startswith("text/event-stream")
        for sse in source.iter_sse():
            out.append({"id": sse.id, "event": sse.event, "data": sse.data})
            if len(out) >= limit:
                break
    return out


def test_health_metrics_and_openapi(api):
    """/health reports store and Zenoh; /metrics is Prometheus text; the OpenAPI document
    lists every endpoint with the job example."""
    h = api.get("/health").json()
    assert h == {"status": "ok", "store": True, "zenoh": True}
    m = api.get("/metrics").text
    assert 'islandgp_jobs{status="queued"}' in m and "islandgp_workers" in m
    doc = api.get("/openapi.json").json()
    for path in (
        "/api/v1/jobs",
        "/api/v1/jobs/{job_id}",
        "/api/v1/jobs/{job_id}/cancel",
        "/api/v1/jobs/{job_id}/generations",
        "/api/v1/jobs/{job_id}/migrations",
        "/api/v1/jobs/{job_id}/best",
        "/api/v1/jobs/{job_id}/best/path",
        "/api/v1/jobs/{job_id}/best/render",
        "/api/v1/jobs/{job_id}/events",
        "/api/v1/workers",
        "/health",
        "/metrics",
    ):
        assert path in doc["paths"], path
    assert "examples" in json.dumps(doc["components"]["schemas"]["JobCreate"])


def test_reads_are_served_from_the_cache_but_never_stale(api):
    """Repeated reads hit the read cache (counted in /metrics); a write is seen by the
    very next read, in the job and in the job list."""

    def cache(result: str) -> float:
        line = [
            ln
            for ln in api.get("/metrics").text.splitlines()
            if ln.startswith(f'islandgp_read_cache_total{{result="{result}"}}')
        ]
        return float(line[0].split()[-1])

    job = api.submit(small_job(name="cached"))
    # the scheduler stores why the job waits (a write) soon after the submit: read after it
    deadline = time.monotonic() + 20
    while api.get(f"/api/v1/jobs/{job}").json().get("placement") is None:
        assert time.monotonic() < deadline, "the queued job never got its placement"
        time.sleep(0.1)
    hits = cache("hit")
    for _ in range(5):
        assert api.get(f"/api/v1/jobs/{job}").json()["status"] == "queued"
    assert cache("hit") >= hits + 4
    assert api.post(f"/api/v1/jobs/{job}/cancel").status_code == 200
    assert api.get(f"/api/v1/jobs/{job}").json()["status"] == "cancelled"
    listed = api.get("/api/v1/jobs", params={"limit": 50}).json()["data"]
    assert [j["status"] for j in listed if j["id"] == job] == ["cancelled"]


def test_example_spec_is_accepted_and_defaults_filled(api):
    """The example JobSpec is accepted as written; omitted fields take the defaults."""
    r = api.post("/api/v1/jobs", EXAMPLE)
    assert r.status_code == 201, r.text
    job = r.json()
    assert job["status"] == "queued" and len(job["islands"]) == 3
    assert job["spec"]["gp"]["crossover_rate"] == 0.9
    assert job["spec"]["world"]["radius"] == 0.2 and job["spec"]["checkpoint_every"] == 5
    got = api.get(f"/api/v1/jobs/{job['id']}").json()
    assert got["id"] == job["id"] and got["name"] == "demo"
    listed = api.get("/api/v1/jobs", params={"status": "queued"}).json()
    assert job["id"] in [j["id"] for j in listed["data"]]
    assert api.get("/api/v1/jobs", params={"status": "finished"}).json()["data"] == []
    page = api.get("/api/v1/jobs", params={"limit": 1}).json()
    assert len(page["data"]) == 1 and page["count"] >= 1


def test_a_spec_naming_rooms_and_no_learning_is_told_it_runs_the_study_protocol(tmp_path):
    """Issue 25's "nothing warned that the protocol had changed", over REST: a job that
    names rooms and no learning settings runs the study's protocol (those rooms every
    generation, nothing held out); the answer to its submit says so in `warnings`, and
    `islandgp submit` prints it on stderr. A spec that says which protocol it means
    (learning given, or no rooms named) gets no warning."""
    from cluster import ISLANDGP

    c = Cluster(tmp_path, token=TOKEN)
    try:
        c.start_coordinator()
        study = small_job(islands=1)
        chosen = small_job(islands=1, learning={"resample": 0})
        r = c.post("/api/v1/jobs", study)
        assert r.status_code == 201, r.text
        (words,) = r.json()["warnings"]
        assert "the study's protocol" in words and 'learning={"resample": 0}' in words
        assert c.post("/api/v1/jobs", chosen).json()["warnings"] == []
        assert c.post("/api/v1/jobs", {"islands": 1}).json()["warnings"] == []
        job = r.json()["id"]
        assert (
            "warnings" not in c.get(f"/api/v1/jobs/{job}").json()
            or not (c.get(f"/api/v1/jobs/{job}").json()["warnings"])
        )
        path = tmp_path / "job.json"
        path.write_text(json.dumps(study))
        env = {**os.environ, "ISLANDGP_TOKEN": TOKEN, "ISLANDGP_URL": c.url}
        proc = subprocess.run(
            [ISLANDGP, "submit", "--config", str(path)],
            capture_output=True,
            text=True,
            env=env,
            timeout=120,
        )
        assert proc.returncode == 0, proc.stderr
        assert proc.stderr.startswith("islandgp: warning: rooms=") and "study's" in proc.stderr
        assert proc.stdout.strip().startswith("j")
    finally:
        c.close()


def test_writes_need_the_token(api):
    """Submit and cancel need the bearer token: missing gives 401, wrong gives 403."""
    assert api.post("/api/v1/jobs", small_job(), auth=False).status_code == 401
    r = api.post(
        "/api/v1/jobs", small_job(), auth=False, headers={"Authorization": "Bearer nope-nope-nope"}
    )
    assert r.status_code == 403
    assert api.post("/api/v1/jobs/xyz/cancel", auth=False).status_code == 401
    assert api.get("/api/v1/jobs").status_code == 200  # reads are open by default


def test_closed_reads_need_the_token_and_say_so(tmp_path):
    """With --closed-reads every read under /api/v1 needs the token (header, or the
    `access_token` query parameter that a browser's EventSource can send); /health stays
    open, and the OpenAPI document declares the security on the reads."""
    c = Cluster(tmp_path, extra=["--closed-reads"])
    try:
        c.start_coordinator()
        job = c.submit(small_job())
        auth = c.headers()
        wrong = {"Authorization": "Bearer nope-nope-nope"}
        for path in (
            "/api/v1/jobs",
            f"/api/v1/jobs/{job}",
            f"/api/v1/jobs/{job}/generations",
            f"/api/v1/jobs/{job}/migrations",
            "/api/v1/workers",
        ):
            assert c.get(path).status_code == 401, path
            assert c.get(path, headers=wrong).status_code == 403, path
            assert c.get(path, headers=auth).status_code == 200, path
            assert c.get(path, params={"access_token": TOKEN}).status_code == 200, path
            assert c.get(path, params={"access_token": "nope-nope-nope"}).status_code == 403
        assert c.get(f"/api/v1/jobs/{job}/events").status_code == 401
        with httpx.stream(
            "GET", f"{c.url}/api/v1/jobs/{job}/events", params={"access_token": TOKEN}, timeout=30
        ) as r:
            assert r.status_code == 200
            assert r.headers["content-type"].startswith("text/event-stream")
        assert c.get("/health").status_code == 200
        doc = c.get("/openapi.json").json()
        assert doc["paths"]["/api/v1/jobs/{job_id}"]["get"]["security"] == [{"HTTPBearer": []}]
        assert "HTTPBearer" in doc["components"]["securitySchemes"]
        assert "security" not in doc["paths"]["/health"]["get"]
    finally:
        c.close()


def test_reads_are_open_by_default_in_the_openapi_too(api):
    """Open reads: the OpenAPI declares no security on reads, only on writes."""
    doc = api.get("/openapi.json").json()
    assert "security" not in doc["paths"]["/api/v1/jobs/{job_id}"]["get"]
    assert doc["paths"]["/api/v1/jobs"]["post"]["security"] == [{"HTTPBearer": []}]


@pytest.mark.parametrize(
    "body, status, where",
    [
        ({**small_job(), "colour": "red"}, 422, "colour"),
        ({**small_job(), "islands": 0}, 422, "islands"),
        ({**small_job(), "islands": 100}, 422, "limit of 64"),
        ({**small_job(), "population": -3}, 422, "population"),
        ({**small_job(), "gp": {"functions": "MEM7"}}, 422, "functions"),
        ({**small_job(), "rooms": ["../../etc/passwd"]}, 422, "rooms"),
        ({**small_job(), "rooms": ["/tmp/room.json"]}, 422, "paths are not accepted"),
        ({**small_job(), "rooms": "no-such-set"}, 422, "unknown room"),
        ({**small_job(), "behaviour": "dance"}, 422, "behaviour"),
    ],
)
def test_bad_specs_name_the_field(api, body, status, where):
    """Invalid specs get 422 with the field and the reason."""
    r = api.post("/api/v1/jobs", body)
    assert r.status_code == status, r.text
    assert where in r.text


def test_malformed_and_huge_bodies(api):
    """Malformed JSON is a 422; a body over the limit is refused (413)."""
    r = httpx.post(
        f"{api.url}/api/v1/jobs",
        content=b"{not json",
        timeout=10,
        headers={**api.headers(), "Content-Type": "application/json"},
    )
    assert r.status_code == 422
    big = {**small_job(), "name": "x" * 2_000_000}
    assert api.post("/api/v1/jobs", big).status_code == 413


def test_unknown_job_is_404_and_queue_limit_is_429(api):
    """An unknown job is 404 everywhere; past max queued jobs a submit gets 429."""
    for path in ("", "/generations", "/migrations", "/best", "/best/path", "/best/render"):
        assert api.get(f"/api/v1/jobs/nope{path}").status_code == 404, path
    codes = [api.post("/api/v1/jobs", small_job()).status_code for _ in range(6)]
    assert 429 in codes
    r = api.post("/api/v1/jobs", small_job())
    assert r.status_code == 429 and "queued" in r.json()["detail"]


def test_cancel_a_queued_job(tmp_path):
    """A queued job can be cancelled once; cancelling again is a conflict."""
    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        job = c.submit(small_job())
        r = c.post(f"/api/v1/jobs/{job}/cancel")
        assert r.status_code == 200 and r.json()["status"] == "cancelled"
        assert c.post(f"/api/v1/jobs/{job}/cancel").status_code == 409
        assert c.get(f"/api/v1/jobs/{job}").json()["status"] == "cancelled"
    finally:
        c.close()


def test_whole_job_through_real_processes(tmp_path):
    """A job runs on real workers: every island stores every generation, the migration
    log fills, the best has per-room results, a path and a picture, SSE streams it all."""
    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        c.start_workers(3)
        c.wait_workers(3)
        job = c.submit(small_job(islands=3, generations=8))
        events = sse_events(c, job)
        done = c.wait_job(job)
        assert done["status"] == "finished", done
        gens = c.get(f"/api/v1/jobs/{job}/generations").json()
        for i in range(3):
            assert sorted(g["generation"] for g in gens if g["island"] == i) == list(range(9))
        one = c.get(f"/api/v1/jobs/{job}/generations", params={"island": 1, "since": 5}).json()
        assert [g["generation"] for g in one] == [5, 6, 7, 8]
        migs = c.get(f"/api/v1/jobs/{job}/migrations").json()
        assert migs and all(m["source"] != m["destination"] for m in migs)
        best = c.get(f"/api/v1/jobs/{job}/best").json()
        assert {r["room"] for r in best["rooms"]} == {"rect-01", "doors-04"}
        assert best["score"] == max(i["best_score"] for i in done["islands"])
        path = c.get(f"/api/v1/jobs/{job}/best/path", params={"room": "doors-04"}).json()
        assert path["room"] == "doors-04" and len(path["path"]) == path["steps"] + 1
        assert path["path"][0][2] == 270.0  # degrees: doors-04 starts at heading index 9
        assert all(p[2] % 30 == 0 for p in path["path"])  # the spec's robot turns by 30
        assert c.get(f"/api/v1/jobs/{job}/best/path", params={"room": "x"}).status_code == 404
        png = c.get(f"/api/v1/jobs/{job}/best/render")
        assert png.headers["content-type"] == "image/png" and png.content[:4] == b"\x89PNG"
        svg = c.get(f"/api/v1/jobs/{job}/best/render", params={"format": "svg"})
        assert b"<svg" in svg.content[:2000]
        kinds = {e.get("event") for e in events}
        assert {"generation", "migration", "status", "assignment"} <= kinds
        assert sum(1 for e in events if e.get("event") == "generation") == 27
        ids = [int(e["id"]) for e in events]
        assert ids == sorted(ids)
        # resume with Last-Event-ID: exactly the events after it
        again = sse_events(c, job, last_id=str(ids[9]))
        assert [int(e["id"]) for e in again] == ids[10:]
        workers = c.get("/api/v1/workers").json()
        assert workers["count"] == 3 and all(w["alive"] for w in workers["data"])
        metrics = c.get("/metrics").text
        assert 'islandgp_jobs{status="finished"} 1.0' in metrics
        assert "islandgp_generation_reports 27.0" in metrics
        check_fetched_folder(c, job, best, migs, tmp_path / "fetched")
    finally:
        c.close()


def check_fetched_folder(c: Cluster, job: str, best: dict, migs: list, out) -> None:
    """`islandgp fetch` leaves the run folder `islandgp evolve --islands` writes: the
    combined and per-island history, the migration log, checkpoints, the best program and
    its pictures, all agreeing with the API."""
    done = subprocess.run(
        [sys.executable, "-m", "islandgp", "fetch", job, "--out", str(out), "--url", c.url],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert str(out) in done.stdout
    names = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    for name in (
        [
            "job.json",
            "settings.json",
            "history.csv",
            "history.json",
            "convergence.png",
            "islands.json",
            "islands.png",
            "migrations.jsonl",
            "best.txt",
            "best.json",
            "paths/rect-01.png",
            "paths/doors-04.png",
        ]
        + [f"islands/island-{i}.csv" for i in range(3)]
        + [f"checkpoints/island-{i}.bin" for i in range(3)]
    ):
        assert name in names, (name, sorted(names))
    assert (out / "best.txt").read_text().strip() == best["program"]
    assert json.loads((out / "best.json").read_text())["score"] == best["score"]
    history = json.loads((out / "history.json").read_text())
    assert [h["generation"] for h in history] == list(range(9))
    assert history[-1]["best_score"] == best["score"]
    lines = (out / "migrations.jsonl").read_text().splitlines()
    assert len(lines) == len(migs)
    islands = json.loads((out / "islands.json").read_text())["islands"]
    assert [i["state"] for i in islands] == ["finished"] * 3
    with httpx.Client() as http:
        missing = http.get(f"{c.url}/api/v1/jobs/no-such-job/export")
    assert missing.status_code == 404


def test_jobs_queue_until_workers_are_free(tmp_path):
    """With too few idle workers a job waits queued; it starts when enough connect."""
    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        c.start_workers(1)
        c.wait_workers(1)
        job = c.submit(small_job(islands=2))
        time.sleep(2)
        assert c.get(f"/api/v1/jobs/{job}").json()["status"] == "queued"
        c.start_workers(1)
        assert c.wait_job(job)["status"] == "finished"
    finally:
        c.close()


# slow: a reassignment from a checkpoint after SIGKILL (about 40 s)
@pytest.mark.slow
def test_killed_worker_island_is_reassigned_with_no_gaps(tmp_path):
    """SIGKILL of a busy worker: its island resumes on a spare worker from its last
    checkpoint, and the job ends with every generation of every island, once."""
    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        c.start_workers(3)
        c.wait_workers(3)
        job = c.submit(small_job(islands=2, generations=40, population=60, checkpoint_every=5))
        deadline = time.monotonic() + 120
        victim = None
        while time.monotonic() < deadline:
            j = c.get(f"/api/v1/jobs/{job}").json()
            isl = [i for i in j["islands"] if i["generation"] >= 12 and i["status"] == "running"]
            if isl:
                victim = isl[0]
                break
            time.sleep(0.05)
        assert victim is not None
        pids = {w["id"]: w for w in c.get("/api/v1/workers").json()["data"]}
        assert victim["worker"] in pids
        pid = int(victim["worker"].split("-")[-3])
        os.kill(pid, signal.SIGKILL)
        done = c.wait_job(job)
        assert done["status"] == "finished", done
        gens = c.get(f"/api/v1/jobs/{job}/generations").json()
        for i in range(2):
            mine = [g["generation"] for g in gens if g["island"] == i]
            assert sorted(mine) == list(range(41)), (i, mine)
        moved = [i for i in done["islands"] if i["island"] == victim["island"]][0]
        assert moved["worker"] != victim["worker"]
    finally:
        c.close()


@pytest.mark.slow  # a long end-to-end run: make verify (CI runs it too)
def test_coordinator_sigkill_and_restart_loses_nothing(tmp_path):
    """SIGKILL of the coordinator mid-job, then a restart on the same file: the job is
    still there and finishes with every generation report of every island."""
    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        c.start_workers(2)
        c.wait_workers(2)
        job = c.submit(small_job(islands=2, generations=60, population=60))
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            j = c.get(f"/api/v1/jobs/{job}").json()
            if j["status"] == "running" and min(i["generation"] for i in j["islands"]) >= 5:
                break
            time.sleep(0.05)
        c.kill_coordinator()
        time.sleep(2.0)  # islands keep evolving; their reports go nowhere meanwhile
        c.start_coordinator()
        done = c.wait_job(job)
        assert done["status"] == "finished", done
        gens = c.get(f"/api/v1/jobs/{job}/generations").json()
        for i in range(2):
            assert sorted(g["generation"] for g in gens if g["island"] == i) == list(range(61))
    finally:
        c.close()


def test_cancel_a_running_job(tmp_path):
    """Cancelling a running job stops its islands and frees the workers."""
    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        c.start_workers(2)
        c.wait_workers(2)
        job = c.submit(small_job(generations=5000, population=60))
        c.wait_job(job, states=("running",))
        time.sleep(1.0)
        r = c.post(f"/api/v1/jobs/{job}/cancel")
        assert r.status_code == 200 and r.json()["status"] == "cancelled"
        c.wait_workers(2, timeout=60)
        j = c.get(f"/api/v1/jobs/{job}").json()
        assert j["status"] == "cancelled"
        assert all(i["generation"] < 5000 for i in j["islands"])
    finally:
        c.close()


def test_a_cancelled_job_from_the_command_line_fetches_its_best_without_warnings(tmp_path):
    """submit, watch, cancel and fetch with --json, through the CLI: a job cancelled after
    a few generations fetches as a run folder with its best (best.txt, best.json, path
    pictures, as GET /best answers), fetch says what it waits for, and the cancel's normal
    tail (the islands' last messages, refused as the job is no longer running) logs no
    WARNING line."""
    from cluster import ISLANDGP

    c = Cluster(tmp_path)
    env = {**os.environ, "ISLANDGP_TOKEN": TOKEN, "ISLANDGP_URL": c.url}

    def cli(*args, check=True):
        proc = subprocess.run(
            [ISLANDGP, *args], capture_output=True, text=True, env=env, timeout=300
        )
        assert not check or proc.returncode == 0, proc.stderr
        return proc

    try:
        c.start_coordinator()
        c.start_workers(1)
        c.wait_workers(1)
        spec = tmp_path / "job.json"
        spec.write_text(json.dumps(small_job(islands=1, generations=5000, population=30)))
        job = json.loads(cli("submit", "--config", str(spec), "--json").stdout)["id"]
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            j = c.get(f"/api/v1/jobs/{job}").json()
            if j["status"] == "running" and j["islands"][0]["generation"] >= 3:
                break
            time.sleep(0.1)
        assert json.loads(cli("cancel", job, "--json").stdout)["status"] == "cancelled"
        watched = cli("watch", job, "--json", check=False)
        assert watched.returncode == 3 and json.loads(watched.stdout)["status"] == "cancelled"
        c.wait_workers(1, timeout=60)
        out = tmp_path / "fetched"
        fetched = cli("fetch", job, "--out", str(out), "--json")
        assert "scoring the best program" in fetched.stderr
        files = json.loads(fetched.stdout)["files"]
        assert {"best.txt", "best.json", "islands.json"} <= set(files), files
        assert any(f.startswith("paths/") for f in files), files
        best = c.get(f"/api/v1/jobs/{job}/best").json()
        assert (out / "best.txt").read_text().strip() == best["program"]
        assert json.loads((out / "best.json").read_text())["score"] == best["score"]
    finally:
        c.close()
    log = (tmp_path / "coordinator.log").read_text()
    assert "refused a" in log  # the tail arrived, and was refused
    warnings = [line for line in log.splitlines() if " WARNING " in line]
    assert not warnings, warnings


def test_token_is_required_off_loopback(tmp_path):
    """The coordinator refuses to start on a non-loopback address without a token."""
    import subprocess

    from cluster import ISLANDGP

    proc = subprocess.run(
        [ISLANDGP, "coordinator", "--host", "0.0.0.0", "--db", str(tmp_path / "x.db")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and "without a token" in proc.stderr
    assert TOKEN
