"""`islandgp experiment`: reproduce one of the source study's experiments, or run the
noise study its further work names."""

from __future__ import annotations

import argparse
from pathlib import Path

from islandgp.cli.options import add, choice, count
from islandgp.experiments import SCALES, STUDIES


def add_parser(sub) -> None:
    p = sub.add_parser(
        "experiment", help="reproduce one of the source study's experiments (or the noise study)"
    )
    p.add_argument("study", type=choice(*STUDIES), help=", ".join(STUDIES))
    add(p, "--scale", type=choice(*SCALES), default="smoke", help=", ".join(SCALES))
    add(p, "--repetitions", type=count(2), help="runs per configuration (default: the scale's)")
    add(p, "--coordinator", metavar="URL", help="run every run as a job on this coordinator")
    add(p, "--token", help="the coordinator's bearer token")
    add(
        p,
        "--workers",
        type=count(1),
        help="local processes (default: every core) or jobs in flight",
    )
    add(
        p,
        "--behaviour",
        "--behavior",
        default="wall",
        help="the behaviour evolved (default wall, the study's; coverage or a plugin's)",
    )
    add(p, "--out", required=True, env=False, help="output folder (resumable)")
    p.set_defaults(func=cmd_experiment)


def cmd_experiment(args: argparse.Namespace) -> int:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from islandgp.experiments import run_study, write_report

    out = Path(args.out)
    with Progress(
        TextColumn(f"{args.study} ({args.scale})"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("runs"),
        TimeElapsedColumn(),
    ) as progress:
        task = progress.add_task("runs", total=None)
        results = run_study(
            args.study,
            args.scale,
            out,
            args.repetitions,
            args.coordinator,
            args.token,
            args.workers,
            progress=lambda done, total: progress.update(task, completed=done, total=total),
            behaviour=args.behaviour,
        )
    report = write_report(args.study, args.scale, results, out, args.behaviour)
    print(f"{len(results)} runs; report: {report}")
    return 0
