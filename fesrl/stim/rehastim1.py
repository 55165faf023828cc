"""RehaStim 1 over ScienceMode 1: one ack byte per command, no device watchdog (every stop comes from the host)."""

from __future__ import annotations

import logging
import math
import time
from typing import Any, ClassVar

import numpy as np
import serial

from fesrl.stim import sciencemode1 as sm1
from fesrl.stim.current import REHASTIM1
from fesrl.stim.errors import (
    StimulatorNak,
    StimulatorTimeout,
)
from fesrl.stim.stimulator import MS_PER_S, Stimulator, interval_code

_log = logging.getLogger(__name__)


class RehaStim1(Stimulator):
    """RehaStim 1, ScienceMode 1: 115200 baud 8N2, RTS/CTS; one ack byte per command; no device watchdog."""

    device = REHASTIM1
    serial_settings: ClassVar[dict[str, Any]] = {
        "baudrate": 115200,
        "bytesize": serial.EIGHTBITS,
        "parity": serial.PARITY_NONE,
        "stopbits": serial.STOPBITS_TWO,
        "rtscts": True,
    }

    def _configure(self, frequency_hz: float) -> float:
        main_code = interval_code(frequency_hz, sm1.MAIN_TIME_OFFSET_MS, sm1.TIME_STEP_MS)
        per_module = max(sum(1 for ch in self.channels if (ch - 1) // sm1.MODULE_SIZE == m) for m in range(2))
        group_ms = sm1.SLOT_MS * per_module  # the shortest t2 the timing rule allows
        group_code = max(0, math.ceil((group_ms - sm1.GROUP_TIME_OFFSET_MS) / sm1.TIME_STEP_MS))
        self._init = sm1.ChannelListInit(self._mask, group_time_code=group_code, main_time_code=main_code)
        problems = sm1.limit_violations(self._init)
        if problems:
            raise ValueError(f"frequency_hz={frequency_hz} for channels {self.channels}: " + "; ".join(problems))
        return MS_PER_S / self._init.main_time_ms

    def _connect(self) -> None:
        # An earlier session may have left it stimulating and nothing else would ever stop it: until this stop is
        # acknowledged it may stimulate, so a stop that fails is ``StopUnconfirmed`` (retried), not a plain timeout.
        self._may_stimulate = True
        self._confirm_stop()

    def _send_init(self) -> None:
        self._command(sm1.encode(self._init), sm1.Ident.INIT)

    def _send_update(self, currents_ma: np.ndarray, pulse_widths_us: np.ndarray) -> None:
        pulses = tuple(map(sm1.ChannelPulse, map(int, pulse_widths_us), map(int, currents_ma)))
        self._command(sm1.encode(sm1.ChannelListUpdate(pulses)), sm1.Ident.UPDATE)

    def _send_stop(self) -> None:
        self._command(sm1.encode(sm1.Stop()), sm1.Ident.STOP)

    def _background(self, now_s: float) -> None:
        self._poll()  # late acks of timed-out commands are dropped; polling also notices a lost port

    def _command(self, wire: bytes, ident: sm1.Ident) -> None:
        self._poll()
        self._write(wire)
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            for ack in sm1.AckDecoder().feed(self._read()):
                if isinstance(ack, sm1.Ack) and ack.ident is ident:
                    if not ack.ok:  # a Stop is one byte: an error ack means it read a bad one and did not act
                        raise StimulatorNak(f"{self.name}: the device rejected {ident.name} (error ack)")
                    return
        raise StimulatorTimeout(f"{self.name}: no {ident.name} ack within {self.timeout_s:g} s")
