"""The README's tutorial runs as it stands, block for block: import a ROS map, evolve on
it under the recommended protocol, trace and export the best program, and drive the
exported controller with the simulated robot's readings from Python."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def tutorial_blocks() -> tuple[str, str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## Tutorial: your own building\n", 1)[1].split("\n## ", 1)[0]
    (sh,) = re.findall(r"```sh\n(.*?)```", section, re.S)
    (py,) = re.findall(r"```python\n(.*?)```", section, re.S)
    return sh, py


def test_the_tutorial_runs_command_for_command(tmp_path):
    """In a folder of its own holding the tutorial's map, with the installed commands on
    PATH: every command succeeds, the path pictures are drawn, the run reports its gain
    over the best initial program, and the controller repeats the robot's actions."""
    sh, py = tutorial_blocks()
    shutil.copytree(ROOT / "docs" / "tutorial", tmp_path / "docs" / "tutorial")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    run = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", sh],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert "gain over the best initial program" in run.stdout
    assert list((tmp_path / "runs" / "my-building" / "paths").glob("*.png"))
    assert (tmp_path / "controller.py").is_file()
    drive = subprocess.run(
        [sys.executable, "-c", py], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert drive.returncode == 0, drive.stderr[-3000:]
    assert drive.stdout.strip().endswith("the same as the simulated robot's: True"), drive.stdout
