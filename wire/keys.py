"""Every Zenoh key expression islandgp uses, built here and nowhere else.

Job J, island i (`"*"` in place of either gives the wildcard a subscriber declares):

| key                                | what                                              |
| ---------------------------------- | ------------------------------------------------- |
| `islandgp/J/migrants/i`            | migrant batches of island i                       |
| `islandgp/J/stats/i`               | a generation report every generation              |
| `islandgp/J/status/i`              | the island's status, on change                    |
| `islandgp/J/checkpoints/i`         | the island's state every `checkpoint_every`       |
| `islandgp/J/islands/i`             | liveliness token while the island runs            |
| `islandgp/J/control/i`             | the coordinator's orders to island i (cancel)     |
| `islandgp/J/history/i`             | query: what a worker kept of island i             |
| `islandgp/workers/W`               | liveliness token of worker W                      |
| `islandgp/workers/W/state`         | worker W's state, on change                       |
| `islandgp/workers/W/assign`        | query: the coordinator assigns an island to W     |
"""

from __future__ import annotations

from typing import Final

ROOT: Final = "islandgp"
ANY: Final = "*"

# the island channels, in the order `island_key` takes them
MIGRANTS: Final = "migrants"
STATS: Final = "stats"
STATUS: Final = "status"
CHECKPOINTS: Final = "checkpoints"
PRESENCE: Final = "islands"
CONTROL: Final = "control"
HISTORY: Final = "history"
ISLAND_CHANNELS: Final = (MIGRANTS, STATS, STATUS, CHECKPOINTS, PRESENCE, CONTROL, HISTORY)


def island_key(job: str, channel: str, island: int | str = ANY) -> str:
    """`islandgp/<job>/<channel>/<island>`; `job` or `island` may be `*`."""
    if channel not in ISLAND_CHANNELS:
        raise ValueError(f"unknown island channel {channel!r}")
    return f"{ROOT}/{job}/{channel}/{island}"


def worker_key(worker: str = ANY) -> str:
    """The liveliness token of a worker (`*`: every worker)."""
    return f"{ROOT}/workers/{worker}"


def worker_state_key(worker: str = ANY) -> str:
    return f"{ROOT}/workers/{worker}/state"


def worker_assign_key(worker: str) -> str:
    return f"{ROOT}/workers/{worker}/assign"


def last_part(key: object) -> str:
    """The last chunk of a key expression (the island index or the worker id)."""
    return str(key).rsplit("/", 1)[-1]


def key(job: str, channel: str, island: int | str = ANY) -> str:
    """Shorthand for `island_key` (tests and scripts)."""
    return island_key(job, channel, island)
