"""A fixed-rate loop clock on the monotonic clock, with overrun counting and period-jitter statistics.

Hardware control runs one control step per tick. ``wait`` sleeps until the next deadline, then spins for the last
fraction of a millisecond, because ``time.sleep`` on Linux wakes up to about 0.1-1 ms late. A step that ends after
its deadline is an overrun: the clock skips to the next future deadline instead of bursting to catch up.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

DEFAULT_SPIN_S = 0.0005
"""Final stretch before a deadline spent polling the clock instead of sleeping, in s."""


@dataclass(frozen=True)
class JitterStats:
    """Loop timing over a run. Jitter is the wake time minus the deadline, in ms (never negative by design).

    Attributes:
        ticks: deadlines waited for.
        overruns: steps that ended after their deadline (the loop then skipped ahead).
        p50_ms: median jitter.
        p99_ms: 99th-percentile jitter.
        max_ms: largest jitter.
        period_s: the configured period.
        busy_p50_ms: median time a step's work took (from one wake-up to the next ``wait`` call).
        busy_p99_ms: its 99th percentile: how much of the period the work leaves free.
    """

    ticks: int
    overruns: int
    p50_ms: float
    p99_ms: float
    max_ms: float
    period_s: float
    busy_p50_ms: float = math.nan
    busy_p99_ms: float = math.nan

    def as_dict(self) -> dict[str, float | int]:
        return {
            "ticks": self.ticks,
            "overruns": self.overruns,
            "jitter_p50_ms": self.p50_ms,
            "jitter_p99_ms": self.p99_ms,
            "jitter_max_ms": self.max_ms,
            "period_s": self.period_s,
            "busy_p50_ms": self.busy_p50_ms,
            "busy_p99_ms": self.busy_p99_ms,
        }


def jitter_stats(
    jitter_s: np.ndarray, overruns: int, period_s: float, busy_s: np.ndarray | None = None
) -> JitterStats:
    """Summary of per-tick jitter (and step work) durations in s (pure)."""
    jitter_ms = np.asarray(jitter_s, dtype=np.float64) * 1e3
    busy_ms = np.asarray([] if busy_s is None else busy_s, dtype=np.float64) * 1e3
    busy = tuple(float(x) for x in np.percentile(busy_ms, [50.0, 99.0])) if busy_ms.size else (math.nan, math.nan)
    if jitter_ms.size == 0:
        return JitterStats(0, overruns, math.nan, math.nan, math.nan, period_s, *busy)
    p50, p99 = np.percentile(jitter_ms, [50.0, 99.0])
    return JitterStats(int(jitter_ms.size), overruns, float(p50), float(p99), float(jitter_ms.max()), period_s, *busy)


class FixedRateClock:
    """Deadlines every ``period_s`` s from ``start()``, on ``time.monotonic``.

    Args:
        period_s: loop period in s (0.02 s for 50 Hz).
        spin_s: how long before each deadline to stop sleeping and poll, in s.
        now: the clock (injectable for tests); monotonic seconds.
        sleep: the sleep function.
    """

    def __init__(
        self,
        period_s: float,
        spin_s: float = DEFAULT_SPIN_S,
        now: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not (math.isfinite(period_s) and period_s > 0):
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self.period_s = float(period_s)
        self.spin_s = max(0.0, min(float(spin_s), self.period_s))
        self._now = now
        self._sleep = sleep
        self._start_s = now()
        self._deadline_s = self._start_s + self.period_s
        self._jitter: list[float] = []
        self._busy: list[float] = []
        self._woke_s: float | None = None
        self.overruns = 0

    def start(self) -> None:
        """Make now time zero; the first deadline is one period away. Statistics restart."""
        self._start_s = self._now()
        self._deadline_s = self._start_s + self.period_s
        self._jitter = []
        self._busy = []
        self._woke_s = self._start_s
        self.overruns = 0

    def now(self) -> float:
        """The clock's current time in s (monotonic)."""
        return self._now()

    def sleep(self, duration_s: float) -> None:
        """Sleep ``duration_s`` s on this clock's sleep (injected in tests)."""
        self._sleep(duration_s)

    def elapsed_s(self) -> float:
        """Seconds since ``start()``."""
        return self._now() - self._start_s

    def deadline_elapsed_s(self) -> float:
        """The last deadline waited for, in s since ``start()`` (the nominal time of the current step)."""
        return self._deadline_s - self.period_s - self._start_s

    def wait(self) -> float:
        """Block until the next deadline; returns the jitter (wake time minus deadline) in s.

        If the deadline has already passed, this is an overrun: it returns the lateness at once and the next
        deadline is the first one still in the future.
        """
        now = self._now()
        if self._woke_s is not None:
            self._busy.append(now - self._woke_s)
        if now > self._deadline_s:
            self.overruns += 1
            late = now - self._deadline_s
            self._jitter.append(late)  # an overrun's lateness counts in the jitter statistics too
            self._deadline_s += (math.floor(late / self.period_s) + 1) * self.period_s
            self._woke_s = now
            return late
        remaining = self._deadline_s - now - self.spin_s
        if remaining > 0:
            self._sleep(remaining)
        while (now := self._now()) < self._deadline_s:
            pass
        jitter = now - self._deadline_s
        self._jitter.append(jitter)
        self._deadline_s += self.period_s
        self._woke_s = now
        return jitter

    def stats(self) -> JitterStats:
        """Jitter and overruns since ``start()``."""
        return jitter_stats(np.asarray(self._jitter), self.overruns, self.period_s, np.asarray(self._busy))
