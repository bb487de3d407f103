"""Which learning protocol a spec gets: the default protocol's rooms, learning settings
and initial programs (a spec that names neither rooms nor learning gets them, see
`RunSettings`), and the warning that a spec naming rooms runs the source study's.

Data and one check, importing nothing of the settings, so that `settings` can use them.
"""

from __future__ import annotations

from typing import Protocol


class NamesRooms(Protocol):
    """What the warning reads of a spec (a `RunSettings` or a `JobSpec`)."""

    @property
    def model_fields_set(self) -> set[str]: ...  # the fields the user gave

    @property
    def rooms(self) -> str | list[str]: ...


# The default protocol (a spec that names neither rooms nor learning gets it): every
# generation learns on 8 rooms, half floors of real scanned buildings (the learning
# split of `islandgp.rooms.buildings`) and half generated floors drawn as rough scans;
# the result is picked on the real buildings' validation split and scored at the end on
# their test split (docs/results/real-buildings.md). Picked on generated floors,
# champions ranked the way real buildings do not.
DEFAULT_POOL = "real:learning,gen:indoor?size=6-16&rough=0.15"
DEFAULT_LEARNING = {
    "resample": 1,
    "draw": 8,
    "starts": 1,
    "validation": "real:validation",
    "hall_of_fame": 10,
    "test": "real:test",
}

# ... and, for the behaviours where it was chosen, the default protocol's parent
# selection: epsilon-lexicase over the learning floors beat tournament selection on the
# validation split by the rule of docs/results/real-buildings.md ("Epsilon-lexicase
# under the default"), for wall following only.
DEFAULT_SELECTION_BY_BEHAVIOUR = {"wall": "lexicase"}

# The default protocol's initial programs for the wall behaviour: eight wall followers
# of 11-17 nodes, the best of a small template searched on floors of the learning pool
# (`islandgp followers`; docs/results/followers.md).
# Each bumps into walls on purpose: `(IFLTE S00 (PROGN2 MF S00) ...)` sees a blocked move
# as an unchanged front reading. Random search rarely builds that test, and evolution
# from random trees alone stalls at sweeping the floor.
DEFAULT_INITIAL = (
    "(IFLTE S00 (PROGN2 MF S00) (PROGN2 TL TL) (IFLTE S09 S08 S00 TR))",
    "(IFLTE S00 (PROGN2 MF S00) (PROGN2 TR (PROGN2 TR TR)) (IFLTE S02 S05 S00 (PROGN2 TL TL)))",
    "(IFLTE S00 (PROGN2 MF S00) (PROGN2 TR TR) (IFLTE S03 S04 S00 TL))",
    "(IFLTE S00 (PROGN2 MF S00) TL (IFLTE S09 S07 S00 (PROGN2 TR TR)))",
    "(IFLTE S00 (PROGN2 MF S00) TR (IFLTE S03 S05 S00 (PROGN2 TL TL)))",
    "(IFLTE S00 (PROGN2 MF S00) (PROGN2 TL TL) (IFLTE S10 S08 S00 TR))",
    "(IFLTE S00 (PROGN2 MF S00) (PROGN2 TR (PROGN2 TR TR)) (IFLTE S03 S04 S00 TL))",
    "(IFLTE S00 (PROGN2 MF S00) TR (IFLTE S03 S04 S00 TL))",
)


# ... and for the coverage behaviour: the same template searched for coverage, on the
# real buildings' learning split and 40 rough generated floors
# (`islandgp followers --behaviour coverage --rooms real:learning --rooms
# "gen:indoor?count=40&seed=7002&size=6-16&rough=0.15"`; docs/results/coverage.md),
# its 8 best by the mean of the two coverage scores.
DEFAULT_COVERAGE_INITIAL = (
    "(IFLTE S00 (PROGN2 MF S00) (PROGN2 TL TL) (IFLTE S10 S01 S00 TR))",
    "(IFLTE S00 (PROGN2 MF S00) (PROGN2 TR TR) (IFLTE S02 S11 S00 TL))",
    "(IFLTE S00 (PROGN2 MF S00) (PROGN2 TR TR) (IFLTE S02 S10 S00 TL))",
    "(IFLTE S00 (PROGN2 MF S00) TL (IFLTE S10 S01 S00 TR))",
    "(IFLTE S00 (PROGN2 MF S00) (PROGN2 TL TL) (IFLTE S10 S03 S00 TR))",
    "(IFLTE S00 (PROGN2 MF S00) (PROGN2 TL TL) (IFLTE S09 S08 S00 TR))",
    "(IFLTE S00 (PROGN2 MF S00) (PROGN2 TR TR) (IFLTE S02 S09 S00 TL))",
    "(IFLTE S00 (PROGN2 MF S00) (PROGN2 TL TL) (IFLTE S10 S04 S00 TR))",
)

# the default initial programs of each behaviour that has them
DEFAULT_INITIAL_BY_BEHAVIOUR = {"wall": DEFAULT_INITIAL, "coverage": DEFAULT_COVERAGE_INITIAL}


class StudyProtocolWarning(UserWarning):
    """A spec names `rooms` and says nothing of `learning`, so it runs the source study's
    protocol: those rooms every generation, random trees, nothing held out. Fine for a
    study or a quick look; for a building of your own, `islandgp.own_building` gives the
    recommended protocol. Giving `learning` (`{"resample": 0}` is the study's) says which
    protocol is meant and silences it."""


def study_protocol_warning(spec: NamesRooms) -> str | None:
    """The words of a `StudyProtocolWarning` for `spec` (a `RunSettings` or a `JobSpec`),
    or None when it chose its protocol: it names no rooms, or it gives `learning`."""
    given = spec.model_fields_set
    if "rooms" not in given or "learning" in given:
        return None
    rooms = spec.rooms
    what = repr(rooms) if isinstance(rooms, str) else f"{len(rooms)} rooms"
    return (
        f"rooms={what} with no learning settings: the study's protocol (those rooms every "
        "generation, random trees, nothing held out, so no score in rooms it never met); "
        "for rooms of your own building, islandgp.own_building(spec, folder) gives the "
        'recommended protocol; learning={"resample": 0} keeps the study\'s and says so'
    )
