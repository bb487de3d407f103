"""`python -m islandgp.cli.prepare_buildings`: prepare the real buildings' rooms once per machine
(`make install` runs it; the default protocol needs them, see islandgp.rooms.buildings)."""

from __future__ import annotations

import json
import sys

from islandgp.common.errors import RoomSetError
from islandgp.rooms.buildings import PACKAGE, SPLITS, VERSION, prepare, prepared_dir


def main() -> int:
    """Prepare the rooms, saying what it does; 1 with one line when it cannot."""
    out = prepared_dir()
    if (out / "floors.json").is_file():
        print(f"real buildings: ready in {out}")
        return 0
    print(f"real buildings: downloading {PACKAGE} {VERSION} and cutting its plans into floors")

    def shown(done: int, total: int) -> None:
        if done % 20 == 0 or done == total:
            print(f"  {done}/{total} plans", flush=True)

    try:
        out = prepare(progress=shown)
    except RoomSetError as exc:
        print(f"real buildings: {exc}", file=sys.stderr)
        return 1
    listing = json.loads((out / "floors.json").read_text(encoding="utf-8"))
    kept = [f for f in listing if f["why"] == "kept"]
    counts = ", ".join(f"{s} {sum(f['split'] == s for f in kept)}" for s in SPLITS)
    print(f"real buildings: {len(kept)} floors ({counts}) in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
