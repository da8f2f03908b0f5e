"""The few recent entries a per-run cache keeps (packed structs, parameter structs, sensor models, noise): a dict
that drops its oldest entry when full, safe for a worker's threads (an envelope's drops may run in threads of one
process). Reads are plain dict reads; put() is the one way in."""
from __future__ import annotations

import threading
from typing import Any


class Recent(dict):
    """At most `kept` entries, the oldest put first out."""

    def __init__(self, kept: int):
        super().__init__()
        self.kept = kept
        self._lock = threading.Lock()

    def put(self, key: Any, value: Any) -> None:
        with self._lock:
            if key not in self and len(self) >= self.kept:
                self.pop(next(iter(self)), None)
            self[key] = value
