"""Stop a stimulator on SIGINT and SIGTERM before anything else runs: no signal may leave it stimulating."""

from __future__ import annotations

import contextlib
import logging
import signal
from collections.abc import Iterator
from typing import Any, Protocol

from fesrl.stim.errors import StimulatorError
from fesrl.termination import raise_unless_held

_log = logging.getLogger(__name__)


class Stoppable(Protocol):
    def stop(self) -> None: ...


@contextlib.contextmanager
def stop_on_signals(
    stimulator: Stoppable, signums: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)
) -> Iterator[Stoppable]:
    """While inside, SIGINT and SIGTERM first stop ``stimulator``, then raise in the main thread.

    SIGINT raises ``KeyboardInterrupt`` and SIGTERM ``SystemExit(128 + signum)``, so the caller's ``finally``
    blocks (log files, ``close()``) still run; the stop is at once, the raise waits out an ``uninterrupted`` write
    (``fesrl.termination``), so no log is torn. The previous handlers come back on exit. Main thread only.
    """

    def handler(signum: int, frame: object) -> None:
        try:
            stimulator.stop()
        except StimulatorError as exc:
            _log.error("stop on signal %d failed: %s", signum, exc)
        raise_unless_held(KeyboardInterrupt() if signum == signal.SIGINT else SystemExit(128 + signum))

    previous: dict[int, Any] = {}
    try:
        for signum in signums:
            previous[signum] = signal.signal(signum, handler)
        yield stimulator
    finally:
        for signum, old in previous.items():
            signal.signal(signum, signal.SIG_DFL if old is None else old)
