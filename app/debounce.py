"""Coalescing bursts of calls (slider drags send an update every 50 ms)."""

from __future__ import annotations

import threading
from collections.abc import Callable


class Debouncer:
    """Run ``fn`` once, ``delay_s`` after the last of a burst of :meth:`trigger` calls.

    :meth:`flush` runs it now (cancelling the pending timer); :meth:`cancel` drops it.
    """

    def __init__(self, delay_s: float, fn: Callable[[], None]) -> None:
        self.delay_s = delay_s
        self._fn = fn
        self._lock = threading.Lock()
        self._timer: threading.Timer | None = None

    def trigger(self) -> None:
        with self._lock:
            if self._timer is not None:
                self._timer.cancel()
            self._timer = threading.Timer(self.delay_s, self._fire)
            self._timer.daemon = True
            self._timer.start()

    def _fire(self) -> None:
        with self._lock:
            self._timer = None
        self._fn()

    def flush(self) -> None:
        self.cancel()
        self._fn()

    def cancel(self) -> None:
        with self._lock:
            if self._timer is not None:
                self._timer.cancel()
            self._timer = None

    @property
    def pending(self) -> bool:
        return self._timer is not None
