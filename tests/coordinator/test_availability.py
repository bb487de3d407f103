"""Availability under hostile load (issue 27): event streams share one store read per
event, and many streams, silent and trickling sockets or slow requests starve neither
`/health`, the job, nor the router. Real coordinator processes and real sockets."""

from __future__ import annotations

import json
import re
import threading
import time

import httpx
import pytest
from cluster import Cluster, small_job

from islandgp.common.settings import JobSpec

# --- availability: event streams cost little --------------------------------------------


def _streams(store, n: int, cursor: int = 0):
    """`n` event streams of job j1 run as the server runs them (the ASGI response on this
    loop); the bodies each one sent, and a way to make their clients leave."""
    import asyncio

    from islandgp.coordinator.api.event_stream import JobEventStream, JobTails

    tails = JobTails(store)
    bodies: list[list[bytes]] = [[] for _ in range(n)]
    leave = asyncio.Event()

    def one(k: int):
        first = [True]

        async def receive():
            if first[0]:
                first[0] = False
                return {"type": "http.request", "body": b"", "more_body": False}
            await leave.wait()
            return {"type": "http.disconnect"}

        async def send(message):
            if message["type"] == "http.response.body" and message["body"]:
                bodies[k].append(message["body"])

        return JobEventStream(tails, "j1", cursor)({"type": "http"}, receive, send)

    return tails, bodies, leave, [asyncio.ensure_future(one(k)) for k in range(n)]


async def _until(check, seconds: float = 10.0) -> None:
    import asyncio

    deadline = asyncio.get_running_loop().time() + seconds
    while not check():
        assert asyncio.get_running_loop().time() < deadline, "timed out"
        await asyncio.sleep(0.01)


def _counted_store(tmp_path):
    from islandgp.coordinator.store import Store

    store = Store(tmp_path / "s.db")
    spec = JobSpec.model_validate(small_job())
    store.add_job("j1", None, spec.model_dump(mode="json"), spec.islands, b"k" * 32)
    reads = [0]
    events = store.events

    def counted(*args, **kw):
        reads[0] += 1
        return events(*args, **kw)

    store.events = counted  # type: ignore[method-assign]
    return store, reads


def test_event_streams_share_one_store_read_per_event(tmp_path):
    """Item 5: every SSE client read the store through the server's shared thread pool
    every 0.25 s, news or not (500 clients: 2,000 thread hops a second, and /health did
    not answer in 20 s); then each stream read the store once per event, 500 reads for
    each event. Now a stream reads the store for itself only to catch up; then the job's
    streams share its tail: idle, they read nothing, and one event is one read for all
    of them."""
    import asyncio

    store, reads = _counted_store(tmp_path)

    async def scenario() -> None:
        tails, bodies, leave, streams = _streams(store, 20)
        await _until(lambda: "j1" in tails.tails and tails.tails["j1"].streams == 20)
        reads[0] = 0
        await asyncio.sleep(1.0)  # four looks of each stream, with nothing new
        assert reads[0] == 0, reads
        await asyncio.to_thread(store.set_placement, "j1", "needs 2 slots")
        await _until(lambda: all(b"event: placement" in b"".join(b) for b in bodies))
        assert reads[0] == 1, reads  # one read of the new event, for all 20 streams
        leave.set()
        await asyncio.wait_for(asyncio.gather(*streams), 10)
        assert tails.tails == {}  # the job's tail goes with its last stream

    asyncio.run(scenario())
    store.close()


def test_a_stream_behind_its_jobs_tail_gets_every_event_in_order(tmp_path, monkeypatch):
    """A burst of events longer than the tail keeps: a stream that had not yet sent them
    reads them from the store, in order, none twice."""
    import asyncio

    from islandgp.coordinator.api import event_stream

    monkeypatch.setattr(event_stream, "TAIL", 3)
    store, _ = _counted_store(tmp_path)

    async def scenario() -> None:
        tails, bodies, leave, streams = _streams(store, 2)
        await _until(lambda: "j1" in tails.tails and tails.tails["j1"].streams == 2)
        before = [len(b"".join(b)) for b in bodies]

        def burst() -> None:
            for k in range(10):
                store.set_placement("j1", f"wait {k}")

        await asyncio.to_thread(burst)
        text = [""] * 2

        def all_came() -> bool:
            for k in range(2):
                text[k] = b"".join(bodies[k])[before[k] :].decode()
            return all("wait 9" in t for t in text)

        await _until(all_came)
        for t in text:
            waits = [int(x) for x in re.findall(r"wait (\d+)", t)]
            assert waits == list(range(10)), t
        leave.set()
        await asyncio.wait_for(asyncio.gather(*streams), 10)

    asyncio.run(scenario())
    store.close()


@pytest.mark.slow
def test_500_event_streams_starve_neither_health_nor_the_job(tmp_path):
    """Item 5: with 500 SSE clients /health did not answer within 20 s and the job took
    twice as long. Here 500 clients follow a running job from its start: every /health
    probe answers within 5 s, the job finishes, and every stream gets every one of the
    job's generation reports, in order, and its final status, and then ends."""
    import asyncio

    streams = 500
    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        c.start_workers(1)
        c.wait_workers(1)
        job = c.submit(small_job(islands=1, generations=80, population=100))
        got: list[list[tuple[str, str]]] = []

        async def follow() -> None:
            limits = httpx.Limits(max_connections=streams + 10)
            async with httpx.AsyncClient(base_url=c.url, timeout=120, limits=limits) as client:

                async def one() -> list[tuple[str, str]]:
                    out, kind = [], ""
                    async with client.stream("GET", f"/api/v1/jobs/{job}/events") as r:
                        assert r.status_code == 200
                        async for line in r.aiter_lines():
                            if line.startswith("event: "):
                                kind = line[7:]
                            elif line.startswith("data: "):
                                out.append((kind, line[6:]))
                    return out

                got.extend(await asyncio.gather(*(one() for _ in range(streams))))

        follower = threading.Thread(target=lambda: asyncio.run(follow()))
        follower.start()
        probes = []
        while follower.is_alive() and len(probes) < 200:
            probes.append(httpx.get(f"{c.url}/health", timeout=5).status_code)
            time.sleep(0.1)
        follower.join(240)
        assert not follower.is_alive(), "the streams did not end with the job"
        assert probes and set(probes) == {200}, probes
        assert c.get(f"/api/v1/jobs/{job}").json()["status"] == "finished"
        assert len(got) == streams
        for events in got:
            gens = [json.loads(d)["generation"] for k, d in events if k == "generation"]
            assert gens == list(range(81)), gens[:5]  # generation 0, then 80 more
            statuses = [json.loads(d)["status"] for k, d in events if k == "status"]
            assert statuses[-1] == "finished", statuses
    finally:
        c.close()


# --- connections: limits and deadlines ---------------------------------------------------


def _closed_by_server(sock, wait: float) -> bool:
    """Whether the server closed `sock` (EOF, a reset, or a 408/503 and then EOF)."""

    sock.settimeout(wait)
    try:
        while True:
            data = sock.recv(4096)
            if not data:
                return True
            if not data.startswith((b"HTTP/1.1 408", b"HTTP/1.1 503")):
                return False
    except (ConnectionResetError, BrokenPipeError):
        return True
    except TimeoutError:
        return False


# slow: a worker, a job and 730 hostile sockets (about 20 s)
@pytest.mark.slow
def test_silent_and_trickling_sockets_starve_neither_health_nor_the_router(tmp_path):
    """Item 6: 1,000 slow connections were never timed out, and silent sockets ran the
    coordinator out of descriptors, so /health was refused and no worker could join the
    router in the same process. Here the coordinator may open 512 files, and 700 silent
    sockets plus 30 that send a request a byte at a time are held open: /health still
    answers, a worker joins and a job finishes, and the server closes every one of
    those sockets within its request deadline (2 s here)."""
    import socket as socketlib

    c = Cluster(tmp_path, extra=["--request-timeout", "2"], coordinator_files=512)
    silent, trickling, stop = [], [], threading.Event()

    def trickle():
        line = b"GET /api/v1/jobs HTTP/1.1\r\nhost: x\r\n" + b"x-pad: " + b"a" * 200
        for k in range(len(line)):
            for s in trickling:
                try:
                    s.send(line[k : k + 1])
                except OSError:
                    pass
            if stop.wait(0.2):
                return

    try:
        c.start_coordinator()
        for _ in range(700):
            silent.append(socketlib.create_connection(("127.0.0.1", c.http_port)))
        for _ in range(30):
            trickling.append(socketlib.create_connection(("127.0.0.1", c.http_port)))
        threading.Thread(target=trickle, daemon=True).start()
        for _ in range(5):
            assert httpx.get(f"{c.url}/health", timeout=5).status_code == 200
        c.start_workers(2)
        job = c.submit(small_job())
        assert c.wait_job(job, timeout=120)["status"] == "finished"
        still_open = [s for s in silent + trickling if not _closed_by_server(s, 4)]
        assert not still_open, f"{len(still_open)} of 730 hostile sockets still open"
        assert httpx.get(f"{c.url}/health", timeout=5).status_code == 200
    finally:
        stop.set()
        for s in silent + trickling:
            s.close()
        c.close()


def test_a_request_sent_too_slowly_gets_408_and_a_silent_socket_is_closed(tmp_path):
    """Item 6: a socket that never sends a request, and one that stops halfway through
    its headers, are closed after the request deadline; a kept-alive connection serves
    a second request, and a whole request in time is answered."""
    import socket as socketlib

    c = Cluster(tmp_path, extra=["--request-timeout", "1"])
    try:
        c.start_coordinator()
        silent = socketlib.create_connection(("127.0.0.1", c.http_port))
        half = socketlib.create_connection(("127.0.0.1", c.http_port))
        half.sendall(b"GET /health HTTP/1.1\r\nhost: x\r\n")
        with httpx.Client(base_url=c.url, timeout=5) as client:
            assert client.get("/health").status_code == 200
            assert client.get("/health").status_code == 200  # the same connection
        half.settimeout(5)
        assert half.recv(4096).startswith(b"HTTP/1.1 408 Request Timeout")
        assert _closed_by_server(half, 5)
        assert _closed_by_server(silent, 5)
    finally:
        c.close()
