"""The command line as a careless user meets it: bad variables, busy ports, closed pipes,
impossible counts. Each mistake is one line and exit 2; nothing ends in a traceback."""

from __future__ import annotations

import json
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


def help_of(*command: str) -> str:
    """What `islandgp COMMAND --help` prints (argparse prints `format_help()`), built in
    this process: thirty start-ups of the command line cost half a minute."""
    parser = build_parser()
    for name in command:
        (sub,) = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"]
        parser = sub.choices[name]
    return parser.format_help()


def one_line_error(proc, *words):
    err = proc.stderr.strip()
    assert proc.returncode == 2, (proc.returncode, proc.stdout, err)
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert err.startswith("islandgp: error:"), err
    for w in words:
        assert w in err, (w, err)


def test_every_flag_of_every_command_has_help():
    """`islandgp COMMAND --help` explains every flag."""
    missing = []

    def walk(parser, command):
        (sub,) = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"]
        for name, p in sub.choices.items():
            for action in p._actions:
                if action.option_strings and action.dest != "help" and not action.help:
                    missing.append(f"{command}{name} {action.option_strings[0]}")
                if not action.option_strings and not action.help:
                    missing.append(f"{command}{name} {action.dest}")
                if action.__class__.__name__ == "_SubParsersAction":
                    walk(p, f"{command}{name} ")

    walk(build_parser(), "")
    assert not missing, missing


@pytest.mark.parametrize(
    "variable, value, args",
    [
        ("ISLANDGP_EVOLVE_POPULATION", "abc", ["evolve", "--generations", "1"]),
        ("ISLANDGP_COORDINATOR_PORT", "abc", ["coordinator"]),
        ("ISLANDGP_EVAL_BUDGET", "-3", ["eval", "--program", "MF", "--rooms", "rect-01"]),
        ("ISLANDGP_EVOLVE_QUIET", "perhaps", ["evolve", "--generations", "1"]),
        ("ISLANDGP_MODE", "hub", ["worker", "--connect", "tcp/127.0.0.1:9"]),
        ("ISLANDGP_ROOMS_IMPORT_RESOLUTION", "x", ["rooms", "import", "map.png"]),
    ],
)
def test_a_bad_environment_variable_is_one_line_naming_it_and_its_command(variable, value, args):
    """A variable is parsed with its flag's own type (and choices); a bad one names itself
    and the command that read it."""
    proc = run(*args, env={variable: value})
    one_line_error(proc, variable, repr(value), "islandgp " + " ".join(args[:1]))


def test_a_variable_is_read_only_by_the_command_whose_flag_it_sets():
    """Bad values for flags of other commands, or of no command, break nothing: `--version`,
    `rooms list` and `eval` run; `eval` reads ISLANDGP_EVAL_BUDGET and not render's."""
    bad = {
        "ISLANDGP_BUDGET": "abc",
        "ISLANDGP_LIMIT": "x",
        "ISLANDGP_JOBS_LIMIT": "x",
        "ISLANDGP_EVOLVE_BUDGET": "abc",
        "ISLANDGP_PORT": "abc",
        "ISLANDGP_OUT": "/no/such/folder",
        "ISLANDGP_JSON": "perhaps",
    }
    version = run("--version", env=bad)
    assert version.returncode == 0 and version.stdout.startswith("islandgp "), version.stderr
    listed = run("rooms", "list", env=bad)
    assert listed.returncode == 0 and "rooms; sets:" in listed.stdout, listed.stderr
    args = ["eval", "--program", "(PROGN2 MF TL)", "--rooms", "rect-01", "--json"]
    plain = run(*args, env={**bad, "ISLANDGP_RENDER_BUDGET": "5"})
    short = run(*args, env={**bad, "ISLANDGP_EVAL_BUDGET": "5"})
    assert plain.returncode == 0 and short.returncode == 0, plain.stderr + short.stderr
    assert json.loads(plain.stdout)["steps"] > 5
    assert json.loads(short.stdout)["steps"] <= 5


def test_help_names_each_flags_own_variable():
    """The help of a command names its own variables, and the declared shared ones."""
    text = " ".join(run("eval", "--help").stdout.split())  # unwrapped
    assert "ISLANDGP_EVAL_BUDGET" in text and "ISLANDGP_BUDGET)" not in text
    worker = " ".join(run("worker", "--help").stdout.split())
    assert "(env ISLANDGP_CONNECT)" in worker and "(env ISLANDGP_SLOTS)" in worker
    assert "(env ISLANDGP_WORKER_ID)" in worker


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
        proc = run(
            "worker", "--connect", f"tcp/127.0.0.1:{port}", env={"ISLANDGP_WORKER_ID": "w-x"}
        )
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
    """A flag added with env=False neither reads a variable nor says it does in its help,
    whatever its action; with env (the default) it reads its command's own variable, and
    with env=SHARED the command-free ISLANDGP_<FLAG>."""
    from islandgp.cli import Parser
    from islandgp.cli.options import SHARED, add, resolve_env, scope_env

    monkeypatch.setenv("ISLANDGP_SOME_FLAG", "1")
    monkeypatch.setenv("ISLANDGP_CMD_OWN_FLAG", "1")
    parser = Parser(prog="islandgp")
    cmd = parser.add_subparsers(dest="command").add_parser("cmd")
    bare = add(cmd, "--bare-flag", env=False, help="a flag", **kind)
    own = add(cmd, "--own-flag", help="a flag", **kind)
    shared = add(cmd, "--some-flag", env=SHARED, help="a flag", **kind)
    scope_env(parser)
    args = parser.parse_args(["cmd"])
    resolve_env(parser, args)
    assert bare.help == "a flag" and args.bare_flag in (None, False)
    assert own.help == "a flag (env ISLANDGP_CMD_OWN_FLAG)"
    assert shared.help == "a flag (env ISLANDGP_SOME_FLAG)"
    assert args.own_flag in ("1", ["1"], True) and args.some_flag in ("1", ["1"], True)


def test_each_rooms_action_has_its_own_parser():
    """`rooms list --help` shows list's flags only, `rooms list --json` is one JSON line per
    room, and an unknown flag is one line with the prefix once."""
    text = run("rooms", "list", "--help").stdout
    assert "--json" in text
    for other in ("--start", "--resolution", "--plan", "--cache", "--behaviour"):
        assert other not in text, other
    proc = run("rooms", "list", "--json")
    assert proc.returncode == 0, proc.stderr
    docs = [json.loads(line) for line in proc.stdout.splitlines()]
    assert len(docs) == 70 and {"name", "walls", "sets"} <= set(docs[0])
    named = run("rooms", "list", "rect-01", "--rooms", "doors-04", "--json")
    assert [json.loads(x)["name"] for x in named.stdout.splitlines()] == ["rect-01", "doors-04"]
    bad = run("rooms", "list", "--bogus")
    one_line_error(bad, "unrecognized arguments: --bogus")
    assert bad.stderr.count("islandgp") == 1, bad.stderr


def test_rooms_import_into_a_missing_folder_is_one_line(tmp_path):
    """An --out whose folder does not exist is a user error: one line naming it."""
    out = tmp_path / "missing-folder" / "room.json"
    proc = run(
        "rooms", "import", str(square_map(tmp_path)), "--resolution", "0.1", "--out", str(out)
    )
    one_line_error(proc, str(out), "cannot write")


def square_map(tmp_path: Path) -> Path:
    """A 60 x 40 pixel map (0.1 m pixels) of one free rectangle inside a wall."""
    import numpy as np
    from PIL import Image

    img = np.zeros((40, 60), dtype=np.uint8)
    img[5:35, 5:55] = 254
    Image.fromarray(img).save(tmp_path / "map.png")
    return tmp_path / "map.png"


def test_a_start_heading_is_in_degrees(tmp_path):
    """`--start X,Y,90` starts the room at 90 degrees (index 3 in the room file); a heading
    off the 30-degree lattice is one line saying the unit."""
    out = tmp_path / "room.json"
    args = ["rooms", "import", str(square_map(tmp_path)), "--resolution", "0.1", "--out", str(out)]
    proc = run(*args, "--start", "2.7,2.1,90")
    assert proc.returncode == 0, proc.stderr
    assert "heading 90 degrees" in proc.stdout
    assert json.loads(out.read_text())["start"]["heading"] == 3
    doc = json.loads(run(*args, "--start", "2.7,2.1,90", "--json").stdout)
    assert doc["start"] == {"x": 2.7, "y": 2.1, "heading": 90}
    assert doc["grid"]["ncols"] > 0 and doc["out"] == str(out)
    one_line_error(run(*args, "--start", "2.7,2.1,45"), "degrees", "multiple of 30")


def test_import_map_takes_the_heading_in_degrees_as_the_cli_does(tmp_path):
    """`import_map(start=(x, y, 90))` gives the room that `rooms import --start x,y,90`
    writes (as do 90.0, 450 and -270), and a heading off the robot's 12 is one line with
    the CLI's words."""
    from islandgp.common.errors import RoomError
    from islandgp.common.world.room import load_room
    from islandgp.rooms.occupancy import import_map

    out = tmp_path / "room.json"
    args = ["rooms", "import", str(square_map(tmp_path)), "--resolution", "0.1", "--out", str(out)]
    proc = run(*args, "--start", "2.7,2.1,90")
    assert proc.returncode == 0, proc.stderr
    cli = load_room(out)
    room = import_map(tmp_path / "map.png", resolution=0.1, start=(2.7, 2.1, 90))
    assert room.to_json() == cli.to_json() and room.start_heading == 3
    for same in (90.0, 450, -270):
        again = import_map(tmp_path / "map.png", resolution=0.1, start=(2.7, 2.1, same))
        assert again.to_json() == room.to_json(), same
    with pytest.raises(RoomError) as info:
        import_map(tmp_path / "map.png", resolution=0.1, start=(2.7, 2.1, 45))
    fault = str(info.value).split("start: ", 1)[1]
    assert "\n" not in str(info.value) and "multiple of 30" in fault
    one_line_error(run(*args, "--start", "2.7,2.1,45"), fault)


def test_one_name_per_concept_across_commands(tmp_path):
    """A job spec is --config, rooms are --rooms, a program can come from --run DIR, and
    every command that lists or reports has --json; the old spellings still work."""
    for command in (["evolve"], ["run"], ["island"], ["submit"]):
        assert "--config JOB.json" in help_of(*command), command
    for command in (["eval"], ["render"], ["trace"], ["evolve"], ["followers"], ["rooms", "show"]):
        assert "--rooms" in help_of(*command), command
    for command in (["eval"], ["render"], ["trace"], ["export"]):
        assert "--run DIR" in help_of(*command), command
    reporting = [["eval"], ["trace"], ["jobs"], ["submit"], ["watch"], ["fetch"], ["cancel"]]
    reporting += [["evolve"], ["followers"], ["rooms", "list"], ["rooms", "check"]]
    reporting += [["rooms", "show"]]
    for command in [*reporting, ["rooms", "import"]]:
        assert "--json" in help_of(*command), command
    out = tmp_path / "run"
    evolve = ["evolve", "--rooms", "rect-01", "--population", "10", "--generations", "1"]
    proc = run(*evolve, "--seed", "1", "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    best = (out / "best.txt").read_text().strip()
    doc = json.loads(proc.stdout)  # one document, no progress display
    assert doc["program"] == best and doc["run_folder"] == str(out) and doc["state"] == "finished"
    traced = run("trace", "--run", str(out), "--rooms", "rect-01", "--json")
    assert traced.returncode == 0, traced.stderr
    same = run("trace", "--program", best, "--room", "rect-01", "--json")  # old spelling
    assert same.returncode == 0 and same.stdout == traced.stdout, same.stderr
    scored = run("eval", "--run", str(out), "--rooms", "rect-01", "--json")
    assert json.loads(scored.stdout)["program"] == best, scored.stderr
    picture = tmp_path / "path.png"
    drawn = run("render", "--run", str(out), "--rooms", "rect-01", "--out", str(picture))
    assert drawn.returncode == 0 and picture.is_file(), drawn.stderr


def test_a_trial_the_world_does_not_run_is_refused():
    """`trace --trial 5` on a 2-trial world is one line naming the trials it has."""
    args = ["trace", "--program", "(PROGN2 MF TL)", "--rooms", "rect-01", "--trials", "2"]
    assert run(*args, "--trial", "1", "--json").returncode == 0
    one_line_error(run(*args, "--trial", "5"), "--trial 5", "2 trials")


@pytest.mark.parametrize(
    "args",
    [
        ["eval", "--rooms", "rect-01"],
        ["trace", "--rooms", "rect-01"],
        ["render", "--rooms", "rect-01", "--out", "x.png"],
        ["export", "--out", "x.py"],
    ],
)
def test_program_and_world_faults_name_what_the_user_wrote(tmp_path, args):
    """A sensor the robot lacks is named at its character offset in the program text (S11
    at offset 11 of "(PROGN2 MF S11)", not node 2); a bad world field is named as in a job
    spec (world.robot.turn), by every command that reads a world."""
    eight = tmp_path / "eight.json"
    eight.write_text(json.dumps({"robot": {"sensors": [0, 45, 90, 135, 180, 225, 270, 315]}}))
    out = [str(tmp_path / a) if a.startswith("x.") else a for a in args]
    proc = run(*out, "--program", "(PROGN2 MF S11)", "--world", str(eight))
    one_line_error(proc, "at offset 11", "S11", "8 sensors")
    wide = tmp_path / "wide.json"
    wide.write_text(json.dumps({"robot": {"turn": 400}}))
    one_line_error(run(*out, "--program", "MF", "--world", str(wide)), "world.robot.turn")


@pytest.mark.parametrize(
    "args",
    [
        ["rooms", "show", "rect-01", "--out", "{bad}/room.png"],
        ["render", "--program", "MF", "--rooms", "rect-01", "--out", "{bad}/path.png"],
        ["evolve", "--rooms", "rect-01", "--population", "4", "--generations", "0"]
        + ["--quiet", "--out", "{bad}/run"],
    ],
)
def test_an_output_that_cannot_be_written_is_one_line(tmp_path, args):
    """An output under a path that cannot be made (here below a file) is one line naming
    the path, never a traceback."""
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    proc = run(*[a.replace("{bad}", str(blocker)) for a in args])
    one_line_error(proc, str(blocker))


def test_followers_lists_as_json():
    """`followers --json`: one line per program kept, with its score on each room set."""
    proc = run("followers", "--rooms", "rect-01", "--rooms", "doors-04", "--top", "2", "--json")
    assert proc.returncode == 0, proc.stderr
    docs = [json.loads(line) for line in proc.stdout.splitlines()]
    assert len(docs) == 2 and docs[0]["rooms"] == ["rect-01", "doors-04"]
    assert len(docs[0]["scores"]) == 2 and docs[0]["mean"] >= docs[1]["mean"]
