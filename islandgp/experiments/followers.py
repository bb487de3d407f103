"""Where the default job's initial programs come from: an exhaustive search of one small
program template, scored on floors of the learning pool.

The template is a wall follower in the spec's program language. Its first test,
`(IFLTE S00 (PROGN2 MF S00) BLOCKED MOVED)`, reads the front before a forward move and
again after it: without sensor noise the two readings are equal exactly when the move
was blocked. So it knows when it bumped into a wall without a constant, which the
language lacks. Then `MOVED` compares two other readings and either does nothing more
or turns:

    (IFLTE S00 (PROGN2 MF S00) TURN (IFLTE Sx Sy S00 SEEK))

Every choice of TURN, Sx, Sy and SEEK is scored on 40 clean and 40 rough floors drawn
from the default learning pool with their own seeds (never a tuning, validation, test or
held-out set), and the best, by the mean of the two scores, are written out:

    islandgp followers --out followers.txt

(about 80 s on 2 cores; `--rooms` searches on other floors). docs/results/followers.md
has the figures; `islandgp.common.learning_protocol.DEFAULT_INITIAL` holds the result.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

from islandgp.common.evaluate.evaluator import Evaluator
from islandgp.common.program import parse
from islandgp.common.settings import RunSettings, parse_settings
from islandgp.rooms.learning import grids_for

# floors of the default pool's two kinds, seeds used for nothing else
SEARCH_ROOMS = (
    "gen:indoor?count=40&seed=7001&size=6-16",
    "gen:indoor?count=40&seed=7002&size=6-16&rough=0.15",
)
TURNS = ("TR", "(PROGN2 TR TR)", "(PROGN2 TR (PROGN2 TR TR))", "TL", "(PROGN2 TL TL)")
SEEKS = ("TL", "(PROGN2 TL TL)", "TR", "(PROGN2 TR TR)", "(PROGN2 TL MF)", "(PROGN2 TR MF)")
READINGS = tuple(f"S{k:02d}" for k in range(12)) + ("SS",)


@dataclass(frozen=True)
class Scored:
    """One program of the template and its score (share of wall targets) on each set."""

    program: str
    scores: tuple[float, ...]

    @property
    def mean(self) -> float:
        return sum(self.scores) / len(self.scores)


def template() -> Iterator[str]:
    """Every program of the template (4,680)."""
    for turn in TURNS:
        for x in READINGS:
            for y in READINGS:
                if x == y:
                    continue
                for seek in SEEKS:
                    yield f"(IFLTE S00 (PROGN2 MF S00) {turn} (IFLTE {x} {y} S00 {seek}))"


def search(
    rooms: tuple[str, ...] = SEARCH_ROOMS,
    behaviour: str = "wall",
    progress: Callable[[str], None] | None = None,
) -> list[Scored]:
    """Every program of the template, best first (by mean score over the room sets, then
    text). Every set is loaded and checked before any scoring (SettingsError,
    RoomSetError or RoomError on a fault); `progress` hears of each set as its scoring
    starts."""
    grid_sets = [
        grids_for(parse_settings(RunSettings, {"rooms": spec, "behaviour": behaviour}))
        for spec in rooms
    ]
    programs = list(template())
    codes = [parse(p) for p in programs]
    per_set = []
    for spec, grids in zip(rooms, grid_sets, strict=True):
        if progress is not None:
            progress(spec)
        per_set.append(Evaluator(grids, behaviour).evaluate(codes).score)
    scored = [Scored(p, tuple(float(s[i]) for s in per_set)) for i, p in enumerate(programs)]
    return sorted(scored, key=lambda s: (-s.mean, s.program))
