"""SIGTERM handled like SIGINT: an exception in the main thread, so every ``finally`` and ``with`` runs.

SLURM, systemd, Docker and ``kill`` send SIGTERM before SIGKILL. ``raise_on_sigterm`` turns it into ``Terminated``,
a ``KeyboardInterrupt``, so the code that already stops stimulation, finishes MCAP files and keeps checkpoints
consistent on Ctrl-C does the same for it; ``fesrl.cli`` turns it into one line on stderr and exit code 143.
A second SIGTERM while that shutdown runs is ignored (it would cut the clean-up short). ``deferred`` holds both
signals back during short critical sections (a checkpoint and its training log), so that they are written together.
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


def terminate() -> NoReturn:
    """Raise ``Terminated``; from now on SIGTERM is ignored while the shutdown runs."""
    global _terminating
    _terminating = True
    raise Terminated


def _on_sigterm(signum: int, frame: object) -> None:
    if not _terminating:  # a second SIGTERM while shutting down is ignored: let the clean-up finish
        terminate()


def raise_on_sigterm() -> None:
    """From now on SIGTERM raises ``Terminated`` in the main thread (once). Main thread only."""
    global _terminating
    _terminating = False
    signal.signal(signal.SIGTERM, _on_sigterm)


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
    if previous is not _on_sigterm:
        raise_on_sigterm()
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _ours(signum: int, handler: Any) -> bool:
    return (signum == signal.SIGINT and handler is signal.default_int_handler) or handler is _on_sigterm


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
