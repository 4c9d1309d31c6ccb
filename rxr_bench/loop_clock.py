"""A fixed-rate loop clock for hardware that runs in wall-clock time.

Period ``k`` of a trial starts at ``origin + k * period``. :meth:`PeriodClock.wait` sleeps to
the start of the next period; when the work of a period ran past that start (by more than
``tolerance`` of a period), the boundaries already passed are counted as late and skipped,
never replayed: the loop waits for the next boundary still ahead, so an overrun costs the
periods it took and is followed by one ordinary period, not by a burst of catch-up steps.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable


class PeriodClock:
    def __init__(
        self,
        period: float,
        tolerance: float = 0.2,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        on_late: Callable[[int, int, float], None] | None = None,
    ) -> None:
        if not period > 0 or not 0 <= tolerance < 1:
            raise ValueError("period must be positive and tolerance within [0, 1)")
        self.period, self.tolerance = period, tolerance
        self.clock, self.sleep = clock, sleep
        self.on_late = on_late
        """Called as ``on_late(period index, periods skipped, seconds late)``."""
        self.start()

    def start(self) -> None:
        """Period 0 starts now; the late count starts at zero."""
        self.origin = self.clock()
        self.index = 0
        self.late = 0
        self.gap = 0.0
        """Time from the boundary met before the last wait to the one it met (s)."""
        self._last = self.origin

    def wait(self) -> int:
        """Sleep to the start of the next period; returns how many boundaries were skipped."""
        self.index += 1
        now = self.clock()
        deadline = self.origin + self.index * self.period
        skipped = 0
        if now > deadline + self.tolerance * self.period:
            skipped = math.floor((now - self.origin) / self.period) - self.index + 1
            if self.on_late is not None:
                self.on_late(self.index, skipped, now - deadline)
            self.index += skipped
            self.late += skipped
            deadline = self.origin + self.index * self.period
        remaining = deadline - self.clock()
        if remaining > 0:
            self.sleep(remaining)
        met = max(deadline, self.clock())
        self.gap = met - self._last
        self._last = met
        return skipped
