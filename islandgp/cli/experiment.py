"""`islandgp experiment`: reproduce one of the source study's experiments, or run the
noise study its further work names."""

from __future__ import annotations

import argparse
import contextlib
import datetime
import sys
import time
from pathlib import Path

from islandgp.cli.options import SHARED, add, choice, count
from islandgp.experiments import SCALES, STUDIES


def add_parser(sub) -> None:
    p = sub.add_parser(
        "experiment", help="reproduce one of the source study's experiments (or the noise study)"
    )
    p.add_argument("study", type=choice(*STUDIES), help=", ".join(STUDIES))
    add(p, "--scale", type=choice(*SCALES), default="smoke", help=", ".join(SCALES))
    add(p, "--repetitions", type=count(2), help="runs per configuration (default: the scale's)")
    add(p, "--coordinator", metavar="URL", help="run every run as a job on this coordinator")
    add(p, "--token", env=SHARED, help="the coordinator's bearer token")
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
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from islandgp.experiments import run_study, write_report

    out = Path(args.out)
    label = f"{args.study} ({args.scale})"
    console = Console(stderr=True)
    with contextlib.ExitStack() as stack:
        if console.is_terminal:
            progress = stack.enter_context(
                Progress(
                    TextColumn(label),
                    BarColumn(),
                    MofNCompleteColumn(),
                    TextColumn("runs"),
                    TimeElapsedColumn(),
                    console=console,
                )
            )
            task = progress.add_task("runs", total=None)

            def show(done: int, total: int) -> None:
                progress.update(task, completed=done, total=total)

        else:  # a log file or a pipe: a line per finished run, which a bar cannot give
            started = time.monotonic()

            def show(done: int, total: int) -> None:
                took = datetime.timedelta(seconds=round(time.monotonic() - started))
                print(f"{label}: {done}/{total} runs, {took}", file=sys.stderr, flush=True)

        results = run_study(
            args.study,
            args.scale,
            out,
            args.repetitions,
            args.coordinator,
            args.token,
            args.workers,
            progress=show,
            behaviour=args.behaviour,
        )
    report = write_report(args.study, args.scale, results, out, args.behaviour)
    print(f"{len(results)} runs; report: {report}")
    return 0
