"""The built wheel, installed into a fresh virtual environment: one top-level package,
and the Python API page's block runs there, outside the checkout; the README's own
Python block runs as it stands."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def python_api_block() -> str:
    """The first Python block of docs/python-api.md (the whole API tour)."""
    text = (ROOT / "docs" / "python-api.md").read_text()
    return re.search(r"```python\n(.*?)```", text, re.S).group(1)


def readme_python_block() -> str:
    """The README's Python block (its short example)."""
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## Python\n", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readme_python_block_runs(tmp_path):
    """The README's Python example runs as it stands, in a folder of its own."""
    script = tmp_path / "readme.py"
    script.write_text(readme_python_block())
    proc = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert proc.stdout.startswith("best: ")
    assert len(proc.stdout.splitlines()) == 3
    assert (tmp_path / "runs" / "readme-demo" / "best.json").is_file()


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q"]
        + ["-w", str(out), str(ROOT)],
        check=True,
        capture_output=True,
    )
    (whl,) = out.glob("islandgp-*.whl")
    return whl


def test_the_wheel_holds_one_top_level_package_with_its_data(wheel):
    """One top-level package, every module of the folders, the rooms and the dashboard
    with its vendored dygraphs files."""
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/", 1)[0] for n in names}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"islandgp"}, tops
    for part in ("common", "wire", "island", "coordinator", "rooms", "dashboards", "cli"):
        assert f"islandgp/{part}/__init__.py" in names, part
    assert "islandgp/rooms/rect-01.json" in names and "islandgp/rooms/sets/learning.txt" in names
    assert "islandgp/dashboards/index.html" in names
    assert any(n.startswith("islandgp/dashboards/static/") for n in names)
    # the vendored charting library, served by the coordinator (no CDN), with its licence
    vendored = ROOT / "dashboards" / "static" / "vendor" / "dygraphs"
    for name in ("dygraph.min.js", "dygraph.min.css", "LICENSE"):
        assert (vendored / name).is_file(), name
        assert f"islandgp/dashboards/static/vendor/dygraphs/{name}" in names, name
    # every module of the checkout's folders is in the wheel
    for folder, part in (("common", "common"), ("wire", "wire"), ("coordinator", "coordinator")):
        for py in (ROOT / folder).rglob("*.py"):
            rel = py.relative_to(ROOT / folder).as_posix()
            assert f"islandgp/{part}/{rel}" in names, rel


# slow: a fresh virtual environment and the Python API page's whole block (about 35 s)
@pytest.mark.slow
def test_the_python_api_block_runs_from_a_fresh_venv_outside_the_checkout(wheel, tmp_path):
    """pip installs the wheel into a new venv (its dependencies come from the test venv's
    site-packages, added by a .pth file: this machine has no index to fetch them from);
    docs/python-api.md's first Python block then runs as it stands, in a folder of its own."""
    venv = tmp_path / "venv"
    env = {
        k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "ISLANDGP", "VIRTUAL"))
    }
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, env=env)
    py = venv / "bin" / "python"
    site = subprocess.run(
        [py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    # the test venv's packages, without its editable islandgp (its finder is in a .pth
    # file that a plain path line does not run)
    Path(site, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run(
        [py, "-m", "pip", "install", "--no-deps", "-q", str(wheel)],
        check=True,
        capture_output=True,
        env=env,
    )
    work = tmp_path / "work"
    work.mkdir()
    script = work / "api.py"
    script.write_text(
        "import islandgp\n"
        f"assert islandgp.__file__.startswith({str(venv)!r}), islandgp.__file__\n"
        + python_api_block()
    )
    env["PATH"] = f"{venv / 'bin'}:{env.get('PATH', '')}"
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")
    proc = subprocess.run(
        [py, str(script)], cwd=work, capture_output=True, text=True, env=env, timeout=600
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = proc.stdout
    assert "best of 3 islands:" in out and "island 1 generation 3" in out
    assert (work / "runs" / "api-demo" / "best.json").is_file()
    assert (work / "runs" / "api-islands" / "migrations.jsonl").is_file()


PARTS = ("common", "rooms", "wire", "island", "coordinator", "dashboards", "islandgp")
MAX_LINES = 800


def test_no_two_modules_share_a_name_and_none_is_over_800_lines():
    """Issue 28's house rules, over the package's folders and the tests: a reader never
    meets two modules of one name (two `results.py`, `settings.py`, ...), and no module
    is over 800 lines."""
    seen: dict[str, list[str]] = {}
    long = []
    for part in (*PARTS, "tests"):
        for path in (ROOT / part).rglob("*.py"):
            rel = path.relative_to(ROOT).as_posix()
            if path.is_symlink() or "egg-info" in rel or rel.startswith("tests/plugin/"):
                continue
            if path.name not in ("__init__.py", "__main__.py", "conftest.py"):
                seen.setdefault(path.name, []).append(rel)
            if len(path.read_text().splitlines()) > MAX_LINES:
                long.append(rel)
    assert {n: p for n, p in seen.items() if len(p) > 1} == {}
    assert long == []
