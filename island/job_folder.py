"""The run folder of an island-model job, from its islands' generation reports.

A local archipelago writes it at the end of `islandgp evolve --islands`; the
coordinator writes the same folder for `GET /api/v1/jobs/{id}/export` and `islandgp
fetch`. Beside a single population's files (see `islandgp.island.run_folder`):

| file                                 | content                                          |
| ------------------------------------ | ------------------------------------------------ |
| `islands/island-<i>.csv`, `.json`    | each island's reports with migration counters    |
| `migrations.jsonl`                   | one line per batch applied                       |
| `islands.json`, `islands.png`        | how each island ended; per-island best curves    |
| `checkpoints/island-<i>.bin`         | the latest checkpoint of each island             |
| `job.json`                           | the job spec                                     |
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.gp.generation_report import BestProgram, GenerationReport
from islandgp.common.program import parse
from islandgp.common.settings import JobSpec
from islandgp.common.world.room import RoomGrid
from islandgp.island.population import held_out_scores
from islandgp.island.run_folder import RunFolder
from islandgp.wire.messages import GenerationMessage

Reports = Mapping[int, Mapping[int, GenerationMessage]]  # island -> generation -> report


class ArchipelagoReport(GenerationReport):
    """One generation over all the islands that reported it: the best program's figures,
    the mean of the islands' means, sums of counts."""

    islands: int
    best_island: int


def _top(reps: list[GenerationMessage], field: str) -> GenerationMessage | None:
    scored = [m for m in reps if getattr(m, field) is not None]
    return min(scored, key=lambda m: (-(getattr(m, field) or 0.0), m.island), default=None)


def combine(reports: Reports) -> list[ArchipelagoReport]:
    """Per generation over the islands that reported it."""
    gens = sorted(set().union(*[set(r) for r in reports.values()]))
    rows = []
    for g in gens:
        reps = [r[g] for r in reports.values() if g in r]
        best = min(reps, key=lambda m: (-m.best_score, m.best_steps, m.island))
        vbest, champ = _top(reps, "validation_score"), _top(reps, "champion_score")
        rows.append(
            ArchipelagoReport(
                generation=g,
                best_score=best.best_score,
                mean_score=sum(m.mean_score for m in reps) / len(reps),
                median_score=sorted(m.median_score for m in reps)[len(reps) // 2],
                best_steps=best.best_steps,
                mean_size=sum(m.mean_size for m in reps) / len(reps),
                max_size=max(m.max_size for m in reps),
                distinct=sum(m.distinct for m in reps),
                evaluations=sum(m.evaluations for m in reps),
                seconds=max(m.seconds for m in reps),
                best_program=best.best_program,
                validation_score=vbest.validation_score if vbest else None,
                validation_steps=vbest.validation_steps if vbest else None,
                champion_score=champ.champion_score if champ else None,
                champion_steps=champ.champion_steps if champ else None,
                champion_program=champ.champion_program if champ else None,
                champion_generation=champ.champion_generation if champ else None,
                champion_learning_score=champ.champion_learning_score if champ else None,
                islands=len(reps),
                best_island=best.island,
            )
        )
    return rows


def migrations(reports: Reports) -> list[dict]:
    rows = [r.model_dump() for reps in reports.values() for m in reps.values() for r in m.applied]
    rows.sort(
        key=lambda r: (r["applied_generation"], r["destination"], r["source"], r["generation"])
    )
    return rows


def island_history(reports: Reports, island: int) -> list[dict]:
    return [m.model_dump(exclude={"applied"}) for _, m in sorted(reports.get(island, {}).items())]


def hall(reports: Reports, limit: int = 50) -> list:
    """The job's hall of fame for the rank correlation: the distinct champions and
    generation bests its islands reported, the latest first (at most `limit`)."""
    out: list = []
    seen: set[str] = set()
    for g in sorted({g for r in reports.values() for g in r}, reverse=True):
        for i in sorted(reports):
            m = reports[i].get(g)
            for text in (m.champion_program, m.best_program) if m is not None else ():
                if text is not None and text not in seen and len(out) < limit:
                    seen.add(text)
                    out.append(parse(text))
    return out


@dataclass
class IslandEnd:
    """How one island ended, for islands.json."""

    state: str
    error: str | None = None
    exit_code: int | None = None


def write_job_folder(
    out: str | Path,
    spec: JobSpec,
    job: str,
    reports: Reports,
    ends: Mapping[int, IslandEnd],
    checkpoints: Mapping[int, bytes],
    best: BestProgram | None,
    grids: list[RoomGrid],
) -> tuple[RunFolder, list[Path]]:
    """Write the folder; returns it and the paths of the best program's pictures."""
    from islandgp.common.render import render_islands  # noqa: PLC0415 (matplotlib: only when drawing)

    folder = RunFolder(out)
    folder.path.mkdir(parents=True, exist_ok=True)
    folder.write_file("job.json", json.dumps(spec.model_dump(mode="json"), indent=2) + "\n")
    history = combine(reports)
    folder.write_settings(
        spec.run_settings(),
        grids,
        {
            "command": "evolve",
            "job": job,
            "islands": spec.islands,
            "migration": spec.migration.model_dump(mode="json"),
            "job_spec": spec.model_dump(mode="json"),
        },
    )
    folder.write_history(history)
    for i in range(spec.islands):
        folder.write_history(island_history(reports, i), f"islands/island-{i}")
    lines = [json.dumps(r) + "\n" for r in migrations(reports)]
    folder.write_file("migrations.jsonl", "".join(lines))
    for i, blob in checkpoints.items():
        folder.write_checkpoint(blob, f"checkpoints/island-{i}.bin")
    islands = [
        {
            "island": i,
            "state": ends[i].state if i in ends else "lost",
            "error": ends[i].error if i in ends else "no final status",
            "generations": len(reports.get(i, {})),
            "exit_code": ends[i].exit_code if i in ends else None,
        }
        for i in range(spec.islands)
    ]
    folder.write_file("islands.json", json.dumps({"job": job, "islands": islands}, indent=2))
    if history:
        folder.write_convergence(
            history, f"{spec.behaviour}, {spec.islands} islands x {spec.population}", spec
        )
        render_islands(
            {i: island_history(reports, i) for i in range(spec.islands)},
            folder.path / "islands.png",
        )
    pictures: list[Path] = []
    if best is not None:
        program = parse(best.program)
        settings = spec.run_settings()
        pictures = folder.write_best(
            Evaluator(grids, spec.behaviour, spec.world, seed=spec.seed),
            program,
            settings,
            {
                "island": best.island,
                "generation": history[-1].generation if history else 0,
                **held_out_scores(settings, program, best, candidates=hall(reports)),
            },
            generation=best.generation,
        )
    return folder, pictures
