"""The live view of a run (Foxglove WebSocket) and the terminal status line; see docs/live_view.md.

The session code publishes its stage and operator events through these two functions, which do nothing when no
live view is running (any command without ``live.enabled``)::

    from fesrl import live

    live.set_stage("staircase")                       # every later /fes/session message and /fes/live carry it
    live.event("operator stop", "q on the terminal")  # one /fes/session message
"""

from __future__ import annotations

from fesrl.live.server import LIVE_TOPIC, SESSION_TOPIC, LiveView
from fesrl.live.status import StatusLine

__all__ = [
    "LIVE_TOPIC",
    "SESSION_TOPIC",
    "LiveView",
    "current",
    "event",
    "install",
    "set_stage",
    "show_status_line",
    "stage",
    "status_line",
]

_current: LiveView | None = None
_stage = ""
_status_line = False


def show_status_line(on: bool) -> None:
    """Whether episodes from now on rewrite a terminal status line (``fesrl.live.session.serving`` sets it)."""
    global _status_line
    _status_line = bool(on)


def status_line() -> StatusLine | None:
    """A new status line for an episode on stdout, or None when it is off."""
    return StatusLine() if _status_line else None


def current() -> LiveView | None:
    """The live view of this process, or None."""
    return _current


def install(view: LiveView | None) -> None:
    """Make ``view`` this process's live view (None: none); the stage set so far carries over."""
    global _current
    _current = view
    if view is not None and _stage:
        view.set_stage(_stage)


def set_stage(name: str, detail: str = "") -> None:
    """The session's stage from now on (``/fes/session``, ``/fes/live`` and the status line); never raises."""
    global _stage
    _stage = str(name)
    if _current is not None:
        _current.set_stage(_stage, detail)


def stage() -> str:
    """The stage last set ("" before any)."""
    return _stage


def event(kind: str, detail: str = "") -> None:
    """An operator or session event on ``/fes/session`` (e.g. ``operator stop``); never raises."""
    if _current is not None:
        _current.event(kind, detail)
