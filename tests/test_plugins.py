"""Extension points: a plugin package installed in the environment (tests/plugin, which
`make install` installs) adds a behaviour and a topology, and every process sees them."""

from __future__ import annotations

from cluster import Cluster, small_job

from islandgp.common.migration import senders, topologies
from islandgp.common.registry import load_plugins
from islandgp.common.settings import RunSettings
from islandgp.common.world.behaviours import behaviours
from islandgp.rooms.learning import grids_for


def test_the_installed_plugin_is_loaded_into_the_registries():
    assert load_plugins() == {}  # no plugin failed
    assert "corners" in behaviours and "star" in topologies
    assert senders("star", 0, 3, 1, 0) == {1, 2}
    assert senders("star", 2, 3, 1, 0) == {0}


def test_a_job_using_the_plugin_runs_through_a_coordinator_and_workers(tmp_path):
    """A 3-island job with the plugin's behaviour and topology: the coordinator accepts
    it, workers (separate processes) run it, and migration follows the star."""
    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        c.start_workers(3)
        c.wait_workers(3)
        spec = small_job(
            behaviour="corners",
            islands=3,
            generations=6,
            migration={"interval": 2, "fraction": 0.1, "topology": "star"},
        )
        job = c.submit(spec)
        done = c.wait_job(job)
        assert done["status"] == "finished", done
        assert done["spec"]["behaviour"] == "corners"
        assert done["spec"]["migration"]["topology"] == "star"
        gens = c.get(f"/api/v1/jobs/{job}/generations").json()
        assert sorted((g["island"], g["generation"]) for g in gens) == [
            (i, g) for i in range(3) for g in range(7)
        ]
        migrations = c.get(f"/api/v1/jobs/{job}/migrations").json()
        assert migrations, "the islands exchanged no migrants"
        for m in migrations:
            assert m["source"] in senders("star", m["destination"], 3, 1, 1), m
        best = c.get(f"/api/v1/jobs/{job}/best").json()
        assert best["behaviour"] == "corners"
        # scored on the plugin's targets (not the wall-following ones)
        corners = grids_for(RunSettings(rooms=spec["rooms"], behaviour="corners"))
        wall = grids_for(RunSettings(rooms=spec["rooms"], behaviour="wall"))
        want = [int(g.targets("corners").sum()) for g in corners]
        assert [r["targets"] for r in best["rooms"]] == want
        assert want != [int(g.targets("wall").sum()) for g in wall]
    finally:
        c.close()
