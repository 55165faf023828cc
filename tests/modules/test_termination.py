"""SIGTERM as an exception, deferred through critical sections: real signals sent to this process."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator

import pytest

from fesrl.stim.signals import stop_on_signals
from fesrl.termination import Terminated, deferred, raise_on_sigterm, uninterrupted


@pytest.fixture
def sigterm_raises() -> Iterator[None]:
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a foreground run: a background job ignores it
    raise_on_sigterm()
    yield
    for signum, handler in previous.items():
        signal.signal(signum, handler)


def test_sigterm_raises_terminated_a_keyboard_interrupt_once(sigterm_raises: None) -> None:
    with pytest.raises(Terminated):
        os.kill(os.getpid(), signal.SIGTERM)
    assert issubclass(Terminated, KeyboardInterrupt)
    os.kill(os.getpid(), signal.SIGTERM)  # a second one, during the shutdown: ignored


def test_deferred_holds_sigterm_and_sigint_until_the_section_ends(sigterm_raises: None) -> None:
    before = signal.getsignal(signal.SIGINT)
    reached_end = False
    with pytest.raises(Terminated):
        with deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            os.kill(os.getpid(), signal.SIGINT)
            reached_end = True
    assert reached_end
    assert signal.getsignal(signal.SIGINT) is before  # handlers restored


def test_deferred_leaves_a_foreign_handler_in_force() -> None:
    """A handler such as the stimulator's stop_on_signals must act at once, even inside a critical section."""
    calls: list[int] = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: calls.append(signum))
    try:
        with deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            assert calls == [signal.SIGTERM]
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_a_launched_job_gets_terminated_on_sigterm_and_the_launchers_handler_back() -> None:
    """A submitit job ignores SIGTERM (its handler); inside ``sigterm_raises`` the job ends cleanly instead."""
    from fesrl.termination import sigterm_raises as job_sigterm

    previous = signal.signal(signal.SIGTERM, signal.SIG_IGN)  # what submitit's "Bypassing signal SIGTERM" amounts to
    try:
        with pytest.raises(Terminated), job_sigterm():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGTERM, previous)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_uninterrupted_holds_the_exception_to_the_end_of_the_outermost_block(sigterm_raises: None, signum: int) -> None:
    reached: list[str] = []
    with pytest.raises(KeyboardInterrupt):
        with uninterrupted():
            with uninterrupted():
                os.kill(os.getpid(), signum)
                reached.append("inner")
            reached.append("outer")
    assert reached == ["inner", "outer"]
    if signum == signal.SIGINT:  # nothing left pending: the next block runs through
        with uninterrupted():
            reached.append("again")
        assert reached[-1] == "again"


class Recorder:
    def __init__(self) -> None:
        self.stops: list[float] = []

    def stop(self) -> None:
        self.stops.append(time.monotonic())


def test_stop_on_signals_stops_at_once_and_raises_after_an_uninterrupted_write() -> None:
    """The stimulator is stopped inside the block (no waiting for a log write); only the exception waits."""
    stimulator = Recorder()
    stopped_inside = False
    with pytest.raises(SystemExit) as ended, stop_on_signals(stimulator):
        with uninterrupted():
            os.kill(os.getpid(), signal.SIGTERM)
            stopped_inside = len(stimulator.stops) == 1
    assert stopped_inside and ended.value.code == 128 + signal.SIGTERM


def test_raise_on_sigterm_leaves_an_ignored_sigint_ignored() -> None:
    """A job started in the background (``cmd &``) ignores SIGINT; fesrl keeps it so and still raises on SIGTERM."""
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        raise_on_sigterm()
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        os.kill(os.getpid(), signal.SIGINT)  # ignored: nothing raised
        with pytest.raises(Terminated):
            os.kill(os.getpid(), signal.SIGTERM)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
