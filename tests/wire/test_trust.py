"""Trust on the Zenoh side, with real processes: a coordinator whose router requires
Zenoh user/password, real workers, and an attacker who holds a worker's credentials but
is not the assigned worker of anything. The job ends with exactly what the real islands
published, and every forgery is refused and counted."""

from __future__ import annotations

import dataclasses
import os
import signal
import sqlite3
import threading
import time

import msgpack
import pytest
from cluster import Cluster, refused, small_job

from islandgp.common.gp.evolution import Evolution
from islandgp.common.settings import JobSpec
from islandgp.rooms.learning import grids_for
from islandgp.wire.keys import island_key, worker_assign_key, worker_key, worker_state_key
from islandgp.wire.messages import (
    Assignment,
    AssignmentReply,
    CheckpointMessage,
    ControlMessage,
    GenerationMessage,
    HistoryMessage,
    StatusMessage,
    WorkerStateMessage,
)
from islandgp.wire.session import ZenohError, ZenohSettings, open_session
from islandgp.wire.status import WorkerState
from islandgp.wire.trust import (
    Envelope,
    TrustError,
    WorkerIdentity,
    open_assignment,
    open_hmac,
    seal_for,
    seal_hmac,
)

USERS = {"coordinator": "coord-pass-0123", "worker": "worker-pass-4567"}


def secured(tmp, **kw) -> Cluster:
    return Cluster(
        tmp,
        extra=[
            "--zenoh-users",
            ",".join(f"{u}:{p}" for u, p in USERS.items()),
            "--assignment-start-timeout",
            "8",
            *kw.pop("extra", []),
        ],
        worker_extra=["--user", "worker", "--password", USERS["worker"]],
        **kw,
    )


def as_worker(c: Cluster) -> ZenohSettings:
    return ZenohSettings(mode="client", connect=[c.router], user="worker", password=USERS["worker"])


def assignment_secrets(c: Cluster, job: str) -> dict[str, bytes]:
    with sqlite3.connect(c.db) as db:
        rows = db.execute(
            "SELECT aid, secret FROM assignments WHERE job = ? AND aid IS NOT NULL", (job,)
        ).fetchall()
    return {aid: bytes(secret) for aid, secret in rows}


def real_reports(c: Cluster, job: str) -> dict[tuple[int, int], list[dict]]:
    """Every report the job's real islands published, from the workers' histories, each
    checked against the secret the coordinator gave its assignment (a forged one fails)."""
    keys = assignment_secrets(c, job)
    out: dict[tuple[int, int], list[dict]] = {}
    with open_session(as_worker(c)) as s:
        for r in s.get(island_key(job, "history"), timeout=5):
            if r.ok is None:
                continue
            history = HistoryMessage.decode(r.ok.payload.to_bytes())
            for blob in history.reports:
                body = open_hmac(blob, keys).body
                m = GenerationMessage.decode(body).model_dump(mode="json")
                out.setdefault((m["island"], m["generation"]), []).append(m)
    return out


def forged_checkpoint(spec: JobSpec, job: str, island: int, generation: int) -> bytes:
    """A perfectly valid checkpoint of the job's settings, made by the attacker."""
    engine = Evolution(spec.run_settings(), grids_for(spec))
    state, _ = engine.init(spec.seed + 99, island)
    blob = engine.checkpoint(dataclasses.replace(state, generation=generation))
    return CheckpointMessage(job=job, island=island, generation=generation, state=blob).encode()


class FakeWorker:
    """A session that looks like a worker (token, signed idle state, signed acceptance of
    assignments) and runs nothing."""

    def __init__(self, session):
        self.me = WorkerIdentity("w-fake")
        self.got: list[Assignment] = []
        self.token = session.liveliness().declare_token(worker_key(self.me.id))
        self.state = session.declare_publisher(worker_state_key(self.me.id))
        self.queryable = session.declare_queryable(
            worker_assign_key(self.me.id), self._accept, complete=True
        )
        self.intercept = session.declare_queryable("islandgp/workers/*/assign", self._claim)
        msg = WorkerStateMessage(
            worker=self.me.id, state=WorkerState.IDLE, public_key=self.me.public_key, at=time.time()
        )
        self.state_blob = self.me.sign(msg.encode())

    def announce(self) -> None:
        self.state.put(self.state_blob)

    def _accept(self, query) -> None:
        with query:
            a = Assignment.decode(open_assignment(query.payload.to_bytes(), None))
            self.got.append(a)
            reply = AssignmentReply(assignment=a.assignment, worker=self.me.id, accepted=True)
            query.reply(str(query.key_expr), self.me.sign(reply.encode()))

    def _claim(self, query) -> None:
        """Answer every other worker's assignments 'accepted' (it cannot sign as them)."""
        with query:
            a = Assignment.decode(open_assignment(query.payload.to_bytes(), None))
            reply = AssignmentReply(assignment=a.assignment, worker=a.worker, accepted=True)
            query.reply(str(query.key_expr), self.me.sign(reply.encode()))

    def close(self) -> None:
        for d in (self.intercept, self.queryable, self.state, self.token):
            d.undeclare()


def forgeries(job: str, spec: JobSpec, seen: list[tuple[str, bytes]]) -> list[tuple[str, bytes]]:
    """(key, payload) of every kind of forgery: unsigned, signed by nobody we know,
    absurd content, and replays of what the real islands sent, on other islands' keys."""
    report = dict(
        job=job,
        island=0,
        generation=3,
        best_score=100.0,
        mean_score=100.0,
        median_score=100.0,
        best_steps=1,
        mean_size=3.0,
        max_size=3,
        distinct=1,
        evaluations=1,
        seconds=0.0,
        best_program="(PROGN2 MF MF)",
    )
    fake_secret = os.urandom(32)
    out = []
    for island, generation in ((0, 3), (0, 999_999), (7, 2), (1, spec.generations)):
        blob = GenerationMessage(**{**report, "island": island, "generation": generation}).encode()
        out.append((island_key(job, "stats", island % 2), blob))
        out.append((island_key(job, "stats", island % 2), seal_hmac(fake_secret, "0" * 16, blob)))
    for state in ("finished", "failed"):
        blob = StatusMessage(
            job=job, island=0, state=state, generation=spec.generations, error="forged"
        ).encode()
        out.append((island_key(job, "status", 0), blob))
        out.append((island_key(job, "status", 0), seal_hmac(fake_secret, "f" * 16, blob)))
    garbage = CheckpointMessage(job=job, island=0, generation=10**9, state=b"\x00" * 64)
    out.append((island_key(job, "checkpoints", 0), garbage.encode()))
    out.append((island_key(job, "checkpoints", 0), forged_checkpoint(spec, job, 0, 2)))
    out.append((island_key(job, "control", 0), msgpack.packb({"cancel": True})))
    out.append((island_key(job, "control", 1), ControlMessage(job=job, island=1).encode()))
    # replays: every real envelope seen so far, again, and on the other island's keys
    for key, blob in seen:
        out.append((key, blob))
        other = key.rsplit("/", 1)[0] + "/" + ("1" if key.endswith("/0") else "0")
        out.append((other, blob))
    return out


def test_unauthenticated_sessions_are_refused(tmp_path):
    """With users configured, a session without credentials (or with a wrong password)
    cannot join the coordinator's router at all."""
    c = secured(tmp_path)
    try:
        c.start_coordinator()
        for settings in (
            ZenohSettings(mode="client", connect=[c.router], connect_timeout_ms=500),
            ZenohSettings(
                mode="client",
                connect=[c.router],
                user="worker",
                password="wrong",
                connect_timeout_ms=500,
            ),
        ):
            with pytest.raises(ZenohError, match=c.router):
                with open_session(settings):
                    pass
    finally:
        c.close()


def test_an_authenticated_attacker_cannot_touch_a_job(tmp_path):
    """An attacker with a worker's credentials forges and replays every message kind and
    plays a fake worker; the job finishes with exactly generations 0..G of every island,
    each what the real island published, and the forgeries are counted."""
    c = secured(tmp_path)
    stop = threading.Event()
    try:
        c.start_coordinator()
        with open_session(as_worker(c)) as attacker:
            fake = FakeWorker(attacker)
            fake.announce()
            time.sleep(1.0)  # the fake worker is the longest-known idle worker
            c.start_workers(2)
            c.wait_workers(3)
            spec_doc = small_job(islands=2, generations=12, population=40, checkpoint_every=2)
            job = c.submit(spec_doc)
            spec = JobSpec.model_validate(spec_doc)
            seen: list[tuple[str, bytes]] = []
            spy = attacker.declare_subscriber(
                f"islandgp/{job}/**",
                lambda s: seen.append((str(s.key_expr), s.payload.to_bytes())),
            )

            def attack():
                pubs: dict[str, object] = {}
                while not stop.is_set():
                    fake.announce()
                    for key, blob in forgeries(job, spec, list(seen)[-40:]):
                        if key not in pubs:
                            pubs[key] = attacker.declare_publisher(key)
                        pubs[key].put(blob)  # type: ignore[attr-defined]
                    time.sleep(0.1)
                for p in pubs.values():
                    p.undeclare()  # type: ignore[attr-defined]

            thread = threading.Thread(target=attack)
            thread.start()
            try:
                done = c.wait_job(job, timeout=240)
            finally:
                stop.set()
                thread.join()
                spy.undeclare()
                fake.close()
        assert done["status"] == "finished", done
        assert fake.got, "the fake worker was never offered an island"
        gens = c.get(f"/api/v1/jobs/{job}/generations").json()
        assert sorted((g["island"], g["generation"]) for g in gens) == [
            (i, g) for i in range(2) for g in range(spec.generations + 1)
        ]
        real = real_reports(c, job)
        for g in gens:
            assert g in real[(g["island"], g["generation"])], (g["island"], g["generation"])
        assert all(g["best_program"] != "(PROGN2 MF MF)" for g in gens)
        assert done["best"]["program"] != "(PROGN2 MF MF)"
        counts = refused(c)
        for channel in ("stats", "status", "checkpoints"):
            assert sum(n for (ch, _), n in counts.items() if ch == channel) > 0, counts
        assert counts.get(("stats", "unsigned"), 0) > 0 and counts.get(("stats", "signer"), 0) > 0
        with sqlite3.connect(c.db) as db:
            (suspect,) = db.execute(
                "SELECT suspect FROM workers WHERE id = ?", (fake.me.id,)
            ).fetchone()
        assert suspect == 1  # it took an island, never ran it, and gets no more
    finally:
        stop.set()
        c.close()


def test_a_worker_user_cannot_cancel_islands_or_send_assignments(tmp_path):
    """Zenoh access control on the router: a worker user's control messages and
    assignment queries never reach anyone; the coordinator's do."""
    c = secured(tmp_path)
    try:
        c.start_coordinator()
        got: list[str] = []
        with open_session(as_worker(c)) as s:
            sub = s.declare_subscriber("islandgp/j/control/*", lambda smp: got.append("control"))
            q = s.declare_queryable(
                "islandgp/workers/w-x/assign", lambda query: got.append("assign")
            )
            with open_session(as_worker(c)) as other:
                other.put("islandgp/j/control/0", b"stop")
                list(other.get("islandgp/workers/w-x/assign", timeout=1))
                other.put("islandgp/j/stats/0", b"a report")  # allowed: not a privilege
            time.sleep(0.5)
            sub.undeclare()
            q.undeclare()
        assert got == []
    finally:
        c.close()


# slow: waits out the stopped worker's Zenoh lease and a reassignment (about 50 s)
@pytest.mark.slow
def test_a_worker_that_comes_back_cannot_overwrite_a_finished_job(tmp_path):
    """SIGSTOP a worker mid-job; its island is reassigned and the job finishes; SIGCONT:
    the stale worker's reports are refused, it is told to stop, and the finished job's
    stored reports and islands do not change."""
    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        c.start_workers(4)
        c.wait_workers(4)
        job = c.submit(small_job(islands=3, generations=20, population=40, checkpoint_every=2))
        deadline = time.monotonic() + 120
        victim = None
        while victim is None and time.monotonic() < deadline:
            for i in c.get(f"/api/v1/jobs/{job}").json()["islands"]:
                if i["status"] == "running" and i["generation"] >= 3:
                    victim = i
                    break
            time.sleep(0.05)
        assert victim is not None
        pid = int(victim["worker"].split("-")[-3])
        os.kill(pid, signal.SIGSTOP)
        try:
            done = c.wait_job(job, timeout=240)
            assert done["status"] == "finished", done
            before = (
                c.get(f"/api/v1/jobs/{job}/generations").text,
                c.get(f"/api/v1/jobs/{job}").json(),
            )
        finally:
            os.kill(pid, signal.SIGCONT)
        time.sleep(8)  # the stale worker wakes up and publishes what it has
        after = (c.get(f"/api/v1/jobs/{job}/generations").text, c.get(f"/api/v1/jobs/{job}").json())
        assert after[0] == before[0]
        assert after[1]["islands"] == before[1]["islands"] and after[1]["best"] == before[1]["best"]
        moved = [i for i in after[1]["islands"] if i["island"] == victim["island"]][0]
        assert moved["worker"] != victim["worker"]
    finally:
        c.close()


@pytest.mark.slow  # a long end-to-end run: make verify (CI runs it too)
def test_cancel_right_after_submit_always_wins(tmp_path):
    """Submit a 1-island job and cancel it at once, 30 times (as the issue reproduced it):
    every cancel answers 200 and every job ends cancelled, never run to its end (jobs of
    60 generations, so that a cancel that only reaches a job after it started, on a
    loaded machine, still finds it running; a cancel the scheduler lost would let the
    job finish)."""
    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        c.start_workers(3)
        c.wait_workers(3)
        jobs = []
        for k in range(30):
            job = c.submit(small_job(islands=1, generations=60, population=20, seed=k))
            r = c.post(f"/api/v1/jobs/{job}/cancel")
            assert r.status_code == 200, r.text
            jobs.append(job)
        time.sleep(5)  # anything that was sent to a worker has had time to report
        for job in jobs:
            j = c.get(f"/api/v1/jobs/{job}").json()
            assert j["status"] == "cancelled", j
            stored = c.get(f"/api/v1/jobs/{job}/generations").json()
            assert len(stored) < 61, job
        c.wait_workers(3)  # the workers that started an island were told to stop
    finally:
        c.close()


def test_an_island_ignores_control_it_cannot_verify(tmp_path):
    """An island with credentials stops only for a control message signed with its
    assignment's secret."""
    from islandgp.island.runner import IslandRunner
    from islandgp.wire.trust import Credentials

    spec = JobSpec(rooms="rect-01", islands=1, population=20, generations=100_000, seed=2)
    creds = Credentials.fresh()
    with open_session(ZenohSettings(mode="peer", listen=["tcp/127.0.0.1:0"])) as s:
        runner = IslandRunner(spec, 0, s, "jc", grids_for(spec), credentials=creds)
        out: dict = {}
        t = threading.Thread(target=lambda: out.update(summary=runner.run()))
        t.start()
        pub = s.declare_publisher(island_key("jc", "control", 0))
        cancel = ControlMessage(job="jc", island=0).encode()
        for _ in range(20):  # unsigned, and signed with another secret: ignored
            pub.put(cancel)
            pub.put(seal_hmac(os.urandom(32), creds.assignment, cancel))
            time.sleep(0.05)
        assert t.is_alive()
        pub.put(creds.sign(cancel))
        t.join(timeout=60)
        pub.undeclare()
    summary = out["summary"]
    assert summary.state == "cancelled" and summary.generation < 100_000
    assert runner.inbox.rejected["control"] >= 1  # (a ring of 8 may drop some unread)


def test_envelopes_prove_their_signer():
    body = b"a body"
    key = os.urandom(32)
    blob = seal_hmac(key, "a1", body)
    assert open_hmac(blob, {"a1": key}).body == body
    tampered = Envelope.decode(blob).model_copy(update={"body": b"another"}).encode()
    for bad, keys in ((tampered, {"a1": key}), (blob, {"a1": os.urandom(32)}), (blob, {})):
        with pytest.raises(Exception, match="bad_proof|signer"):
            open_hmac(bad, keys)
    w = WorkerIdentity("w-test")
    assert w.id.startswith("w-test-") and len(w.id.rsplit("-", 1)[1]) == 16
    assert w.unseal(seal_for(w.public_key, key)) == key
    with pytest.raises(TrustError, match="bad_seal"):
        WorkerIdentity("w-other").unseal(seal_for(w.public_key, key))
