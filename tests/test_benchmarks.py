"""`make bench` is not part of CI, so these checks keep its programs runnable: every
benchmark module imports with the helpers it takes from tests/support/, and the
coordinator benchmark's in-process parts store what they send."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BENCHMARKS = ["engine", "islands", "protocol", "coordinator", "scale", "hostile"]


def test_every_benchmark_imports_with_its_helpers():
    # `oracle` is imported inside the engine benchmark's functions: import it the way
    # the benchmark's own path makes it importable
    code = "; ".join(f"import benchmarks.{name}" for name in BENCHMARKS) + "; import oracle"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr


def test_coordinator_benchmark_stores_its_reports(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))  # benchmarks/ is a folder of the checkout
    from benchmarks.coordinator import fill_store, ingest_in_process
    from islandgp.coordinator.store import Store

    assert fill_store(tmp_path / "big.db", 2_500) == 2_500
    store = Store(tmp_path / "big.db")
    try:
        assert store.job("jbig")["status"] == "running"
    finally:
        store.close()
    assert ingest_in_process(tmp_path, 500) > 0
