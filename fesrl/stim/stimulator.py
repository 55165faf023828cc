"""The stimulator driver base: safety gate, current mapping, acks with timeouts, a supervisor thread, stop on error.

``RehaStim1`` (``rehastim1.py``) and ``RehaStim2`` (``rehastim2.py``) fill in the protocol; ``rehastim.py`` has the
factory and the overview.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence
from typing import Any, ClassVar

import numpy as np
import serial

from fesrl.stim import sciencemode1 as sm1
from fesrl.stim.current import CurrentRange, DeviceCurrentLimits, intensity_to_current_ma
from fesrl.stim.errors import (
    DeviceLost,
    SessionLimitReached,
    StimulatorError,
    StimulatorStateError,
    StimulatorTimeout,
    one_line,
)
from fesrl.stim.limits import SafetyGate, StimulationLimits
from fesrl.stim.serial_port import open_serial

_log = logging.getLogger(__name__)
READ_SLICE_S = 0.01
"""Serial read timeout (s); a command's answer is read in slices until its own deadline."""
SUPERVISOR_PERIOD_S = 0.05
"""How often the background thread polls the port, the session clock and the keep-alive (s)."""
MS_PER_S = 1000.0


def interval_code(frequency_hz: float, offset_ms: float, step_ms: float) -> int:
    """Code of the main interval nearest ``1 / frequency_hz``: ``t1 = code * step_ms + offset_ms``."""
    if not (math.isfinite(frequency_hz) and frequency_hz > 0.0):
        raise ValueError(f"frequency_hz must be finite and > 0, got {frequency_hz}")
    return round((MS_PER_S / frequency_hz - offset_ms) / step_ms)


class Stimulator(ABC):
    """One stimulator on one serial port: ``start``, ``set_intensity``, ``stop``, ``close`` (also a context manager).

    Args:
        port: ``/dev/ttyUSB0``, a pty path, or any pyserial URL such as ``socket://host:port``.
        channels: stimulator channels 1-8, strictly ascending; intensity index ``i`` drives ``channels[i]``.
        current_ranges: one ``CurrentRange`` per channel, within the device's limits.
        frequency_hz: stimulation frequency (Hz), rounded to the device's 0.5 ms grid (``frequency_hz`` attribute).
        timeout_s: how long to wait for each answer, and for a blocked write (s).
        limits: the ``SafetyGate`` limits (normalised intensity ceiling, slew limit).
        max_session_s: after this long since the first ``start()`` (s), stimulation is stopped and every call but
            ``stop``/``close`` raises ``SessionLimitReached``; ``None`` for no limit.

    Raises:
        ValueError: a setting outside the device's limits, with one sentence per problem.
        StimulatorError: the port cannot be opened (``DeviceLost``) or the device does not answer.
    """

    device: ClassVar[DeviceCurrentLimits]
    serial_settings: ClassVar[dict[str, Any]]

    def __init__(
        self,
        port: str,
        channels: Sequence[int],
        current_ranges: Sequence[CurrentRange],
        *,
        frequency_hz: float = 50.0,
        timeout_s: float = 0.5,
        limits: StimulationLimits | None = None,
        max_session_s: float | None = None,
    ) -> None:
        self._check_settings(channels, current_ranges, frequency_hz, timeout_s, max_session_s)
        self.port, self.timeout_s, self.max_session_s = port, float(timeout_s), max_session_s
        self.name = f"{type(self).__name__} on {port}"
        self._gate = SafetyGate(len(self.channels), limits)
        self._currents = np.zeros(len(self.channels), dtype=np.int64)
        self._lock = threading.RLock()  # re-entrant: a signal handler may stop() while this thread holds it
        self._closed = threading.Event()
        self._stimulating = False
        self._lost: str | None = None
        self._pending: StimulatorError | None = None
        self._session_start_s: float | None = None
        self._last_update_s = self._last_tx_s = time.monotonic()
        try:
            self._serial = open_serial(port, timeout=READ_SLICE_S, write_timeout=self.timeout_s, **self.serial_settings)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DeviceLost(f"{self.name}: cannot open the port: {one_line(exc)}") from exc
        try:
            with self._lock:
                self._connect()
        except BaseException:
            self._serial.close()
            raise
        self._thread = threading.Thread(target=self._supervise, name=f"supervisor {self.name}", daemon=True)
        self._thread.start()

    @classmethod
    def validate(
        cls,
        channels: Sequence[int],
        current_ranges: Sequence[CurrentRange],
        *,
        frequency_hz: float = 50.0,
        timeout_s: float = 0.5,
        max_session_s: float | None = None,
    ) -> float:
        """Every check of the constructor's settings, without opening a port (a config's pre-check); returns the
        stimulation frequency the device will run at (Hz); raises ``ValueError`` like the constructor."""
        probe = cls.__new__(cls)
        probe._check_settings(channels, current_ranges, frequency_hz, timeout_s, max_session_s)
        return probe.frequency_hz

    def _check_settings(
        self,
        channels: Sequence[int],
        current_ranges: Sequence[CurrentRange],
        frequency_hz: float,
        timeout_s: float,
        max_session_s: float | None,
    ) -> None:
        """Check the settings and derive the channel mask, pulse widths and device frequency from them."""
        self.channels, self.current_ranges = tuple(channels), tuple(current_ranges)
        if not self.channels or list(self.channels) != sorted(set(self.channels)):
            raise ValueError(f"channels must be non-empty and strictly ascending, got {self.channels}")
        if len(self.current_ranges) != len(self.channels):
            raise ValueError(f"{len(self.current_ranges)} current_ranges for {len(self.channels)} channels")
        for current_range in self.current_ranges:
            current_range.check(self.device)
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        if max_session_s is not None and not (math.isfinite(max_session_s) and max_session_s > 0):
            raise ValueError(f"max_session_s must be > 0 or None, got {max_session_s}")
        self._mask = sm1.channel_mask(self.channels)
        self._pulse_widths_us = [c.pulse_width_us for c in self.current_ranges]
        self.frequency_hz = self._configure(frequency_hz)

    # Protocol-specific parts.
    @abstractmethod
    def _configure(self, frequency_hz: float) -> float:
        """Build the channel-list initialisation; return the frequency it gives (Hz). Raise ValueError if invalid."""

    @abstractmethod
    def _connect(self) -> None:
        """Bring a freshly opened device to a known, stopped state."""

    @abstractmethod
    def _send_init(self) -> None: ...

    @abstractmethod
    def _send_update(self, currents_ma: np.ndarray) -> None: ...

    @abstractmethod
    def _send_stop(self) -> None: ...

    @abstractmethod
    def _background(self, now_s: float) -> None:
        """Called every ``SUPERVISOR_PERIOD_S`` under the lock: read what arrived unasked; keep the device alive."""

    # Public API.
    @property
    def is_stimulating(self) -> bool:
        """Whether the host believes stimulation runs (false after any error, stop or close)."""
        return self._stimulating

    @property
    def currents_ma(self) -> np.ndarray:
        """The currents last sent (mA), shape ``(channels,)``; zeros when stopped."""
        return self._currents.copy()

    def start(self) -> None:
        """Initialise the channel list and start stimulating at 0 mA on every channel."""
        with self._lock:
            self._check_usable()
            with self._failsafe():
                self._send_init()
                self._send_update(np.zeros(len(self.channels), dtype=np.int64))
            self._stimulating = True
            self._gate.reset()
            self._currents[:] = 0
            self._last_update_s = time.monotonic()
            self._session_start_s = self._session_start_s or self._last_update_s

    def set_intensity(self, intensity: np.ndarray) -> np.ndarray:
        """Stimulate at normalised ``intensity`` (shape ``(channels,)``; anything unsafe is clamped or zeroed).

        Returns:
            The integer currents sent (mA), shape ``(channels,)``.
        """
        with self._lock:
            self._check_usable()
            if not self._stimulating:
                raise StimulatorStateError(f"{self.name}: set_intensity() before start()")
            now_s = time.monotonic()
            safe = self._gate.apply(intensity, now_s - self._last_update_s)
            currents = intensity_to_current_ma(safe, self.current_ranges, self.device)
            with self._failsafe():
                self._send_update(currents)
            self._currents, self._last_update_s = currents, now_s
            return currents.copy()

    def stop(self) -> None:
        """Stop stimulating and wait for the ack; allowed in any state (a no-op once closed)."""
        with self._lock:
            if self._closed.is_set():
                return
            self._mark_stopped()
            if self._lost is not None:
                raise DeviceLost(self._lost)
            self._send_stop()

    def close(self) -> None:
        """Send a stop (errors are logged, not raised), close the port and end the background thread."""
        with self._lock:
            if self._closed.is_set():
                return
            try:
                self.stop()
            except StimulatorError as exc:
                _log.error("%s: stop on close failed, the device may still stimulate: %s", self.name, exc)
            finally:
                self._closed.set()
                self._serial.close()
        self._thread.join()

    def __enter__(self) -> Stimulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # Shared machinery.
    def _mark_stopped(self) -> None:
        self._stimulating = False
        self._gate.reset()
        self._currents = np.zeros(len(self.channels), dtype=np.int64)

    def _session_over(self, now_s: float) -> bool:
        start = self._session_start_s
        return self.max_session_s is not None and start is not None and now_s - start >= self.max_session_s

    def _check_usable(self) -> None:
        if self._closed.is_set():
            raise StimulatorStateError(f"{self.name} is closed")
        if self._lost is not None:
            raise DeviceLost(self._lost)
        if self._pending is not None:
            error, self._pending = self._pending, None
            raise error
        if self._session_over(time.monotonic()):
            if self._stimulating:
                self._abort()
            raise SessionLimitReached(f"{self.name}: max_session_s={self.max_session_s:g} s reached, stimulation off")

    @contextlib.contextmanager
    def _failsafe(self) -> Iterator[None]:
        """On any ``StimulatorError``, try to stop, then re-raise."""
        try:
            yield
        except StimulatorError:
            self._abort()
            raise

    def _abort(self) -> None:
        """Best-effort stop after an error: never raises."""
        self._mark_stopped()
        if self._lost is None and self._serial.is_open:
            with contextlib.suppress(StimulatorError):
                self._send_stop()

    def _supervise(self) -> None:
        while not self._closed.wait(SUPERVISOR_PERIOD_S):
            with self._lock:
                if self._closed.is_set() or self._lost is not None:
                    return
                now_s = time.monotonic()
                try:
                    self._background(now_s)
                    if self._stimulating and self._session_over(now_s):
                        _log.warning("%s: max_session_s reached, stopping", self.name)
                        self._abort()
                except StimulatorError as exc:
                    _log.error("%s: %s", self.name, exc)
                    self._pending = self._pending or exc
                    self._abort()

    def _lose(self, exc: BaseException) -> DeviceLost:
        self._lost = f"{self.name}: connection lost ({one_line(exc)})"
        self._mark_stopped()
        return DeviceLost(self._lost)

    def _write(self, data: bytes) -> None:
        try:
            self._serial.write(data)
        except serial.SerialTimeoutException as exc:
            raise StimulatorTimeout(f"{self.name}: a write blocked for {self.timeout_s:g} s") from exc
        except (serial.SerialException, OSError) as exc:
            raise self._lose(exc) from exc
        self._last_tx_s = time.monotonic()

    def _read(self) -> bytes:
        """What is waiting, else what arrives within ``READ_SLICE_S``."""
        try:
            return self._serial.read(max(1, self._serial.in_waiting))
        except (serial.SerialException, OSError) as exc:
            raise self._lose(exc) from exc

    def _poll(self) -> bytes:
        """What is waiting, without blocking."""
        try:
            waiting = self._serial.in_waiting
            return self._serial.read(waiting) if waiting else b""
        except (serial.SerialException, OSError) as exc:
            raise self._lose(exc) from exc
