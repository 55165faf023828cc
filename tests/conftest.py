"""Shared test fixtures."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from hypothesis import settings

from fesrl.stim import unconfirmed

settings.register_profile("shared_machine", deadline=None)
settings.load_profile("shared_machine")
"""No per-example time limit for property tests: the machines running them are shared and loaded, so a 200 ms
deadline fails on load, not on behaviour (speed is measured in benchmarks, scripts/bench_*.py)."""


@pytest.fixture(autouse=True)
def _forget_unproven_stops() -> Iterator[None]:
    """A test that leaves an emulated device's stop unproven (on purpose) must not turn a later in-process CLI run
    into exit code 3: the process-wide record (``fesrl.stim.unconfirmed``) is per test."""
    yield
    unconfirmed.reset()
