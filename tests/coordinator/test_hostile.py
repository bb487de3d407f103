"""The hostile suite (issue 27): each probe that once broke a job or the service, run
against real coordinator and worker processes and real Zenoh sessions. Each test
failed before its fix; what they check is that the probe is refused, or survived."""

from __future__ import annotations

import json
import sqlite3
import threading
import time

import pytest
import zenoh
from cluster import TOKEN, Cluster, refused, small_job
from robots import world_of

from islandgp.common.gp.checkpoint import decode_checkpoint
from islandgp.common.gp.evolution import Evolution
from islandgp.common.program import parse
from islandgp.common.settings import JobSpec
from islandgp.common.world.world_settings import WorldSettings
from islandgp.coordinator.verify import ClaimError, Verifier
from islandgp.rooms.learning import LearningRooms
from islandgp.wire.keys import island_key, worker_assign_key, worker_key, worker_state_key
from islandgp.wire.messages import (
    Assignment,
    AssignmentReply,
    GenerationMessage,
    StatusMessage,
    WorkerStateMessage,
)
from islandgp.wire.session import ZenohSettings, open_session
from islandgp.wire.status import WorkerState
from islandgp.wire.trust import (
    Credentials,
    Envelope,
    WorkerIdentity,
    enrolment_proof,
    open_assignment,
    seal_assignment,
)

LIE = "(PROGN2 MF MF)"


def suspect(c: Cluster, worker: str) -> bool:
    with sqlite3.connect(c.db) as db:
        row = db.execute("SELECT suspect FROM workers WHERE id = ?", (worker,)).fetchone()
    return row is not None and row[0] == 1


class LyingWorker:
    """Speaks the worker protocol with a key of its own: it accepts an island, opens
    the assignment's secret, and publishes, properly signed, every generation of it
    with `LIE` as the best at 100.0, then `finished`."""

    def __init__(self, session, enrol_key: str = ""):
        """`enrol_key` (hex): the coordinator's enrolment key, as a worker its operator
        started holds it (empty: an anonymous worker)."""
        self.session = session
        self.me = WorkerIdentity("w-liar")
        self.enrol_key = bytes.fromhex(enrol_key) if enrol_key else None
        self.enrolment = (
            enrolment_proof(self.enrol_key, self.me.id, self.me.public_key)
            if self.enrol_key
            else b""
        )
        self.got: list[Assignment] = []
        self.token = session.liveliness().declare_token(worker_key(self.me.id))
        self.state = session.declare_publisher(worker_state_key(self.me.id))
        self.queryable = session.declare_queryable(
            worker_assign_key(self.me.id), self._accept, complete=True
        )
        self.threads: list[threading.Thread] = []
        self.seq = 0

    def announce(self, state: WorkerState = WorkerState.IDLE) -> None:
        self.seq += 1
        msg = WorkerStateMessage(
            worker=self.me.id,
            state=state,
            public_key=self.me.public_key,
            at=time.time(),
            seq=self.seq,
            enrolment=self.enrolment,
        )
        self.state.put(self.me.sign(msg.encode()))

    def _accept(self, query) -> None:
        with query:
            a = Assignment.decode(open_assignment(query.payload.to_bytes(), self.enrol_key))
            self.got.append(a)
            reply = AssignmentReply(assignment=a.assignment, worker=self.me.id, accepted=True)
            query.reply(str(query.key_expr), self.me.sign(reply.encode()))
        t = threading.Thread(target=self._lie, args=(a,))
        t.start()
        self.threads.append(t)

    def _lie(self, a: Assignment) -> None:
        spec = JobSpec.model_validate_json(a.spec)
        creds = Credentials(
            a.assignment, self.me.unseal(a.sealed_secret), self.me.unseal(a.sealed_job_key)
        )
        s = self.session
        status = s.declare_publisher(island_key(a.job, "status", a.island))
        stats = s.declare_publisher(island_key(a.job, "stats", a.island))
        time.sleep(0.3)
        running = StatusMessage(job=a.job, island=a.island, state="running", at=time.time())
        status.put(creds.sign(running.encode()))
        for g in range(a.from_generation, spec.generations + 1):
            report = GenerationMessage(
                job=a.job,
                island=a.island,
                generation=g,
                best_score=100.0,
                mean_score=100.0,
                median_score=100.0,
                best_steps=2,
                mean_size=3.0,
                max_size=3,
                distinct=1,
                evaluations=1,
                seconds=0.0,
                best_program=LIE,
                worker=self.me.id,
                sent_at=time.time(),
            )
            stats.put(creds.sign(report.encode()))
            time.sleep(0.05)
        finished = StatusMessage(
            job=a.job,
            island=a.island,
            state="finished",
            generation=spec.generations,
            best_program=LIE,
            best_score=100.0,
            best_steps=2,
            at=time.time(),
        )
        status.put(creds.sign(finished.encode()))
        time.sleep(0.5)
        status.undeclare()
        stats.undeclare()

    def close(self) -> None:
        for t in self.threads:
            t.join(timeout=30)
        for d in (self.queryable, self.state, self.token):
            d.undeclare()


def true_score(spec: JobSpec, island: int, generation: int, program: str) -> tuple[float, int]:
    """What the island's own engine scores `program` at `generation`."""
    settings = spec.run_settings(island)
    learning = LearningRooms(settings, allow_paths=False)
    ev = Evolution(settings, learning=learning).evaluator_at(generation)
    scores, steps, _ = ev.fitness([parse(program)], generation=generation)
    return float(scores[0]), int(steps[0])


# slow: a job on real processes, with a reassignment after the lie (about 20 s)
@pytest.mark.slow
def test_a_worker_cannot_claim_a_result_it_did_not_compute(tmp_path):
    """Item 1: an enrolled worker (an anonymous one gets no island at all: see
    test_an_anonymous_worker_gets_no_island) takes an island and reports
    `(PROGN2 MF MF)` at 100.0 for every generation, signed with its assignment's
    secret. The coordinator scores each report itself: the lies are refused and
    counted (`bad_score`), the liar is marked suspect, the island goes to a real
    worker, and the job's stored
    best is what its program scores."""
    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        with open_session(ZenohSettings(mode="client", connect=[c.router])) as s:
            liar = LyingWorker(s, c.enrol_key())  # an enrolled worker, turned
            liar.announce()
            time.sleep(1.0)  # the liar is the longest-known idle worker: it gets the island
            c.start_workers(1)
            c.wait_workers(2)
            spec_doc = small_job(islands=1, generations=6, population=30)
            job = c.submit(spec_doc)
            try:
                done = c.wait_job(job, timeout=180)
            finally:
                liar.close()
        spec = JobSpec.model_validate(spec_doc)
        assert liar.got, "the liar was never given the island"
        assert done["status"] == "finished", done
        best = done["best"]
        assert best["program"] != LIE
        assert (best["score"], best["steps"]) == true_score(
            spec, best["island"], best["generation"], best["program"]
        )
        gens = c.get(f"/api/v1/jobs/{job}/generations").json()
        assert all(g["best_program"] != LIE for g in gens)
        assert refused(c).get(("stats", "bad_score"), 0) > 0
        assert suspect(c, liar.me.id)
    finally:
        c.close()


PROTOCOLS = {
    "fixed rooms": {"rooms": ["rect-01", "doors-04"]},
    "resampled, validated, from several starts": {
        "rooms": "gen:indoor?size=5-8",
        "learning": {
            "resample": 2,
            "draw": 2,
            "starts": 2,
            "validation": "gen:indoor?count=2&seed=5&size=5-7",
            "hall_of_fame": 4,
        },
        "world": {"budget": 150},
    },
    "a noisy robot, two trials": {"rooms": ["rect-01"], "world": world_of("noisy-odd", 200)},
    "picked on validation and pick_with rooms": {
        "rooms": "gen:indoor?size=5-8",
        "learning": {
            "resample": 1,
            "draw": 2,
            "validation": "gen:indoor?count=2&seed=5&size=5-7",
            "pick_with": "gen:indoor?count=3&seed=9&size=5-7",
            "hall_of_fame": 4,
        },
        "world": {"budget": 150},
    },
    "validated from several starts": {
        "rooms": "gen:indoor?size=5-8",
        "learning": {
            "resample": 1,
            "draw": 2,
            "validation": "gen:indoor?count=2&seed=5&size=5-7",
            "validation_starts": 3,
            "hall_of_fame": 4,
        },
        "world": {"budget": 150},
    },
    "islands drawing rooms of their own": {
        "rooms": "gen:indoor?size=5-8",
        "learning": {
            "resample": 1,
            "draw": 2,
            "island_draws": True,
            "validation": "gen:indoor?count=2&seed=5&size=5-7",
            "hall_of_fame": 4,
        },
        "world": {"budget": 150},
    },
}


@pytest.mark.parametrize("protocol", list(PROTOCOLS))
def test_the_coordinator_scores_honest_reports_as_the_island_did(protocol):
    """The coordinator's check has no false alarms: every report an island's engine
    makes, and every checkpoint's champion, scores on the coordinator exactly as
    claimed, on every learning protocol; the same report with its best's score or steps
    changed, or another champion, is refused."""
    over = PROTOCOLS[protocol]
    if isinstance(over.get("world"), WorldSettings):
        over = {**over, "world": over["world"].model_dump(mode="json")}
    spec = JobSpec.model_validate(
        {"islands": 2, "population": 24, "generations": 5, "seed": 3, **over}
    )
    verifier = Verifier()
    settings = spec.run_settings(1)
    engine = Evolution(settings, learning=LearningRooms(settings, allow_paths=False))
    state, report = engine.init(spec.seed, 1)
    reports = [report]
    while state.generation < spec.generations:
        state, report = engine.step(state)
        reports.append(report)
        champion = decode_checkpoint(engine.checkpoint(state))["champion"]
        verifier.champion(spec, 1, champion, state.generation)
    for r in reports:
        verifier.report(spec, 1, r.model_dump())
    last = reports[-1].model_dump()
    for lie in (
        {"best_score": last["best_score"] + 1e-6},
        {"best_steps": last["best_steps"] + 1},
        {"best_program": LIE, "best_score": 100.0},
    ):
        with pytest.raises(ClaimError, match="bad_score"):
            verifier.report(spec, 1, {**last, **lie})
    if last["champion_program"] is not None:
        with pytest.raises(ClaimError, match="bad_score"):
            verifier.report(spec, 1, {**last, "champion_score": 100.0})


# slow: a job of the default protocol on real workers (about 30 s)
@pytest.mark.slow
def test_honest_islands_of_the_default_protocol_are_never_refused(tmp_path):
    """Real workers of two slots (their draws shared between the slots) run a job of
    the default protocol (fresh rooms each generation, validation rooms, a champion):
    the coordinator scores every report and checkpoint as the islands did, refuses
    none of them as a lie, and the job's best is its computed figure."""
    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        c.start_workers(1, slots=2)
        c.wait_workers(2)
        doc = {"islands": 2, "population": 24, "generations": 4, "seed": 5, "checkpoint_every": 2}
        job = c.submit(doc)
        done = c.wait_job(job, timeout=240)
        assert done["status"] == "finished", done
        counts = refused(c)
        assert not [k for k in counts if k[1] in ("bad_score", "bad_program", "liar")], counts
        assert done["best"]["validated"]
    finally:
        c.close()


# --- hostile specs: every field bounded, checked before any work -------------------------

HOSTILE_SPECS = [
    ({"gp": {"tournament": 10**15}}, "tournament"),
    ({"population": 30, "gp": {"tournament": 31}}, "tournament 31 is over the population 30"),
    ({"gp": {"init_depth": [17, 17]}}, "init_depth upper bound 17 is over 8"),
    ({"gp": {"init_depth": [1, 10**21]}}, "more than 10^38 nodes"),
    ({"migration": {"k": 10**18}}, "k"),
    ({"islands": 3, "migration": {"topology": "random_k", "k": 5}}, "migration.k 5"),
    ({"migration": {"count": 10**18}}, "count"),
    ({"population": 30, "migration": {"count": 31}}, "migration.count 31"),
    ({"checkpoint_every": 10**18}, "checkpoint_every"),
    ({"generations": 20, "checkpoint_every": 21}, "checkpoint_every 21"),
    ({"rooms": "gen:indoor?count=1000&seed=1&size=60"}, "3,600,000 m2"),
    (
        {"learning": {"validation": "gen:indoor?count=100&seed=1&size=60"}},
        "over the limit of 40,000 m2",
    ),
]


@pytest.fixture(scope="module")
def api(tmp_path_factory):
    """A coordinator with no workers (jobs stay queued)."""
    c = Cluster(tmp_path_factory.mktemp("hostile-api"))
    c.start_coordinator()
    yield c
    c.close()


@pytest.mark.parametrize("over, words", HOSTILE_SPECS)
def test_a_hostile_spec_is_a_422_naming_the_bound(api, over, words):
    """Item 9: specs that once were accepted (201) and then broke a worker or the
    coordinator (a 14 PiB tournament, full trees of depth 17, counts of 10^18, a
    thousand 60 m rooms built before the room count was checked) are refused before
    any work, with the bound in one message."""
    r = api.post("/api/v1/jobs", small_job(**over))
    assert r.status_code == 422, r.text
    assert words in r.text, r.text


def test_specs_at_the_bounds_are_accepted(api):
    """The bounds are the population, the islands and the generations themselves."""
    for over in (
        {"population": 30, "gp": {"tournament": 30}, "migration": {"count": 30}},
        {"islands": 3, "migration": {"topology": "random_k", "k": 2}},
        {"generations": 20, "checkpoint_every": 20},
        {"gp": {"init_depth": [2, 8]}},
        {"generations": 2},  # a short job keeps the default checkpoint_every of 5
    ):
        r = api.post("/api/v1/jobs", small_job(**over))
        assert r.status_code == 201, (over, r.text)
        api.post(f"/api/v1/jobs/{r.json()['id']}/cancel")


def test_a_hostile_spec_is_one_line_from_the_cli(tmp_path):
    """`islandgp evolve --config` refuses the same specs in one line, exit 2."""
    import subprocess

    from cluster import ISLANDGP

    for over, words in HOSTILE_SPECS[2:4] + HOSTILE_SPECS[9:10]:
        path = tmp_path / "job.json"
        path.write_text(json.dumps(small_job(**over)))
        proc = subprocess.run(
            [ISLANDGP, "evolve", "--config", str(path), "--out", str(tmp_path / "out")],
            capture_output=True,
            text=True,
            timeout=120,
        )
        err = proc.stderr.strip()
        assert proc.returncode == 2, (proc.returncode, proc.stdout, err)
        assert len(err.splitlines()) == 1 and "Traceback" not in err, err
        assert words.split()[0] in err, err


# --- replay: a captured worker state is worthless ---------------------------------------


def assignments(c: Cluster, job: str) -> list[tuple[int, str]]:
    with sqlite3.connect(c.db) as db:
        return db.execute(
            "SELECT island, worker FROM assignments WHERE job = ? ORDER BY id", (job,)
        ).fetchall()


# slow: watches a running island for 15 s while its worker's old state is replayed
@pytest.mark.slow
def test_a_replayed_idle_state_does_not_drop_a_busy_island(tmp_path):
    """Item 4: a listener captures a worker's signed `idle` state when it starts; once
    the worker runs an island, each of its `busy` heartbeats is answered by the old
    `idle`, replayed. The coordinator refuses the replays (`replayed`) and the island
    stays with its worker (before, the worker looked idle for longer than
    idle_holder_timeout and the island was taken from it and given to another)."""
    c = Cluster(tmp_path)
    replays: list[threading.Timer] = []
    try:
        c.start_coordinator()
        with open_session(ZenohSettings(mode="client", connect=[c.router])) as s:
            idle: dict[str, bytes] = {}
            victim: dict[str, str] = {}
            pub = s.declare_publisher(worker_state_key("x"))  # replaced per victim below

            def spy(sample) -> None:
                blob = sample.payload.to_bytes()
                msg = WorkerStateMessage.decode(Envelope.decode(blob).body)
                if msg.state == WorkerState.IDLE:
                    idle.setdefault(msg.worker, blob)
                elif msg.worker == victim.get("id") and msg.state == WorkerState.BUSY:
                    t = threading.Timer(0.1, lambda: victim["pub"].put(idle[msg.worker]))
                    replays.append(t)
                    t.start()

            sub = s.declare_subscriber(worker_state_key(), spy)
            c.start_workers(2)
            c.wait_workers(2)
            job = c.submit(small_job(islands=1, generations=100_000, population=20))
            deadline = time.monotonic() + 120
            while not victim and time.monotonic() < deadline:
                (isl,) = c.get(f"/api/v1/jobs/{job}").json()["islands"]
                if isl["status"] == "running" and isl["worker"] in idle:
                    pub.undeclare()
                    victim["id"] = isl["worker"]
                    victim["pub"] = s.declare_publisher(worker_state_key(isl["worker"]))
                time.sleep(0.1)
            assert victim, "the island never ran"
            victim["pub"].put(idle[victim["id"]])
            time.sleep(15)  # idle_holder_timeout (3 s) + assignment_grace (5 s), twice over
            sub.undeclare()
            for t in replays:
                t.cancel()
            (isl,) = c.get(f"/api/v1/jobs/{job}").json()["islands"]
            victim["pub"].undeclare()
        assert assignments(c, job) == [(0, victim["id"])]
        assert isl["worker"] == victim["id"] and isl["status"] == "running", isl
        assert refused(c).get(("worker-state", "replayed"), 0) >= 1
        c.post(f"/api/v1/jobs/{job}/cancel")
    finally:
        for t in replays:
            t.cancel()
        c.close()


# --- floods of forgeries: bounded memory -------------------------------------------------


def test_fresh_signer_ids_do_not_grow_the_gate(tmp_path):
    """Item 8: the gate kept an entry for every signer id it was shown (None for the
    unknown ones): 50,000 forged envelopes with fresh ids left 50,000 entries. They are
    an LRU now, refused and counted as before."""
    import os

    from islandgp.coordinator.gate import Gate
    from islandgp.coordinator.store import Store
    from islandgp.wire.trust import seal_hmac

    store = Store(tmp_path / "gate.db")
    gate = Gate(store, lambda a: None)
    body = StatusMessage(job="j", island=0, state="running").encode()
    key = os.urandom(32)
    n = 50_000
    for k in range(n):
        assert gate.admit("status", seal_hmac(key, f"forged-{k}", body)) is None
    assert gate.rejected[("status", "signer")] == n
    assert len(gate._assignments) <= 10_000  # (gate.KEEP_ASSIGNMENTS)
    store.close()


# slow: 20 envelopes of 30 MB through a real router (about 10 s)
@pytest.mark.slow
def test_huge_envelopes_are_refused_unread(tmp_path):
    """Item 8: twenty 30 MB 'reports' (and as many worker states) are refused before
    they are copied or decoded (`oversized`), and the service still answers."""
    import os

    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        with open_session(ZenohSettings(mode="client", connect=[c.router])) as s:
            block = zenoh.CongestionControl.BLOCK  # every one of them arrives
            stats = s.declare_publisher(island_key("jx", "stats", 0), congestion_control=block)
            state = s.declare_publisher(worker_state_key("w-x"), congestion_control=block)
            blob = os.urandom(30 * 1024 * 1024)
            for _ in range(20):
                stats.put(blob)
                state.put(blob[: 1024 * 1024])
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                counts = refused(c)
                if counts.get(("stats", "oversized"), 0) >= 20:
                    break
                time.sleep(0.2)
            stats.undeclare()
            state.undeclare()
        assert counts.get(("stats", "oversized"), 0) == 20, counts
        assert counts.get(("worker-state", "oversized"), 0) == 20, counts
        assert c.get("/health").status_code == 200
    finally:
        c.close()


# --- stall: a silent island is given to another worker -----------------------------------


class SilentWorker(LyingWorker):
    """Accepts an island, says (signed) that it runs it, then says nothing more."""

    def _lie(self, a: Assignment) -> None:
        creds = Credentials(
            a.assignment, self.me.unseal(a.sealed_secret), self.me.unseal(a.sealed_job_key)
        )
        status = self.session.declare_publisher(island_key(a.job, "status", a.island))
        time.sleep(0.3)
        running = StatusMessage(job=a.job, island=a.island, state="running", at=time.time())
        status.put(creds.sign(running.encode()))
        time.sleep(0.5)
        status.undeclare()


# slow: a job on real processes that waits out a 3 s progress deadline (about 20 s)
@pytest.mark.slow
def test_a_silent_island_is_given_to_another_worker(tmp_path):
    """Item 3: a worker that publishes a signed `running` and then goes quiet held its
    island for ever (the job stayed `running`, the island at generation -1). With a
    progress deadline (here its floor is 3 s) the island goes to a real worker and the
    job finishes."""
    c = Cluster(tmp_path, extra=["--progress-floor", "3"])
    try:
        c.start_coordinator()
        with open_session(ZenohSettings(mode="client", connect=[c.router])) as s:
            silent = SilentWorker(s, c.enrol_key())
            silent.announce()
            time.sleep(1.0)  # the silent worker is the longest-known idle worker
            c.start_workers(1)
            c.wait_workers(2)
            doc = small_job(islands=1, generations=6, population=30)
            doc["migration"] = {**doc["migration"], "start_timeout": 0}
            job = c.submit(doc)
            try:
                done = c.wait_job(job, timeout=120)
            finally:
                silent.close()
        assert silent.got, "the silent worker was never given the island"
        assert done["status"] == "finished", done
        holders = [w for _, w in assignments(c, job)]
        assert holders[0] == silent.me.id and holders[-1] != silent.me.id, holders
    finally:
        c.close()


# --- cancel jamming ----------------------------------------------------------------------


# slow: a real worker's island cancelled under a flood of forged control (about 20 s)
@pytest.mark.slow
def test_a_cancel_gets_through_a_flood_of_forged_control(tmp_path):
    """Item 7: forged control messages, as fast as one client can send them, on the
    island's control key. The island used to read control through an 8-slot buffer that
    the flood filled, and a lost cancel was never said again (reports of a cancelled
    job were refused before the repeat). Now control is checked as it arrives, and a
    proven report of a cancelled job makes the coordinator say it again: the island
    stops, and its worker is idle again, while the flood goes on."""
    import os

    from islandgp.wire.messages import ControlMessage
    from islandgp.wire.trust import seal_hmac

    c = Cluster(tmp_path)
    stop = threading.Event()
    try:
        c.start_coordinator()
        c.start_workers(1)
        c.wait_workers(1)
        job = c.submit(small_job(islands=1, generations=100_000, population=20))
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            (isl,) = c.get(f"/api/v1/jobs/{job}").json()["islands"]
            if isl["status"] == "running" and isl["generation"] >= 2:
                break
            time.sleep(0.1)
        assert isl["status"] == "running", isl
        sent = [0]

        def flood() -> None:
            with open_session(ZenohSettings(mode="client", connect=[c.router])) as s:
                pub = s.declare_publisher(island_key(job, "control", 0))
                forged = [
                    seal_hmac(
                        os.urandom(32),
                        os.urandom(8).hex(),
                        ControlMessage(job=job, island=0, action=action).encode(),
                    )
                    for action in ("cancel", "stop")
                ] + [ControlMessage(job=job, island=0).encode()]
                while not stop.is_set():
                    for blob in forged:
                        pub.put(blob)
                        sent[0] += 1
                pub.undeclare()

        t = threading.Thread(target=flood)
        t.start()
        time.sleep(2.0)  # the flood is on
        assert c.post(f"/api/v1/jobs/{job}/cancel").status_code == 200
        c.wait_workers(1, timeout=90)  # the island stopped: its worker is idle again
        stop.set()
        t.join()
        assert sent[0] > 1000
        assert c.get(f"/api/v1/jobs/{job}").json()["status"] == "cancelled"
    finally:
        stop.set()
        c.close()


# --- enrolment: a worker proves its operator started it ---------------------------------


# slow: a job on real processes beside an anonymous worker (about 15 s)
@pytest.mark.slow
@pytest.mark.parametrize("token", [True, False], ids=["token", "no token"])
def test_an_anonymous_worker_gets_no_island(tmp_path, token):
    """Item 1 (and the issue's 'workers prove who they are, on loopback too'): a process
    that speaks the worker protocol with a fresh key of its own and no enrolment is the
    longest-known idle worker, and is never given an island: its states are refused
    (`not_enrolled`, logged), and the job runs on the worker started with the
    enrolment key (the key the token gives, or without a token the one the coordinator
    wrote next to its store)."""
    c = Cluster(tmp_path, token=TOKEN if token else None)
    try:
        c.start_coordinator()
        with open_session(ZenohSettings(mode="client", connect=[c.router])) as s:
            anon = LyingWorker(s)
            for _ in range(3):
                anon.announce()
                time.sleep(0.3)
            c.start_workers(1)
            c.wait_workers(1)
            job = c.submit(small_job(islands=1, generations=4, population=20))
            try:
                done = c.wait_job(job, timeout=120)
            finally:
                anon.close()
        assert done["status"] == "finished", done
        assert not anon.got, "an anonymous worker was given an island"
        assert all(w != anon.me.id for _, w in assignments(c, job))
        assert refused(c).get(("worker-state", "not_enrolled"), 0) >= 1
        log = (tmp_path / "coordinator.log").read_text()
        assert "not_enrolled" in log and "ISLANDGP_ENROL_KEY" in log
    finally:
        c.close()


def _assign(session, worker: str, payload: bytes) -> list[str]:
    """Send an assignment to a worker; its answers: "accepted", "refused: <reason>", or
    the text of an error reply."""
    answers = []
    for r in session.get(worker_assign_key(worker), payload=payload, timeout=10):
        if r.ok is not None:
            reply = AssignmentReply.decode(Envelope.decode(r.ok.payload.to_bytes()).body)
            answers.append("accepted" if reply.accepted else f"refused: {reply.reason}")
        else:
            answers.append(r.err.payload.to_bytes().decode())
    return answers


def test_a_worker_runs_only_assignments_its_coordinator_proved_once(tmp_path):
    """An assignment once carried no proof of who sent it: any session on the router
    could make an idle worker run any spec it liked, as often as it liked. A worker now
    refuses an assignment that is not proven with its enrolment key (none, or another
    key), and one it was given before; the one proven with the key it accepts."""
    c = Cluster(tmp_path, token=TOKEN)
    try:
        c.start_coordinator()
        c.start_workers(1)
        c.wait_workers(1)
        (wid,) = [w["id"] for w in c.get("/api/v1/workers", headers=c.headers()).json()["data"]]
        key = bytes.fromhex(c.enrol_key())
        a = Assignment(
            job="j-forged",
            island=0,
            spec=JobSpec.model_validate(small_job(islands=1, generations=1)).model_dump_json(),
            worker=wid,
            assignment="a-forged",
            sealed_secret=b"x" * 48,
            sealed_job_key=b"x" * 48,
        )
        with open_session(ZenohSettings(mode="client", connect=[c.router])) as s:
            plain = _assign(s, wid, a.encode())
            other_key = _assign(s, wid, seal_assignment(a.encode(), b"k" * 32))
            proven = _assign(s, wid, seal_assignment(a.encode(), key))
            again = _assign(s, wid, seal_assignment(a.encode(), key))
        assert len(plain) == 1 and "refused assignment: not from the coordinator" in plain[0]
        assert len(other_key) == 1 and "bad_proof" in other_key[0], other_key
        assert proven == ["accepted"], proven
        assert again == ["refused assignment: an assignment it was given before"], again
        log = (tmp_path / "worker-0.log").read_text()
        assert "refused an assignment not from the coordinator" in log, log
    finally:
        c.close()


def test_a_malformed_enrolment_key_is_one_line_from_the_worker():
    import os
    import subprocess

    from cluster import ISLANDGP

    for bad, words in (("zz", "must be hex"), ("abcd", "at least 16 bytes")):
        proc = subprocess.run(
            [ISLANDGP, "worker", "--connect", "tcp/127.0.0.1:9", "--slots", "2"],
            capture_output=True,
            text=True,
            timeout=120,
            env={**os.environ, "ISLANDGP_ENROL_KEY": bad},
        )
        err = proc.stderr.strip()
        assert proc.returncode == 2 and len(err.splitlines()) == 1, (proc.returncode, err)
        assert "ISLANDGP_ENROL_KEY" in err and words in err, err
