"""The installed islandgp's version (from the package metadata, so it is written once)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("islandgp")
except PackageNotFoundError:  # imported from a checkout that was never installed
    __version__ = "0+unknown"
