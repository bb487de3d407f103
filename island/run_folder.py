"""A run folder: what `islandgp evolve` leaves behind for a person to read and reuse.

| file                      | content                                                        |
| ------------------------- | -------------------------------------------------------------- |
| `settings.json`           | every setting, the rooms with their digests, software versions |
| `history.csv`, `.json`    | one row per generation (the `GenerationReport` fields)         |
| `best.txt`, `best.json`   | the best program, its figures overall and per room             |
| `convergence.png`         | score and steps over generations                               |
| `paths/<room>.png`        | the best program's path in each room                           |
| `checkpoint.bin`          | the state after the last generation done (restorable)          |

`RunFolder(path)` writes these and reads them back (`best`, `history`, `settings`,
`checkpoint`). Files are written whole or not at all (a temporary file, then a rename),
so a run interrupted at any moment leaves a readable folder.
"""

from __future__ import annotations

import csv
import io
import json
import os
import platform
from collections.abc import Sequence
from pathlib import Path

import numba
import numpy
from pydantic import BaseModel

from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.gp.generation_report import HISTORY_FIELDS, BestProgram
from islandgp.common.program import to_text
from islandgp.common.settings import RunSettings
from islandgp.common.version import __version__
from islandgp.common.world.room import RoomGrid


def software_versions() -> dict:
    return {
        "islandgp": __version__,
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "numba": numba.__version__,
    }


def _rows(history: Sequence[BaseModel | dict]) -> list[dict]:
    return [h.model_dump() if isinstance(h, BaseModel) else dict(h) for h in history]


class RunFolder:
    """One run's folder on disk."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunFolder({str(self.path)!r})"

    # --- writing ---------------------------------------------------------------------------

    def write_file(self, name: str, data: bytes | str) -> Path:
        """Write a file whole or not at all."""
        out = self.path / name
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(out.name + ".tmp")
        tmp.write_bytes(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, out)
        return out

    def write_settings(self, settings: RunSettings, grids: list[RoomGrid], extra: dict) -> None:
        doc = {
            "settings": settings.model_dump(mode="json"),
            "rooms": [
                {
                    "name": g.room.name,
                    "source": g.room.source,
                    "digest": g.room.digest,
                    "targets": int(g.targets(settings.behaviour).sum()),
                }
                for g in grids
            ],
            "software": software_versions(),
            **extra,
        }
        self.write_file("settings.json", json.dumps(doc, indent=2) + "\n")

    def write_history(self, history: Sequence[BaseModel | dict], stem: str = "history") -> None:
        rows = _rows(history)
        self.write_file(f"{stem}.json", json.dumps(rows, indent=1) + "\n")
        text = io.StringIO()
        writer = csv.DictWriter(text, fieldnames=list(HISTORY_FIELDS), extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
        self.write_file(f"{stem}.csv", text.getvalue())

    def write_checkpoint(self, blob: bytes, name: str = "checkpoint.bin") -> Path:
        return self.write_file(name, blob)

    def write_convergence(
        self, history: Sequence[BaseModel | dict], title: str, settings: RunSettings
    ) -> Path:
        """convergence.png; the champion's score is named a pick score where
        `learning.pick_with` adds rooms to the validation rooms."""
        from islandgp.common.render import render_convergence  # noqa: PLC0415 (matplotlib: only when drawing)

        return render_convergence(
            _rows(history),
            self.path / "convergence.png",
            title,
            settings.learning.champion_score_name,
        )

    def write_best(
        self,
        evaluator: Evaluator,
        program,
        settings: RunSettings,
        extra: dict | None = None,
        pictures: bool = True,
        generation: int = 0,
    ) -> list[Path]:
        """best.txt, best.json and a path picture per room; returns the picture paths.
        In a noisy world the figures are those of `generation`'s noise: the generation
        that scored the program, so best.json's score is the one the run reported."""
        from islandgp.common.render import render_trace  # noqa: PLC0415 (matplotlib: only when drawing)

        self.write_file("best.txt", to_text(program) + "\n")
        (result,) = evaluator.results([program], generation=generation)
        doc = result.to_json()
        doc.update(
            {"behaviour": settings.behaviour, "world": settings.world.model_dump(mode="json")}
        )
        doc.update(extra or {})
        self.write_file("best.json", json.dumps(doc, indent=2) + "\n")
        if not pictures:
            return []
        out = []
        for q, grid in enumerate(evaluator.grids):
            trace = evaluator.trace(program, q, generation=generation)
            out.append(render_trace(trace, grid, self.path / "paths" / f"{grid.room.name}.png"))
        return out

    # --- reading ---------------------------------------------------------------------------

    def _read_json(self, name: str):
        return json.loads((self.path / name).read_text())

    @property
    def settings(self) -> dict:
        """settings.json as written (the run's settings are under "settings")."""
        return self._read_json("settings.json")

    @property
    def history(self) -> list[dict]:
        return self._read_json("history.json")

    @property
    def best(self) -> BestProgram:
        doc = self._read_json("best.json")
        return BestProgram(
            program=doc["program"],
            score=doc["score"],
            steps=doc["steps"],
            island=doc.get("island", 0),
            generation=doc.get("generation", 0),
        )

    @property
    def best_results(self) -> dict:
        """best.json: the best program's figures overall and per room."""
        return self._read_json("best.json")

    @property
    def checkpoint(self) -> bytes:
        return (self.path / "checkpoint.bin").read_bytes()

    def exists(self) -> bool:
        return (self.path / "settings.json").is_file()
