"""The command line as a careless user meets it: bad variables, busy ports, closed pipes,
impossible counts. Each mistake is one line and exit 2; nothing ends in a traceback."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from islandgp.cli import build_parser

ISLANDGP = shutil.which("islandgp", path=str(Path(sys.executable).parent))


def run(*args, env=None, timeout=120):
    full = {**os.environ, **(env or {})}
    return subprocess.run(
        [ISLANDGP, *args], capture_output=True, text=True, timeout=timeout, env=full
    )


def one_line_error(proc, *words):
    err = proc.stderr.strip()
    assert proc.returncode == 2, (proc.returncode, proc.stdout, err)
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert err.startswith("islandgp: error:"), err
    for w in words:
        assert w in err, (w, err)


def test_every_flag_of_every_command_has_help():
    """`islandgp COMMAND --help` explains every flag."""
    parser = build_parser()
    (sub,) = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"]
    missing = []
    for name, p in sub.choices.items():
        for action in p._actions:
            if action.option_strings and action.dest != "help" and not action.help:
                missing.append(f"{name} {action.option_strings[0]}")
            if not action.option_strings and not action.help:
                missing.append(f"{name} {action.dest}")
    assert not missing, missing


@pytest.mark.parametrize(
    "variable, value, args",
    [
        ("ISLANDGP_POPULATION", "abc", ["--help"]),
        ("ISLANDGP_PORT", "abc", ["jobs"]),
        ("ISLANDGP_BUDGET", "-3", ["eval", "--program", "MF", "--rooms", "rect-01"]),
        ("ISLANDGP_QUIET", "perhaps", ["evolve", "--generations", "1"]),
    ],
)
def test_a_bad_environment_variable_is_one_line_naming_it(variable, value, args):
    """ISLANDGP_* values are parsed with the flag's own type; a bad one names itself."""
    proc = run(*args, env={variable: value})
    one_line_error(proc, variable, repr(value))


@pytest.mark.parametrize(
    "args, words",
    [
        (["evolve", "--islands", "0"], ["--islands", "out of range"]),
        (["evolve", "--threads", "0"], ["--threads", "out of range"]),
        (["evolve", "--population", "1"], ["--population"]),
        (["run", "--workers", "0"], ["--workers"]),
        (["evolve", "--init-depth", "x"], ["--init-depth"]),
        (["evolve", "--config", "/no/such/job.json"], ["/no/such/job.json", "cannot read"]),
        (["evolve", "--resume", "/no/such/run"], ["/no/such/run"]),
        (["evolve", "--topology", "hexagon", "--islands", "2"], ["topology", "hexagon"]),
        (["jobs", "--url", "http://127.0.0.1:9"], ["cannot reach"]),
    ],
)
def test_impossible_settings_are_refused_in_one_line(args, words):
    one_line_error(run(*args), *words)


def test_a_busy_zenoh_port_is_one_line_naming_the_endpoint():
    """A router (or coordinator) whose listen port is taken says so and names it."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        proc = run("router", "--listen", f"tcp/127.0.0.1:{port}")
    one_line_error(proc, f"tcp/127.0.0.1:{port}", "in use")


def test_an_unreachable_router_is_one_line_naming_the_endpoint():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, never listening: nothing answers there
        proc = run("worker", "--connect", f"tcp/127.0.0.1:{port}", env={"ISLANDGP_ID": "w-x"})
    one_line_error(proc, f"tcp/127.0.0.1:{port}", "unreachable")


def test_a_closed_pipe_is_quiet():
    """`islandgp rooms list | head -1` prints one line and no BrokenPipeError."""
    proc = subprocess.run(
        f"'{ISLANDGP}' rooms list | head -1", shell=True, capture_output=True, text=True
    )
    assert proc.returncode == 0 and len(proc.stdout.splitlines()) == 1
    assert proc.stderr == "", proc.stderr


def test_unreadable_program_and_job_files_are_one_line(tmp_path):
    binary = tmp_path / "programs.bin"
    binary.write_bytes(b"\x00\xff\xfe" * 100)
    one_line_error(run("eval", "--programs", str(binary), "--rooms", "rect-01"), str(binary))
    bad = tmp_path / "job.json"
    bad.write_text("[1, 2]")
    one_line_error(run("evolve", "--config", str(bad)), str(bad), "JSON object")


@pytest.mark.parametrize("kind", [{"action": "store_true"}, {"action": "append"}, {}])
def test_a_flag_without_an_environment_variable_claims_none(monkeypatch, kind):
    """A flag added with env=False neither reads ISLANDGP_<FLAG> nor says it does in its
    help, whatever its action; with env (the default) it does both."""
    import argparse

    from islandgp.cli.options import add

    monkeypatch.setenv("ISLANDGP_SOME_FLAG", "1")
    bare, read = argparse.ArgumentParser(), argparse.ArgumentParser()
    add(bare, "--some-flag", env=False, help="a flag", **kind)
    add(read, "--some-flag", help="a flag", **kind)
    (b,) = [a for a in bare._actions if "--some-flag" in a.option_strings]
    (r,) = [a for a in read._actions if "--some-flag" in a.option_strings]
    assert b.help == "a flag" and b.default in (None, False)
    assert r.help == "a flag (env ISLANDGP_SOME_FLAG)" and r.default in ("1", ["1"], True)
