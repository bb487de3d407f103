"""A job's results as a run folder (the same files as `islandgp evolve --islands`), and as
a zip of it for `GET /api/v1/jobs/{id}/export` and `islandgp fetch`."""

from __future__ import annotations

import io
import json
import tempfile
import zipfile
from pathlib import Path

from islandgp.common.gp.generation_report import BestProgram
from islandgp.common.settings import JobSpec
from islandgp.coordinator.results import evaluator_for, job_best
from islandgp.coordinator.store import Store
from islandgp.island.job_folder import IslandEnd, write_job_folder
from islandgp.wire.messages import GenerationMessage


def write_export(store: Store, job_id: str, out: Path) -> Path:
    """The job's run folder in `out` (KeyError when there is no such job)."""
    job = store.job(job_id)
    if job is None:
        raise KeyError(job_id)
    spec = JobSpec.model_validate_json(job["spec"])
    reports: dict[int, dict[int, GenerationMessage]] = {i: {} for i in range(spec.islands)}
    for row in store.generation_rows(job_id):
        m = GenerationMessage.model_validate_json(row)
        reports.setdefault(m.island, {})[m.generation] = m
    ends = {isl["island"]: IslandEnd(isl["status"], isl["error"]) for isl in store.islands(job_id)}
    checkpoints = {}
    for i in range(spec.islands):
        ck = store.checkpoint(job_id, i)
        if ck is not None:
            checkpoints[i] = ck[1]
    # a job that ended without a final best (cancelled, failed) has the best of its
    # islands' latest reports, as GET /best answers
    doc = json.loads(job["best"]) if job["best"] else job_best(store, job_id, spec)
    best = None
    if doc:
        best = BestProgram(
            program=doc["program"],
            score=doc["score"],
            steps=doc["steps"],
            island=doc["island"],
            generation=doc["generation"],
            learning_score=doc.get("learning_score"),
            validated=bool(doc.get("validated")),
        )
    grids = evaluator_for(spec).grids
    write_job_folder(out, spec, job_id, reports, ends, checkpoints, best, grids)
    return out


def export_zip(store: Store, job_id: str) -> bytes:
    """The run folder of the job, zipped (paths relative to the folder)."""
    with tempfile.TemporaryDirectory() as tmp:
        root = write_export(store, job_id, Path(tmp) / job_id)
        data = io.BytesIO()
        with zipfile.ZipFile(data, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    zf.write(path, path.relative_to(root).as_posix())
        return data.getvalue()
