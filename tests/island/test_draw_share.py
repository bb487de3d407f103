"""Learning draws shared by the island processes of one host (island.draw_share): each
draw is made once, the run is the same as without sharing, and the folder is private."""

from __future__ import annotations

import os
import re

import numpy as np
import pytest

from islandgp.common.errors import SettingsError
from islandgp.common.gp.evolution import Evolution
from islandgp.common.settings import JobSpec
from islandgp.island import draw_share
from islandgp.island.archipelago import Archipelago
from islandgp.island.draw_share import SharedDraws, new_folder
from islandgp.rooms.learning import LearningRooms

LEARNING = {
    "resample": 1,
    "draw": 2,
    "validation": "gen:indoor?count=2&seed=5&size=5-7",
    "hall_of_fame": 3,
}
TRANSPORT = ("seconds", "sent_at", "migration_seconds", "batches_in")


def job() -> JobSpec:
    return JobSpec.model_validate(
        {
            "rooms": "gen:indoor?size=5-8,gen:indoor?size=5-8&rough=0.15",
            "learning": LEARNING,
            "islands": 2,
            "population": 20,
            "generations": 5,
            "seed": 7,
            "world": {"budget": 150},
            "migration": {"interval": 2, "mode": "sync", "sync_timeout": 60},
        }
    )


def run(tmp_path, name: str, share: bool) -> dict:
    arch = Archipelago(job(), tmp_path / name, share_draws=share)
    try:
        arch.start()
        folder = arch.draws_folder
        assert arch.wait(timeout=240), "the job did not finish in time"
    finally:
        arch.close()
    assert (folder is not None) == share
    assert folder is None or not folder.exists()  # the launcher removes it
    hist = {
        i: [{k: v for k, v in h.items() if k not in TRANSPORT} for h in arch.island_history(i)]
        for i in range(2)
    }
    return {"history": hist, "best": arch.best()}


@pytest.mark.slow
def test_islands_make_each_draw_once_and_run_as_without_sharing(tmp_path):
    """Two island processes, sync migration (bit-identical runs): with a shared folder
    the 6 learning draws are made 6 times in all, not 12, and every report, migrant and
    the result are those of the same job run without sharing."""
    assert run(tmp_path, "shared", share=True) == run(tmp_path, "alone", share=False)
    made = shared_n = 0
    for i in range(2):
        log = (tmp_path / "shared" / "logs" / f"island-{i}.log").read_text()
        m = re.search(r"learning draws made (\d+), shared (\d+)", log)
        assert m, log[-500:]
        made, shared_n = made + int(m[1]), shared_n + int(m[2])
    assert (made, shared_n) == (6, 6)
    alone = (tmp_path / "alone" / "logs" / "island-0.log").read_text()
    assert "learning draws" not in alone


def test_engines_sharing_a_folder_score_as_one_alone(tmp_path):
    """In one process: the second engine takes every draw from the folder, and both
    score every generation exactly as an engine that makes its own draws."""
    folder = tmp_path / "draws"
    folder.mkdir(mode=0o700)
    s = job().run_settings(0)
    a, b = SharedDraws(folder), SharedDraws(folder)
    engines = [
        Evolution(s, learning=LearningRooms(s), share=a),
        Evolution(s, learning=LearningRooms(s), share=b),
        Evolution(s, learning=LearningRooms(s)),
    ]
    states = [e.init()[0] for e in engines]
    for _ in range(3):
        states = [e.step(st)[0] for e, st in zip(engines, states, strict=True)]
        assert np.array_equal(states[0].scores, states[2].scores)
        assert np.array_equal(states[1].scores, states[2].scores)
        g = states[2].generation
        assert engines[1].rooms_hash(g) == engines[2].rooms_hash(g)
    assert (a.built, a.loaded, b.built, b.loaded) == (4, 0, 0, 4)


def test_old_draws_are_deleted_and_an_unreadable_one_is_made_again(tmp_path):
    folder = tmp_path / "draws"
    folder.mkdir(mode=0o700)
    share = SharedDraws(folder)
    for k in range(10):
        assert share.get_or_build(k, "key", lambda k=k: {"draw": k}) == {"draw": k}
    kept = sorted({int(p.name.split("-")[0]) for p in folder.iterdir()})
    assert kept == list(range(9 - draw_share.KEEP, 10))
    (folder / f"{9:08d}-other.pickle").write_bytes(b"not a pickle")
    assert share.get_or_build(9, "other", lambda: "made again") == "made again"
    assert SharedDraws(folder).get_or_build(9, "other", lambda: "not called") == "made again"


def test_a_draw_that_cannot_be_stored_is_made_all_the_same(tmp_path):
    """The folder only saves work: where a draw cannot be written (here a directory is
    in the way), the island makes it and goes on."""
    folder = tmp_path / "draws"
    folder.mkdir(mode=0o700)
    (folder / f"{0:08d}-key.pickle").mkdir()
    share = SharedDraws(folder)
    assert share.get_or_build(0, "key", lambda: [1, 2]) == [1, 2]
    assert share.get_or_build(0, "key", lambda: [1, 2, 3]) == [1, 2, 3]
    assert (share.built, share.loaded) == (2, 0)
    assert not list(folder.glob("*.part"))


def test_a_folder_that_others_can_write_to_is_refused(tmp_path):
    """The folder holds pickles: one that another user may write is one line, exit 2."""
    open_folder = tmp_path / "open"
    open_folder.mkdir()
    os.chmod(open_folder, 0o777)
    with pytest.raises(SettingsError, match="others may write to it"):
        SharedDraws(open_folder)
    with pytest.raises(SettingsError, match="not a directory"):
        SharedDraws(__file__)
    with pytest.raises(SettingsError, match="No such file"):
        SharedDraws(tmp_path / "missing")
    fresh = new_folder()  # what the launchers make: private, so accepted
    try:
        assert oct(fresh.stat().st_mode & 0o777) == "0o700"
        assert SharedDraws(fresh).folder == fresh
    finally:
        fresh.rmdir()
