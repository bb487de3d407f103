"""Allow `python -m islandgp`."""

import sys

from islandgp.cli import main

sys.exit(main())
