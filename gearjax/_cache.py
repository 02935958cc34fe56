"""A small bounded cache for draw-independent precomputations (quadratures)."""
from __future__ import annotations

from typing import Callable, Hashable


class BoundedCache:
    """At most `size` entries, the oldest evicted first; `get(key, make)` computes on a miss."""

    def __init__(self, size: int = 16):
        self.size = size
        self._d: dict = {}

    def get(self, key: Hashable, make: Callable):
        if key not in self._d:
            if len(self._d) >= self.size:
                self._d.pop(next(iter(self._d)))
            self._d[key] = make()
        return self._d[key]

    def clear(self) -> None:
        self._d.clear()
