"""One slot of a worker of several slots: a `Worker` process its supervisor started.

The supervisor (`islandgp.island.supervisor`) runs `python -m islandgp.island.slot` and
writes the slot's `SlotConfig` as JSON to its standard input (the Zenoh settings,
password included, so no secret is ever on a command line). The slot answers on its
standard output with one line: `ready <worker id>` once it is connected and announced,
or `error <message>` when it cannot start (the supervisor then says that message, once).
It logs to the standard error it shares with the supervisor.

It stops after the island in progress on SIGTERM or SIGINT, and by itself when its
supervisor is gone (its parent process changes: a supervisor killed outright leaves no
slot behind for long).
"""

from __future__ import annotations

import logging
import os
import sys
import threading

from pydantic import Field

from islandgp.common.errors import IslandGPError
from islandgp.common.frozen_model import FrozenModel
from islandgp.common.logs import configure_logging
from islandgp.island.local_processes import worker_prefix
from islandgp.wire.session import ZenohSettings

log = logging.getLogger(__name__)

READY = "ready"
ERROR = "error"
PARENT_CHECK = 1.0  # seconds between checks that the supervisor is still there


class SlotConfig(FrozenModel):
    """What a slot process is told at start."""

    zenoh: ZenohSettings
    host: str = Field(description="the supervisor's id, which every slot names as its host")
    slot: int = Field(ge=0)
    slots: int = Field(ge=1)
    threads: int = Field(ge=1, description="evaluator threads of each island")
    ident: str | None = Field(None, description="the worker id's prefix (default: random)")
    max_islands: int | None = Field(None, ge=1, description="exit after this many islands")
    parent: int = Field(description="the supervisor's process id")
    log_level: int = logging.INFO
    shared_draws: str | None = Field(
        None, description="the private folder where the slots share learning draws"
    )


def _watch_parent(worker, parent: int) -> None:
    while not worker.stop.wait(PARENT_CHECK):
        if os.getppid() != parent:
            log.warning("the supervisor (process %d) is gone: stopping", parent)
            worker.stop.set()
            worker.island_stop.set()
            return


def run_slot(config: SlotConfig, say) -> int:
    """Run the slot's worker until it is stopped; `say(line)` answers the supervisor."""
    from islandgp.island.draw_share import SharedDraws  # noqa: PLC0415 (see below)
    from islandgp.island.worker import Slot, Worker  # noqa: PLC0415 (the engine: only in slot processes)

    worker = Worker(
        config.zenoh,
        config.ident or worker_prefix(),
        config.max_islands,
        Slot(config.host, config.slot, config.slots, config.threads),
        on_ready=lambda wid: say(f"{READY} {wid}"),
        share=SharedDraws(config.shared_draws) if config.shared_draws else None,
    )
    worker.stop_on_signals()
    threading.Thread(target=_watch_parent, args=(worker, config.parent), daemon=True).start()
    try:
        return worker.run()
    except IslandGPError as exc:  # cannot join Zenoh, for one: the supervisor says it
        say(f"{ERROR} {' '.join(str(exc).split())}")
        return 2


def main() -> int:
    config = SlotConfig.model_validate_json(sys.stdin.read())
    configure_logging(config.log_level)

    def say(line: str) -> None:
        sys.stdout.write(line + "\n")
        sys.stdout.flush()

    return run_slot(config, say)


if __name__ == "__main__":
    sys.exit(main())
