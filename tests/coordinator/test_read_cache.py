"""The coordinator's read cache never serves a document older than the last write."""

from __future__ import annotations

import threading

from islandgp.coordinator.read_cache import ReadCache
from islandgp.coordinator.store import Store


def test_a_document_is_rebuilt_after_every_write_and_kept_between(tmp_path):
    store = Store(tmp_path / "c.db")
    cache = ReadCache(store)
    builds = []

    def doc():
        builds.append(1)
        return [r["id"] for r in store.jobs(None, 50, 0)[0]]

    assert cache.get("jobs", doc) == []
    assert cache.get("jobs", doc) == [] and len(builds) == 1  # no write: kept
    store.add_job("j1", "one", {"generations": 3}, 2, b"k" * 32)
    assert cache.get("jobs", doc) == ["j1"] and len(builds) == 2  # a write: rebuilt
    store.set_job_status("j1", "running")
    store.add_job("j2", "two", {"generations": 3}, 2, b"k" * 32)
    assert cache.get("jobs", doc) == ["j2", "j1"]
    store.close()


def test_a_write_during_a_build_leaves_the_entry_stale(tmp_path):
    """The write count is taken before the build, so a write landing mid-build makes the
    next read rebuild (it cannot keep serving what the build saw)."""
    store = Store(tmp_path / "c.db")
    cache = ReadCache(store)
    started, go = threading.Event(), threading.Event()

    def slow():
        rows = [r["id"] for r in store.jobs(None, 50, 0)[0]]
        started.set()
        go.wait(5)
        return rows

    t = threading.Thread(target=lambda: cache.get("jobs", slow))
    t.start()
    started.wait(5)
    store.add_job("j1", "one", {"generations": 3}, 2, b"k" * 32)  # lands during the build
    go.set()
    t.join()
    assert cache.get("jobs", lambda: [r["id"] for r in store.jobs(None, 50, 0)[0]]) == ["j1"]
    store.close()


def test_errors_are_not_kept_and_the_cache_is_bounded(tmp_path):
    store = Store(tmp_path / "c.db")
    cache = ReadCache(store, size=3)

    def missing():
        raise KeyError("no such job")

    for _ in range(2):
        try:
            cache.get("nope", missing)
        except KeyError:
            pass
        else:
            raise AssertionError("the error was not raised again")
    for k in range(10):
        cache.get(k, lambda k=k: k)
    assert len(cache._docs) == 3 and cache.get(9, lambda: "rebuilt") == 9
    store.close()
