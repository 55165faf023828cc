"""RehaStim 2 over ScienceMode 2: Init handshake, acks matched by packet number, Watchdog keep-alive."""

from __future__ import annotations

import logging
import time
from typing import Any, ClassVar

import numpy as np
import serial

from fesrl.stim import sciencemode2 as sm2
from fesrl.stim.current import REHASTIM2
from fesrl.stim.errors import (
    StimulatorFault,
    StimulatorNak,
    StimulatorTimeout,
)
from fesrl.stim.stimulator import MS_PER_S, Stimulator, interval_code

_log = logging.getLogger(__name__)
KEEPALIVE_PERIOD_S = 0.3
"""RehaStim 2: send ``Watchdog`` when nothing was sent for this long (s) and the loop is alive (an update within
``deadman_s``); the device waits 1.2 s (reference)."""
INIT_WAIT_S = 0.6
"""RehaStim 2: wait this long for the device's ``Init`` (sent every 0.5 s until acknowledged, reference)."""


class RehaStim2(Stimulator):
    """RehaStim 2, ScienceMode 2: 460800 baud 8E1, no flow control; Init/InitAck handshake; keep-alive thread."""

    device = REHASTIM2
    serial_settings: ClassVar[dict[str, Any]] = {
        "baudrate": sm2.BAUD_RATE,
        "bytesize": serial.EIGHTBITS,
        "parity": serial.PARITY_EVEN,
        "stopbits": serial.STOPBITS_ONE,
        "rtscts": False,
        "xonxoff": False,
    }

    def _configure(self, frequency_hz: float) -> float:
        code = interval_code(frequency_hz, 1.0, sm2.TIME_STEP_MS)
        self._init = sm2.InitChannelListMode(self._mask, main_interval_code=code)
        problems = sm2.limit_violations(self._init) + (["one-shot (code 0) is not continuous"] if code == 0 else [])
        if problems:
            raise ValueError(f"frequency_hz={frequency_hz}: " + "; ".join(problems))
        self._decoder = sm2.Decoder()
        self._number = 0
        return MS_PER_S / (code * sm2.TIME_STEP_MS + 1.0)

    def _connect(self) -> None:
        deadline = time.monotonic() + INIT_WAIT_S
        while time.monotonic() < deadline:
            for item in self._decoder.feed(self._read()):
                if isinstance(item, sm2.Packet) and isinstance(item.message, sm2.Init):
                    self._ack_init(item.number)
                    return
        try:  # no Init: the device may already be initialised by an earlier session that ended < 1.2 s ago
            reply = self._transact(sm2.GetStimulationMode(), sm2.Command.GET_STIMULATION_MODE_ACK)
        except StimulatorTimeout as exc:
            raise StimulatorTimeout(f"{self.name}: no Init within {INIT_WAIT_S:g} s and {exc}") from None
        if reply.mode != sm2.StimulationMode.START:  # it may stimulate until a stop is acknowledged
            self._may_stimulate = True
            self._confirm_stop()

    def _ack_init(self, number: int) -> None:
        self._write(sm2.encode(sm2.Ack(sm2.Command.INIT_ACK, sm2.Result.OK), number))  # echoes the Init's number

    def _send_init(self) -> None:
        self._transact(self._init, sm2.Command.INIT_CHANNEL_LIST_MODE_ACK)

    def _send_update(self, currents_ma: np.ndarray, pulse_widths_us: np.ndarray) -> None:
        pulses = tuple(map(sm2.ChannelPulse, map(int, pulse_widths_us), map(int, currents_ma)))
        self._transact(sm2.StartChannelListMode(pulses), sm2.Command.START_CHANNEL_LIST_MODE_ACK)

    def _send_stop(self) -> None:
        self._transact(sm2.StopChannelListMode(), sm2.Command.STOP_CHANNEL_LIST_MODE_ACK)

    def _background(self, now_s: float) -> None:
        for item in self._decoder.feed(self._poll()):
            self._unasked(item)
        alive = now_s - self._last_update_s <= self.deadman_s  # a hung loop gets no keep-alive (docs/safety.md)
        if self._stimulating and alive and now_s - self._last_tx_s >= KEEPALIVE_PERIOD_S:
            self._write(sm2.encode(sm2.Watchdog(), self._next_number()))

    def _next_number(self) -> int:
        number, self._number = self._number, (self._number + 1) % 0x100
        return number

    def _unasked(self, item: sm2.Packet | sm2.PacketError) -> None:
        """A packet that answers nothing we wait for: a fault, a restart, or a late answer (dropped)."""
        message = item.message if isinstance(item, sm2.Packet) else None
        if isinstance(message, sm2.StimulationError):
            self._device_stopped()
            code = sm2.StimulationErrorCode(message.code).name if message.code in (-1, -2, -3) else message.code
            raise StimulatorFault(f"{self.name}: the device stopped stimulation: StimulationError {code}")
        if isinstance(message, sm2.Init) and isinstance(item, sm2.Packet):
            self._ack_init(item.number)
            if self._stimulating:
                self._device_stopped()
                raise StimulatorFault(f"{self.name}: the device restarted (sent Init) and stopped stimulation")
        elif item is not None:
            _log.debug("%s: dropped %s", self.name, item)

    def _transact(self, message: sm2.Message, expect: sm2.Command) -> Any:
        number = self._next_number()
        self._write(sm2.encode(message, number))
        what = type(message).__name__
        stopping = isinstance(message, sm2.StopChannelListMode)  # WRONG_MODE to a stop: it was not stimulating
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            for item in self._decoder.feed(self._read()):
                reply = item.message if isinstance(item, sm2.Packet) and item.number == number else None
                if isinstance(reply, sm2.UnknownCommand):
                    raise StimulatorNak(f"{self.name}: the device answered {what} with UnknownCommand")
                if isinstance(reply, sm2.Ack | sm2.GetStimulationModeAck) and _command_of(reply) == expect:
                    if reply.result != sm2.Result.OK and not (stopping and reply.result == sm2.Result.WRONG_MODE):
                        result = sm2.Result(reply.result).name if reply.result in set(sm2.Result) else reply.result
                        raise StimulatorNak(f"{self.name}: the device answered {what} with {result}")
                    return reply
                self._unasked(item)
        raise StimulatorTimeout(f"{self.name}: no {expect.name} to packet {number} within {self.timeout_s:g} s")


def _command_of(reply: sm2.Ack | sm2.GetStimulationModeAck) -> sm2.Command:
    return reply.command if isinstance(reply, sm2.Ack) else sm2.Command.GET_STIMULATION_MODE_ACK
