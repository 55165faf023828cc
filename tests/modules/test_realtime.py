"""The fixed-rate loop clock: deadlines, overruns and jitter statistics."""

from __future__ import annotations

import time

import numpy as np
import pytest

from fesrl.plants.realtime import FixedRateClock, jitter_stats


class FakeTime:
    """A clock that advances only when slept on (and by a fixed amount per poll, so spinning terminates)."""

    def __init__(self, poll_step_s: float = 1e-5) -> None:
        self.t = 100.0
        self.poll_step_s = poll_step_s

    def now(self) -> float:
        self.t += self.poll_step_s
        return self.t

    def sleep(self, s: float) -> None:
        self.t += s


def test_deadlines_are_a_fixed_grid_from_start():
    fake = FakeTime()
    clock = FixedRateClock(0.02, now=fake.now, sleep=fake.sleep)
    clock.start()
    start = fake.t
    for k in range(1, 6):
        jitter = clock.wait()
        assert 0.0 <= jitter < 1e-4
        assert fake.t == pytest.approx(start + 0.02 * k, abs=2e-4)
    assert clock.stats().ticks == 5
    assert clock.stats().overruns == 0


def test_a_late_step_is_an_overrun_and_the_clock_skips_ahead_without_bursting():
    fake = FakeTime()
    clock = FixedRateClock(0.02, now=fake.now, sleep=fake.sleep)
    clock.start()
    start = fake.t
    clock.wait()
    fake.t += 0.05  # a step that took 2.5 periods
    late = clock.wait()
    assert late == pytest.approx(0.03, abs=1e-3)
    assert clock.overruns == 1
    clock.wait()  # the next deadline is the first future one on the grid: start + 0.08
    assert fake.t == pytest.approx(start + 0.08, abs=2e-4)
    assert clock.overruns == 1


def test_real_clock_keeps_period_within_a_few_ms():
    clock = FixedRateClock(0.01)
    clock.start()
    t0 = time.monotonic()
    for _ in range(20):
        clock.wait()
    elapsed = time.monotonic() - t0
    assert elapsed == pytest.approx(0.2, abs=0.05)
    stats = clock.stats()
    assert stats.ticks == 20 and stats.p50_ms <= stats.p99_ms <= stats.max_ms and stats.period_s == 0.01


def test_jitter_stats_percentiles():
    stats = jitter_stats(np.arange(101) * 1e-4, overruns=2, period_s=0.02)
    assert stats.p50_ms == pytest.approx(5.0)
    assert stats.p99_ms == pytest.approx(9.9)
    assert stats.max_ms == pytest.approx(10.0)
    assert stats.as_dict()["overruns"] == 2
    assert np.isnan(jitter_stats(np.array([]), 0, 0.02).p50_ms)


def test_period_must_be_positive():
    with pytest.raises(ValueError, match="period_s"):
        FixedRateClock(0.0)


def test_step_work_is_the_time_from_a_wake_up_to_the_next_wait():
    fake = FakeTime(poll_step_s=0.0)
    fake.t = 0.0
    clock = FixedRateClock(0.02, spin_s=0.0, now=fake.now, sleep=fake.sleep)
    clock.start()
    for work_s in (0.005, 0.005, 0.015):
        fake.t += work_s
        clock.wait()
    stats = clock.stats()
    assert stats.busy_p50_ms == pytest.approx(5.0)
    assert stats.busy_p99_ms == pytest.approx(15.0, abs=0.2)
