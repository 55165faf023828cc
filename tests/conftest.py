"""Shared test fixtures."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from fesrl.stim import unconfirmed


@pytest.fixture(autouse=True)
def _forget_unproven_stops() -> Iterator[None]:
    """A test that leaves an emulated device's stop unproven (on purpose) must not turn a later in-process CLI run
    into exit code 3: the process-wide record (``fesrl.stim.unconfirmed``) is per test."""
    yield
    unconfirmed.reset()
