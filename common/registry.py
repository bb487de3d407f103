"""Extension points: named registries that plugins add to.

islandgp has four families of swappable parts, each a `Registry`:

- `islandgp.common.world.behaviours.behaviours`: a `Behaviour`, which cells of a room are
  targets (`@register("name")` on `fn(grid) -> mask`);
- `islandgp.common.migration.topologies`: `fn(island, islands, k, seed)`, the islands
  whose emigrants `island` accepts;
- `islandgp.common.migration.selections`: `fn(rng, scores, steps, k, tournament)`, the
  indexes of the k emigrants;
- `islandgp.common.migration.replacements`: `fn(rng, scores, steps, k, protect,
  tournament)`, the indexes the k immigrants replace (never one of the `protect` best).

A plugin is a package that registers entries when it is imported, and declares itself
in the `islandgp.plugins` entry-point group of its own `pyproject.toml`:

    [project.entry-points."islandgp.plugins"]
    my-plugin = "my_plugin"              # a module, imported once

    # or "my_plugin:setup": a function, called once after its module is imported

Plugins are loaded the first time a registry is asked for a name it does not know, or
for the list of its names, so every process (an island subprocess, a worker, the
coordinator) sees every plugin installed in its environment without doing anything.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Iterator
from importlib.metadata import entry_points
from typing import Generic, TypeVar

log = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "islandgp.plugins"
T = TypeVar("T")

_plugins_loaded = False
_plugins_lock = threading.RLock()
_plugin_errors: dict[str, str] = {}


def load_plugins() -> dict[str, str]:
    """Import every installed plugin once; returns {plugin: error} for those that failed
    (a broken plugin is logged and skipped, never fatal)."""
    global _plugins_loaded
    with _plugins_lock:
        if _plugins_loaded:
            return dict(_plugin_errors)
        _plugins_loaded = True  # set first: a plugin may look names up while it loads
        for ep in entry_points(group=ENTRY_POINT_GROUP):
            try:
                obj = ep.load()
                if callable(obj):
                    obj()
            except Exception as exc:  # a plugin's own bug must not stop islandgp
                _plugin_errors[ep.name] = f"{type(exc).__name__}: {exc}"
                log.warning("plugin %s (%s) failed to load: %s", ep.name, ep.value, exc)
        return dict(_plugin_errors)


class Registry(Generic[T]):
    """Named entries of one kind; names are unique, aliases map to a name."""

    def __init__(self, kind: str):
        self.kind = kind
        self._entries: dict[str, T] = {}
        self._aliases: dict[str, str] = {}

    def register(
        self, name: str, entry: T | None = None, *, aliases: tuple[str, ...] = ()
    ) -> Callable[[T], T]:
        """Register `entry` as `name` (or use as a decorator: `@registry.register("x")`)."""

        def add(obj: T) -> T:
            for label in (name, *aliases):
                if label in self._aliases:
                    raise ValueError(f"{self.kind} {label!r} is already registered")
            self._entries[name] = obj
            for label in (name, *aliases):
                self._aliases[label] = name
            return obj

        if entry is not None:
            add(entry)
        return add

    def unregister(self, name: str) -> None:
        """Remove an entry and its aliases (for tests and plugin reloads)."""
        self._entries.pop(name, None)
        for label in [a for a, n in self._aliases.items() if n == name]:
            del self._aliases[label]

    def canonical(self, name: str) -> str:
        """The registered name of `name` or of one of its aliases; KeyError if unknown."""
        if name not in self._aliases:
            load_plugins()
        if name not in self._aliases:
            raise KeyError(f"unknown {self.kind} {name!r}; known: {', '.join(self.names())}")
        return self._aliases[name]

    def get(self, name: str) -> T:
        return self._entries[self.canonical(name)]

    def names(self) -> list[str]:
        load_plugins()
        return sorted(self._entries)

    def __contains__(self, name: object) -> bool:
        if not isinstance(name, str):
            return False
        try:
            self.canonical(name)
        except KeyError:
            return False
        return True

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __getitem__(self, name: str) -> T:
        return self.get(name)
