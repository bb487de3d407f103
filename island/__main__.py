"""`python -m island ...` is `islandgp island ...` (used to spawn local island processes)."""

import sys

from islandgp.cli import main

sys.exit(main(["island", *sys.argv[1:]]))
