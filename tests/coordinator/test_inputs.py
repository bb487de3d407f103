"""Bad input, against a real coordinator process: a clear 4xx naming the fault, never a
500, never a lost job; heavy reads cannot starve the API; the store's health is real."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import httpx
import pytest
from cluster import Cluster, small_job
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ISLANDGP = shutil.which("islandgp", path=str(Path(sys.executable).parent))

FLOAT_FIELDS = [
    ("world", "radius"),
    ("world", "step_length"),
    ("world", "cell_size"),
    ("world", "no_hit_reading"),
    ("world", "memory_offset"),
    ("gp", "crossover_rate"),
    ("gp", "internal_node_rate"),
    ("gp", "mutation_rate"),
    ("gp", "grow_function_rate"),
    ("migration", "fraction"),
    ("migration", "sync_timeout"),
    ("migration", "start_timeout"),
]


@pytest.fixture(scope="module")
def api(tmp_path_factory):
    c = Cluster(tmp_path_factory.mktemp("inputs"), extra=["--max-queued-jobs", "10000"])
    c.start_coordinator()
    yield c
    c.close()


def post_raw(c: Cluster, text: str) -> httpx.Response:
    return httpx.post(
        c.url + "/api/v1/jobs",
        content=text.encode("utf-8", "surrogatepass"),
        headers={**c.headers(), "content-type": "application/json"},
        timeout=30,
    )


def names_field(r: httpx.Response, *loc: str) -> bool:
    return any(list(d["loc"])[1 : 1 + len(loc)] == list(loc) for d in r.json()["detail"])


@pytest.mark.parametrize("section, field", FLOAT_FIELDS)
@pytest.mark.parametrize("value", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_numbers_are_422_naming_the_field(api, section, field, value):
    r = post_raw(api, f'{{"{section}": {{"{field}": {value}}}}}')
    assert r.status_code == 422, r.text
    assert names_field(r, section, field), r.text


@pytest.mark.parametrize(
    "body, loc",
    [
        ('{"name": "bad \\ud800 name"}', ("name",)),
        ('{"rooms": ["\\udfff"]}', ("rooms",)),
        ('{"islands": "3"}', ("islands",)),
        ('{"islands": true}', ("islands",)),
        ('{"population": 40.0}', ("population",)),
        ('{"world": {"cell_size": 1e-9}}', ("world", "cell_size")),
        ('{"world": {"budget": 1e30}}', ("world", "budget")),
        ('{"gp": {"init_depth": [2, "4"]}}', ("gp", "init_depth")),
        (json.dumps({"rooms": [f"r{k}" for k in range(90_000)]}), ("rooms",)),
    ],
)
def test_bad_values_are_422_naming_the_field(api, body, loc):
    r = post_raw(api, body)
    assert r.status_code in (413, 422), r.text
    if r.status_code == 422:
        assert names_field(r, *loc), r.text


def test_too_many_rooms_or_too_big_a_spec_is_422(api):
    r = api.post("/api/v1/jobs", small_job(rooms=["rect-01"] * 201))
    assert r.status_code == 422 and "201 rooms" in r.text, r.text
    r = api.post("/api/v1/jobs", small_job(name="x" * 100, rooms=["rect-01"] * 199 + ["r" * 900]))
    assert r.status_code == 422, r.text


def test_a_valid_spec_still_passes(api):
    assert api.post("/api/v1/jobs", small_job()).status_code == 201


def test_events_of_an_unknown_job_are_404_and_a_bad_cursor_is_400(api):
    assert api.get("/api/v1/jobs/nope/events").status_code == 404
    job = api.submit(small_job())
    for bad in ("1e29", "abc", "-5", "9" * 30):
        r = api.get(f"/api/v1/jobs/{job}/events", headers={"Last-Event-ID": bad})
        assert r.status_code == 400, (bad, r.status_code)


@given(
    spec=st.fixed_dictionaries(
        {},
        optional={
            "name": st.text(alphabet=st.characters(codec=None), max_size=10),
            "rooms": st.lists(st.text(alphabet=st.characters(codec=None), max_size=5), max_size=3),
            "population": st.one_of(st.integers(), st.floats(), st.text(max_size=3)),
            "world": st.fixed_dictionaries(
                {}, optional={f: st.floats() for s, f in FLOAT_FIELDS if s == "world"}
            ),
            "migration": st.fixed_dictionaries(
                {}, optional={f: st.floats() for s, f in FLOAT_FIELDS if s == "migration"}
            ),
        },
    )
)
@settings(max_examples=60, deadline=None, database=None, suppress_health_check=list(HealthCheck))
def test_random_specs_with_non_finite_numbers_and_surrogates_never_500(api, spec):
    """Floats (NaN, infinities included) and text (lone surrogates included) anywhere in a
    spec: the answer is 201 or a 4xx, never a server error, and always JSON."""
    body = json.dumps(spec)  # writes NaN / Infinity literals and \\udXXX escapes
    r = post_raw(api, body)
    assert r.status_code < 500, (body, r.status_code, r.text)
    r.json()


def test_heavy_reads_are_bounded_and_never_starve_health(tmp_path):
    """Many picture renders at once: beyond the pool they are 503 with Retry-After, and
    /health and the API keep answering while the pool is busy."""
    c = Cluster(tmp_path, extra=["--heavy-reads", "2"])
    try:
        c.start_coordinator()
        c.start_workers(1)
        c.wait_workers(1)
        job = c.submit(small_job(islands=1, generations=2))
        assert c.wait_job(job)["status"] == "finished"
        codes: list[int] = []
        retry: list[str] = []

        def render():
            r = httpx.get(f"{c.url}/api/v1/jobs/{job}/best/render", timeout=120)
            codes.append(r.status_code)
            retry.append(r.headers.get("retry-after", ""))

        threads = [threading.Thread(target=render) for _ in range(30)]
        for t in threads:
            t.start()
        health = [c.get("/health").status_code for _ in range(5)]
        listed = c.get("/api/v1/jobs").status_code
        for t in threads:
            t.join()
        assert health == [200] * 5 and listed == 200
        assert codes.count(200) >= 2 and 503 in codes, codes
        assert all(r == "2" for code, r in zip(codes, retry, strict=True) if code == 503)
    finally:
        c.close()


@pytest.mark.skipif(shutil.which("mount") is None, reason="no mount command here")
def test_health_says_so_when_the_store_cannot_write(tmp_path):
    """The store's file system fills up: /health answers 503 with store: false and a
    submit is 503 (not 500); with room again, both recover and nothing was lost."""
    fs = tmp_path / "fs"
    fs.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(fs)]).returncode:
        pytest.skip("cannot mount a tmpfs here (needs root / CAP_SYS_ADMIN)")
    c = Cluster(tmp_path)
    c.db = fs / "coordinator.db"
    filler = fs / "filler"
    try:
        c.start_coordinator()
        first = c.submit(small_job())
        assert c.get("/health").json()["store"] is True
        # unbuffered: a write that fills the disk leaves nothing behind for close() to
        # flush (with a buffer, close raised whenever the free space was not a multiple
        # of the block written, as the coordinator's enrolment key file made it)
        with open(filler, "wb", buffering=0) as fh:
            try:
                while True:
                    fh.write(b"\0" * 65536)
            except OSError:
                pass  # the disk is full
        r = c.get("/health")
        assert r.status_code == 503 and r.json()["store"] is False, r.text
        r = c.post("/api/v1/jobs", small_job())
        assert r.status_code == 503 and "store" in r.json()["detail"], r.text
        filler.unlink()
        assert c.get("/health").status_code == 200
        assert c.post("/api/v1/jobs", small_job()).status_code == 201
        assert c.get(f"/api/v1/jobs/{first}").json()["status"] == "queued"
    finally:
        c.close()
        subprocess.run(["umount", "-l", str(fs)])


def run_cli(*args):
    return subprocess.run([ISLANDGP, *args], capture_output=True, text=True, timeout=120)


def one_line(proc, *words):
    err = proc.stderr.strip()
    assert proc.returncode == 2 and "Traceback" not in err and len(err.splitlines()) == 1, err
    for w in words:
        assert w in err, (w, err)


def test_a_corrupt_database_is_one_line_naming_the_file(tmp_path):
    db = tmp_path / "bad.db"
    db.write_bytes(b"this is not an SQLite database, just bytes\x00" * 100)
    one_line(run_cli("coordinator", "--db", str(db), "--port", "0"), str(db))


def room_text(walls: list, start=(1.25, 1.25)) -> str:
    return json.dumps(
        {"name": "x", "walls": walls, "start": {"x": start[0], "y": start[1], "heading": 0}}
    )


HUGE = 3000  # a square room this many metres a side: 36 million cells of 0.5 m


@pytest.mark.parametrize(
    "content, fault",
    [
        (room_text([[0, 0, 1e308, 0]]), "beyond"),
        ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
        (
            room_text(
                [[0, 0, HUGE, 0], [HUGE, 0, HUGE, HUGE], [HUGE, HUGE, 0, HUGE], [0, HUGE, 0, 0]]
            ),
            "cells",
        ),
    ],
)
def test_room_files_that_cannot_be_used_are_one_line(tmp_path, content, fault):
    room = tmp_path / "room.json"
    room.write_text(content)
    one_line(run_cli("eval", "--program", "MF", "--rooms", str(room)), str(room), fault)
