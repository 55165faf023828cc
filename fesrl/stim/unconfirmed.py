"""Process-wide record of stops that were not proven: while it holds one, stimulation may still be on somewhere.

A driver marks its port when it starts a stop while the device may stimulate and clears the mark only once the device
acknowledged a stop (``fesrl.stim.stimulator``). A stop cut short (a second Ctrl-C inside its ack wait), retried in
vain, or a port lost while stimulating leaves the mark. The CLI reads it on every exit path before it chooses a
message or an exit code (``fesrl.cli``): while a mark is set, no path says "stimulation stopped"; it prints the mark's
message (it ends with ``EMERGENCY_SWITCH``) and exits with ``EXIT_STOP_UNCONFIRMED`` (3).
"""

from __future__ import annotations

import threading

_lock = threading.Lock()
_marks: dict[str, str] = {}
"""Port -> the message of its unproven stop. By port, not by driver: an acknowledged stop from a later driver on the
same device proves that device stopped."""


def mark(port: str, message: str) -> None:
    """Record that a stop on ``port`` is not proven (``message``: one line ending with the emergency-switch words)."""
    with _lock:
        _marks[port] = message


def clear(port: str) -> None:
    """The device on ``port`` acknowledged a stop (or reported that it stopped)."""
    with _lock:
        _marks.pop(port, None)


def message() -> str | None:
    """The message of the first unproven stop still recorded, or ``None`` when every stop was acknowledged."""
    with _lock:
        return next(iter(_marks.values()), None)


def reset() -> None:
    """Forget every mark (tests only: a test that left a device unproven must not fail the next test's CLI)."""
    with _lock:
        _marks.clear()
