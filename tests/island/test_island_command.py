"""`islandgp island`: islands started by hand, in client mode through a router, and
resumed from a checkpoint."""

from __future__ import annotations

import json
import queue
import shutil
import subprocess
import sys
from pathlib import Path

from islandgp.island.local_processes import free_ports
from islandgp.wire.keys import key
from islandgp.wire.messages import CheckpointMessage, GenerationMessage
from islandgp.wire.session import ZenohSettings, open_session

ISLANDGP = shutil.which("islandgp", path=str(Path(sys.executable).parent))


def job_file(tmp_path: Path, **over) -> Path:
    spec = {
        "name": "by-hand",
        "behaviour": "wall",
        "rooms": "rect-01,u-shape-02",
        "islands": 2,
        "population": 30,
        "generations": 6,
        "seed": 3,
        "checkpoint_every": 2,
        "migration": {"interval": 2, "fraction": 0.1, "start_timeout": 30},
    }
    spec.update(over)
    path = tmp_path / "job.json"
    path.write_text(json.dumps(spec))
    return path


def collect(session, job: str, kind: str) -> queue.Queue:
    q: queue.Queue = queue.Queue()
    sub = session.declare_subscriber(key(job, kind, "*"), lambda s: q.put(s.payload.to_bytes()))
    return q, sub


def drain(q: queue.Queue) -> list[bytes]:
    out = []
    while not q.empty():
        out.append(q.get())
    return out


def test_islands_started_by_hand_through_a_router(tmp_path):
    """Two `islandgp island --connect` processes (client mode) find each other through a
    router, exchange migrants and finish; their figures reach any subscriber. Sync
    migration: async, one island can finish its 20 short generations before the other,
    slower to start on a loaded machine, sends anything."""
    (port,) = free_ports(1)
    router = f"tcp/127.0.0.1:{port}"
    path = job_file(
        tmp_path,
        generations=20,
        migration={"interval": 2, "fraction": 0.1, "start_timeout": 30, "mode": "sync"},
    )
    with open_session(ZenohSettings(mode="router", listen=[router])) as session:
        q, sub = collect(session, "hand-job", "stats")
        try:
            procs = [
                subprocess.Popen(
                    [
                        ISLANDGP,
                        "island",
                        "--job-file",
                        str(path),
                        "--island",
                        str(i),
                        "--job",
                        "hand-job",
                        "--connect",
                        router,
                        "--out",
                        str(tmp_path / "out"),
                    ],
                    stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE,
                    text=True,
                )
                for i in range(2)
            ]
            outs = [p.communicate(timeout=180) for p in procs]
        finally:
            sub.undeclare()
        reports = [GenerationMessage.decode(b) for b in drain(q)]
    for p, (out, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
        assert "finished at generation 20" in out
    for i in range(2):
        mine = sorted(r.generation for r in reports if r.island == i)
        assert mine == list(range(21))
        assert max(r.migrants_in for r in reports if r.island == i) > 0
        hist = json.loads((tmp_path / "out" / f"island-{i}.history.json").read_text())
        assert [h["generation"] for h in hist] == list(range(21))
        assert (tmp_path / "out" / f"island-{i}.checkpoint.bin").stat().st_size > 0


def test_restarted_island_resumes_from_its_checkpoint(tmp_path):
    """An island restarted from a checkpoint of generation 4 goes on from generation 5,
    exactly as the run that never stopped (no migration here, so it is deterministic)."""
    path = job_file(tmp_path, islands=1, migration={"interval": 100, "start_timeout": 0})
    (port,) = free_ports(1)
    router = f"tcp/127.0.0.1:{port}"
    with open_session(ZenohSettings(mode="router", listen=[router])) as session:
        qs, sub_s = collect(session, "resume-job", "stats")
        qc, sub_c = collect(session, "resume-job", "checkpoints")
        try:
            base = [
                ISLANDGP,
                "island",
                "--job-file",
                str(path),
                "--island",
                "0",
                "--job",
                "resume-job",
                "--connect",
                router,
            ]
            subprocess.run(base, check=True, capture_output=True, timeout=180)
            straight = {m.generation: m for m in map(GenerationMessage.decode, drain(qs))}
            checkpoints = {c.generation: c for c in map(CheckpointMessage.decode, drain(qc))}
            assert sorted(checkpoints) == [0, 2, 4, 6]
            ckpt = tmp_path / "gen4.bin"
            ckpt.write_bytes(checkpoints[4].state)
            proc = subprocess.run(
                base + ["--resume", str(ckpt)], capture_output=True, text=True, timeout=180
            )
            assert proc.returncode == 0, proc.stderr
            resumed = {m.generation: m for m in map(GenerationMessage.decode, drain(qs))}
        finally:
            sub_s.undeclare()
            sub_c.undeclare()
    assert sorted(resumed) == [5, 6]
    skip = {"seconds", "sent_at", "evaluations", "migration_seconds"}
    for g in (5, 6):
        assert resumed[g].model_dump(exclude=skip) == straight[g].model_dump(exclude=skip)


def test_bad_job_file_is_one_clear_line(tmp_path):
    """A job file with a bad field gives one line naming the file and the field."""
    path = job_file(tmp_path, islands=0)
    proc = subprocess.run(
        [ISLANDGP, "island", "--job-file", str(path), "--island", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert str(path) in proc.stderr and "islands" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
