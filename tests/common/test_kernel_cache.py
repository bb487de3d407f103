"""numba's cache knows a compiled function by its own file only, so a kernel whose callee
in another module changed was loaded as it was compiled, old callee and all. The cache
now lives in a folder named by a digest of every kernel module's source."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

from islandgp.common import jit

COMMON = Path(jit.__file__).parent


def compiled_here(path: Path) -> bool:
    """Whether a module defines a function under @jit or @parallel_jit (or jit(...))."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.FunctionDef):
            for d in node.decorator_list:
                target = d.func if isinstance(d, ast.Call) else d
                if isinstance(target, ast.Name) and target.id in ("jit", "parallel_jit"):
                    return True
    return False


def test_every_module_with_compiled_functions_is_in_the_digest():
    found = {
        p.relative_to(COMMON).with_suffix("").as_posix()
        for p in COMMON.rglob("*.py")
        if p.stem != "jit" and compiled_here(p)
    }
    assert found == set(jit.KERNEL_MODULES), found ^ set(jit.KERNEL_MODULES)


def test_a_change_to_any_kernel_module_is_a_new_cache_folder(tmp_path):
    for name in jit.KERNEL_MODULES:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(COMMON / f"{name}.py", tmp_path / f"{name}.py")
    before = jit.sources_digest(tmp_path)
    assert before == jit.sources_digest(COMMON)
    for name in jit.KERNEL_MODULES:  # a callee's file changes, the caller's does not
        path = tmp_path / f"{name}.py"
        text = path.read_text()
        path.write_text(text + "\n# changed\n")
        assert jit.sources_digest(tmp_path) != before, name
        path.write_text(text)
    assert jit.sources_digest(tmp_path) == before


def test_the_cache_folder_is_under_numba_cache_dir_when_it_is_set(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    code = "import numba; from islandgp.common import jit; print(numba.config.CACHE_DIR)"
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(tmp_path / f"numba-{jit.sources_digest()}")
