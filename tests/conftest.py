"""Shared pytest set-up: make the shared helpers of tests/support/ importable
(`from oracle import ...`, `from cluster import Cluster`)."""

import os
import sys

_SUPPORT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "support")
if _SUPPORT not in sys.path:
    sys.path.insert(0, _SUPPORT)
