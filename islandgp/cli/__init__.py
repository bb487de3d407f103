"""The `islandgp` command. It parses arguments and prints; the work is in the library.

Commands by group: `evolve` (islandgp.cli.evolve); `eval`, `render`, `rooms`, `followers`
(islandgp.cli.engine); `trace`, `export` (islandgp.cli.trace_export); `island`, `worker`, `router`,
`coordinator`, `run`, `compile` (islandgp.cli.launch); `submit`, `jobs`, `watch`, `fetch`, `cancel`
(islandgp.cli.job_commands); `experiment` (islandgp.cli.experiment).

User mistakes (unknown room, bad program text, a bad setting or ISLANDGP_* variable, an
unreachable coordinator or Zenoh endpoint, a path that cannot be read or written) print
one line starting with `islandgp: error:` and exit with status 2; no traceback. A closed output pipe
(`islandgp rooms list | head`) ends quietly.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

from islandgp.cli.options import resolve_env, scope_env
from islandgp.common.errors import IslandGPError
from islandgp.common.logs import LOG_FORMAT as LOG_FORMAT  # kept here for importers
from islandgp.common.logs import configure_logging as _configure


class UsageError(IslandGPError):
    """A command line that does not parse (the message names the flag and the fault)."""


class Parser(argparse.ArgumentParser):
    """argparse, but a mistake is one line (`islandgp: error: ...`, exit 2), not the
    usage text: `islandgp COMMAND --help` shows that."""

    def error(self, message: str):  # type: ignore[override]
        command = self.prog.removeprefix("islandgp").strip()
        raise UsageError(f"{command}: {message}" if command else message)


def build_parser() -> argparse.ArgumentParser:
    from islandgp.cli import engine, evolve, experiment, job_commands, launch, trace_export
    from islandgp.common.version import __version__

    parser = Parser(
        prog="islandgp", description="island-model genetic programming of robot controllers"
    )
    parser.add_argument("--version", action="version", version=f"islandgp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    evolve.add_parser(sub)
    engine.add_parsers(sub)
    trace_export.add_parsers(sub)
    launch.add_parsers(sub)
    job_commands.add_parsers(sub)
    experiment.add_parser(sub)
    scope_env(parser)
    return parser


def configure_logging() -> None:
    """Timestamped, levelled log lines on stderr (ISLANDGP_LOG_LEVEL, default info)."""
    level = os.environ.get("ISLANDGP_LOG_LEVEL", "info").upper()
    _configure(level)  # lines of island-running code name their job and island
    if level != "DEBUG":  # one line per HTTP request of the client is debugging detail
        logging.getLogger("httpx").setLevel(logging.WARNING)


def main(argv: list[str] | None = None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        resolve_env(parser, args)
        if getattr(args, "log_level", None):
            os.environ["ISLANDGP_LOG_LEVEL"] = args.log_level
        configure_logging()
        return int(args.func(args) or 0)
    except IslandGPError as exc:
        print(f"islandgp: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("islandgp: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (`| head`): stop quietly, and keep Python from
        # complaining again when it flushes stdout at exit
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except OSError as exc:
        if exc.filename is None:
            raise
        # a path the user gave that cannot be read or written (a missing folder, no
        # permission): one line naming it, like every other user error
        path = f"{exc.filename} -> {exc.filename2}" if exc.filename2 else exc.filename
        print(f"islandgp: error: {path}: {exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
