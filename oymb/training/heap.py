"""Memory housekeeping: hand freed heap memory back to the system every so many steps."""

from __future__ import annotations

import ctypes


def _load_malloc_trim():
    try:
        return ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):  # not glibc: nothing to trim
        return None


_MALLOC_TRIM = _load_malloc_trim()


def trim_heap() -> None:
    """glibc's ``malloc_trim``: the update's short-lived tensors fragment the heap, and without
    it a paper-scale LunarLander run's memory grows until it is killed (REPORT.md, "Time and
    memory on this machine"). It changes no number."""
    if _MALLOC_TRIM is not None:
        _MALLOC_TRIM(0)


class HeapTrimmer:
    """Calls ``trim_heap`` once every ``every`` ticks (lockstep steps)."""

    def __init__(self, every: int = 1000):
        self.every, self.ticks = every, 0

    def tick(self) -> None:
        self.ticks += 1
        if self.ticks % self.every == 0:
            trim_heap()
