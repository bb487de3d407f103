"""The `islandgp` command: evolve, eval, render, rooms, island, worker, router,
coordinator, submit, jobs, watch, run and experiment.

User mistakes (unknown room, bad program text, bad setting) print one line starting
with `islandgp: error:` and exit with status 2; no traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from islandgp.common.errors import IslandGPError, SettingsError


def _env_default(name: str, default):
    """Every flag also reads ISLANDGP_<FLAG> from the environment."""
    return os.environ.get("ISLANDGP_" + name.upper().replace("-", "_"), default)


def _env_flag(name: str) -> bool:
    """A boolean flag's environment default: ISLANDGP_<FLAG>=1/true/yes turns it on."""
    raw = os.environ.get("ISLANDGP_" + name.upper().replace("-", "_"), "")
    return raw.strip().lower() in ("1", "true", "yes", "on")


def _add_world(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--budget",
        type=int,
        default=_env_default("budget", None),
        help="step budget per room (default 600)",
    )


def _add_rooms(p: argparse.ArgumentParser, default: str | None = "learning") -> None:
    p.add_argument(
        "--rooms",
        default=_env_default("rooms", default),
        required=default is None,
        help="room set name, comma-separated room names, or room file paths (default: %(default)s)",
    )
    p.add_argument(
        "--behaviour",
        "--behavior",
        default=_env_default("behaviour", "wall"),
        help="wall or coverage (default: %(default)s)",
    )


def _world(args) -> dict:
    return {} if args.budget is None else {"budget": int(args.budget)}


def _load_grids(spec, behaviour: str, world_json: dict):
    from islandgp.common.room import build_grid
    from islandgp.common.roomsets import resolve_rooms
    from islandgp.common.settings import WorldSettings, parse_settings

    world = parse_settings(WorldSettings, world_json)
    rooms = resolve_rooms(spec)
    grids = [build_grid(r, world) for r in rooms]
    for g in grids:
        g.targets(behaviour)  # checks the room has targets for this behaviour
    return world, grids


def _canonical_behaviour(name: str) -> str:
    from islandgp.common.behaviours import behaviour_names, canonical_behaviour

    try:
        return canonical_behaviour(name)
    except KeyError:
        raise SettingsError(
            f"unknown behaviour {name!r}; known: {', '.join(behaviour_names())}"
        ) from None


def add_zenoh_args(p: argparse.ArgumentParser, default_mode: str | None = None) -> None:
    """Flags that say how a process joins the Zenoh network (see README: Connecting)."""
    p.add_argument(
        "--connect",
        action="append",
        default=None,
        help="Zenoh endpoint to connect to, e.g. tcp/HOST:7447 (repeatable)",
    )
    p.add_argument(
        "--listen",
        action="append",
        default=None,
        help="Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7448 (repeatable)",
    )
    p.add_argument(
        "--mode",
        choices=["peer", "client", "router"],
        default=_env_default("mode", default_mode),
        help="Zenoh mode (default: client with --connect only, else peer)",
    )
    p.add_argument(
        "--multicast",
        action="store_true",
        default=_env_flag("multicast"),
        help="enable multicast scouting",
    )
    p.add_argument("--tls-root-ca", default=_env_default("tls_root_ca", None))
    p.add_argument("--tls-cert", default=_env_default("tls_cert", None))
    p.add_argument("--tls-key", default=_env_default("tls_key", None))
    p.add_argument(
        "--tls-mtls", action="store_true", default=_env_flag("tls-mtls"), help="mutual TLS"
    )
    p.add_argument("--user", default=_env_default("user", None), help="Zenoh user/password auth")
    p.add_argument("--password", default=_env_default("password", None))
    p.add_argument(
        "--credentials-file",
        default=_env_default("credentials_file", None),
        help="router: file of user:password lines",
    )


def zenoh_settings(args, mode: str | None = None, listen: list[str] | None = None):
    """ZenohSettings from the flags of add_zenoh_args (and ISLANDGP_CONNECT/LISTEN);
    `mode` and `listen` are defaults for commands that have their own (a router)."""
    from islandgp.common.settings import ZenohSettings, parse_settings

    def env_list(name):
        raw = os.environ.get("ISLANDGP_" + name.upper())
        return [x for x in raw.split(",") if x] if raw else []

    connect = args.connect or env_list("connect")
    listen = args.listen or env_list("listen") or listen or []
    mode = args.mode or mode or ("client" if connect and not listen else "peer")
    return parse_settings(
        ZenohSettings,
        {
            "mode": mode,
            "connect": connect,
            "listen": listen,
            "multicast": bool(args.multicast),
            "tls_root_ca": args.tls_root_ca,
            "tls_certificate": args.tls_cert,
            "tls_private_key": args.tls_key,
            "tls_mtls": bool(args.tls_mtls),
            "user": args.user,
            "password": args.password,
            "credentials_file": args.credentials_file,
        },
    )


def load_job_file(path: str):
    from islandgp.common.settings import JobSpec, parse_settings

    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise SettingsError(f"{path}: cannot read: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise SettingsError(f"{path}: not valid JSON: {exc.msg} at line {exc.lineno}") from None
    if not isinstance(data, dict):
        raise SettingsError(f"{path}: a job spec must be a JSON object")
    try:
        return parse_settings(JobSpec, data)
    except SettingsError as exc:
        raise SettingsError(f"{path}: {exc}") from None


def cmd_island(args) -> int:
    from islandgp.island.process import run_island_process

    spec = load_job_file(args.job_file)
    if not 0 <= args.island < spec.islands:
        raise SettingsError(f"--island {args.island} is outside 0..{spec.islands - 1}")
    resume = None
    if args.resume:
        try:
            resume = Path(args.resume).read_bytes()
        except OSError as exc:
            raise SettingsError(f"--resume {args.resume}: {exc.strerror}") from None
    summary = run_island_process(
        spec,
        args.island,
        zenoh_settings(args),
        job=args.job,
        resume=resume,
        out=Path(args.out) if args.out else None,
    )
    print(
        f"island {args.island} {summary['state']} at generation {summary['generation']}: "
        f"best {summary['best_score']:.2f} ({summary['best_steps']} steps), "
        f"migrants in {summary['migrants_in']} out {summary['migrants_out']}"
    )
    return 0 if summary["state"] == "finished" else 3


# --- coordinator, worker and clients ------------------------------------------------------


def cmd_coordinator(args) -> int:
    import uvicorn

    from islandgp.common.settings import parse_settings
    from islandgp.coordinator.app import create_app
    from islandgp.coordinator.settings import CoordinatorSettings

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
            "limits": {
                "max_islands": args.max_islands,
                "max_population": args.max_population,
                "max_generations": args.max_generations,
                "max_queued_jobs": args.max_queued_jobs,
                "max_body_bytes": args.max_body_bytes,
            },
        },
    )
    print(
        f"islandgp coordinator on http://{args.host}:{args.port}/ (store {args.db}, "
        f"Zenoh {z.mode} {', '.join(z.listen or z.connect)})",
        flush=True,
    )
    uvicorn.run(create_app(settings), host=args.host, port=args.port, log_level=args.log_level)
    return 0


def cmd_worker(args) -> int:
    from islandgp.island.worker import run_worker

    return run_worker(zenoh_settings(args), args.id, args.max_islands)


def _client(args):
    import httpx

    headers = {"Authorization": f"Bearer {args.token}"} if args.token else {}
    return httpx.Client(base_url=args.url.rstrip("/"), headers=headers, timeout=30)


def _http_error(resp) -> SettingsError:
    try:
        detail = resp.json().get("detail")
    except ValueError:
        detail = resp.text
    if isinstance(detail, list):
        detail = "; ".join(
            f"{'.'.join(str(x) for x in d.get('loc', []))}: {d.get('msg')}" for d in detail
        )
    return SettingsError(f"HTTP {resp.status_code}: {detail}")


def _request(args, method: str, path: str, **kw):
    import httpx

    try:
        with _client(args) as c:
            resp = c.request(method, path, **kw)
    except httpx.HTTPError as exc:
        raise SettingsError(f"cannot reach {args.url}: {exc}") from None
    if resp.status_code >= 400:
        raise _http_error(resp)
    return resp.json()


def cmd_submit(args) -> int:
    spec = load_job_file(args.spec)
    job = _request(
        args, "POST", "/api/v1/jobs", json=spec.model_dump(mode="json", exclude_unset=True)
    )
    print(job["id"])
    return 0


def cmd_jobs(args) -> int:
    params = {"limit": args.limit}
    if args.status:
        params["status"] = args.status
    doc = _request(args, "GET", "/api/v1/jobs", params=params)
    for j in doc["data"]:
        best = j.get("best") or {}
        print(
            f"{j['id']}  {j['status']:<9} {100 * j['progress']:5.1f}%  "
            f"{len(j['islands'])} islands  best {best.get('score', float('nan')):6.2f}  "
            f"{j['name'] or ''}"
        )
    print(f"{doc['count']} jobs")
    return 0


def cmd_watch(args) -> int:
    import httpx
    from rich.progress import BarColumn, Progress, TextColumn

    job = _request(args, "GET", f"/api/v1/jobs/{args.job}")
    gens = job["spec"]["generations"]
    columns = [
        TextColumn("island {task.fields[island]}"),
        BarColumn(),
        TextColumn(
            "gen {task.completed:>4.0f}/{task.total:.0f}  best "
            "{task.fields[best]:6.2f}  steps {task.fields[steps]:>6}  "
            "{task.fields[state]}"
        ),
    ]
    final = job["status"]
    with Progress(*columns) as progress:
        tasks = {
            i["island"]: progress.add_task(
                "",
                total=gens,
                island=i["island"],
                best=i["best_score"] or 0.0,
                steps=i["best_steps"] or 0,
                state=i["status"],
                completed=max(0, i["generation"]),
            )
            for i in job["islands"]
        }
        last_id = None
        while final not in ("finished", "failed", "cancelled"):
            headers = {"Last-Event-ID": last_id} if last_id else {}
            try:
                with (
                    _client(args) as c,
                    c.stream(
                        "GET", f"/api/v1/jobs/{args.job}/events", headers=headers, timeout=None
                    ) as resp,
                ):
                    if resp.status_code >= 400:
                        resp.read()
                        raise _http_error(resp)
                    event, data = None, None
                    for line in resp.iter_lines():
                        if line.startswith("id:"):
                            last_id = line[3:].strip()
                        elif line.startswith("event:"):
                            event = line[6:].strip()
                        elif line.startswith("data:"):
                            data = json.loads(line[5:].strip())
                        elif line == "" and event and data is not None:
                            if event == "generation" and data["island"] in tasks:
                                progress.update(
                                    tasks[data["island"]],
                                    completed=data["generation"],
                                    best=data["best_score"],
                                    steps=data["best_steps"],
                                )
                            elif event == "island" and data.get("island") in tasks:
                                progress.update(tasks[data["island"]], state=data["state"])
                            elif event == "status":
                                final = data["status"]
                            event, data = None, None
            except httpx.HTTPError:
                import time

                time.sleep(1.0)  # the coordinator may be restarting: resume from last_id
    job = _request(args, "GET", f"/api/v1/jobs/{args.job}")
    best = job.get("best") or {}
    print(
        f"job {args.job} {job['status']}"
        + (
            f": best {best['score']:.2f} ({best['steps']} steps, island {best['island']})"
            if best
            else ""
        )
    )
    if best:
        print(best["program"])
    return 0 if job["status"] == "finished" else 3


def cmd_run(args) -> int:
    import argparse as _ap

    from islandgp.coordinator.local import DEFAULT_JOB, run_service

    job = dict(DEFAULT_JOB)
    if args.job_file:
        job = load_job_file(args.job_file).model_dump(mode="json")

    def watch(job_id, url, token):
        return cmd_watch(_ap.Namespace(job=job_id, url=url, token=token))

    return run_service(Path(args.out), args.workers, job, watch)


def cmd_router(args) -> int:
    """A bare Zenoh router (a session in router mode), for compose files and clusters
    where the official zenohd image cannot be pulled."""
    import signal
    import threading

    z = zenoh_settings(args)
    if z.mode != "router":
        from islandgp.common.settings import ZenohSettings

        z = ZenohSettings(**{**z.model_dump(), "mode": "router"})
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    signal.signal(signal.SIGINT, lambda *a: stop.set())
    from islandgp.wire.session import open_session

    with open_session(z):
        print(f"islandgp router listening on {', '.join(z.listen)}", flush=True)
        stop.wait()
    return 0


def cmd_experiment(args) -> int:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from islandgp.experiments import SCALES, STUDIES, run_study, write_report

    if args.study not in STUDIES:
        raise SettingsError(f"unknown study {args.study!r}; known: {', '.join(STUDIES)}")
    if args.scale not in SCALES:
        raise SettingsError(f"unknown scale {args.scale!r}; known: {', '.join(SCALES)}")
    if args.repetitions is not None and args.repetitions < 2:
        raise SettingsError("--repetitions must be at least 2 (the tests compare samples)")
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
        )
    report = write_report(args.study, args.scale, results, out)
    print(f"{len(results)} runs; report: {report}")
    return 0


# --- evolve ---------------------------------------------------------------------------------


def cmd_evolve(args) -> int:
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from islandgp.common.evolution import Evolution
    from islandgp.common.jit import set_threads
    from islandgp.common.settings import RunSettings, parse_settings
    from islandgp.island import run_folder

    if args.threads:
        set_threads(args.threads)
    gp = {"functions": args.functions}
    if args.init_depth:
        low, _, high = args.init_depth.partition(",")
        try:
            gp["init_depth"] = (int(low), int(high or low))
        except ValueError:
            raise SettingsError(f"--init-depth must be LOW,HIGH, got {args.init_depth!r}") from None
    settings = parse_settings(
        RunSettings,
        {
            "behaviour": args.behaviour,
            "rooms": args.rooms,
            "population": args.population,
            "generations": args.generations,
            "seed": args.seed,
            "gp": gp,
            "world": _world(args),
        },
    )
    world, grids = _load_grids(
        settings.rooms, settings.behaviour, settings.world.model_dump(mode="json")
    )
    out = Path(args.out)
    if args.islands > 1:
        return _evolve_islands(args, settings, out)
    out.mkdir(parents=True, exist_ok=True)
    run_folder.write_settings(out, settings, grids, {"command": "evolve"})
    engine = Evolution(settings, grids)
    history: list[dict] = []
    columns = [
        TextColumn("gen {task.completed:>4.0f}/{task.total:.0f}"),
        BarColumn(),
        TextColumn("best {task.fields[best]:6.2f}  steps {task.fields[steps]:>6}"),
        TimeElapsedColumn(),
    ]
    with Progress(*columns, disable=args.quiet, transient=False) as progress:
        task = progress.add_task("evolve", total=settings.generations, best=0.0, steps=0)
        state, report = engine.init()
        history.append(report.to_dict())
        progress.update(task, completed=0, best=report.best_score, steps=report.best_steps)
        for _ in range(settings.generations):
            state, report = engine.step(state)
            history.append(report.to_dict())
            progress.update(
                task, completed=state.generation, best=report.best_score, steps=report.best_steps
            )
    run_folder.write_history(out, history)
    (out / "checkpoint.bin").write_bytes(engine.checkpoint(state))
    from islandgp.common.render import render_convergence

    render_convergence(
        history,
        out / "convergence.png",
        f"{settings.behaviour} on {len(grids)} rooms, population {settings.population}",
    )
    best = state.population[state.best_index()]
    pictures = run_folder.write_best(
        out, engine.evaluator, best, settings, {"generation": state.generation}
    )
    print(
        f"best program (score {state.scores[state.best_index()]:.2f}, "
        f"steps {int(state.steps[state.best_index()])}):"
    )
    print((out / "best.txt").read_text().strip())
    print(f"run folder: {out}")
    print(f"path pictures: {pictures[0].parent}/ ({len(pictures)} rooms, e.g. {pictures[0]})")
    print(f"convergence plot: {out / 'convergence.png'}")
    return 0


def _evolve_islands(args, settings, out: Path) -> int:
    from islandgp.common.settings import JobSpec, parse_settings
    from islandgp.island.archipelago import run_local

    migration = {
        "interval": args.interval,
        "topology": args.topology,
        "mode": args.mode_migration,
        "selection": args.selection,
        "replacement": args.replacement,
    }
    if args.fraction is not None:
        migration["fraction"] = args.fraction
    spec = parse_settings(
        JobSpec,
        {**settings.model_dump(mode="json"), "islands": args.islands, "migration": migration},
    )
    summary = run_local(spec, out, quiet=args.quiet)
    best = summary["best"]
    if best is None:
        raise SettingsError("no island reported any generation (see the logs/ folder)")
    island, text, score, steps = best
    lost = [i for i, st in summary["statuses"].items() if st != "finished"]
    print(
        f"best program over {spec.islands} islands (island {island}, score {score:.2f}, "
        f"steps {steps}):"
    )
    print(text)
    print(f"run folder: {out}  (job {summary['job']})")
    if summary["pictures"]:
        print(
            f"path pictures: {summary['pictures'][0].parent}/ ({len(summary['pictures'])} rooms,"
            f" e.g. {summary['pictures'][0]})"
        )
    print(f"migration log: {out / 'migrations.jsonl'}")
    if lost:
        print(f"islands that did not finish: {lost} (see {out / 'logs'})")
        return 3
    return 0


# --- eval -----------------------------------------------------------------------------------


def _read_programs(args) -> list[tuple[str, object]]:
    from islandgp.common.errors import ProgramError
    from islandgp.common.program import parse

    texts: list[tuple[str, str]] = []
    for text in args.program or []:
        texts.append(("--program", text))
    if args.programs:
        source = sys.stdin if args.programs == "-" else None
        try:
            lines = (source or open(args.programs, encoding="utf-8")).read().splitlines()
        except OSError as exc:
            raise SettingsError(f"{args.programs}: cannot read: {exc.strerror}") from None
        for n, line in enumerate(lines, 1):
            if line.strip() and not line.lstrip().startswith("#"):
                texts.append((f"{args.programs}:{n}", line))
    if not texts:
        raise SettingsError("give --program TEXT or --programs FILE")
    out = []
    for where, text in texts:
        try:
            out.append((where, parse(text)))
        except ProgramError as exc:
            raise SettingsError(f"{where}: bad program {exc}") from None
    return out


def cmd_eval(args) -> int:
    from islandgp.common.evaluator import Evaluator
    from islandgp.island.run_folder import program_results

    behaviour = _canonical_behaviour(args.behaviour)
    world, grids = _load_grids(args.rooms, behaviour, _world(args))
    programs = _read_programs(args)
    docs = program_results(Evaluator(grids, behaviour, world), [p for _, p in programs])
    for doc in docs:
        if args.json:
            print(json.dumps(doc))
        else:
            print(f"{doc['score']:7.2f}  {doc['steps']:>7} steps  {doc['program']}")
    return 0


# --- render ---------------------------------------------------------------------------------


def cmd_render(args) -> int:
    from islandgp.common.errors import ProgramError
    from islandgp.common.evaluator import Evaluator
    from islandgp.common.program import parse
    from islandgp.common.render import render_trace

    behaviour = _canonical_behaviour(args.behaviour)
    world, grids = _load_grids(args.room, behaviour, _world(args))
    if len(grids) != 1:
        raise SettingsError("--room must name exactly one room")
    try:
        program = parse(args.program)
    except ProgramError as exc:
        raise SettingsError(f"--program: bad program {exc}") from None
    if Path(args.out).suffix.lower() not in (".png", ".svg"):
        raise SettingsError(f"--out {args.out}: must end in .png or .svg")
    trace = Evaluator(grids, behaviour, world).trace(program, 0)
    out = render_trace(trace, grids[0], args.out)
    print(f"{out}: {trace.visited}/{trace.targets} targets visited in {trace.steps} steps")
    return 0


# --- rooms ----------------------------------------------------------------------------------


def cmd_rooms(args) -> int:
    from islandgp.common.behaviours import behaviour_names
    from islandgp.common.room import build_grid, load_room
    from islandgp.common.roomsets import (
        expand,
        read_set,
        resolve_rooms,
        room_names,
        rooms_dir,
        set_names,
    )

    base = rooms_dir()
    if args.action == "list":
        membership: dict[str, list[str]] = {}
        for s in set_names(base):
            for name in read_set(s, base):
                membership.setdefault(name, []).append(s)
        for name in room_names(base):
            room = load_room(base / f"{name}.json")
            sets = ",".join(membership.get(name, [])) or "-"
            print(f"{name:<20} {len(room.walls):>3} walls  sets: {sets}")
        print(
            f"{len(room_names(base))} rooms; sets: "
            + ", ".join(f"{s} ({len(read_set(s, base))})" for s in set_names(base))
        )
        return 0
    if args.action == "check":
        names = expand(args.names or room_names(base))
        failures = 0
        for item in names:
            path = Path(item) if ("/" in item or item.endswith(".json")) else base / f"{item}.json"
            try:
                grid = build_grid(load_room(path))
                counts = {b: int(grid.targets(b).sum()) for b in behaviour_names()}
                print(
                    f"ok    {item:<20} {grid.ncols}x{grid.nrows} cells, "
                    + ", ".join(f"{b} {n}" for b, n in counts.items())
                )
            except IslandGPError as exc:
                failures += 1
                print(f"FAIL  {exc}")
        print(f"{len(names) - failures} ok, {failures} failed")
        return 1 if failures else 0
    if args.action == "show":
        from islandgp.common.render import render_room

        if not args.names:
            raise SettingsError("rooms show needs a room name")
        behaviour = _canonical_behaviour(args.behaviour)
        for room in resolve_rooms(args.names):
            grid = build_grid(room)
            out = (
                Path(args.out)
                if args.out and len(args.names) == 1
                else Path(args.out or ".") / f"{room.name}.png"
            )
            if args.out and len(args.names) == 1 and out.suffix == "":
                out = out / f"{room.name}.png"
            render_room(grid, behaviour, out)
            print(f"{out}: {room.name}, {int(grid.targets(behaviour).sum())} {behaviour} targets")
        return 0
    raise SettingsError(f"unknown rooms action {args.action!r}")


# --- parser ---------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    from islandgp.common.version import __version__

    parser = argparse.ArgumentParser(
        prog="islandgp", description="island-model genetic programming of robot controllers"
    )
    parser.add_argument("--version", action="version", version=f"islandgp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("evolve", help="evolve one population on this machine")
    _add_rooms(p)
    p.add_argument("--population", type=int, default=int(_env_default("population", 1000)))
    p.add_argument("--generations", type=int, default=int(_env_default("generations", 500)))
    p.add_argument(
        "--functions",
        default=_env_default("functions", "MEM3"),
        help="function set MEM0..MEM3 (default: %(default)s)",
    )
    p.add_argument(
        "--init-depth",
        default=_env_default("init_depth", None),
        help="ramped half-and-half depth range LOW,HIGH (default 2,4)",
    )
    p.add_argument("--seed", type=int, default=int(_env_default("seed", 0)))
    p.add_argument("--out", default=_env_default("out", "runs/evolve"), help="run folder")
    p.add_argument("--threads", type=int, default=None, help="evaluator threads (default: all)")
    p.add_argument(
        "--quiet", action="store_true", default=_env_flag("quiet"), help="no progress bar"
    )
    p.add_argument(
        "--islands",
        type=int,
        default=int(_env_default("islands", 1)),
        help="island processes on this machine (population is per island)",
    )
    p.add_argument("--interval", type=int, default=5, help="generations between migrations")
    p.add_argument("--fraction", type=float, default=None, help="share that emigrates (0.1)")
    p.add_argument(
        "--topology", default="fully_connected", help="fully_connected, ring or random_k"
    )
    p.add_argument("--migration-mode", dest="mode_migration", default="async", help="async or sync")
    p.add_argument("--selection", default="best", help="emigrants: best, tournament, random")
    p.add_argument(
        "--replacement", default="worst", help="immigrants replace: worst, random, tournament_worst"
    )
    _add_world(p)
    p.set_defaults(func=cmd_evolve)

    p = sub.add_parser("island", help="run one island of a job (started by hand anywhere)")
    p.add_argument("--job-file", required=True, help="the job spec (JSON, as POST /api/v1/jobs)")
    p.add_argument("--island", type=int, required=True, help="island index 0..islands-1")
    p.add_argument("--job", default=None, help="job id (default: derived from the spec)")
    p.add_argument("--resume", default=None, help="checkpoint file to resume from")
    p.add_argument("--out", default=None, help="folder for this island's history and checkpoint")
    add_zenoh_args(p)
    p.set_defaults(func=cmd_island)

    p = sub.add_parser("eval", help="score programs on rooms")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--program", action="append", help="program text (repeatable)")
    g.add_argument("--programs", help="file with one program per line ('-' for stdin)")
    _add_rooms(p)
    p.add_argument(
        "--json", action="store_true", default=_env_flag("json"), help="one JSON line per program"
    )
    _add_world(p)
    p.set_defaults(func=cmd_eval)

    p = sub.add_parser("render", help="draw a program's path in a room")
    p.add_argument("--program", required=True)
    p.add_argument("--room", required=True, help="room name or room file path")
    p.add_argument("--behaviour", "--behavior", default="wall")
    p.add_argument("--out", required=True, help="FILE.png or FILE.svg")
    _add_world(p)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("rooms", help="list, check or show rooms")
    p.add_argument("action", choices=["list", "check", "show"])
    p.add_argument("names", nargs="*", help="room names, set names or room files")
    p.add_argument("--behaviour", "--behavior", default="wall")
    p.add_argument("--out", default=None, help="show: output PNG (or folder for several rooms)")
    p.set_defaults(func=cmd_rooms)
    p = sub.add_parser("coordinator", help="the REST coordinator (FastAPI) and its Zenoh router")
    p.add_argument("--host", default=_env_default("host", "127.0.0.1"))
    p.add_argument("--port", type=int, default=int(_env_default("port", 8080)))
    p.add_argument("--db", default=_env_default("db", "islandgp.db"), help="SQLite file")
    p.add_argument(
        "--token", default=_env_default("token", None), help="bearer token for submit and cancel"
    )
    p.add_argument(
        "--closed-reads",
        action="store_true",
        default=_env_flag("closed-reads"),
        help="reading endpoints need the token too",
    )
    p.add_argument(
        "--zenoh-listen",
        action="append",
        default=None,
        help="router endpoint (default tcp/127.0.0.1:7447)",
    )
    p.add_argument("--log-level", default=_env_default("log_level", "warning"))
    for flag, default in (
        ("max-islands", 64),
        ("max-population", 20000),
        ("max-generations", 100000),
        ("max-queued-jobs", 100),
        ("max-body-bytes", 1000000),
    ):
        p.add_argument(
            f"--{flag}",
            type=int,
            default=int(_env_default(flag, default)),
            help="operator limit (default: %(default)s)",
        )
    add_zenoh_args(p)
    p.set_defaults(func=cmd_coordinator)

    p = sub.add_parser("experiment", help="reproduce one of the source study's experiments")
    p.add_argument("study", help="depth, memory, islands or generalisation")
    p.add_argument("--scale", default="smoke", help="smoke, standard or paper")
    p.add_argument("--repetitions", type=int, default=None, help="runs per configuration")
    p.add_argument(
        "--coordinator",
        default=_env_default("coordinator", None),
        help="run every run as a job on this coordinator (URL)",
    )
    p.add_argument("--token", default=_env_default("token", None))
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local processes (default: every core) or jobs in flight",
    )
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_experiment)

    p = sub.add_parser("router", help="a Zenoh router (session in router mode)")
    add_zenoh_args(p)
    p.set_defaults(func=cmd_router)

    p = sub.add_parser("run", help="coordinator + local workers + one job, with live progress")
    p.add_argument("--workers", type=int, default=5)
    p.add_argument("--job-file", default=None, help="job spec (default: 5 x 100, 40 generations)")
    p.add_argument("--out", default="runs/make-run")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("worker", help="an idle worker that runs islands it is assigned")
    p.add_argument("--id", default=_env_default("id", None), help="worker id (default: random)")
    p.add_argument("--max-islands", type=int, default=None, help="exit after this many islands")
    add_zenoh_args(p)
    p.set_defaults(func=cmd_worker)

    for name, fn, hlp in (
        ("submit", cmd_submit, "submit a job spec file"),
        ("jobs", cmd_jobs, "list jobs"),
        ("watch", cmd_watch, "follow a job live"),
    ):
        p = sub.add_parser(name, help=hlp)
        if name == "submit":
            p.add_argument("spec", help="job spec JSON file")
        if name == "watch":
            p.add_argument("job", help="job id")
        if name == "jobs":
            p.add_argument("--status", default=None)
            p.add_argument("--limit", type=int, default=50)
        p.add_argument("--url", default=_env_default("url", "http://127.0.0.1:8080"))
        p.add_argument("--token", default=_env_default("token", None))
        p.set_defaults(func=fn)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except IslandGPError as exc:
        print(f"islandgp: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("islandgp: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
