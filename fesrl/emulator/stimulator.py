"""RehaStim 1 and 2 emulators: pure device state machines, and a server that puts one behind a pseudo-terminal.

Layer 1, pure (no I/O, time passed in): ``ScienceMode1Device`` and ``ScienceMode2Device`` answer bytes as the
devices would (``feed``), emit what a device sends on its own (``tick``: ScienceMode 2 ``Init`` every 500 ms until
acknowledged; its watchdog) and report what each channel stimulates (``output``). They reuse the codecs' device side
(``Decoder``, ``device_reply``, ``device_result``).

Layer 2, ``PtyDeviceServer``: a thread serving one state machine on ``os.openpty()``; give its ``device_path`` to a
driver (``RehaStim1(server.device_path, ...)``) and read ``server.output()`` from any thread.

Coupling to a simulated plant (done outside ``fesrl/stim``, which stays physiology-free)::

    with PtyDeviceServer(ScienceMode2Device()) as server:
        ...  # hand server.device_path to the controller's driver, in this process or another
        while running:  # the plant's own loop, any thread
            currents_ma = [out.current_ma for out in server.output()]  # index = channel - 1
            plant.apply(currents_to_activation(currents_ma), dt_s)

Where the reference is silent, the emulators make a documented choice (marked "Assumption").
"""

from __future__ import annotations

import collections
import logging
import os
import select
import threading
import time
import tty
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from fesrl.stim import sciencemode1 as sm1
from fesrl.stim import sciencemode2 as sm2
from fesrl.stim.sciencemode2_framing import MIN_PAYLOAD, FrameErrorReason, unstuff

_log = logging.getLogger(__name__)
HISTORY_LENGTH = 1000
"""Accepted commands kept in ``history``, newest last."""
_MS_PER_S = 1000.0
_CLOCK_TOLERANCE_S = 1e-9
"""Float slack on the fake clock: 14.2 - 13.0 is 1.1999999999999993."""
_HEADER_BYTES = 5
"""``F0 81 CRC 81 LEN`` before a ScienceMode 2 payload."""


@dataclass(frozen=True)
class ChannelOutput:
    """What one channel delivers now: all zero when the channel is off.

    Attributes:
        channel: 1-8.
        current_ma: pulse amplitude, in mA.
        pulse_width_us: pulse width, in us.
        frequency_hz: pulse groups per second, in Hz (low-frequency channels included).
        pulses_per_group: 1 single, 2 doublet, 3 triplet.
    """

    channel: int
    current_ma: int = 0
    pulse_width_us: int = 0
    frequency_hz: float = 0.0
    pulses_per_group: int = 0

    @property
    def active(self) -> bool:
        """Whether pulses with non-zero charge are being delivered."""
        return self.current_ma > 0 and self.pulse_width_us > 0 and self.frequency_hz > 0.0


def _outputs(
    pulses: Sequence[sm1.ChannelPulse | sm2.ChannelPulse] = (),
    active_mask: int = 0,
    period_ms: float = 0.0,
    lf_mask: int = 0,
    lf_factor: int = 0,
) -> tuple[ChannelOutput, ...]:
    """Per-channel outputs of a running channel list (both protocols), index = channel - 1; no pulses: all off."""
    out = [ChannelOutput(ch) for ch in range(1, sm1.CHANNELS + 1)]
    for ch, pulse in zip(sm1.channels_of(active_mask), pulses, strict=True):
        slow = lf_mask >> (ch - 1) & 1
        hz = _MS_PER_S / period_ms / (lf_factor + 1 if slow else 1)
        if pulse.current_ma > 0 and pulse.pulse_width_us > 0:
            out[ch - 1] = ChannelOutput(ch, pulse.current_ma, pulse.pulse_width_us, hz, pulse.mode + 1)
    return tuple(out)


class ScienceMode1Device:
    """RehaStim 1 state machine. No watchdog: stimulation runs until a Stop (reference, ScienceMode 1).

    Assumptions: an accepted init replaces the channel list and stimulation pauses until the next update; a Stop
    keeps the channel list, so an update restarts stimulation; a single pulse leaves no lasting output.
    """

    def __init__(self) -> None:
        self.init: sm1.ChannelListInit | None = None
        self.pulses: tuple[sm1.ChannelPulse, ...] | None = None
        self.history: collections.deque[tuple[float, sm1.Command]] = collections.deque(maxlen=HISTORY_LENGTH)
        """``(now_s, command)`` of every accepted command."""
        self._decoder = sm1.Decoder()

    @property
    def stimulating(self) -> bool:
        return self.pulses is not None

    def feed(self, data: bytes, now_s: float) -> bytes:
        """Consume host bytes at time ``now_s`` (s); return the ack bytes, one per command, in order."""
        out = bytearray()
        for byte in data:  # byte by byte: a rejected init must not change how the next update is split
            for frame in self._decoder.feed(bytes([byte])):
                reply = sm1.device_reply(frame, self.init)
                out += reply
                if reply and reply[0] & 1:
                    self._apply(frame, now_s)
                self._decoder.active_channel_count = None if self.init is None else len(self.init.active_channels)
        return bytes(out)

    def _apply(self, command: sm1.Frame, now_s: float) -> None:
        if isinstance(command, sm1.DecodeError):
            return
        self.history.append((now_s, command))
        if isinstance(command, sm1.ChannelListInit):
            self.init, self.pulses = command, None
        elif isinstance(command, sm1.ChannelListUpdate):
            self.pulses = command.pulses
        elif isinstance(command, sm1.Stop):
            self.pulses = None

    def tick(self, now_s: float) -> bytes:
        """RehaStim 1 sends nothing on its own."""
        return b""

    def output(self, now_s: float) -> tuple[ChannelOutput, ...]:
        """One ``ChannelOutput`` per channel 1-8 (index = channel - 1)."""
        if self.init is None or self.pulses is None:
            return _outputs()
        i = self.init
        return _outputs(self.pulses, i.active_mask, i.main_time_ms, i.low_frequency_mask, i.low_frequency_factor)


_COMMAND_OF: dict[type, sm2.Command] = {
    sm2.InitChannelListMode: sm2.Command.INIT_CHANNEL_LIST_MODE,
    sm2.StartChannelListMode: sm2.Command.START_CHANNEL_LIST_MODE,
    sm2.StopChannelListMode: sm2.Command.STOP_CHANNEL_LIST_MODE,
    sm2.SinglePulse: sm2.Command.SINGLE_PULSE,
}
"""Host commands answered by a plain ack (command + 1)."""
MAIN_INTERVAL_OFFSET_MS = 1.0
"""ScienceMode 2 main interval ``t1 = code * 0.5 + 1`` ms (reference, command 30)."""


class ScienceMode2Device:
    """RehaStim 2 state machine: handshake, stimulation modes, result codes, watchdog (reference, ScienceMode 2).

    Assumptions: stimulation commands before the InitAck are answered WRONG_MODE; Stop is accepted in every mode
    and returns to mode START (a new InitChannelListMode is needed); InitChannelListMode while started and
    SinglePulse outside mode START are WRONG_MODE; a frame with a bad CRC whose command has an ack gets that ack
    with TRANSFER_ERROR; the watchdog applies once a channel list is initialised.

    Args:
        version: protocol version sent in ``Init``.
    """

    def __init__(self, version: int = 1) -> None:
        self.version = version
        self.handshake_done = False
        self.mode = sm2.StimulationMode.START
        self.init: sm2.InitChannelListMode | None = None
        self.pulses: tuple[sm2.ChannelPulse, ...] | None = None
        self.watchdog_expiries = 0
        """Times the watchdog stopped stimulation."""
        self.history: collections.deque[tuple[float, sm2.Message]] = collections.deque(maxlen=HISTORY_LENGTH)
        """``(now_s, message)`` of every well-formed host packet."""
        self._decoder = sm2.Decoder(accept_in_place_xor=True)
        self._number = 0
        self._next_init_s: float | None = None
        self._last_valid_s: float | None = None

    @property
    def stimulating(self) -> bool:
        return self.mode is sm2.StimulationMode.STARTED

    def feed(self, data: bytes, now_s: float) -> bytes:
        """Consume host bytes at time ``now_s`` (s); return the device's answers, in order."""
        self._expire(now_s)
        out = bytearray()
        for item in self._decoder.feed(data):
            out += self._answer(item, now_s)
        return bytes(out)

    def tick(self, now_s: float) -> bytes:
        """Advance to ``now_s`` (s): the watchdog, and an ``Init`` packet every 500 ms until the InitAck."""
        self._expire(now_s)
        if self.handshake_done or (self._next_init_s is not None and now_s < self._next_init_s - _CLOCK_TOLERANCE_S):
            return b""
        period_s = sm2.INIT_PERIOD_MS / _MS_PER_S
        self._next_init_s = now_s + period_s if self._next_init_s is None else max(self._next_init_s + period_s, now_s)
        return self._send(sm2.Init(self.version))

    def fault(self, code: int, now_s: float) -> bytes:
        """Stop as after an emergency switch or electrode error (``StimulationErrorCode``); return the error packet."""
        self._reset()
        return self._send(sm2.StimulationError(code))

    def output(self, now_s: float) -> tuple[ChannelOutput, ...]:
        """One ``ChannelOutput`` per channel 1-8 (index = channel - 1), after the watchdog at ``now_s`` (s)."""
        self._expire(now_s)
        i = self.init
        if i is None or self.pulses is None or i.main_interval_code == 0:  # code 0 is one-shot: nothing lasting
            return _outputs()
        period_ms = i.main_interval_code * sm2.TIME_STEP_MS + MAIN_INTERVAL_OFFSET_MS
        return _outputs(self.pulses, i.active_mask, period_ms, i.low_frequency_mask, i.low_frequency_factor)

    def _send(self, message: sm2.Message) -> bytes:
        wire = sm2.encode(message, self._number)
        self._number = (self._number + 1) % 0x100
        return wire

    def _reset(self) -> None:
        self.mode, self.init, self.pulses = sm2.StimulationMode.START, None, None

    def _expire(self, now_s: float) -> None:
        if self.mode is sm2.StimulationMode.START or self._last_valid_s is None:
            return
        if now_s - self._last_valid_s >= sm2.WATCHDOG_TIMEOUT_MS / _MS_PER_S - _CLOCK_TOLERANCE_S:
            self._reset()
            self.watchdog_expiries += 1

    def _answer(self, item: sm2.Packet | sm2.PacketError, now_s: float) -> bytes:
        if isinstance(item, sm2.PacketError):
            return self._answer_error(item)
        self._last_valid_s = now_s
        self.history.append((now_s, item.message))
        message, number = item.message, item.number
        if isinstance(message, sm2.Ack) and message.command is sm2.Command.INIT_ACK:
            self.handshake_done = self.handshake_done or message.result == sm2.Result.OK
            return b""
        if isinstance(message, sm2.Watchdog):
            return b""
        if isinstance(message, sm2.GetStimulationMode):
            return sm2.encode(sm2.GetStimulationModeAck(sm2.Result.OK, self.mode), number)
        command = _COMMAND_OF.get(type(message))
        if command is None:  # a device-to-host message sent by the host
            return sm2.encode(sm2.UnknownCommand(), number)
        return sm2.encode(sm2.ack_for(command, self._execute(message)), number)

    def _execute(self, message: sm2.StimulationCommand) -> sm2.Result:
        if isinstance(message, sm2.StopChannelListMode):
            self._reset()
            return sm2.Result.OK
        started = self.mode is sm2.StimulationMode.STARTED
        if not self.handshake_done:
            return sm2.Result.WRONG_MODE
        if isinstance(message, sm2.InitChannelListMode):
            if started:
                return sm2.Result.WRONG_MODE
            result = sm2.device_result(message)
            if result is sm2.Result.OK:
                self.mode, self.init, self.pulses = sm2.StimulationMode.INITIALISED, message, None
            return result
        if isinstance(message, sm2.SinglePulse):
            return sm2.Result.WRONG_MODE if self.mode is not sm2.StimulationMode.START else sm2.device_result(message)
        if self.init is None:
            return sm2.Result.WRONG_MODE
        wrong_count = len(message.pulses) != len(sm1.channels_of(self.init.active_mask))
        if wrong_count or sm2.device_result(message) is not sm2.Result.OK:
            return sm2.Result.PARAMETER_ERROR
        self.mode, self.pulses = sm2.StimulationMode.STARTED, message.pulses
        return sm2.Result.OK

    def _answer_error(self, error: sm2.PacketError) -> bytes:
        number, command, result = error.number, error.command, sm2.Result.PARAMETER_ERROR
        if error.reason is FrameErrorReason.BAD_CRC:  # read what the damaged frame claims to be, best effort
            try:
                payload = unstuff(error.wire[_HEADER_BYTES:-1])
            except ValueError:
                payload = b""
            number, command = (payload[0], payload[1]) if len(payload) >= MIN_PAYLOAD else (None, None)
            result = sm2.Result.TRANSFER_ERROR
        if number is None:
            return b""
        if error.reason is sm2.PacketErrorReason.UNKNOWN_COMMAND:
            return sm2.encode(sm2.UnknownCommand(), number)
        if command in _COMMAND_OF.values():
            return sm2.encode(sm2.ack_for(command, result), number)
        return b""


class EmulatedDevice(Protocol):
    """What ``PtyDeviceServer`` serves: either state machine above."""

    def feed(self, data: bytes, now_s: float) -> bytes: ...

    def tick(self, now_s: float) -> bytes: ...

    def output(self, now_s: float) -> tuple[ChannelOutput, ...]: ...


OutputCallback = Callable[[float, tuple[ChannelOutput, ...]], None]
"""``on_output(now_s, outputs)``: called from the server thread when any channel's output changes."""
TICK_PERIOD_S = 0.01
"""The server calls ``tick`` at least this often (s)."""


class PtyDeviceServer:
    """Serves an emulated device on a pseudo-terminal, in a daemon thread.

    Args:
        device: the state machine; the server owns it from now on (reach it through ``call``).
        on_output: optional ``on_output(now_s, outputs)``, called from the server thread whenever the outputs
            change (``time.monotonic()`` clock). Keep it short; it may call ``output()``.

    Attributes:
        device_path: the pty's slave path (``/dev/pts/N``), for any serial client.
        silent: while true the device still executes what it reads but its replies are lost (a broken TX line).
    """

    def __init__(self, device: EmulatedDevice, *, on_output: OutputCallback | None = None) -> None:
        self._device = device
        self._on_output = on_output
        self._lock = threading.Lock()
        self._closing = threading.Event()
        self.silent = False
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.device_path = os.ttyname(self._slave)
        self._thread = threading.Thread(target=self._serve, name=f"emulator {self.device_path}", daemon=True)
        self._thread.start()

    @property
    def device(self) -> EmulatedDevice:
        """The state machine, to inspect (``history``, ``watchdog_expiries``); change it only through ``call``."""
        return self._device

    def output(self) -> tuple[ChannelOutput, ...]:
        """Each channel's output now (thread-safe), index = channel - 1."""
        with self._lock:
            return self._device.output(time.monotonic())

    def call(self, action: Callable[[EmulatedDevice, float], bytes]) -> None:
        """Run ``action(device, now_s)`` under the server's lock and send the bytes it returns (e.g. a fault)."""
        with self._lock:
            if not self._closing.is_set():
                self._write(action(self._device, time.monotonic()))

    def close(self) -> None:
        """Stop serving and close the pty: the client's next read or write fails, as when a cable is pulled."""
        if self._closing.is_set():
            return
        self._closing.set()
        self._thread.join()
        with self._lock:
            os.close(self._master)
            os.close(self._slave)

    def __enter__(self) -> PtyDeviceServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _serve(self) -> None:
        last: tuple[ChannelOutput, ...] | None = None
        while not self._closing.is_set():
            readable, _, _ = select.select([self._master], [], [], TICK_PERIOD_S)
            data = b""
            if readable:
                try:
                    data = os.read(self._master, 4096)
                except OSError:  # e.g. EAGAIN after a spurious wake-up
                    time.sleep(TICK_PERIOD_S)
            now_s = time.monotonic()
            with self._lock:
                reply = (self._device.feed(data, now_s) if data else b"") + self._device.tick(now_s)
                outputs = self._device.output(now_s)
            self._write(reply)
            if self._on_output is not None and outputs != last:
                try:
                    self._on_output(now_s, outputs)
                except Exception:  # a plant's bug must not silence the device
                    _log.exception("on_output callback failed")
            last = outputs

    def _write(self, data: bytes) -> None:
        if self.silent or not data:
            return
        try:
            os.write(self._master, data)
        except (BlockingIOError, OSError):  # nobody reads the port and its buffer is full: a device loses it too
            pass
