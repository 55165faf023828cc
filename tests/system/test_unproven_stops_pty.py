"""Stops that are not proven stay unproven, on the emulators over real ptys (review findings 1, 3, 7, 8, 11, 12,
14, 16): an error ack to a RehaStim 1 Stop, a signal inside a stop's ack wait, a dying supervisor, the session budget
reached while the stop fails; the ack timeout's bound; the driver's slew on a declared ``dt_s`` and per channel."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest

from fesrl.emulator.stimulator import PtyDeviceServer, ScienceMode1Device, ScienceMode2Device
from fesrl.stim import sciencemode1 as sm1
from fesrl.stim import unconfirmed
from fesrl.stim.current import CurrentRange
from fesrl.stim.errors import SessionLimitReached, StimulatorError, StimulatorStateError, StopUnconfirmed
from fesrl.stim.limits import StimulationLimits
from fesrl.stim.rehastim import RehaStim1, Stimulator, make_stimulator
from fesrl.stim.stimulator import ACK_TIMEOUT_S, DEADMAN_S, STOP_ATTEMPTS

RANGE = CurrentRange(10, 40, 300)
MARGIN_S = 0.6
"""Scheduling slack of this shared machine on top of a bound."""


class StopRejecting(ScienceMode1Device):
    """A RehaStim 1 that answers a Stop with an error ack while ``reject_stops``: it read a bad byte and did not act
    (it keeps pulsing, as the emulator does for any command it rejects)."""

    reject_stops = False

    def feed(self, data: bytes, now_s: float) -> bytes:
        if self.reject_stops and data == sm1.encode(sm1.Stop()):
            return sm1.encode_ack(sm1.Ident.STOP, ok=False)
        return super().feed(data, now_s)


@pytest.fixture(params=["rehastim1", "rehastim2"])
def kind(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture
def server(kind: str) -> Iterator[PtyDeviceServer]:
    device = StopRejecting() if kind == "rehastim1" else ScienceMode2Device()
    with PtyDeviceServer(device) as server:
        yield server


def connect(kind: str, server: PtyDeviceServer, **settings: object) -> Stimulator:
    return make_stimulator(kind, port=server.device_path, channels=(1,), current_ranges=[RANGE], **settings)


def output_ma(server: PtyDeviceServer) -> int:
    return server.output()[0].current_ma


def wait_until(condition, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"condition not met within {timeout_s} s"
        time.sleep(0.005)


@pytest.mark.parametrize("kind", ["rehastim1"])
def test_an_error_ack_to_a_rehastim1_stop_is_not_a_stop(kind, server):
    stim = connect(kind, server)
    stim.start()
    stim.set_intensity(np.array([0.5]))
    server.device.reject_stops = True
    with pytest.raises(StopUnconfirmed, match=r"error ack.*EMERGENCY SWITCH"):  # was: counted as a proven stop
        stim.stop()
    assert output_ma(server) == 24 and not stim.stop_confirmed  # the device still stimulates, and we say so
    assert "EMERGENCY SWITCH" in (unconfirmed.message() or "")  # what the CLI reads on every exit path
    server.device.reject_stops = False
    stim.close()  # acknowledged now: proven, and the process-wide record is cleared
    assert output_ma(server) == 0 and stim.stop_confirmed and unconfirmed.message() is None


@pytest.mark.parametrize("kind", ["rehastim1"])
def test_a_rehastim1_whose_connect_time_stop_is_rejected_is_unproven(kind, server):
    server.device.reject_stops = True  # an earlier session may have left it stimulating
    with pytest.raises(StopUnconfirmed, match="EMERGENCY SWITCH"):  # was: a plain error (exit 1), no emergency line
        connect(kind, server)
    assert unconfirmed.message() is not None


def interrupt_next_stop(stim: Stimulator) -> None:
    """The next stop is cut short by a signal (a second Ctrl-C inside its ack wait), before a byte is written."""
    real = stim._send_stop

    def cut_short() -> None:
        stim._send_stop = real  # type: ignore[method-assign]
        raise KeyboardInterrupt

    stim._send_stop = cut_short  # type: ignore[method-assign]


def test_a_stop_cut_short_by_a_signal_is_unproven_and_the_supervisor_finishes_it(kind, server):
    with connect(kind, server) as stim:
        stim.start()
        stim.set_intensity(np.array([0.5]))
        interrupt_next_stop(stim)
        with pytest.raises(KeyboardInterrupt):
            stim.stop()
        assert not stim.stop_confirmed and unconfirmed.message() is not None  # was: stop_confirmed read True
        assert output_ma(server) > 0
        wait_until(lambda: output_ma(server) == 0, DEADMAN_S + MARGIN_S)  # was: nothing ever stopped it
        wait_until(lambda: stim.stop_confirmed, 1.0)
        assert unconfirmed.message() is None


def test_a_close_cut_short_by_a_signal_keeps_saying_so(kind, server):
    stim = connect(kind, server)
    stim.start()
    stim.set_intensity(np.array([0.5]))
    interrupt_next_stop(stim)
    with pytest.raises(KeyboardInterrupt):
        stim.close()
    assert output_ma(server) > 0  # nothing stopped it (RehaStim 2's own watchdog would, 1.2 s later)
    with pytest.raises(StopUnconfirmed, match="EMERGENCY SWITCH"):  # was: stop() returned silently
        stim.stop()
    with pytest.raises(StopUnconfirmed):
        stim.close()
    assert unconfirmed.message() is not None


def test_a_supervisor_error_stops_stimulation_and_is_reported(kind, server, monkeypatch):
    with connect(kind, server) as stim:
        stim.start()
        stim.set_intensity(np.array([0.5]))
        real = stim._background

        def broken(now_s: float) -> None:
            stim._background = real  # type: ignore[method-assign]
            raise ZeroDivisionError("a bug")

        stim._background = broken  # type: ignore[method-assign]
        wait_until(lambda: output_ma(server) == 0, 1.0)  # was: the thread died and the current stayed on
        with pytest.raises(StimulatorError, match=r"supervisor failed.*ZeroDivisionError"):
            stim.set_intensity(np.array([0.5]))


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_a_dead_supervisor_refuses_to_stimulate(kind, server):
    with connect(kind, server) as stim:
        stim.start()
        stim.set_intensity(np.array([0.5]))

        def dies(now_s: float) -> None:
            raise SystemExit  # not an Exception: ends the thread

        stim._background = dies  # type: ignore[method-assign]
        wait_until(lambda: not stim._thread.is_alive(), 1.0)
        with pytest.raises(StimulatorStateError, match="supervisor thread"):  # was: stimulated with no dead-man
            stim.set_intensity(np.array([0.5]))
        assert output_ma(server) == 0 and stim.stop_confirmed


def test_the_session_budget_never_says_off_when_the_stop_failed(kind, server):
    stim = connect(kind, server, max_session_s=0.2, deadman_s=1.0)
    stim.start()
    stim.set_intensity(np.array([0.5]))
    server.silent = True  # the supervisor's stop at the budget gets no ack
    time.sleep(0.2 + STOP_ATTEMPTS * ACK_TIMEOUT_S + 0.3)
    for _ in range(2):  # the pending error, then the budget check itself: was SessionLimitReached "stimulation off"
        with pytest.raises(StopUnconfirmed, match="EMERGENCY SWITCH"):
            stim.set_intensity(np.array([0.5]))
    server.silent = False
    stim.stop()
    with pytest.raises(SessionLimitReached, match="stimulation off"):  # true now
        stim.set_intensity(np.array([0.5]))
    stim.close()


def test_the_ack_timeout_is_bounded_by_the_dead_man():
    with pytest.raises(ValueError, match=r"ack timeout_s=0\.5 s x \(1 \+ 3 stop attempts\) = 2 s .*deadman_s=0\.45"):
        RehaStim1.validate((1,), [RANGE], timeout_s=0.5)
    RehaStim1.validate((1,), [RANGE], timeout_s=DEADMAN_S / (1 + STOP_ATTEMPTS))
    assert ACK_TIMEOUT_S * (1 + STOP_ATTEMPTS) <= DEADMAN_S


def test_a_declared_dt_s_counts_for_at_most_the_control_period(kind, server):
    limits = StimulationLimits(max_slew_per_s=2.0)
    with connect(kind, server, limits=limits, control_period_s=0.1) as stim:
        stim.start()
        stim.set_intensity(np.array([0.9]), dt_s=100.0)  # was: 0.9 at once (the window was the declared 100 s)
        assert stim.intensity[0] == pytest.approx(0.2)


def test_one_channel_switched_off_goes_off_at_once_on_the_device(kind, server):
    ranges = [RANGE, CurrentRange(8, 30, 300)]
    limits = StimulationLimits(max_slew_per_s=0.5)
    with make_stimulator(kind, port=server.device_path, channels=(1, 2), current_ranges=ranges,
                         limits=limits) as stim:  # fmt: skip
        stim.start()
        for level in np.arange(0.05, 0.6, 0.05):
            stim.set_intensity(np.array([level, level]), dt_s=0.1)
        assert stim.set_intensity(np.array([0.0, 0.55]), dt_s=0.1)[0] == 0  # was: slewed down, still on
        assert server.output()[0].current_ma == 0 and server.output()[1].current_ma > 0
