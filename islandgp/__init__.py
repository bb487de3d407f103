"""islandgp: island-model genetic programming of robot controllers."""

__version__ = "0.1.0"
