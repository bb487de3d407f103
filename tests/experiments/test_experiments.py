"""`islandgp experiment` at smoke scale, end to end; resume; the statistics helper."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from islandgp.experiments import REFERENCE, plan
from islandgp.experiments.stats import mann_whitney, summary

ISLANDGP = shutil.which("islandgp", path=str(Path(sys.executable).parent))


@pytest.mark.parametrize(
    "study",
    # islands: local archipelagos over Zenoh, about 20 s, with the longer checks
    ["depth", "memory", pytest.param("islands", marks=pytest.mark.slow), "generalisation"],
)
def test_smoke_experiment_report_has_every_row_and_figure(study, tmp_path):
    """Each study runs end to end at smoke scale: raw results, a report with one row per
    configuration and the p-value table, the figures, and the settings used."""
    out = tmp_path / study
    proc = subprocess.run(
        [ISLANDGP, "experiment", study, "--scale", "smoke", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    report = (out / "report.md").read_text()
    for config in REFERENCE[study]:
        assert f"| {config} |" in report, config
    assert "Mann-Whitney" in report and "| p |" in report and "p (Holm)" in report
    assert "A12" in report
    for fig in ("convergence-score.png", "convergence-steps.png", "convergence-size.png"):
        assert (out / fig).read_bytes()[:4] == b"\x89PNG"
    runs = sorted((out / "runs").glob("*.json"))
    configs = {r.config for r in plan(study, "smoke", None)}
    assert len(runs) == len(configs) * 2
    doc = json.loads(runs[0].read_text())
    assert {"best_score", "best_steps", "history", "spec", "best_program"} <= set(doc)
    assert len(doc["history"]) == doc["spec"]["generations"] + 1
    if study == "generalisation":
        assert doc["test_room"] not in doc["spec"]["rooms"] and "test_score" in doc
        # every pool room it did not learn on is scored too, and the report shows it
        assert doc["unseen_rooms"] == 60 - len(doc["spec"]["rooms"])
        assert doc["unseen_min_score"] <= doc["test_score"]
        assert doc["unseen_min_score"] <= doc["unseen_mean_score"] <= 100
        assert "all unseen pool rooms" in report
        assert (out / "unseen-rooms.png").read_bytes()[:4] == b"\x89PNG"
        # the new protocols are rows too, every run is scored on held-out layouts and maps
        for config in ("pool, drawn", "indoor, drawn"):
            assert f"| {config} |" in report, config
        for path in runs:
            run = json.loads(path.read_text())
            assert 0 <= run["indoor_score"] <= 100 and 0 <= run["maps_score"] <= 100
        drawn = json.loads((out / "runs" / "indoor_drawn-r0.json").read_text())
        assert drawn["spec"]["learning"]["resample"] == 1
        assert "held-out indoor layouts" in report
        assert (out / "held-out.png").read_bytes()[:4] == b"\x89PNG"
    settings = json.loads((out / "settings.json").read_text())
    assert settings["study"] == study and settings["software"]["islandgp"]


@pytest.mark.slow  # a long end-to-end run: make verify (CI runs it too)
def test_experiment_through_a_coordinator_spreads_runs_over_its_workers(tmp_path):
    """With --coordinator every run is a job submitted over REST (here with closed reads,
    so every call carries the token), the runs spread over the workers, and the report
    is the same kind as a local one."""
    from cluster import TOKEN, Cluster

    c = Cluster(tmp_path / "cluster", extra=["--closed-reads"])
    (tmp_path / "cluster").mkdir()
    try:
        c.start_coordinator()
        c.start_workers(2)
        c.wait_workers(2)
        out = tmp_path / "memory"
        proc = subprocess.run(
            [
                ISLANDGP,
                "experiment",
                "memory",
                "--scale",
                "smoke",
                "--out",
                str(out),
                "--coordinator",
                c.url,
                "--token",
                TOKEN,
            ],
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert proc.returncode == 0, proc.stderr
        runs = [json.loads(p.read_text()) for p in sorted((out / "runs").glob("*.json"))]
        assert len(runs) == 8 and all(r["job"] for r in runs)
        jobs = c.get("/api/v1/jobs", headers=c.headers(), params={"limit": 10}).json()["data"]
        assert {j["id"] for j in jobs} == {r["job"] for r in runs}
        assert all(j["status"] == "finished" for j in jobs)
        workers = set()
        for j in jobs:
            workers |= {i["worker"] for i in j["islands"]}
            gens = c.get(f"/api/v1/jobs/{j['id']}/generations", headers=c.headers()).json()
            assert len(gens) == j["spec"]["islands"] * (j["spec"]["generations"] + 1)
        assert len(workers) == 2  # both workers took runs
        for r in runs:
            assert len(r["history"]) == r["spec"]["generations"] + 1
            assert r["best_score"] == max(h["best_score"] for h in r["history"])
        report = (out / "report.md").read_text()
        assert all(f"| {f} |" in report for f in ("MEM0", "MEM1", "MEM2", "MEM3"))
    finally:
        c.close()


@pytest.mark.slow  # a long end-to-end run: make verify (CI runs it too)
def test_an_interrupted_experiment_resumes_without_redoing_runs(tmp_path):
    """Finished runs are kept; a second invocation runs only what is missing."""
    out = tmp_path / "memory"
    args = [ISLANDGP, "experiment", "memory", "--scale", "smoke", "--out", str(out)]
    subprocess.run(args, check=True, capture_output=True, timeout=600)
    runs = {p.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*.json")}
    victim = sorted(runs)[3]
    (out / "runs" / victim).unlink()  # as if the experiment had stopped before it
    again = subprocess.run(args, check=True, capture_output=True, text=True, timeout=600)
    # written to a pipe, progress is a line per finished run: first what was there, then
    # the one run it did
    lines = again.stderr.splitlines()
    total = len(runs)
    assert lines[0].startswith(f"memory (smoke): {total - 1}/{total} runs, 0:00:0"), lines
    assert lines[-1].startswith(f"memory (smoke): {total}/{total} runs, "), lines
    after = {p.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*.json")}
    assert set(after) == set(runs)
    assert [n for n in runs if after[n] != runs[n]] == [victim]
    # the same folder resumed as another behaviour is refused, not mixed
    other = subprocess.run(
        [*args, "--behaviour", "coverage"], capture_output=True, text=True, timeout=600
    )
    assert other.returncode == 2
    assert other.stderr.strip().count("\n") == 0
    assert "behaviour wall" in other.stderr and "another --out" in other.stderr
    assert {p.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*.json")} == after


def test_plans_follow_the_study():
    """The plans hold the study's configurations; generalisation never tests on a room
    it learned on; the islands study compares 1 x N with 5 x N/5."""
    assert {r.config for r in plan("depth", "paper", None)} == set(REFERENCE["depth"])
    isl = plan("islands", "paper", 3)
    one = [r for r in isl if r.config == "1 x 2000"][0].spec
    five = [r for r in isl if r.config == "5 x 400"][0].spec
    assert (one["islands"], one["population"]) == (1, 2000)
    assert (five["islands"], five["population"]) == (5, 400)
    assert five["migration"] == {"interval": 5, "fraction": 0.1, "topology": "fully_connected"}
    gen = plan("generalisation", "standard", 10)
    assert all(r.test_room not in r.spec["rooms"] for r in gen)
    study = [r for r in gen if r.config.endswith(("room", "rooms"))]
    assert {len(r.spec["rooms"]) for r in study} == {1, 2, 5, 10}
    drawn = [r for r in gen if r not in study]
    assert {r.config for r in drawn} == {"pool, drawn", "indoor, drawn"}
    assert all(r.spec["learning"]["resample"] == 1 for r in drawn)
    assert len(plan("memory", "standard", None)) == 40


def test_statistics_against_known_values():
    """Mann-Whitney U and the summaries match hand-computed values."""
    t = mann_whitney([1, 2, 3], [4, 5, 6])
    assert t["u"] == 0.0 and abs(t["p"] - 0.1) < 1e-12  # exact: 2 of 20 orderings
    t = mann_whitney([1, 2, 3, 4, 5], [1, 2, 3, 4, 5])
    assert t["u"] == 12.5 and t["p"] == pytest.approx(1.0)
    assert mann_whitney([7, 7], [7, 7]) == {"u": 2.0, "p": 1.0}
    s = summary([1.0, 2.0, 6.0])
    assert (s["min"], s["mean"], s["max"], s["n"]) == (1.0, 3.0, 6.0, 3)
    assert s["sd"] == pytest.approx(2.6457513, rel=1e-6)
    assert os.cpu_count()


def test_holm_and_a12_against_known_values():
    """Holm's adjusted p-values and the Vargha-Delaney A12 match hand-computed values."""
    from islandgp.experiments.stats import a12, holm, magnitude

    # p sorted: 0.01 (x3 = 0.03), 0.02 (x2 = 0.04), 0.04 (x1 = 0.04, kept monotone)
    assert holm([0.04, 0.01, 0.02]) == pytest.approx([0.04, 0.03, 0.04])
    assert holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])
    assert a12([4, 5, 6], [1, 2, 3]) == 1.0 and a12([1, 2, 3], [4, 5, 6]) == 0.0
    assert a12([1, 2], [1, 2]) == 0.5  # ties count half
    assert a12([3, 1], [2, 2]) == 0.5
    assert magnitude(0.5) == "none" and magnitude(0.8) == "large" and magnitude(0.36) == "medium"


def test_noise_experiment_scores_both_controllers_at_every_level(tmp_path):
    """`islandgp experiment noise` at smoke scale, end to end: controllers evolved without
    and with noise (same seeds), each scored at every noise level over several trials;
    the report has the robustness table, the tests per level and the figure."""
    from islandgp.experiments.plan import EVOLVED_NOISE, NOISE_FREE, NOISE_LEVELS, NOISY

    out = tmp_path / "noise"
    proc = subprocess.run(
        [ISLANDGP, "experiment", "noise", "--scale", "smoke", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    report = (out / "report.md").read_text()
    for config in (NOISE_FREE, NOISY):
        assert f"| {config} | mean trial score |" in report
        assert f"| {config} | worst trial |" in report
    assert "| 0% | 5% | 10% | 15% | 20% |" in report and "p (Holm)" in report
    assert (out / "robustness.png").read_bytes()[:4] == b"\x89PNG"
    runs = {p.stem: json.loads(p.read_text()) for p in (out / "runs").glob("*.json")}
    assert len(runs) == 4
    for doc in runs.values():
        points = doc["robustness"]
        assert [p["level"] for p in points] == list(NOISE_LEVELS)
        assert points[0]["trials"] == 1 and points[0]["score_spread"] == 0.0
        assert all(p["trials"] == 3 for p in points[1:])
        assert all(p["score_min"] <= p["score"] <= 100 for p in points)
        if doc["config"] == NOISE_FREE:
            # noise-free and on its learning rooms: the evolved score, exactly
            assert points[0]["score"] == doc["best_score"]
            assert "robot" not in doc["spec"]["world"]
        else:
            noise = doc["spec"]["world"]["robot"]["noise"]
            assert noise["sensor_relative"] == EVOLVED_NOISE and doc["spec"]["world"]["trials"] == 2
    # the two configurations of a repetition share its seed
    seeds = {(d["repetition"], d["config"]): d["spec"]["seed"] for d in runs.values()}
    assert seeds[(0, NOISE_FREE)] == seeds[(0, NOISY)] != seeds[(1, NOISY)]


def test_report_shows_unseen_room_counts_and_tests_only_like_measures(tmp_path):
    """From the committed paper-scale runs: the table gives how many unseen pool rooms
    each row is scored on, and the pool-drawn runs (one unseen room each: they learn on
    54 of the 60 and are picked on 5) are not tested against averages over 50-60 rooms
    on that measure, though they are on every other."""
    from islandgp.experiments.study_report import write_report

    folder = Path(__file__).parents[2] / "docs" / "results" / "generalisation-paper"
    runs = plan("generalisation", "paper", 10)
    results = [json.loads((folder / "runs" / f"{r.key}.json").read_text()) for r in runs]
    report = write_report("generalisation", "paper", results, tmp_path).read_text()
    table = [line.split(" | ") for line in report.splitlines() if " gen. | " in line]
    rows = {cells[0][2:]: cells for cells in table}
    assert rows["pool, drawn"][7] == "1" and rows["10 rooms"][7] == "50"
    tests = [line for line in report.splitlines() if line.count("|") == 8]
    on_pool = [t for t in tests if "pool, drawn" in t]
    assert on_pool and not any("all unseen pool rooms" in t for t in on_pool)
    assert any("| 5 rooms | 10 rooms | all unseen pool rooms |" in t for t in tests)
    assert "Not tested on all unseen pool rooms" in report
