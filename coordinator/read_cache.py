"""Documents the REST API builds from the store, kept until the store's next write.

Under load most reads ask for what they asked a moment ago (a dashboard polling a job,
fifty clients watching the same one); between two writes the answer cannot change. So
each document is kept with the store's count of writes it was built at and served again
while that count holds. The count is read *before* the document is built: a write
that lands during the build leaves the entry already stale, never wrong for long.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable

from islandgp.coordinator.store import Store


class ReadCache:
    def __init__(self, store: Store, size: int = 512):
        self.store = store
        self.size = size
        self._docs: OrderedDict[Hashable, tuple[int, object]] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def get(self, key: Hashable, build: Callable[[], object]):
        version = self.store.writes
        with self._lock:
            kept = self._docs.get(key)
            if kept is not None and kept[0] == version:
                self._docs.move_to_end(key)
                self.hits += 1
                return kept[1]
        doc = build()  # outside the lock; an exception (a 404) is never kept
        with self._lock:
            self.misses += 1
            self._docs[key] = (version, doc)
            self._docs.move_to_end(key)
            while len(self._docs) > self.size:
                self._docs.popitem(last=False)
        return doc
