"""The coordinator's store: one SQLite file in WAL mode.

Holds jobs, island states and assignments, every generation report of every island,
the migration log, the latest checkpoint of each island, best programs, workers, and
an append-only event log that the SSE stream replays (its row id is the event id).
A job is committed before its 201 is sent, so an accepted job survives a crash. The
schema carries a version; migrations in `MIGRATIONS` are applied at start.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections.abc import Iterable
from pathlib import Path

from islandgp.common.errors import IslandGPError
from islandgp.wire.status import (
    ISLAND_HELD,
    JOB_TERMINAL,
    IslandStatus,
    JobStatus,
    WorkerState,
)


def _sql(*values: str) -> str:
    """A SQL list of status literals, e.g. ('assigned', 'running'), from the enums."""
    return "(" + ", ".join(f"'{v}'" for v in sorted(values)) + ")"


HELD = _sql(*ISLAND_HELD)

SCHEMA_VERSION = 3


class StoreError(IslandGPError):
    """The database file cannot be used (not a database, too new, unreadable)."""


MIGRATIONS: dict[int, str] = {
    1: """
    CREATE TABLE jobs (
        id TEXT PRIMARY KEY, name TEXT, spec TEXT NOT NULL, status TEXT NOT NULL,
        created_at REAL NOT NULL, started_at REAL, finished_at REAL, error TEXT,
        best TEXT, seq INTEGER NOT NULL
    );
    CREATE INDEX jobs_status ON jobs(status, seq);
    CREATE TABLE islands (
        job TEXT NOT NULL, island INTEGER NOT NULL, status TEXT NOT NULL,
        worker TEXT, generation INTEGER NOT NULL DEFAULT -1, best_score REAL,
        best_steps INTEGER, best_program TEXT, error TEXT, updated_at REAL,
        PRIMARY KEY (job, island)
    );
    CREATE TABLE generations (
        job TEXT NOT NULL, island INTEGER NOT NULL, generation INTEGER NOT NULL,
        data TEXT NOT NULL, PRIMARY KEY (job, island, generation)
    );
    CREATE TABLE migrations (
        job TEXT NOT NULL, destination INTEGER NOT NULL, source INTEGER NOT NULL,
        generation INTEGER NOT NULL, applied_generation INTEGER NOT NULL,
        count INTEGER NOT NULL, sent_at REAL, applied_at REAL,
        PRIMARY KEY (job, destination, source, generation)
    );
    CREATE TABLE checkpoints (
        job TEXT NOT NULL, island INTEGER NOT NULL, generation INTEGER NOT NULL,
        state BLOB NOT NULL, PRIMARY KEY (job, island)
    );
    CREATE TABLE workers (
        id TEXT PRIMARY KEY, alive INTEGER NOT NULL, state TEXT NOT NULL,
        job TEXT, island INTEGER, first_seen REAL, last_seen REAL
    );
    CREATE TABLE assignments (
        id INTEGER PRIMARY KEY AUTOINCREMENT, job TEXT NOT NULL, island INTEGER NOT NULL,
        worker TEXT NOT NULL, assigned_at REAL NOT NULL, ended_at REAL, reason TEXT,
        from_generation INTEGER
    );
    CREATE TABLE events (
        id INTEGER PRIMARY KEY AUTOINCREMENT, job TEXT NOT NULL, kind TEXT NOT NULL,
        data TEXT NOT NULL, at REAL NOT NULL
    );
    CREATE INDEX events_job ON events(job, id);
    """,
    # trust: each assignment has an id and a secret, each job a key for its migrants;
    # workers are known by their public key; a health row proves the store can write
    2: """
    ALTER TABLE jobs ADD COLUMN job_key BLOB;
    ALTER TABLE islands ADD COLUMN assignment TEXT;
    ALTER TABLE islands ADD COLUMN status_at REAL;
    ALTER TABLE assignments ADD COLUMN aid TEXT;
    ALTER TABLE assignments ADD COLUMN secret BLOB;
    CREATE UNIQUE INDEX assignments_aid ON assignments(aid);
    CREATE INDEX assignments_island ON assignments(job, island, id);
    ALTER TABLE workers ADD COLUMN public_key BLOB;
    ALTER TABLE workers ADD COLUMN suspect INTEGER NOT NULL DEFAULT 0;
    CREATE TABLE health (id INTEGER PRIMARY KEY, at REAL NOT NULL);
    """,
    # slots: a queued job says why it waits; a worker process is one slot of a host
    3: """
    ALTER TABLE jobs ADD COLUMN placement TEXT;
    ALTER TABLE workers ADD COLUMN host TEXT;
    ALTER TABLE workers ADD COLUMN slot INTEGER;
    ALTER TABLE workers ADD COLUMN slots INTEGER;
    ALTER TABLE workers ADD COLUMN threads INTEGER;
    """,
}


def _result(report: dict) -> tuple:
    """A report's result: its champion (chosen on validation rooms), else its best."""
    if report.get("champion_program") is not None:
        return report["champion_score"], report["champion_steps"], report["champion_program"]
    return report["best_score"], report["best_steps"], report["best_program"]


class Store:
    """Thread-safe access: one writer connection behind a lock, a reader per call."""

    def __init__(self, path: str | Path):
        self.path = str(path)
        if self.path != ":memory:":
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.RLock()
        self._local = threading.local()
        self._readers: list[sqlite3.Connection] = []
        self.writes = 0  # committed write transactions so far, in this process
        # figures for /metrics, kept here so a scrape costs no table scan: reports stored
        # now (counted once at start), and migrants stored since start; a transaction's
        # changes count once it commits
        self.report_rows = 0
        self.migrants_stored = 0
        self._delta = [0, 0]
        # each job's latest event id written by this process (event streams read the
        # store only when it moves; see api.routes.jobs.job_events)
        self.last_event: dict[str, int] = {}
        self._new_events: dict[str, int] = {}
        try:
            self._db = self._connect()
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._migrate()
            self.report_rows = self._db.execute("SELECT COUNT(*) FROM generations").fetchone()[0]
        except sqlite3.Error as exc:
            raise StoreError(f"{self.path}: cannot be used as the store: {exc}") from None

    def _connect(self) -> sqlite3.Connection:
        db = sqlite3.connect(self.path, check_same_thread=False, timeout=30, isolation_level=None)
        db.row_factory = sqlite3.Row
        db.execute("PRAGMA busy_timeout=30000")
        return db

    def _migrate(self) -> None:
        with self._lock:
            self._db.execute("CREATE TABLE IF NOT EXISTS schema_version (version INTEGER)")
            row = self._db.execute("SELECT version FROM schema_version").fetchone()
            current = row[0] if row else 0
            if current > SCHEMA_VERSION:
                raise StoreError(
                    f"{self.path}: schema version {current} is newer than "
                    f"this islandgp ({SCHEMA_VERSION})"
                )
            for version in range(current + 1, SCHEMA_VERSION + 1):
                self._db.execute("BEGIN IMMEDIATE")
                for statement in MIGRATIONS[version].split(";"):
                    if statement.strip():
                        self._db.execute(statement)
                self._db.execute("DELETE FROM schema_version")
                self._db.execute("INSERT INTO schema_version VALUES (?)", (version,))
                self._db.execute("COMMIT")

    @property
    def version(self) -> int:
        return self.read("SELECT version FROM schema_version")[0]["version"]

    def close(self) -> None:
        with self._lock:
            for db in self._readers:
                try:
                    db.close()
                except sqlite3.ProgrammingError:  # made in another thread: closed at exit
                    pass
            self._db.close()

    # --- primitives --------------------------------------------------------------------------

    def read(self, sql: str, args: Iterable = ()) -> list[sqlite3.Row]:
        """A read on this thread's own connection (WAL: readers never block the writer)."""
        db = getattr(self._local, "db", None)
        if db is None:
            db = self._local.db = self._connect()
            self._readers.append(db)
        return db.execute(sql, tuple(args)).fetchall()

    def write(self, fn):
        """Run fn(db) in one immediate transaction; returns its result."""
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            self._delta = [0, 0]
            self._new_events = {}
            try:
                out = fn(self._db)
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")
            self.last_event.update(self._new_events)  # what event streams look at
            self.writes += 1  # after the commit: see coordinator.read_cache
            self.report_rows += self._delta[0]
            self.migrants_stored += self._delta[1]
            return out

    def event(self, db: sqlite3.Connection, job: str, kind: str, data: dict) -> int:
        cur = db.execute(
            "INSERT INTO events (job, kind, data, at) VALUES (?, ?, ?, ?)",
            (job, kind, json.dumps(data), time.time()),
        )
        eid = int(cur.lastrowid or 0)
        self._new_events[job] = eid  # known to readers once the transaction commits
        return eid

    # --- jobs --------------------------------------------------------------------------------

    def add_job(
        self, job_id: str, name: str | None, spec: dict, islands: int, job_key: bytes
    ) -> None:
        def fn(db):
            seq = db.execute("SELECT COALESCE(MAX(seq), 0) + 1 FROM jobs").fetchone()[0]
            db.execute(
                "INSERT INTO jobs (id, name, spec, status, created_at, seq, job_key) "
                "VALUES (?, ?, ?, ?, ?, ?, ?)",
                (job_id, name, json.dumps(spec), JobStatus.QUEUED, time.time(), seq, job_key),
            )
            db.executemany(
                "INSERT INTO islands (job, island, status) VALUES (?, ?, ?)",
                [(job_id, i, IslandStatus.QUEUED) for i in range(islands)],
            )
            self.event(db, job_id, "status", {"job": job_id, "status": JobStatus.QUEUED})

        self.write(fn)

    def job(self, job_id: str) -> sqlite3.Row | None:
        rows = self.read("SELECT * FROM jobs WHERE id = ?", (job_id,))
        return rows[0] if rows else None

    def jobs(self, status: str | None, limit: int, offset: int) -> tuple[list[sqlite3.Row], int]:
        where, args = ("WHERE status = ?", [status]) if status else ("", [])
        total = self.read(f"SELECT COUNT(*) AS n FROM jobs {where}", args)[0]["n"]
        rows = self.read(
            f"SELECT * FROM jobs {where} ORDER BY seq DESC LIMIT ? OFFSET ?", [*args, limit, offset]
        )
        return rows, total

    def jobs_with_status(self, status: str) -> list[sqlite3.Row]:
        """Jobs of one status, oldest first."""
        return self.read("SELECT * FROM jobs WHERE status = ? ORDER BY seq", (status,))

    def count_jobs(self, status: str) -> int:
        return self.read("SELECT COUNT(*) AS n FROM jobs WHERE status = ?", (status,))[0]["n"]

    def set_job_status(
        self, job_id: str, status: str, error: str | None = None, best: dict | None = None
    ) -> None:
        now = time.time()

        def fn(db):
            cols: dict[str, object] = {"status": status}
            if status == JobStatus.RUNNING:
                cols["started_at"] = now
            if status in JOB_TERMINAL:
                cols["finished_at"] = now
            if error is not None:
                cols["error"] = error
            if best is not None:
                cols["best"] = json.dumps(best)
            sets = ", ".join(f"{k} = ?" for k in cols)
            db.execute(f"UPDATE jobs SET {sets} WHERE id = ?", [*cols.values(), job_id])
            payload = {"job": job_id, "status": status}
            if error:
                payload["error"] = error
            self.event(db, job_id, "status", payload)

        self.write(fn)

    def islands(self, job_id: str) -> list[sqlite3.Row]:
        return self.read("SELECT * FROM islands WHERE job = ? ORDER BY island", (job_id,))

    def set_island(self, job_id: str, island: int, **cols) -> None:
        cols["updated_at"] = time.time()
        sets = ", ".join(f"{k} = ?" for k in cols)
        self.write(
            lambda db: db.execute(
                f"UPDATE islands SET {sets} WHERE job = ? AND island = ?",
                [*cols.values(), job_id, island],
            )
        )

    # --- ingest ------------------------------------------------------------------------------

    def ingest(self, reports: list[dict], statuses: list[dict], checkpoints: list[dict]) -> int:
        """Store a batch of generation reports, statuses and checkpoints in one transaction.

        Each item carries the `assignment` that signed it (the coordinator's gate checked
        the proof); here, inside the transaction, an item counts only while its job runs,
        a status or checkpoint only from the island's current assignment. A replayed
        generation replaces the stored one (primary key), never duplicates; a report or
        status seen before (a backfill) changes nothing and makes no event. Returns the
        number of reports stored."""

        def fn(db):
            running: dict[str, bool] = {}

            def runs(job: str) -> bool:
                if job not in running:
                    row = db.execute("SELECT status FROM jobs WHERE id = ?", (job,)).fetchone()
                    running[job] = row is not None and row["status"] == JobStatus.RUNNING
                return running[job]

            stored = sum(self._report(db, r) for r in reports if runs(r["job"]))
            for s in statuses:
                if runs(s["job"]):
                    self._status(db, s)
            for c in checkpoints:
                if runs(c["job"]):
                    self._checkpoint(db, c)
            return stored

        return self.write(fn)

    @staticmethod
    def _current(db: sqlite3.Connection, job: str, island: int) -> sqlite3.Row | None:
        return db.execute(
            "SELECT status, assignment, status_at FROM islands WHERE job = ? AND island = ?",
            (job, island),
        ).fetchone()

    def _report(self, db: sqlite3.Connection, item: dict) -> bool:
        r = {k: v for k, v in item.items() if k != "assignment"}
        job, isl, gen = r["job"], r["island"], r["generation"]
        owner = db.execute(
            "SELECT aid FROM assignments WHERE job = ? AND island = ? AND from_generation <= ? "
            "ORDER BY id DESC LIMIT 1",
            (job, isl, gen),
        ).fetchone()
        if owner is None or owner["aid"] != item["assignment"]:
            return False  # the generation belongs to another assignment (now)
        data = json.dumps(r)
        old = db.execute(
            "SELECT data FROM generations WHERE job = ? AND island = ? AND generation = ?",
            (job, isl, gen),
        ).fetchone()
        if old is not None and old["data"] == data:
            return False  # seen before (a backfill or a resend): no change, no event
        db.execute("INSERT OR REPLACE INTO generations VALUES (?, ?, ?, ?)", (job, isl, gen, data))
        self._delta[0] += old is None
        self._delta[1] += sum(m["count"] for m in r.get("applied", []))
        db.execute(
            "UPDATE islands SET generation = MAX(generation, ?), best_score = ?, "
            "best_steps = ?, best_program = ?, updated_at = ? "
            "WHERE job = ? AND island = ? AND generation <= ?",
            (gen, *_result(r), time.time(), job, isl, gen),
        )
        for m in r.get("applied", []):
            db.execute(
                "INSERT OR REPLACE INTO migrations VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    job,
                    m["destination"],
                    m["source"],
                    m["generation"],
                    m["applied_generation"],
                    m["count"],
                    m["sent_at"],
                    m["applied_at"],
                ),
            )
            self.event(db, job, "migration", m)
        self.event(db, job, "generation", {k: v for k, v in r.items() if k != "applied"})
        return True

    def _status(self, db: sqlite3.Connection, item: dict) -> None:
        s = {k: v for k, v in item.items() if k != "assignment"}
        cur = self._current(db, s["job"], s["island"])
        if cur is None or cur["assignment"] != item["assignment"]:
            return  # unknown, or a late word from an earlier assignment
        if cur["status"] in (IslandStatus.CANCELLED, s["state"]):
            return  # cancelled by the user, or no change
        if cur["status_at"] is not None and s["at"] <= cur["status_at"]:
            return  # older than the status it would replace: a replay
        db.execute(
            "UPDATE islands SET status = ?, error = ?, updated_at = ?, status_at = ? "
            "WHERE job = ? AND island = ?",
            (s["state"], s.get("error"), time.time(), s["at"], s["job"], s["island"]),
        )
        # a status's best is a claim nobody checked: the island's result is its last
        # report's, which the gate scored (see coordinator.verify)
        claimed = ("best_program", "best_score", "best_steps", "validated")
        self.event(db, s["job"], "island", {k: v for k, v in s.items() if k not in claimed})

    def _checkpoint(self, db: sqlite3.Connection, c: dict) -> None:
        cur = self._current(db, c["job"], c["island"])
        if cur is None or cur["assignment"] != c["assignment"]:
            return
        db.execute(
            "INSERT INTO checkpoints VALUES (?, ?, ?, ?) "
            "ON CONFLICT (job, island) DO UPDATE SET "
            "generation = excluded.generation, state = excluded.state "
            "WHERE excluded.generation >= generation",
            (c["job"], c["island"], c["generation"], c["state"]),
        )

    def generations_json(
        self, job_id: str, island: int | None, since: int | None, limit: int, offset: int
    ) -> str:
        """The reports as one JSON array, joined from the stored JSON texts unparsed."""
        sql = "SELECT data FROM generations WHERE job = ?"
        args: list = [job_id]
        if island is not None:
            sql += " AND island = ?"
            args.append(island)
        if since is not None:
            sql += " AND generation >= ?"
            args.append(since)
        sql += " ORDER BY island, generation LIMIT ? OFFSET ?"
        return "[" + ",".join(r["data"] for r in self.read(sql, [*args, limit, offset])) + "]"

    def generation_rows(self, job_id: str) -> list[str]:
        """Every stored report of the job, as its JSON text, by island then generation."""
        rows = self.read(
            "SELECT data FROM generations WHERE job = ? ORDER BY island, generation", (job_id,)
        )
        return [r["data"] for r in rows]

    def generation_numbers(self, job_id: str, island: int) -> list[int]:
        rows = self.read(
            "SELECT generation FROM generations WHERE job = ? AND island = ? ORDER BY generation",
            (job_id, island),
        )
        return [r["generation"] for r in rows]

    def migrations(self, job_id: str, limit: int, offset: int) -> list[dict]:
        rows = self.read(
            "SELECT * FROM migrations WHERE job = ? ORDER BY applied_generation, "
            "destination, source, generation LIMIT ? OFFSET ?",
            (job_id, limit, offset),
        )
        return [{k: r[k] for k in r.keys() if k != "job"} for r in rows]

    def checkpoint(self, job_id: str, island: int) -> tuple[int, bytes] | None:
        rows = self.read(
            "SELECT generation, state FROM checkpoints WHERE job = ? AND island = ?",
            (job_id, island),
        )
        return (rows[0]["generation"], bytes(rows[0]["state"])) if rows else None

    def events(self, job_id: str, after: int, limit: int = 500) -> list[sqlite3.Row]:
        return self.read(
            "SELECT id, kind, data FROM events WHERE job = ? AND id > ? ORDER BY id LIMIT ?",
            (job_id, after, limit),
        )

    # --- workers and assignments ---------------------------------------------------------

    def worker_seen(self, worker: str, alive: bool) -> None:
        now = time.time()

        def fn(db):
            db.execute(
                "INSERT INTO workers (id, alive, state, first_seen, last_seen) "
                "VALUES (?, ?, ?, ?, ?) ON CONFLICT (id) DO UPDATE SET "
                "alive = excluded.alive, last_seen = excluded.last_seen",
                (worker, int(alive), WorkerState.IDLE, now, now),
            )
            if not alive:
                db.execute("UPDATE workers SET state = ? WHERE id = ?", (WorkerState.GONE, worker))

        self.write(fn)

    def set_worker(
        self,
        worker: str,
        state: str,
        job: str | None,
        island: int | None,
        slot: tuple[str, int, int, int | None] | None = None,
    ) -> None:
        """The worker's state and assignment; `slot`: (host, slot, slots, threads)."""
        host, index, slots, threads = slot or (worker, 0, 1, None)
        self.write(
            lambda db: db.execute(
                "UPDATE workers SET state = ?, job = ?, island = ?, last_seen = ?, host = ?, "
                "slot = ?, slots = ?, threads = ? WHERE id = ?",
                (state, job, island, time.time(), host, index, slots, threads, worker),
            )
        )

    def workers(self) -> list[sqlite3.Row]:
        return self.read("SELECT * FROM workers ORDER BY first_seen")

    def assign(
        self,
        job_id: str,
        island: int,
        worker: str,
        from_generation: int,
        aid: str,
        secret: bytes,
    ) -> bool:
        """Record an accepted assignment; False (and nothing recorded) when the job is no
        longer running (a cancel that came first)."""

        def fn(db):
            job = db.execute("SELECT status FROM jobs WHERE id = ?", (job_id,)).fetchone()
            if job is None or job["status"] != JobStatus.RUNNING:
                return False
            now = time.time()
            db.execute(
                "UPDATE assignments SET ended_at = ?, reason = 'superseded' "
                "WHERE job = ? AND island = ? AND ended_at IS NULL",
                (now, job_id, island),
            )
            db.execute(
                "INSERT INTO assignments (job, island, worker, assigned_at, "
                "from_generation, aid, secret) VALUES (?, ?, ?, ?, ?, ?, ?)",
                (job_id, island, worker, now, from_generation, aid, secret),
            )
            db.execute(
                "UPDATE islands SET status = ?, worker = ?, assignment = ?, updated_at = ?, "
                "status_at = NULL WHERE job = ? AND island = ?",
                (IslandStatus.ASSIGNED, worker, aid, now, job_id, island),
            )
            # the new assignment replays from its checkpoint: what the island's earlier
            # lineage stored after it goes, so the stored history stays one lineage
            gone = db.execute(
                "DELETE FROM generations WHERE job = ? AND island = ? AND generation >= ?",
                (job_id, island, from_generation),
            )
            self._delta[0] -= gone.rowcount
            db.execute(
                "DELETE FROM migrations WHERE job = ? AND destination = ? "
                "AND applied_generation >= ?",
                (job_id, island, from_generation),
            )
            last = db.execute(
                "SELECT data FROM generations WHERE job = ? AND island = ? AND generation = ?",
                (job_id, island, from_generation - 1),
            ).fetchone()
            kept = _result(json.loads(last["data"])) if last else (None, None, None)
            db.execute(
                "UPDATE islands SET generation = ?, best_score = ?, best_steps = ?, "
                "best_program = ? WHERE job = ? AND island = ?",
                (from_generation - 1, *kept, job_id, island),
            )
            db.execute(
                "UPDATE workers SET state = ?, job = ?, island = ? WHERE id = ?",
                (WorkerState.BUSY, job_id, island, worker),
            )
            self.event(
                db,
                job_id,
                "assignment",
                {
                    "job": job_id,
                    "island": island,
                    "worker": worker,
                    "from_generation": from_generation,
                },
            )
            return True

        return bool(self.write(fn))

    def end_assignment(self, job_id: str, island: int, worker: str, reason: str) -> None:
        self.write(
            lambda db: db.execute(
                "UPDATE assignments SET ended_at = ?, reason = ? WHERE job = ? AND island = ? "
                "AND worker = ? AND ended_at IS NULL",
                (time.time(), reason, job_id, island, worker),
            )
        )

    def assignments(self, job_id: str) -> list[sqlite3.Row]:
        return self.read("SELECT * FROM assignments WHERE job = ? ORDER BY id", (job_id,))

    def last_assigned_at(self, job_id: str, island: int) -> float | None:
        rows = self.read(
            "SELECT MAX(assigned_at) AS t FROM assignments WHERE job = ? AND island = ?",
            (job_id, island),
        )
        return rows[0]["t"]

    def workers_holding_islands(self) -> set[str]:
        """Workers that hold an island of a running job."""
        rows = self.read(
            "SELECT i.worker FROM islands i JOIN jobs j ON j.id = i.job "
            f"WHERE j.status = ? AND i.status IN {HELD}",
            (JobStatus.RUNNING,),
        )
        return {r["worker"] for r in rows}

    def lose_island(self, job_id: str, island: int, worker: str, reason: str) -> None:
        """The island's worker is gone: end its assignment and mark the island lost."""
        now = time.time()

        def fn(db):
            db.execute(
                "UPDATE assignments SET ended_at = ?, reason = ? WHERE job = ? AND island = ? "
                "AND worker = ? AND ended_at IS NULL",
                (now, reason, job_id, island, worker),
            )
            db.execute(
                "UPDATE islands SET status = ?, updated_at = ? WHERE job = ? AND island = ?",
                (IslandStatus.LOST, now, job_id, island),
            )
            self.event(
                db,
                job_id,
                "island",
                {"job": job_id, "island": island, "state": IslandStatus.LOST, "worker": worker},
            )

        self.write(fn)

    def start_job(self, job_id: str) -> bool:
        """queued -> running, atomically: False when the job is no longer queued (a cancel
        won the race)."""

        def fn(db):
            cur = db.execute(
                "UPDATE jobs SET status = ?, started_at = ?, placement = NULL "
                "WHERE id = ? AND status = ?",
                (JobStatus.RUNNING, time.time(), job_id, JobStatus.QUEUED),
            )
            if cur.rowcount:
                self.event(db, job_id, "status", {"job": job_id, "status": JobStatus.RUNNING})
            return cur.rowcount == 1

        return bool(self.write(fn))

    def set_placement(self, job_id: str, placement: str | None) -> bool:
        """Why a queued job waits (None: it does not); an event when it changes. False
        when nothing changed (or the job is no longer queued)."""

        def fn(db):
            cur = db.execute(
                "UPDATE jobs SET placement = ? WHERE id = ? AND status = ? AND placement IS NOT ?",
                (placement, job_id, JobStatus.QUEUED, placement),
            )
            if cur.rowcount:
                self.event(db, job_id, "placement", {"job": job_id, "placement": placement})
            return cur.rowcount == 1

        return bool(self.write(fn))

    def cancel_job(self, job_id: str) -> bool:
        """The job and its unfinished islands become cancelled, in one transaction; False
        when the job had already ended."""
        now = time.time()

        def fn(db):
            cur = db.execute(
                f"UPDATE jobs SET status = ?, finished_at = ? WHERE id = ? "
                f"AND status NOT IN {_sql(*JOB_TERMINAL)}",
                (JobStatus.CANCELLED, now, job_id),
            )
            if cur.rowcount == 0:
                return False
            db.execute(
                "UPDATE islands SET status = ? WHERE job = ? AND status != ?",
                (IslandStatus.CANCELLED, job_id, IslandStatus.FINISHED),
            )
            self.event(db, job_id, "status", {"job": job_id, "status": JobStatus.CANCELLED})
            return True

        return bool(self.write(fn))

    def check(self) -> bool:
        """The store can write: a row written and committed (not counted as a write, so
        the read cache keeps its documents)."""
        try:
            with self._lock:
                self._db.execute("BEGIN IMMEDIATE")
                try:
                    self._db.execute(
                        "INSERT OR REPLACE INTO health (id, at) VALUES (1, ?)", (time.time(),)
                    )
                except BaseException:
                    self._db.execute("ROLLBACK")
                    raise
                self._db.execute("COMMIT")
            return True
        except sqlite3.Error:
            return False

    # --- trust ----------------------------------------------------------------------------

    def job_key(self, job_id: str) -> bytes | None:
        rows = self.read("SELECT job_key FROM jobs WHERE id = ?", (job_id,))
        return bytes(rows[0]["job_key"]) if rows and rows[0]["job_key"] else None

    def assignment_by_id(self, aid: str) -> sqlite3.Row | None:
        rows = self.read("SELECT * FROM assignments WHERE aid = ?", (aid,))
        return rows[0] if rows else None

    def island_assignments(self, job_id: str, island: int) -> list[sqlite3.Row]:
        """The island's assignments, oldest first."""
        return self.read(
            "SELECT * FROM assignments WHERE job = ? AND island = ? AND aid IS NOT NULL "
            "ORDER BY id",
            (job_id, island),
        )

    def set_worker_key(self, worker: str, public_key: bytes) -> None:
        self.write(
            lambda db: db.execute(
                "UPDATE workers SET public_key = ? WHERE id = ? AND public_key IS NULL",
                (public_key, worker),
            )
        )

    def worker_keys(self) -> dict[str, bytes]:
        rows = self.read("SELECT id, public_key FROM workers WHERE public_key IS NOT NULL")
        return {r["id"]: bytes(r["public_key"]) for r in rows}

    def mark_suspect(self, worker: str) -> None:
        self.write(lambda db: db.execute("UPDATE workers SET suspect = 1 WHERE id = ?", (worker,)))

    def suspects(self) -> set[str]:
        return {r["id"] for r in self.read("SELECT id FROM workers WHERE suspect = 1")}

    # --- figures for /metrics ------------------------------------------------------------

    def counts(self) -> dict:
        """Jobs by status and workers by state (`gone`: seen, and their token vanished),
        in one query over the two small tables; reports and migrants are counted in
        memory (`report_rows`, `migrants_stored`)."""
        rows = self.read(
            "SELECT 'job' AS kind, status AS name, COUNT(*) AS n FROM jobs GROUP BY status "
            "UNION ALL SELECT 'worker', CASE WHEN alive = 1 THEN state ELSE ? END, COUNT(*) "
            "FROM workers GROUP BY 2",
            (WorkerState.GONE,),
        )
        jobs = {r["name"]: r["n"] for r in rows if r["kind"] == "job"}
        workers = {r["name"]: r["n"] for r in rows if r["kind"] == "worker"}
        return {"jobs": jobs, "workers": workers}
