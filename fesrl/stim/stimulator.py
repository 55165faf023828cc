"""The stimulator driver base: limits, current mapping, acks with timeouts, a dead-man supervisor, proven stops.

Safety, in short (``docs/safety.md``):

- **Dead-man**: a supervisor thread stops stimulation (and waits for the device's ack) unless ``set_intensity`` came
  within ``deadman_s``; it polls every ``SUPERVISOR_PERIOD_S``, so the stop starts at most ``deadman_s +
  SUPERVISOR_PERIOD_S`` after the last update. The lock it takes is never held by a caller longer than one
  command's ack wait plus a stop's retries, ``timeout_s x (1 + STOP_ATTEMPTS)``, which must be at most
  ``deadman_s``: no user code ever runs under it. It also retries, every ``deadman_s``, a stop that was not proven
  (cut short by a signal, or unanswered). If the thread dies, every call but ``stop``/``close`` is refused.
- **Proven stops**: a stop counts once the device acknowledged it (``STOP_ATTEMPTS`` tries); otherwise, while the
  device may stimulate, ``StopUnconfirmed`` (the operator must use the hardware emergency switch). From the start of
  a stop until its ack the port is marked in ``fesrl.stim.unconfirmed``, which the CLI reads on every exit path.
- **One gate**: the driver re-applies only the idempotent clamp (ceiling, NaN, ``off_below``) and refuses a change
  faster than the slew limit, measured on the caller's ``dt_s``; a command from the env's ``SafetyGate`` reaches the
  device unchanged, and ``intensity``/``currents_ma``/``pulse_widths_us`` say what was delivered.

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
from fesrl.stim import unconfirmed
from fesrl.stim.current import MAX_CHARGE_PER_PHASE_UC, CurrentRange, DeviceCurrentLimits
from fesrl.stim.errors import (
    EMERGENCY_SWITCH,
    DeadmanStop,
    DeviceLost,
    SessionLimitReached,
    StimulatorError,
    StimulatorStateError,
    StimulatorTimeout,
    StopUnconfirmed,
    one_line,
)
from fesrl.stim.limits import StimulationLimits, clamp_intensity
from fesrl.stim.pulses import Pulses, check_modulation, delivered_intensity, stimulus_pulses
from fesrl.stim.serial_port import open_serial

_log = logging.getLogger(__name__)
READ_SLICE_S = 0.01
"""Serial read timeout (s); a command's answer is read in slices until its own deadline."""
SUPERVISOR_PERIOD_S = 0.01
"""How often the supervisor thread polls the port, the dead-man, the session budget and the keep-alive (s): the
dead-man's stop starts at most this long after ``deadman_s`` ran out."""
DEADMAN_S = 0.45
"""Default ``deadman_s``: stimulation stops when no update came for this long (s). The longest gap a healthy
``HardwarePlant`` loop leaves between updates is one 20 ms tick, plus a host pause (docs/realtime.md: up to ~180 ms,
which the supervisor sits out too), plus the stale-angle grace after it (at most 0.22 s,
``fesrl.plants.hardware.grace_s``): 0.42 s. 0.45 s covers it and stays well under RehaStim 2's own 1.2 s watchdog
(docs/reference/sciencemode.md), which the keep-alive no longer defeats."""
MAX_DEADMAN_S = 1.0
"""Largest ``deadman_s`` accepted (s): below RehaStim 2's 1.2 s watchdog, which a longer one would only duplicate."""
STOP_ATTEMPTS = 3
"""A stop is sent up to this many times, each waiting ``timeout_s`` for the ack, before it is reported unconfirmed."""
ACK_TIMEOUT_S = 0.1
"""Default ``timeout_s`` (s): a RehaStim answers in a few ms (an emulator over a pty too); ``timeout_s x (1 +
STOP_ATTEMPTS)`` (a command's lost ack, then the stop's tries: 0.4 s) must be at most ``deadman_s``, so a lost ack
never holds the supervisor's lock past the dead-man's own bound."""
MAX_SLEW_WINDOW_S = 1.0
"""Default ``control_period_s`` (s): the longest control period fesrl accepts (``fesrl.envs.fes_env``); the slew
check never allows more change than this long's worth, whatever ``dt_s`` a caller declares."""
SLEW_TOLERANCE_S = 0.02
"""Slack of the slew check on wall-clock time (s, one 50 Hz loop tick): a command gated for ``dt_s`` that arrives a
little early (loop jitter) is not reshaped a second time."""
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
        limits: the limits (normalised intensity ceiling, slew limit, ``off_below``), enforced on what is sent.
        max_session_s: after this much stimulation (s with any channel above 0 mA, ``stimulated_s``), stimulation is
            stopped and every call but ``stop``/``close`` raises ``SessionLimitReached``; ``None`` for no limit.
        deadman_s: stimulation is stopped when no ``set_intensity`` came for this long (s), ``DEADMAN_S``.
        max_charge_uc: per-channel charge-per-phase ceiling (uC); each ``current_max_ma * pulse_width_us / 1000``
            must be within it (``None``: no ceiling beyond the device's).
        control_period_s: the caller's control period (s): a ``dt_s`` declared to ``set_intensity`` counts for at
            most this long (``MAX_SLEW_WINDOW_S``).
        modulation: what the intensity modulates, ``current``, ``pulse_width`` or ``charge``: the device model
            ``fesrl.stim.pulses.stimulus_pulses``, the simulation's own.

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
        timeout_s: float = ACK_TIMEOUT_S,
        limits: StimulationLimits | None = None,
        max_session_s: float | None = None,
        deadman_s: float = DEADMAN_S,
        max_charge_uc: float | None = MAX_CHARGE_PER_PHASE_UC,
        control_period_s: float = MAX_SLEW_WINDOW_S,
        modulation: str = "current",
    ) -> None:
        self.modulation = check_modulation(modulation)
        self._check_settings(channels, current_ranges, frequency_hz, timeout_s, max_session_s, deadman_s, max_charge_uc)
        if not (math.isfinite(control_period_s) and 0 < control_period_s <= MAX_SLEW_WINDOW_S):
            raise ValueError(f"control_period_s must be in (0, {MAX_SLEW_WINDOW_S:g}] s, got {control_period_s}")
        self.port, self.timeout_s, self.max_session_s = port, float(timeout_s), max_session_s
        self.deadman_s, self.control_period_s = float(deadman_s), float(control_period_s)
        self.name = f"{type(self).__name__} on {port}"
        self.limits = limits or StimulationLimits()
        n = len(self.channels)
        self._ceilings = self.limits.ceilings(n)
        self._slew_rates = self.limits.slew_rates(n)
        self._currents = np.zeros(n, dtype=np.int64)
        self._widths = np.asarray(self._pulse_widths_us, dtype=np.int64)
        self._intensity = np.zeros(n)
        self._lock = threading.RLock()  # re-entrant: a signal handler may stop() while this thread holds it
        self._closed = threading.Event()
        self._stimulating = False
        self._may_stimulate = False  # False only once the device acknowledged a stop (or reported one)
        self._unconfirmed: str | None = None
        self._lost: str | None = None
        self._pending: StimulatorError | None = None
        self._thread: threading.Thread | None = None
        self._last_stop_s = -math.inf  # when the last stop attempt ended: an unproven one is retried deadman_s later
        self._stimulated_before_s = 0.0
        self._on_since_s: float | None = None
        self._last_update_s = self._last_tx_s = time.monotonic()
        self._last_change_s = -math.inf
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
        timeout_s: float = ACK_TIMEOUT_S,
        max_session_s: float | None = None,
        deadman_s: float = DEADMAN_S,
        max_charge_uc: float | None = MAX_CHARGE_PER_PHASE_UC,
    ) -> float:
        """Every check of the constructor's settings, without opening a port (a config's pre-check); returns the
        stimulation frequency the device will run at (Hz); raises ``ValueError`` like the constructor."""
        probe = cls.__new__(cls)
        probe._check_settings(channels, current_ranges, frequency_hz, timeout_s, max_session_s, deadman_s,
                              max_charge_uc)
        return probe.frequency_hz

    def _check_settings(
        self,
        channels: Sequence[int],
        current_ranges: Sequence[CurrentRange],
        frequency_hz: float,
        timeout_s: float,
        max_session_s: float | None,
        deadman_s: float = DEADMAN_S,
        max_charge_uc: float | None = MAX_CHARGE_PER_PHASE_UC,
    ) -> None:
        """Check the settings and derive the channel mask, pulse widths and device frequency from them."""
        self.channels, self.current_ranges = tuple(channels), tuple(current_ranges)
        if not self.channels or list(self.channels) != sorted(set(self.channels)):
            raise ValueError(f"channels must be non-empty and strictly ascending, got {self.channels}")
        if len(self.current_ranges) != len(self.channels):
            raise ValueError(f"{len(self.current_ranges)} current_ranges for {len(self.channels)} channels")
        for current_range in self.current_ranges:
            current_range.check(self.device, max_charge_uc)
        if not (math.isfinite(deadman_s) and 0 < deadman_s <= MAX_DEADMAN_S):
            raise ValueError(f"deadman_s must be in (0, {MAX_DEADMAN_S:g}] s, got {deadman_s}")
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        if timeout_s * (1 + STOP_ATTEMPTS) > deadman_s + 1e-9:
            raise ValueError(f"ack timeout_s={timeout_s:g} s x (1 + {STOP_ATTEMPTS} stop attempts) = "
                             f"{timeout_s * (1 + STOP_ATTEMPTS):g} s must be at most deadman_s={deadman_s:g} s "
                             "(a lost ack must not hold the dead-man back; docs/safety.md)")  # fmt: skip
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
    def _send_update(self, currents_ma: np.ndarray, pulse_widths_us: np.ndarray) -> None: ...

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
    def stop_confirmed(self) -> bool:
        """True only once the device acknowledged a stop (or reported one) since it last may have stimulated: false
        while stimulating, during a stop's ack wait, and after a stop that was cut short or never acknowledged."""
        return not self._may_stimulate

    @property
    def currents_ma(self) -> np.ndarray:
        """The currents last delivered (mA, acknowledged), shape ``(channels,)``; zeros when stopped."""
        return self._currents.copy()

    @property
    def intensity(self) -> np.ndarray:
        """The normalised intensities last delivered (after the limits), shape ``(channels,)``; zeros when stopped."""
        return self._intensity.copy()

    @property
    def pulse_widths_us(self) -> np.ndarray:
        """The pulse width each channel last delivered (us; 0 where its current is 0), shape ``(channels,)``."""
        return np.where(self._currents > 0, self._widths, 0).astype(np.int64)

    @property
    def delivered_intensity(self) -> np.ndarray:
        """The pulses last delivered as a normalised intensity of each channel's range, shape ``(channels,)``
        (``fesrl.stim.pulses.delivered_intensity``: the device's steps, floor and off rule show); zeros when stopped."""
        pulses = Pulses(self._currents.astype(np.float64), self.pulse_widths_us.astype(np.float64))
        return delivered_intensity(pulses, self.current_ranges)

    @property
    def stimulated_s(self) -> float:
        """Seconds of stimulation so far (any channel above 0 mA), over every ``start``; what ``max_session_s``
        counts."""
        on_since = self._on_since_s
        return self._stimulated_before_s + (time.monotonic() - on_since if on_since is not None else 0.0)

    @property
    def session_budget_left_s(self) -> float | None:
        """Seconds of stimulation left before ``max_session_s`` (0 when used up); ``None`` without a limit."""
        if self.max_session_s is None:
            return None
        return max(0.0, self.max_session_s - self.stimulated_s)

    def start(self) -> None:
        """Initialise the channel list and start stimulating at 0 mA on every channel."""
        with self._lock:
            self._check_usable()
            self._may_stimulate = True
            with self._failsafe():
                self._send_init()
                self._send_update(np.zeros(len(self.channels), dtype=np.int64), np.asarray(self._pulse_widths_us))
            self._stimulating = True
            self._deliver(np.zeros(len(self.channels)), np.zeros(len(self.channels), dtype=np.int64), time.monotonic())
            self._last_change_s = -math.inf  # it was off: as if 0 had been held for ever (see ``_limit``)

    def set_intensity(self, intensity: np.ndarray, dt_s: float | None = None) -> np.ndarray:
        """Stimulate at normalised ``intensity`` (shape ``(channels,)``); the limits are enforced, never exceeded.

        Args:
            intensity: normally the env's ``SafetyGate`` output, which passes unchanged; anything unsafe (NaN, inf,
                negative, above the ceiling, under ``off_below``) is clamped or zeroed, and a change faster than the
                slew limit is cut to it.
            dt_s: the time the caller's gate allowed for the change since its previous command (the control period,
                s); the slew check uses it, at most the wall-clock time since the last change plus
                ``SLEW_TOLERANCE_S``. ``None``: the wall-clock time since the last update.

        Returns:
            The integer currents delivered (mA), shape ``(channels,)``.
        """
        with self._lock:
            self._check_usable()
            if not self._stimulating:
                raise StimulatorStateError(f"{self.name}: set_intensity() before start()")
            now_s = time.monotonic()
            safe = self._limit(intensity, now_s, dt_s)
            pulses = stimulus_pulses(safe, self.current_ranges, self.device, self.modulation, self.limits.off_below)
            currents = pulses.current_ma.astype(np.int64)  # the devices' steps are whole mA and us
            widths = np.where(currents > 0, pulses.pulse_width_us, self._pulse_widths_us).astype(np.int64)
            with self._failsafe():
                self._send_update(currents, widths)
            self._deliver(safe, currents, now_s, widths)
            return currents.copy()

    def stop(self) -> None:
        """Stop stimulating and wait for the device's ack (retried); allowed in any state (a no-op once closed).

        Raises:
            StopUnconfirmed: no ack after ``STOP_ATTEMPTS`` tries (or the port is lost) while the device may
                stimulate: the operator must use the hardware emergency switch.
            StimulatorError: the stop failed but the device had already acknowledged being stopped.
        """
        with self._lock:
            if self._closed.is_set():
                self._raise_if_unproven()
                return
            if isinstance(self._pending, DeadmanStop):
                self._pending = None  # the caller stops anyway: the dead-man's stop needs no report any more
            self._confirm_stop()

    def close(self) -> None:
        """Send a stop, close the port and end the supervisor thread; a failed stop is logged, except
        ``StopUnconfirmed``, raised once the port is closed (and by every later ``stop``/``close``) while the device
        may stimulate: also when the stop was cut short (a signal inside its ack wait)."""
        unconfirmed: StopUnconfirmed | None = None
        with self._lock:
            if self._closed.is_set():
                self._raise_if_unproven()
                return
            try:
                self._confirm_stop()
            except StopUnconfirmed as exc:
                unconfirmed = exc
            except StimulatorError as exc:
                _log.error("%s: stop on close failed (the device had acknowledged being stopped): %s", self.name, exc)
            finally:
                self._closed.set()
                self._serial.close()
        if self._thread is not None:
            self._thread.join()
        if unconfirmed is not None:
            raise unconfirmed
        self._raise_if_unproven()

    def _raise_if_unproven(self) -> None:
        if self._may_stimulate:
            raise StopUnconfirmed(self._unconfirmed or f"{self.name}: no stop was acknowledged; stimulation may still "
                                  f"be on: {EMERGENCY_SWITCH}")  # fmt: skip

    def __enter__(self) -> Stimulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # Shared machinery.
    def _limit(self, intensity: object, now_s: float, dt_s: float | None) -> np.ndarray:
        """``intensity`` within the limits: the gate's idempotent clamp, then the slew limit as a bound (a command
        within it passes unchanged)."""
        off_below = self.limits.off_below
        safe = clamp_intensity(intensity, self._ceilings, off_below)
        if self._slew_rates is None or not np.any(safe > 0.0):
            return safe
        if dt_s is None:
            window_s = now_s - self._last_update_s
        else:
            declared = float(dt_s) if math.isfinite(dt_s) and dt_s > 0 else 0.0
            window_s = min(declared, now_s - self._last_change_s + SLEW_TOLERANCE_S)
        step = self._slew_rates * min(max(window_s, 0.0), self.control_period_s)  # a declared dt_s is not trusted
        last = self._intensity
        rise = np.where(last < off_below, np.maximum(step, off_below), step)
        limited = np.clip(np.clip(safe, last - step, last + rise), 0.0, self._ceilings)
        limited[(limited < off_below) | (safe == 0.0)] = 0.0  # a channel switched off goes off at once
        return limited

    def _deliver(self, safe: np.ndarray, currents: np.ndarray, now_s: float, widths: np.ndarray | None = None) -> None:
        """Record what the device acknowledged: intensities, currents, pulse widths, the stimulation clock."""
        if widths is not None:
            self._widths = widths
        if not np.array_equal(safe, self._intensity):
            self._last_change_s = now_s
        self._intensity, self._currents, self._last_update_s = safe.copy(), currents, now_s
        on = bool(np.any(currents > 0))
        if on and self._on_since_s is None:
            self._on_since_s = now_s
        elif not on:
            self._close_on_interval(now_s)

    def _close_on_interval(self, now_s: float) -> None:
        if self._on_since_s is not None:
            self._stimulated_before_s += max(0.0, now_s - self._on_since_s)
            self._on_since_s = None

    def _mark_stopped(self) -> None:
        """The host sends nothing more (no update, no keep-alive); the device is stopped only once it acked."""
        self._stimulating = False
        self._close_on_interval(time.monotonic())
        self._intensity = np.zeros(len(self.channels))
        self._currents = np.zeros(len(self.channels), dtype=np.int64)

    def _device_stopped(self) -> None:
        """The device acknowledged a stop, or reported that it stopped by itself: the only place a stop is proven."""
        self._mark_stopped()
        self._may_stimulate = False
        self._unconfirmed = None
        if isinstance(self._pending, StopUnconfirmed):
            self._pending = None  # proven now
        unconfirmed.clear(self.port)

    def _set_unconfirmed(self, message: str) -> None:
        self._unconfirmed = message
        unconfirmed.mark(self.port, message)

    def _confirm_stop(self) -> None:
        """Stop and wait for the ack, ``STOP_ATTEMPTS`` tries; raise ``StopUnconfirmed`` if none came while the
        device may stimulate (else the last error)."""
        self._mark_stopped()
        if self._lost is not None:
            if self._may_stimulate:
                raise StopUnconfirmed(self._unconfirmed or f"{self._lost}; stimulation may still be on: "
                                      f"{EMERGENCY_SWITCH}")  # fmt: skip
            raise DeviceLost(self._lost)
        if self._may_stimulate:  # until the ack: a stop cut short (a second Ctrl-C in its wait) is not a proven one
            self._set_unconfirmed(f"{self.name}: a stop was sent but never acknowledged (cut short); stimulation may "
                                  f"still be on: {EMERGENCY_SWITCH}")  # fmt: skip
        error: StimulatorError | None = None
        try:
            for _ in range(STOP_ATTEMPTS):
                try:
                    self._send_stop()
                except DeviceLost as exc:
                    error = exc
                    break
                except StimulatorError as exc:
                    error = exc
                    continue
                self._device_stopped()
                return
        finally:
            self._last_stop_s = time.monotonic()
        assert error is not None
        if not self._may_stimulate:
            raise error
        if self._lost is None:  # a lost port's message (``_lose``) says more
            self._set_unconfirmed(f"{self.name}: the device did not acknowledge the stop ({one_line(error)}); "
                                  f"stimulation may still be on: {EMERGENCY_SWITCH}")  # fmt: skip
        raise StopUnconfirmed(self._unconfirmed) from error

    def _session_over(self) -> bool:
        return self.max_session_s is not None and self.stimulated_s >= self.max_session_s

    def _check_usable(self) -> None:
        if self._closed.is_set():
            raise StimulatorStateError(f"{self.name} is closed")
        if self._lost is not None:
            raise DeviceLost(self._lost)
        if self._pending is not None:
            error, self._pending = self._pending, None
            raise error
        if self._thread is not None and not self._thread.is_alive():  # no dead-man any more: refuse to stimulate
            if self._may_stimulate:
                self._abort()
            raise StimulatorStateError(f"{self.name}: the supervisor thread (the dead-man) has died; the driver "
                                       "cannot be used any more")  # fmt: skip
        if self._session_over():
            if self._stimulating:
                self._abort()
            self._raise_if_unproven()  # "stimulation off" only once the device acknowledged it
            raise SessionLimitReached(f"{self.name}: max_session_s={self.max_session_s:g} s of stimulation used up, "
                                      "stimulation off")  # fmt: skip

    @contextlib.contextmanager
    def _failsafe(self) -> Iterator[None]:
        """On any ``StimulatorError``, try to stop, then re-raise."""
        try:
            yield
        except StimulatorError:
            self._abort()
            raise

    def _abort(self) -> None:
        """Stop after an error (acknowledged, retried); never raises: a stop left unconfirmed is raised by the next
        ``stop``/``close``."""
        try:
            self._confirm_stop()
        except StimulatorError as exc:
            _log.error("%s: stop after an error failed: %s", self.name, exc)

    def _supervise(self) -> None:
        while not self._closed.wait(SUPERVISOR_PERIOD_S):
            with self._lock:  # held by callers only for a command's ack wait: never by user code
                if self._closed.is_set() or self._lost is not None:
                    return
                now_s = time.monotonic()
                try:
                    self._background(now_s)
                    quiet_s = now_s - max(self._last_update_s, self._last_stop_s)  # also retries an unproven stop
                    if self._may_stimulate and quiet_s > self.deadman_s:
                        self._deadman(now_s)
                    elif self._stimulating and self._session_over():
                        _log.warning("%s: max_session_s of stimulation used up, stopping", self.name)
                        self._abort()
                except StopUnconfirmed as exc:
                    _log.error("%s", exc)
                    self._pending = exc
                except StimulatorError as exc:
                    _log.error("%s: %s", self.name, exc)
                    self._pending = self._pending or exc
                    self._abort()
                except Exception as exc:  # a bug here must not end the dead-man silently: stop, and tell the loop
                    _log.exception("%s: the supervisor failed", self.name)
                    self._pending = self._pending or StimulatorError(
                        f"{self.name}: the supervisor failed ({type(exc).__name__}: {one_line(exc)})")
                    self._abort()

    def _deadman(self, now_s: float) -> None:
        """No update for ``deadman_s``: stop (acknowledged), and tell the loop at its next call."""
        idle_ms = MS_PER_S * (now_s - self._last_update_s)
        self._confirm_stop()
        message = (f"{self.name}: no update for {idle_ms:.0f} ms (deadman_s={self.deadman_s:g} s): the dead-man "
                   "stopped stimulation (acknowledged)")  # fmt: skip
        _log.error("%s", message)
        self._pending = DeadmanStop(message)

    def _lose(self, exc: BaseException) -> DeviceLost:
        self._lost = f"{self.name}: connection lost ({one_line(exc)})"
        if self._may_stimulate:
            self._set_unconfirmed(f"{self._lost}; stimulation may still be on: {EMERGENCY_SWITCH}")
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
