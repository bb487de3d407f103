"""`islandgp island`, `worker`, `router`, `coordinator` and `run`: the processes."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from islandgp.cli.connect import add_config_arg, add_zenoh_args, load_job_file, zenoh_settings
from islandgp.cli.options import SHARED, add, choice, count, number
from islandgp.common.errors import IslandGPError, SettingsError
from islandgp.island.local_processes import cores
from islandgp.wire.trust import CREDENTIALS_ENV, ENROL_ENV, Credentials, enrol_key_from_env


def add_parsers(sub) -> None:
    p = sub.add_parser(
        "island",
        help="run one island of a job (started by hand anywhere)",
        description="Run one island. With ISLANDGP_CREDENTIALS=ASSIGNMENT:SECRET:JOBKEY (hex) "
        "in its environment it signs what it publishes and accepts only signed migrants and "
        "control (local archipelagos do this); without, it is unauthenticated.",
    )
    add_config_arg(p, "the job spec (JSON, as POST /api/v1/jobs); required")
    add(p, "--island", type=count(0), required=True, env=False, help="island index 0..islands-1")
    add(p, "--job", env=False, help="job id (default: derived from the spec)")
    add(p, "--resume", env=False, help="checkpoint file to resume from")
    add(p, "--out", env=False, help="folder for this island's history and checkpoint")
    add_zenoh_args(p)
    p.set_defaults(func=cmd_island)

    p = sub.add_parser(
        "worker",
        help="an idle worker that runs the islands it is assigned",
        description="Run up to --slots islands at once, one process per slot (each a worker "
        "of its own to the coordinator), each island with --threads evaluator threads, so "
        "the worker never runs more threads than the machine has cores. A slot process "
        "that dies is started again; SIGTERM or Ctrl-C stops every slot after the "
        "generation in progress. A coordinator without Zenoh users gives islands only to "
        "workers started with its enrolment key in ISLANDGP_ENROL_KEY (hex; it writes it "
        "to DB.enrol-key: ISLANDGP_ENROL_KEY=$(cat islandgp.db.enrol-key)).",
    )
    add(p, "--id", help="worker id (default: random)")
    add(
        p,
        "--slots",
        type=count(1, 4096),
        default=cores(),
        env=SHARED,
        help=f"islands run at once (default: this machine's cores, {cores()})",
    )
    add(
        p,
        "--threads",
        type=count(1, 4096),
        env=SHARED,
        help="evaluator threads per island (default: max(1, cores // slots))",
    )
    add(
        p,
        "--max-islands",
        type=count(1),
        help="each slot ends after this many islands; the worker exits when all have",
    )
    add_zenoh_args(p)
    p.set_defaults(func=cmd_worker)

    p = sub.add_parser("router", help="a Zenoh router (a session in router mode)")
    add_zenoh_args(p)
    p.set_defaults(func=cmd_router)

    p = sub.add_parser("coordinator", help="the REST coordinator (FastAPI) and its Zenoh router")
    add(p, "--host", default="127.0.0.1", help="HTTP address to listen on (default 127.0.0.1)")
    add(p, "--port", type=count(0, 65535), default=8080, help="HTTP port (default 8080)")
    add(p, "--db", default="islandgp.db", help="SQLite file (default islandgp.db)")
    add(p, "--token", env=SHARED, help="bearer token for submit and cancel (and closed reads)")
    add(
        p,
        "--closed-reads",
        action="store_true",
        env=SHARED,
        help="reading endpoints need the token too",
    )
    add(
        p,
        "--zenoh-listen",
        action="append",
        help="its router's Zenoh endpoint (default tcp/127.0.0.1:7447)",
    )
    add(
        p,
        "--assignment-start-timeout",
        type=number(1, 3600),
        default=60.0,
        help="seconds a worker has to start an island it accepted (default 60)",
    )
    add(
        p,
        "--progress-floor",
        type=number(1, 86400),
        default=120.0,
        help="seconds an island may go without a new generation before it is given to "
        "another worker, at least (default 120; longer for slow generations)",
    )
    add(
        p,
        "--log-level",
        type=choice("debug", "info", "warning", "error"),
        default="info",
        env=SHARED,
        help="log level (default info)",
    )
    for flag, default in (
        ("max-islands", 64),
        ("max-population", 20000),
        ("max-generations", 100000),
        ("max-queued-jobs", 100),
        ("max-body-bytes", 1000000),
        ("max-spec-bytes", 65536),
        ("max-rooms", 200),
        ("heavy-reads", 2),
        ("max-connections", 1000),
    ):
        add(
            p,
            f"--{flag}",
            type=count(1),
            default=default,
            help=f"operator limit: {flag.removeprefix('max-').replace('-', ' ')} "
            f"(default {default})",
        )
    add(
        p,
        "--request-timeout",
        type=number(0.1, 3600),
        default=15.0,
        help="seconds a client has to send a whole request before 408 and close (default 15)",
    )
    add_zenoh_args(p)
    p.set_defaults(func=cmd_coordinator)

    p = sub.add_parser(
        "compile",
        help="compile the evaluator into numba's cache (once per machine; make install does)",
        description="Compile the evaluator's numba kernels into numba's on-disk cache "
        "(numba-<digest of the kernels' sources> under $NUMBA_CACHE_DIR, else under "
        "__pycache__ beside the code), so that every later process "
        "loads them in about a second. make install and the image build run it; run, "
        "evolve and worker do it themselves before they start islands.",
    )
    p.set_defaults(func=cmd_compile)

    p = sub.add_parser("run", help="coordinator + local workers + one job, with live progress")
    add(
        p,
        "--workers",
        type=count(1, 64),
        default=5,
        help="islands at once: one local worker of this many slots (default 5)",
    )
    add_config_arg(p, "job spec (default: the built-in demo job)")
    add(p, "--out", default="runs/make-run", help="folder for the database, logs and results")
    p.set_defaults(func=cmd_run)


def cmd_island(args: argparse.Namespace) -> int:
    from islandgp.island.draw_share import ENV as SHARED_DRAWS_ENV
    from islandgp.island.draw_share import SharedDraws
    from islandgp.island.island_process import run_island_process

    if not args.config:
        raise SettingsError("island needs the job spec: --config JOB.json")
    spec = load_job_file(args.config)
    if not 0 <= args.island < spec.islands:
        raise SettingsError(f"--island {args.island} is outside 0..{spec.islands - 1}")
    resume = None
    if args.resume:
        try:
            resume = Path(args.resume).read_bytes()
        except OSError as exc:
            raise SettingsError(f"--resume {args.resume}: {exc.strerror}") from None
    raw = os.environ.get(CREDENTIALS_ENV)
    shared = os.environ.get(SHARED_DRAWS_ENV)  # set by a launcher of this host's islands
    z = zenoh_settings(args)
    z.check_exposure()
    share = SharedDraws(shared) if shared else None
    summary = run_island_process(
        spec,
        args.island,
        z,
        job=args.job,
        resume=resume,
        out=Path(args.out) if args.out else None,
        credentials=Credentials.from_text(raw) if raw else None,
        share=share,
    )
    print(
        f"island {args.island} {summary.state} at generation {summary.generation}: "
        f"best {summary.best.score:.2f} ({summary.best.steps} steps), "
        f"migrants in {summary.migrants_in} out {summary.migrants_out}"
        + (f"; learning draws made {share.built}, shared {share.loaded}" if share else "")
    )
    return 0 if summary.state == "finished" else 3


def cmd_worker(args: argparse.Namespace) -> int:
    from islandgp.island.supervisor import default_threads, run_supervisor
    from islandgp.island.worker import run_worker

    z = zenoh_settings(args)
    z.check_exposure()
    try:  # a malformed key is one line here, not a traceback in every slot
        enrol_key_from_env(dict(os.environ))
    except IslandGPError as exc:
        raise SettingsError(str(exc)) from None
    threads = args.threads or default_threads(args.slots)
    fixed = [ep for ep in z.listen if not ep.endswith(":0")]
    if args.slots > 1 and fixed:
        raise SettingsError(
            f"--listen {fixed[0]}: each of the {args.slots} slots is a session of its own and "
            "cannot share a port; listen on port 0, connect to a router, or use --slots 1"
        )
    compile_first(logged=True)  # before any slot starts: the slots load the cache
    if args.slots == 1:  # the worker itself runs the island: no supervisor
        return run_worker(z, args.id, args.max_islands, threads)
    return run_supervisor(z, args.slots, threads, args.id, args.max_islands)


def cmd_router(args: argparse.Namespace) -> int:
    """A bare Zenoh router, for compose files and clusters where the official zenohd image
    cannot be pulled."""
    import signal
    import threading

    from islandgp.wire.session import open_session

    z = zenoh_settings(args, mode="router")
    if z.mode != "router":
        raise SettingsError("a router runs in router mode (drop --mode)")
    if not z.listen:
        raise SettingsError("a router needs --listen ENDPOINT")
    z.check_exposure()
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    signal.signal(signal.SIGINT, lambda *a: stop.set())
    with open_session(z):
        print(f"islandgp router listening on {', '.join(z.listen)}", flush=True)
        stop.wait()
    return 0


def cmd_coordinator(args: argparse.Namespace) -> int:
    from islandgp.common.settings import parse_settings
    from islandgp.coordinator.app import create_app
    from islandgp.coordinator.config import CoordinatorSettings
    from islandgp.coordinator.serve import serve

    if args.connect:
        z = zenoh_settings(args)
    else:  # its own router
        z = zenoh_settings(args, mode="router", listen=args.zenoh_listen or ["tcp/127.0.0.1:7447"])
    settings = parse_settings(
        CoordinatorSettings,
        {
            "host": args.host,
            "port": args.port,
            "db": args.db,
            "token": args.token,
            "open_reads": not args.closed_reads,
            "zenoh": z.model_dump(),
            "assignment_start_timeout": args.assignment_start_timeout,
            "progress_floor": args.progress_floor,
            "enrol_key": os.environ.get(ENROL_ENV) or None,
            "limits": {
                "max_islands": args.max_islands,
                "max_population": args.max_population,
                "max_generations": args.max_generations,
                "max_queued_jobs": args.max_queued_jobs,
                "max_body_bytes": args.max_body_bytes,
                "max_spec_bytes": args.max_spec_bytes,
                "max_rooms": args.max_rooms,
                "heavy_reads": args.heavy_reads,
                "max_connections": args.max_connections,
                "request_timeout": args.request_timeout,
            },
        },
    )
    app = create_app(settings)  # opens the store now: a bad database is one line here
    print(
        f"islandgp coordinator on http://{args.host}:{args.port}/ (store {args.db}, "
        f"Zenoh {z.mode} {', '.join(z.listen or z.connect)})",
        flush=True,
    )
    serve(app, args.host, args.port, settings.limits)
    return 0


def cmd_compile(args: argparse.Namespace) -> int:
    from islandgp.island.kernel_warmup import compile_kernels

    say("compiling the evaluator's kernels into numba's cache, or loading them if done")
    seconds = compile_kernels()
    from islandgp.common.jit import kernel_cache_dir

    print(f"evaluator ready in {seconds:.1f} s (numba cache: {kernel_cache_dir()})")
    return 0


def say(message: str) -> None:
    """A line on stderr about a wait (a log or a pipe shows it too)."""
    print(f"{message} ...", file=sys.stderr, flush=True)


def compile_first(spec=None, logged: bool = False) -> None:
    """Compile the kernels a job needs before islands start (they then load the cache),
    saying so when the cache does not hold them yet: a line on stderr, or a log line for
    a process whose stderr is its log (a worker)."""
    import logging

    from islandgp.island.kernel_warmup import compile_kernels

    tell = logging.getLogger("islandgp.cli").info if logged else say
    if spec is None:
        compile_kernels(on_compile=tell)
    else:
        compile_kernels(spec.world, spec.behaviour, on_compile=tell)


def cmd_run(args: argparse.Namespace) -> int:
    from islandgp.cli.job_commands import watch_job
    from islandgp.common.settings import JobSpec, parse_settings
    from islandgp.coordinator.local import DEFAULT_JOB, run_service

    job = dict(DEFAULT_JOB)
    if args.config:
        job = load_job_file(args.config).model_dump(mode="json")
    compile_first(parse_settings(JobSpec, job))
    return run_service(Path(args.out), args.workers, job, watch_job)
