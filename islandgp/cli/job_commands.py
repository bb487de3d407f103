"""`islandgp submit`, `jobs`, `watch`, `fetch` and `cancel`: the coordinator from the
command line."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from islandgp.cli.connect import add_config_arg, load_job_file
from islandgp.cli.options import SHARED, add, choice, count
from islandgp.cli.show import best_lines, waiting
from islandgp.common.errors import SettingsError
from islandgp.common.settings import LearningSettings
from islandgp.coordinator.client import Client
from islandgp.wire.status import JOB_TERMINAL, JobStatus


def _add_url(p: argparse.ArgumentParser) -> None:
    add(
        p,
        "--url",
        default="http://127.0.0.1:8080",
        env=SHARED,
        help="the coordinator (default %(default)s)",
    )
    add(p, "--token", env=SHARED, help="the coordinator's bearer token")


def add_parsers(sub) -> None:
    p = sub.add_parser("submit", help="submit a job spec file; prints the job id")
    add_config_arg(p, "the job spec (JSON, as POST /api/v1/jobs)")
    p.add_argument("spec", nargs="?", help="the job spec, as --config")
    add(p, "--json", action="store_true", help="print the job document the API answered")
    _add_url(p)
    p.set_defaults(func=cmd_submit)

    p = sub.add_parser("jobs", help="list jobs")
    add(p, "--status", type=choice(*JobStatus), help="only jobs of this status")
    add(p, "--limit", type=count(1, 500), default=50, help="at most this many (default 50)")
    add(p, "--json", action="store_true", help="print the API's JSON document")
    _add_url(p)
    p.set_defaults(func=cmd_jobs)

    p = sub.add_parser("watch", help="follow a job live")
    p.add_argument("job", help="job id")
    add(p, "--json", action="store_true", help="no bars: the job's final document as JSON")
    _add_url(p)
    p.set_defaults(func=cmd_watch)

    p = sub.add_parser("fetch", help="download a job's run folder (history, pictures, best)")
    p.add_argument("job", help="job id")
    add(p, "--out", help="the folder to write (default: the job id)")
    add(p, "--json", action="store_true", help="what was written, as JSON")
    _add_url(p)
    p.set_defaults(func=cmd_fetch)

    p = sub.add_parser("cancel", help="cancel a queued or running job")
    p.add_argument("job", help="job id")
    add(p, "--json", action="store_true", help="print the job document the API answered")
    _add_url(p)
    p.set_defaults(func=cmd_cancel)


def cmd_submit(args: argparse.Namespace) -> int:
    if args.config and args.spec:
        raise SettingsError("give the job spec once: --config JOB.json (or JOB.json)")
    path = args.config or args.spec
    if not path:
        raise SettingsError("submit needs the job spec: --config JOB.json")
    spec = load_job_file(path)
    with Client(args.url, args.token) as client:
        job = client.submit(spec)
    for words in job.get("warnings", []):
        print(f"islandgp: warning: {words}", file=sys.stderr)
    print(json.dumps(job) if args.json else job["id"])
    return 0


def cmd_jobs(args: argparse.Namespace) -> int:
    with Client(args.url, args.token) as client:
        doc = client.jobs(args.status, args.limit)
    if args.json:
        print(json.dumps(doc))
        return 0
    for j in doc["data"]:
        best = j.get("best") or {}
        print(
            f"{j['id']}  {j['status']:<9} {100 * j['progress']:5.1f}%  "
            f"{len(j['islands'])} islands  best {best.get('score', float('nan')):6.2f}  "
            f"{j['name'] or ''}"
        )
        if j.get("placement"):
            print(f"    waits: {j['placement']}")
    print(f"{doc['count']} jobs")
    return 0


def cmd_cancel(args: argparse.Namespace) -> int:
    with Client(args.url, args.token) as client:
        job = client.cancel(args.job)
    print(json.dumps(job) if args.json else f"job {args.job} {job['status']}")
    return 0


def cmd_fetch(args: argparse.Namespace) -> int:
    with Client(args.url, args.token) as client:
        # the coordinator scores the best on every room and draws its paths first
        with waiting(
            f"job {args.job}: the coordinator writes its run folder (scoring the best "
            "program and drawing its paths), then it downloads"
        ):
            out = client.fetch(args.job, args.out or args.job)
    files = sorted(p.relative_to(out).as_posix() for p in Path(out).rglob("*") if p.is_file())
    if args.json:
        print(json.dumps({"job": args.job, "out": str(out), "files": files}))
    else:
        print(f"job {args.job}: run folder in {out} ({len(files)} files)")
    return 0


def cmd_watch(args: argparse.Namespace) -> int:
    if args.json:
        with Client(args.url, args.token) as client:
            job = client.wait(args.job)
        print(json.dumps(job))
        return 0 if job["status"] == "finished" else 3
    return watch_job(args.job, args.url, args.token)


def wait_queued(client: Client, job: dict, poll: float = 0.5) -> dict:
    """While the job is queued, say why it waits, and again whenever that changes;
    returns the job once it is not queued."""
    shown: str | None = None
    while job["status"] == JobStatus.QUEUED:
        why = job.get("placement")
        if why and why != shown:
            print(f"job {job['id']} queued: {why}", flush=True)
            shown = why
        time.sleep(poll)
        job = client.job(job["id"])
    return job


def watch_job(job_id: str, url: str, token: str | None) -> int:
    """While the job is queued, why it waits; then per-island progress bars from its
    event stream, then the best program."""
    from rich.progress import BarColumn, Progress, TextColumn

    with Client(url, token) as client:
        job = client.job(job_id)
        if job["status"] == JobStatus.QUEUED:
            job = wait_queued(client, job)
        columns = [
            TextColumn("island {task.fields[island]}"),
            BarColumn(),
            TextColumn(
                "gen {task.completed:>4.0f}/{task.total:.0f}  learning "
                "{task.fields[best]:6.2f}  steps {task.fields[steps]:>6}  "
                "{task.fields[validation]}{task.fields[state]}"
            ),
        ]
        with Progress(*columns) as progress:
            tasks = {
                i["island"]: progress.add_task(
                    "",
                    total=job["spec"]["generations"],
                    island=i["island"],
                    best=i["best_score"] or 0.0,
                    steps=i["best_steps"] or 0,
                    state=i["status"],
                    validation="",
                    completed=max(0, i["generation"]),
                )
                for i in job["islands"]
            }
            picked = LearningSettings.model_validate(
                job["spec"].get("learning") or {}
            ).champion_score_name
            if job["status"] not in JOB_TERMINAL:
                for ev in client.events(job_id):
                    data = ev.data
                    if ev.event == "generation" and data["island"] in tasks:
                        champion = data.get("champion_score")
                        progress.update(
                            tasks[data["island"]],
                            completed=data["generation"],
                            best=data["best_score"],
                            steps=data["best_steps"],
                            validation=f"{picked} {champion:6.2f}  " if champion else "",
                        )
                    elif ev.event == "island" and data.get("island") in tasks:
                        progress.update(tasks[data["island"]], state=data["state"])
                    elif ev.event == "status" and data["status"] in JOB_TERMINAL:
                        break
        job = client.job(job_id)
    best = job.get("best") or {}
    print(f"job {job_id} {job['status']}")
    if best:
        print(best_lines(best))
    return 0 if job["status"] == "finished" else 3
