"""`python -m islandgp.island ...` is `islandgp island ...` (how local islands are spawned)."""

import sys

from islandgp.cli import main

sys.exit(main(["island", *sys.argv[1:]]))
