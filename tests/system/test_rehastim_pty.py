"""RehaStim drivers against the emulators over real pseudo-terminals: updates, limits, timeouts, disconnects,
the RehaStim 2 watchdog, and stops on signals from a separate process."""

from __future__ import annotations

import math
import os
import select
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from fesrl.emulator.stimulator import ChannelOutput, PtyDeviceServer, ScienceMode1Device, ScienceMode2Device
from fesrl.stim import sciencemode1 as sm1
from fesrl.stim import sciencemode2 as sm2
from fesrl.stim.current import CurrentRange
from fesrl.stim.errors import DeadmanStop, StopUnconfirmed
from fesrl.stim.limits import StimulationLimits
from fesrl.stim.rehastim import (
    DeviceLost,
    SessionLimitReached,
    Stimulator,
    StimulatorFault,
    StimulatorNak,
    StimulatorStateError,
    StimulatorTimeout,
    make_stimulator,
    stop_on_signals,
)
from fesrl.stim.stimulator import STOP_ATTEMPTS

KINDS = ["rehastim1", "rehastim2"]
DEVICES = {"rehastim1": ScienceMode1Device, "rehastim2": ScienceMode2Device}
CHANNELS = (1, 5)
CALIBRATIONS = (CurrentRange(10, 40, 200), CurrentRange(8, 30, 300))
TIMEOUT_S = 0.1
"""The ack timeout: ``TIMEOUT_S x (1 + STOP_ATTEMPTS)`` must be at most the default ``deadman_s`` (0.45 s)."""
REPO = Path(__file__).resolve().parents[2]


def on_channels(outputs: tuple[ChannelOutput, ...]) -> list[int]:
    """Emulator currents on ``CHANNELS`` (mA)."""
    return [outputs[ch - 1].current_ma for ch in CHANNELS]


class Recorder:
    """Every output the emulator reports, from its thread."""

    def __init__(self) -> None:
        self.events: list[tuple[float, list[int]]] = []

    def __call__(self, now_s: float, outputs: tuple[ChannelOutput, ...]) -> None:
        self.events.append((now_s, on_channels(outputs)))


@pytest.fixture(params=KINDS)
def kind(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture
def recorder() -> Recorder:
    return Recorder()


@pytest.fixture
def server(kind: str, recorder: Recorder) -> Iterator[PtyDeviceServer]:
    with PtyDeviceServer(DEVICES[kind](), on_output=recorder) as server:
        yield server


def connect(kind: str, server: PtyDeviceServer, **settings: object) -> Stimulator:
    defaults = {"channels": CHANNELS, "current_ranges": CALIBRATIONS, "timeout_s": TIMEOUT_S}
    return make_stimulator(kind, port=server.device_path, **{**defaults, **settings})


def wait_until(condition, timeout_s: float, step_s: float = 0.005) -> float:
    """Seconds until ``condition()`` held; fails after ``timeout_s``."""
    start = time.monotonic()
    while not condition():
        assert time.monotonic() - start < timeout_s, f"condition not met within {timeout_s} s"
        time.sleep(step_s)
    return time.monotonic() - start


def test_updates_change_the_emulators_output(kind, server):
    with connect(kind, server) as stim:
        assert not stim.is_stimulating and on_channels(server.output()) == [0, 0]
        stim.start()
        assert stim.is_stimulating and on_channels(server.output()) == [0, 0]
        expected = [24, 30] if kind == "rehastim1" else [25, 30]  # 2 mA grid on RehaStim 1
        assert stim.set_intensity(np.array([0.5, 1.0])).tolist() == expected
        assert on_channels(server.output()) == expected  # the ack comes after the device applied it
        out = server.output()[CHANNELS[1] - 1]
        assert (out.pulse_width_us, out.frequency_hz) == (300, 50.0)
        assert stim.set_intensity(np.array([0.0, 1e-6])).tolist() == [0, 0]  # off means off: under off_below
        assert on_channels(server.output()) == [0, 0]
        assert stim.set_intensity(np.array([0.0, 0.02])).tolist() == [0, 8]  # off_below: the motor threshold
        assert on_channels(server.output()) == [0, 8]
        assert stim.pulse_widths_us.tolist() == [0, 300] and stim.intensity.tolist() == [0.0, 0.02]
        stim.stop()
        assert not stim.is_stimulating and on_channels(server.output()) == [0, 0]
        with pytest.raises(StimulatorStateError, match="before start"):
            stim.set_intensity(np.array([0.5, 0.5]))
        stim.start()
        stim.set_intensity(np.array([0.2, 0.2]))
    assert on_channels(server.output()) == [0, 0]  # leaving the block stopped it
    with pytest.raises(StimulatorStateError, match="closed"):
        stim.start()


def test_a_second_session_opens_the_same_device(kind, server):
    """Train, then eval, against one emulator: the second open must work (the pty parity quirk, serial_port.py)."""
    for current in ([24, 30], [24, 30], [24, 30]):
        with connect(kind, server) as stim:
            stim.start()
            sent = stim.set_intensity(np.array([0.5, 1.0])).tolist()
            assert sent[1] == current[1] and on_channels(server.output()) == sent
        assert on_channels(server.output()) == [0, 0]


def test_unsafe_requests_never_exceed_the_limits_on_the_device(kind, server, recorder):
    rng = np.random.default_rng(0)
    specials = np.array([math.nan, math.inf, -math.inf, -1.0, -1e300, 1e300, 3.0, 0.69, 1.0, 0.0])
    ceiling = 0.7
    with connect(kind, server, limits=StimulationLimits(max_intensity=ceiling)) as stim:
        stim.start()
        for _ in range(40):
            request = rng.choice(specials, size=2) if rng.random() < 0.7 else rng.normal(0.5, 10.0, size=2)
            sent = stim.set_intensity(request)
            assert on_channels(server.output()) == sent.tolist()
        stim.set_intensity(np.array([1e300, 1e300]))
        top = on_channels(server.output())
    assert top == ([30, 22] if kind == "rehastim1" else [31, 23])  # 10 + 0.7 * 30 = 31 mA, 8 + 0.7 * 22 = 23.4 mA
    seen = np.array([currents for _, currents in recorder.events])
    assert len(seen) > 10 and np.all(seen <= np.array(top)) and np.all(seen >= 0)


def test_silent_device_times_out_quickly_and_its_stop_is_not_claimed(kind, server):
    with connect(kind, server) as stim:
        stim.start()
        stim.set_intensity(np.array([0.5, 0.5]))
        server.silent = True  # the device still executes what it reads; its answers are lost
        start = time.monotonic()
        with pytest.raises(StimulatorTimeout) as caught:
            stim.set_intensity(np.array([0.6, 0.6]))
        assert time.monotonic() - start < (1 + STOP_ATTEMPTS) * TIMEOUT_S + 0.3  # the ack wait, then the stop's tries
        assert "\n" not in str(caught.value) and server.device_path in str(caught.value)
        assert not stim.is_stimulating and not stim.stop_confirmed  # the host stopped sending, but nothing proves it
        with pytest.raises(StopUnconfirmed, match="EMERGENCY SWITCH") as unconfirmed:
            stim.stop()
        assert "\n" not in str(unconfirmed.value)
        server.silent = False
        stim.stop()  # acknowledged now
        assert stim.stop_confirmed
        stim.start()  # recoverable once the device answers again
        assert stim.set_intensity(np.array([1.0, 1.0])).tolist() == [40, 30]


def test_a_stop_that_is_never_acknowledged_is_raised_by_close(kind, server):
    stim = connect(kind, server)
    stim.start()
    stim.set_intensity(np.array([0.5, 0.5]))
    server.silent = True
    with pytest.raises(StopUnconfirmed, match="did not acknowledge the stop"):
        stim.close()
    with pytest.raises(StopUnconfirmed):  # and stays so once closed: never reported as stopped
        stim.stop()


def test_connecting_to_a_silent_device_times_out(kind, server):
    server.silent = True
    start = time.monotonic()
    # RehaStim 1: an earlier session may have left it stimulating and its connect-time stop got no ack (retried):
    # unproven, with the emergency line. RehaStim 2: no Init and no mode answer (its watchdog stops it by itself).
    expected = StopUnconfirmed if kind == "rehastim1" else StimulatorTimeout
    with pytest.raises(expected, match="EMERGENCY SWITCH" if kind == "rehastim1" else "within"):
        connect(kind, server)
    assert time.monotonic() - start < 1.0 + TIMEOUT_S


def test_device_closed_mid_session_raises_device_lost(kind, server):
    stim = connect(kind, server)
    stim.start()
    stim.set_intensity(np.array([0.5, 0.5]))
    server.close()  # the cable is pulled
    with pytest.raises(DeviceLost) as caught:
        stim.set_intensity(np.array([0.5, 0.5]))
    message = str(caught.value)
    assert "\n" not in message and "connection lost" in message and server.device_path in message
    assert not stim.is_stimulating
    with pytest.raises(DeviceLost):
        stim.start()
    with pytest.raises(StopUnconfirmed, match="connection lost"):  # it was stimulating: nothing proves it stopped
        stim.stop()
    with pytest.raises(StopUnconfirmed):  # nor does closing the port
        stim.close()
    assert not stim.stop_confirmed


def test_device_closed_while_stopped_is_only_logged_on_close(kind, server):
    with connect(kind, server) as stim:
        stim.start()
        stim.stop()
        server.close()
    assert stim.stop_confirmed  # close() logged the failed stop: the device had acknowledged being stopped


def test_session_limit_stops_without_the_host(kind, server):
    with connect(kind, server, max_session_s=0.4, deadman_s=1.0) as stim:
        stim.start()
        stim.set_intensity(np.array([0.5, 0.5]))
        assert wait_until(lambda: on_channels(server.output()) == [0, 0], 1.0) < 0.6
        with pytest.raises(SessionLimitReached, match=r"max_session_s=0\.4 s of stimulation"):
            stim.set_intensity(np.array([0.5, 0.5]))
        with pytest.raises(SessionLimitReached):
            stim.start()
        assert stim.session_budget_left_s == 0.0 and stim.stimulated_s >= 0.4


def test_the_session_budget_counts_stimulation_time_only(kind, server):
    with connect(kind, server, max_session_s=60.0) as stim:
        assert stim.stimulated_s == 0.0 and stim.session_budget_left_s == 60.0
        stim.start()
        for _ in range(10):  # 0.2 s at 0 mA (started, nothing delivered): not stimulation
            stim.set_intensity(np.array([0.0, 0.01]))
            time.sleep(0.02)
        assert stim.stimulated_s == 0.0
        stim.set_intensity(np.array([0.5, 0.0]))
        time.sleep(0.2)
        stim.stop()
        stimulated = stim.stimulated_s
        time.sleep(0.2)  # stopped: the clock does not run
        assert stim.stimulated_s == stimulated and 0.2 <= stimulated < 2.0
        assert stim.session_budget_left_s == pytest.approx(60.0 - stimulated)


def keep_updating(stim: Stimulator, until: threading.Event, period_s: float = 0.02) -> threading.Thread:
    """A control loop in a thread: the same intensity every ``period_s`` until ``until`` is set."""

    def loop() -> None:
        while not until.is_set():
            stim.set_intensity(np.array([0.5, 0.5]))
            time.sleep(period_s)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    return thread


DEADMAN_S = 0.3
TICK_S = 0.02
"""The dead-man's bound: the output is 0 mA within ``deadman_s`` + one supervisor tick + the stop's round trip; the
assertions allow ``DEADMAN_MARGIN_S`` on top for this shared 2-core machine."""
DEADMAN_MARGIN_S = 0.25


def last_update_time(recorder: Recorder) -> float:
    return max(t for t, currents in recorder.events if currents != [0, 0])


def test_a_hung_loop_is_stopped_by_the_dead_man(kind, server, recorder):
    """The main thread stops updating (blocked in a sleep: the hung ``act``, a stalled log): the emulator's output
    goes to 0 mA within deadman_s plus a tick, and the next call says why."""
    with connect(kind, server, deadman_s=DEADMAN_S, timeout_s=DEADMAN_S / (1 + STOP_ATTEMPTS)) as stim:
        stim.start()
        for _ in range(30):  # 0.6 s at 50 Hz
            stim.set_intensity(np.array([0.6, 0.6]))
            time.sleep(TICK_S)
        last_sent = time.monotonic()
        stopped_after = wait_until(lambda: on_channels(server.output()) == [0, 0], 2.0)
        assert DEADMAN_S - 0.05 < time.monotonic() - last_sent
        assert stopped_after < DEADMAN_S + TICK_S + DEADMAN_MARGIN_S
        assert not stim.is_stimulating and stim.stop_confirmed
        with pytest.raises(DeadmanStop, match=r"no update for \d+ ms \(deadman_s=0\.3 s\).*acknowledged"):
            stim.set_intensity(np.array([0.6, 0.6]))
        stim.start()  # a new start works again
        assert stim.set_intensity(np.array([0.5, 0.5])).tolist() == ([24, 18] if kind == "rehastim1" else [25, 19])


def test_the_dead_man_stops_even_while_the_main_thread_holds_nothing_and_waits(kind, server):
    """The main thread blocked for good (waiting on an event that never comes) after its last update."""
    with connect(kind, server, deadman_s=DEADMAN_S, timeout_s=DEADMAN_S / (1 + STOP_ATTEMPTS)) as stim:
        stim.start()
        stim.set_intensity(np.array([0.6, 0.6]))
        blocked = threading.Event()
        started = time.monotonic()
        blocked.wait(DEADMAN_S + TICK_S + DEADMAN_MARGIN_S)  # the main thread does nothing meanwhile
        assert on_channels(server.output()) == [0, 0], time.monotonic() - started


def test_a_live_loop_is_never_stopped_by_the_dead_man(kind, server, recorder):
    with connect(kind, server, deadman_s=DEADMAN_S, timeout_s=DEADMAN_S / (1 + STOP_ATTEMPTS)) as stim:
        stim.start()
        done = threading.Event()
        thread = keep_updating(stim, done)
        time.sleep(1.0)
        done.set()
        thread.join()
        assert stim.is_stimulating and on_channels(server.output()) == ([24, 18] if kind == "rehastim1" else [25, 19])
        assert all(currents != [0, 0] for t, currents in recorder.events[1:])


@pytest.mark.parametrize("kind", ["rehastim2"])
def test_rehastim2_keep_alive_stops_with_the_loop_and_the_output_goes_to_zero(kind, server, recorder):
    """The opposite of the old keep-alive test: a host that is idle (the loop hung) sends no keep-alive once the
    loop's last update is older than deadman_s, and the output is 0 mA."""
    device = server.device
    with connect(kind, server) as stim:  # the default deadman_s
        stim.start()
        stim.set_intensity(np.array([0.5, 0.5]))
        idle_from = time.monotonic()
        time.sleep(1.5)  # longer than the device's own 1.2 s watchdog
        assert on_channels(server.output()) == [0, 0]
        assert recorder.events[-1][1] == [0, 0]
        stopped_at = recorder.events[-1][0]
        assert stopped_at - idle_from < stim.deadman_s + TICK_S + DEADMAN_MARGIN_S  # the host's stop, not the device's
        assert device.watchdog_expiries == 0
        keep_alives = [t for t, m in device.history if isinstance(m, sm2.Watchdog) and t >= idle_from]
        assert all(t - idle_from <= stim.deadman_s for t in keep_alives)
        assert isinstance(device.history[-1][1], sm2.StopChannelListMode)


@pytest.mark.parametrize("kind", ["rehastim2"])
def test_rehastim2_faults_and_rejections_become_errors(kind, server):
    with connect(kind, server) as stim:
        stim.start()
        stim.set_intensity(np.array([0.5, 0.5]))
        server.call(lambda device, now_s: device.fault(sm2.StimulationErrorCode.ELECTRODE_ERROR, now_s))
        time.sleep(0.15)  # the background thread reads it
        with pytest.raises(StimulatorFault, match="ELECTRODE_ERROR"):
            stim.set_intensity(np.array([0.5, 0.5]))
        stim.start()
        server.silent = True  # a fault packet lost on the way: the host still thinks it stimulates
        server.call(lambda device, now_s: device.fault(sm2.StimulationErrorCode.MODULE_ERROR, now_s))
        server.silent = False
        with pytest.raises(StimulatorNak, match="StartChannelListMode with WRONG_MODE"):
            stim.set_intensity(np.array([0.5, 0.5]))


CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from fesrl.stim.current import CurrentRange
    from fesrl.stim.rehastim import make_stimulator, stop_on_signals

    kind, port = sys.argv[1], sys.argv[2]
    stim = make_stimulator(kind, port=port, channels=(1,), current_ranges=[CurrentRange(10, 40, 200)])
    try:
        with stop_on_signals(stim):  # no close(): only the signal handler can stop it
            stim.start()
            stim.set_intensity(np.array([1.0]))
            try:
                print("ready", flush=True)  # inside the try: the signal may come at once
                for _ in range(1500):  # a live control loop at 50 Hz for 30 s, else the dead-man stops it
                    stim.set_intensity(np.array([1.0]))
                    time.sleep(0.02)
            finally:
                print("finally ran, stimulating:", stim.is_stimulating, flush=True)
    except KeyboardInterrupt:
        print("KeyboardInterrupt", flush=True)
        sys.exit(130)
    """
)


def spawn(kind: str, port: str) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    cmd = [sys.executable, "-c", CHILD, kind, port]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO)
    ready, _, _ = select.select([proc.stdout], [], [], 15.0)
    line = proc.stdout.readline() if ready else ""
    if line.strip() != "ready":
        proc.kill()
        pytest.fail(f"child did not start: {line!r} {proc.communicate(timeout=5)}")
    return proc


@pytest.mark.parametrize("kind", ["rehastim2"])
def test_rehastim2_device_stops_within_1_3_s_of_the_host_being_killed(kind, server):
    device = server.device
    proc = spawn(kind, server.device_path)
    try:
        time.sleep(0.5)
        assert server.output()[0].current_ma == 40
        proc.send_signal(signal.SIGKILL)  # nothing can run in the host: only the device watchdog can stop
        proc.wait(5)
        stopped_after_s = wait_until(lambda: not server.output()[0].active, 2.0)
    finally:
        proc.kill()
        proc.communicate()
    assert 0.8 < stopped_after_s < 1.3  # the last update was at most 0.02 s before the kill
    assert device.watchdog_expiries == 1


@pytest.mark.parametrize("kind", ["rehastim1"])
@pytest.mark.parametrize(("signum", "returncode", "said"), [(signal.SIGTERM, 143, ""), (signal.SIGINT, 130, "Key")])
def test_rehastim1_host_stops_on_sigterm_and_sigint(kind, server, signum, returncode, said):
    device = server.device
    proc = spawn(kind, server.device_path)
    try:
        assert server.output()[0].current_ma == 40
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=5)
    finally:
        proc.kill()
    assert proc.returncode == returncode, err
    assert "finally ran, stimulating: False" in out and said in out
    assert not server.output()[0].active
    assert isinstance(device.history[-1][1], sm1.Stop)


@pytest.mark.parametrize("kind", ["rehastim1"])
def test_stop_on_signals_restores_the_previous_handlers(kind, server):
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    with connect(kind, server) as stim, stop_on_signals(stim):
        assert signal.getsignal(signal.SIGTERM) not in before
        stim.start()
        stim.set_intensity(np.array([1.0, 1.0]))
        with pytest.raises(SystemExit) as caught:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)  # the handler runs here
        assert caught.value.code == 143 and on_channels(server.output()) == [0, 0]
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before


def test_settings_are_checked_before_the_port_is_opened():
    missing = "/dev/no-such-stimulator"
    cal = {"current_min_ma": 10, "current_max_ma": 40, "pulse_width_us": 200}
    with pytest.raises(ValueError, match="unknown stimulator kind 'rehastim3'"):
        make_stimulator("rehastim3", port=missing, channels=(1,), current_ranges=[cal])
    with pytest.raises(ValueError, match="above the RehaStim 1 maximum"):
        make_stimulator("rehastim1", port=missing, channels=(1,), current_ranges=[{**cal, "current_max_ma": 130}])
    with pytest.raises(ValueError, match="strictly ascending"):
        make_stimulator("rehastim2", port=missing, channels=(2, 1), current_ranges=[cal, cal])
    with pytest.raises(ValueError, match="frequency_hz=1000"):
        make_stimulator("rehastim2", port=missing, channels=(1,), current_ranges=[cal], frequency_hz=1000)
    with pytest.raises(ValueError, match="max_intensity"):
        make_stimulator("rehastim2", port=missing, channels=(1,), current_ranges=[cal], limits={"max_intensity": 2})
    with pytest.raises(DeviceLost, match="cannot open the port") as caught:
        make_stimulator("rehastim1", port=missing, channels=(1,), current_ranges=[cal])
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize("kind", ["rehastim1"])
def test_factory_takes_config_mappings(kind, server):
    cals = [{"current_min_ma": 10, "current_max_ma": 40, "pulse_width_us": 200}] * 2
    limits = {"max_intensity": [0.5, 1.0]}
    with make_stimulator(kind, port=server.device_path, channels=[2, 3], current_ranges=cals, limits=limits) as stim:
        stim.start()
        assert stim.set_intensity(np.array([1.0, 1.0])).tolist() == [24, 40]
        assert [o.current_ma for o in server.output()[1:3]] == [24, 40]


def test_socket_url_reaches_a_device_over_tcp():
    device = ScienceMode1Device()
    listener = socket.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]

    def serve() -> None:
        connection, _ = listener.accept()
        with connection:
            while data := connection.recv(256):
                connection.sendall(device.feed(data, time.monotonic()))

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        url = f"socket://127.0.0.1:{port}"
        with make_stimulator("rehastim1", port=url, channels=(2,), current_ranges=[CALIBRATIONS[0]]) as stim:
            stim.start()
            assert stim.set_intensity(np.array([1.0])).tolist() == [40]
            assert device.output(0.0)[1].current_ma == 40
        assert not device.output(0.0)[1].active
    finally:
        listener.close()
        thread.join(2.0)
