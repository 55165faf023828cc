"""SIGTERM handled like SIGINT: an exception in the main thread, so every ``finally`` and ``with`` runs.

SLURM, systemd, Docker and ``kill`` send SIGTERM before SIGKILL. ``raise_on_sigterm`` turns it into ``Terminated``,
a ``KeyboardInterrupt``, so the code that already stops stimulation, finishes MCAP files and keeps checkpoints
consistent on Ctrl-C does the same for it; ``fesrl.cli`` turns it into one line on stderr and exit code 143.
A second SIGTERM while that shutdown runs is ignored (it would cut the clean-up short). ``deferred`` holds both
signals back during short critical sections (a checkpoint and its training log), so that they are written together.
``uninterrupted`` is the cheap form for writes that must not be torn (an MCAP step or chunk, ``fesrl.logging``): a
signal's exception waits until the block ends, while what a handler does besides raising (stopping stimulation) still
happens at once. An exception raised between two of mcap's writes loses the chunk it was writing: the writer empties
its chunk buffer before the chunk reaches the file, so the summary would index a chunk with no messages.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from typing import Any, NoReturn

EXIT_TERMINATED = 128 + signal.SIGTERM
"""Exit code of a command ended by SIGTERM (143), the shell's convention."""
EXIT_STOP_UNCONFIRMED = 3
"""Exit code of a session whose stimulator never acknowledged a stop: stimulation may still be on, and the one line
on stderr tells the operator to use the stimulator's hardware emergency switch (``docs/safety.md``)."""


class Terminated(KeyboardInterrupt):
    """The process received SIGTERM; handled wherever ``KeyboardInterrupt`` is."""


_terminating = False
_MAIN_THREAD_ID = threading.main_thread().ident


class _Hold:
    """How many ``uninterrupted`` blocks the main thread is in, and the first exception a signal raised meanwhile."""

    depth = 0
    pending: BaseException | None = None


def raise_unless_held(error: BaseException) -> None:
    """For a signal handler: raise ``error`` now, or, inside ``uninterrupted``, when the outermost block ends."""
    if _Hold.depth > 0:
        if _Hold.pending is None:
            _Hold.pending = error
        return
    raise error


class uninterrupted:  # lower case: used like contextlib.suppress, ``with uninterrupted():``
    """Inside, a signal's exception (``KeyboardInterrupt``, ``Terminated``, ``stop_on_signals``' ``SystemExit``)
    waits until the outermost block ends, and is raised then. Two counter updates: cheap enough for every logged
    step. Only handlers that call ``raise_unless_held`` wait (this module's, and ``fesrl.stim.signals``'); Python's
    default SIGINT handler does not, so ``raise_on_sigterm`` replaces it. A no-op outside the main thread (signals
    are handled there)."""

    __slots__ = ("_counted",)

    def __enter__(self) -> None:
        self._counted = threading.get_ident() == _MAIN_THREAD_ID
        if self._counted:
            _Hold.depth += 1

    def __exit__(self, *exc_info: object) -> None:
        if not self._counted:
            return
        _Hold.depth -= 1
        if _Hold.depth == 0 and _Hold.pending is not None:
            error, _Hold.pending = _Hold.pending, None
            raise error


def terminate() -> NoReturn:
    """Raise ``Terminated``; from now on SIGTERM is ignored while the shutdown runs."""
    global _terminating
    _terminating = True
    raise Terminated


def _on_sigterm(signum: int, frame: object) -> None:
    global _terminating
    if not _terminating:  # a second SIGTERM while shutting down is ignored: let the clean-up finish
        _terminating = True
        raise_unless_held(Terminated())


def _on_sigint(signum: int, frame: object) -> None:
    raise_unless_held(KeyboardInterrupt())


def raise_on_sigterm() -> None:
    """From now on SIGTERM raises ``Terminated`` in the main thread (once), and SIGINT's ``KeyboardInterrupt`` (if
    Python's default handler had it) waits out an ``uninterrupted`` block. Main thread only."""
    global _terminating
    _terminating = False
    signal.signal(signal.SIGTERM, _on_sigterm)
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not SIG_IGN (a background job)
        signal.signal(signal.SIGINT, _on_sigint)


@contextlib.contextmanager
def sigterm_raises() -> Iterator[None]:
    """Inside, SIGTERM raises ``Terminated`` (main thread only); on leaving, the previous handler is back.

    For a job a launcher runs without ``fesrl.cli.main`` (a submitit SLURM job, a joblib worker): submitit's own
    handler ignores SIGTERM, so a ``scancel`` would run on until SIGKILL instead of ending cleanly.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGTERM)
    previous_sigint = signal.getsignal(signal.SIGINT)
    if previous is not _on_sigterm:
        raise_on_sigterm()
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_sigint)


def _ours(signum: int, handler: Any) -> bool:
    return (signum == signal.SIGINT and handler in (signal.default_int_handler, _on_sigint)) or handler is _on_sigterm


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """While inside, SIGINT and SIGTERM wait; on leaving, the first one that came is raised.

    Only this module's and Python's default handlers are deferred: a handler someone else installed (the
    stimulator's ``stop_on_signals``, which must stop stimulation at once) stays in force. A no-op outside the
    main thread.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    previous: dict[int, Any] = {}

    def hold(signum: int, frame: object) -> None:
        pending.append(signum)

    try:
        for signum in (signal.SIGINT, signal.SIGTERM):
            handler = signal.getsignal(signum)
            if _ours(signum, handler):
                previous[signum] = signal.signal(signum, hold)
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    if pending:
        first = pending[0]
        if first == signal.SIGINT:
            raise KeyboardInterrupt
        terminate()
