"""A person's limb as a plant: a stimulator, an elbow-angle source and a fixed-rate real-time clock.

``apply(stimulation, dt_s)`` holds the (already gated) intensities for ``dt_s``: a whole number of ticks of the
loop clock (``loop_period_s``, 50 Hz), each of which sends them to the stimulator, waits for the tick, checks for an
operator stop and measures the newest angle sample. So the controller may act at 10 Hz (the simulated arm's rate)
while the safety checks run at 50 Hz. Every failure path stops the stimulator before it raises: a stale angle
reading (older than ``max_sample_age_s``), a lost device, an operator stop, any exception. A stop the stimulator
could not prove (``StopUnconfirmed`` from the driver, told apart by its ``stop_unconfirmed`` attribute so that this
layer needs no driver import) becomes ``UnconfirmedStop``, never a message saying that stimulation stopped.

The stimulator and the angle source are injected (``StimulatorDevice``, ``AngleSource``): the drivers live in
``fesrl.stim`` and ``fesrl.sensors``, and this layer never imports them (only the driver-free ``fesrl.stim.errors``'s
emergency-switch words).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from fesrl.plants.base import Measurement
from fesrl.plants.collector import CollectorHold
from fesrl.plants.realtime import FixedRateClock, JitterStats
from fesrl.plants.sensing import filtered_velocity
from fesrl.stim.errors import EMERGENCY_SWITCH

LATE_TICK_S = 0.01
"""A loop tick that wakes at least this late (s) was held up with the whole host, the IMU reader thread included."""
STALL_GRACE_S = 0.02
"""After such a tick, the reader gets this long (s: two reads at the default 100 Hz), plus as long as the tick was
late (``MAX_STALL_GRACE_S`` at most: the sensor link's far end may have been paused as long), to deliver a new angle
before the staleness check runs: the check then judges the sensor, not the host's pause (``docs/realtime.md``)."""
READING_POLL_S = 0.002
"""How often a wait for a new angle sample looks for one (s)."""
MAX_STALL_GRACE_S = 0.2
"""The most a host pause extends the grace (s): a dead sensor stops stimulation at most this + ``STALL_GRACE_S`` after
a paused tick."""


class HardwareError(RuntimeError):
    """A hardware session cannot go on; the stimulator has been stopped. The message is one line."""


class UnconfirmedStop(HardwareError):
    """The stimulator did not acknowledge a stop: stimulation may still be on (the CLI's exit code 3, and the
    operator is told to use the hardware emergency switch)."""


class StaleSensorError(HardwareError):
    """The newest angle sample is older than allowed (or there is none)."""


class OperatorStop(HardwareError):
    """The operator asked to stop (a key, Ctrl-C or a signal)."""


class StimulatorDevice(Protocol):
    """What the plant needs of a stimulator driver (``fesrl.stim.rehastim``)."""

    @property
    def is_stimulating(self) -> bool:
        """Whether stimulation runs (after ``start``, until a stop or an error)."""

    def start(self) -> None:
        """Initialise the channel list and start stimulating at 0 mA."""

    @property
    def intensity(self) -> np.ndarray:
        """The normalised intensities last delivered, after the driver's limits."""

    @property
    def pulse_widths_us(self) -> np.ndarray:
        """The pulse width each channel last delivered (us, 0 where off)."""

    @property
    def delivered_intensity(self) -> np.ndarray:
        """The pulses last delivered as a normalised intensity of each channel's range."""

    def set_intensity(self, intensity: np.ndarray, dt_s: float | None = None) -> np.ndarray:
        """Deliver normalised intensities per channel (gated for ``dt_s`` s since the previous command); returns the
        current delivered per channel in mA."""

    def stop(self) -> None:
        """Stop all stimulation now; an error with a true ``stop_unconfirmed`` attribute if it was not acknowledged."""

    @property
    def stop_confirmed(self) -> bool:
        """Whether the device acknowledged a stop since it last may have stimulated."""

    def close(self) -> None:
        """Stop and release the port."""


@dataclass(frozen=True)
class AngleSample:
    """One elbow-angle reading.

    Attributes:
        angle_deg: elbow flexion in deg.
        time_s: when it was read, on ``time.monotonic`` in s.
        raw: the raw readings behind it (e.g. quaternion components), logged to ``/fes/sensor``.
    """

    angle_deg: float
    time_s: float
    raw: dict[str, float] = field(default_factory=dict)


class AngleSource(Protocol):
    """A source of elbow-angle samples, read without blocking (a background reader keeps the newest)."""

    timeouts: int
    """Sensor reads that got no answer in time and were retried (the sample aged meanwhile)."""

    def latest(self) -> AngleSample | None:
        """The newest sample, or ``None`` before the first."""

    def reader_stats(self) -> dict[str, float]:
        """Diagnostics of the reader since ``reset_stats`` (e.g. its longest read and gap, ms), for the run record."""

    def reset_stats(self) -> None:
        """Restart those diagnostics (at each episode's reset)."""

    def close(self) -> None:
        """Release the sensor."""


class HardwarePlant:
    """The vertical elbow of a person: one or more stimulation channels, elbow angle and velocity measured.

    Args:
        stimulator: the stimulator driver (applies its own device limits too).
        angle_source: the elbow-angle source.
        loop_period_s: the hardware loop's tick in s (0.02 s: 50 Hz); ``apply`` takes whole numbers of ticks.
        channel_names: one name per stimulation channel.
        max_sample_age_s: a sample older than this at a tick is stale, in s.
        clock: the loop clock (default: a ``FixedRateClock`` at ``loop_period_s``).
        stop_event: set by an operator (key or signal handler) to stop at the next tick.
    """

    measurement_names = ("elbow_angle_deg", "elbow_velocity_deg_s")

    def __init__(
        self,
        stimulator: StimulatorDevice,
        angle_source: AngleSource,
        loop_period_s: float,
        channel_names: tuple[str, ...] = ("biceps",),
        max_sample_age_s: float = 0.1,
        clock: FixedRateClock | None = None,
        stop_event: threading.Event | None = None,
    ) -> None:
        if not max_sample_age_s > 0:
            raise ValueError(f"max_sample_age_s must be > 0, got {max_sample_age_s}")
        self.stimulator = stimulator
        self.angle_source = angle_source
        if not loop_period_s > 0:
            raise ValueError(f"loop_period_s must be > 0, got {loop_period_s}")
        self.loop_period_s = float(loop_period_s)
        self.channel_names = tuple(channel_names)
        self.channel_muscles = tuple((name,) for name in self.channel_names)
        self.muscle_names = self.channel_names  # muscles are not observed separately on a person
        self.max_sample_age_s = float(max_sample_age_s)
        self.clock = clock or FixedRateClock(self.loop_period_s)
        self.stop_event = stop_event or threading.Event()
        self.collector = CollectorHold()
        """Automatic garbage collection is off from ``reset`` to ``stop``/``close`` (``fesrl.plants.collector``)."""
        self.current_ma = np.zeros(len(self.channel_names))
        self.applied = np.zeros(len(self.channel_names))
        self.pulse_width_us = np.zeros(len(self.channel_names))
        self.delivered = np.zeros(len(self.channel_names))
        self.sample: AngleSample | None = None
        self.max_sample_age_seen_s = 0.0
        """The oldest sample a tick has found since the last reset (before any grace), in s: how close the loop came
        to a stop."""
        self.grace_uses = 0
        """Ticks since the last reset that found the angle stale after a host pause and waited for a new one."""
        self._velocity_deg_s = 0.0
        self._closed = False

    # --- Plant protocol ------------------------------------------------------------------------------------
    def reset(self, rng: np.random.Generator, randomize: bool, target: float | None = None) -> Measurement:
        """Stop stimulating and restart the loop clock; the person's arm starts wherever it is."""
        del rng, randomize, target  # a person's initial state is not ours to choose
        self._guarded(self.stimulator.stop)
        self.current_ma = np.zeros(len(self.channel_names))
        self.collector.hold()  # stimulation is off: the one full collection of the episode runs now
        self.collector.pauses.reset()
        self._await_reading_after(self.clock.now())
        self.angle_source.reset_stats()  # after the collection: its pause is not the episode's
        self.clock.start()
        self.max_sample_age_seen_s = 0.0
        self.grace_uses = 0
        self.sample = self._fresh_sample()
        self._velocity_deg_s = 0.0
        return self._measurement()

    def apply(self, stimulation: np.ndarray, dt_s: float) -> Measurement:
        """Hold ``stimulation`` for ``dt_s`` (``ticks(dt_s)`` loop ticks, each sending it, checking and measuring);
        the measurement of the last tick."""
        for _ in range(self.ticks(dt_s)):
            self._check_operator()
            if not self.stimulator.is_stimulating:
                self._guarded(self.stimulator.start)  # the first step of an episode (reset stops stimulation)
            sent = self._guarded(self.stimulator.set_intensity, stimulation, dt_s)
            self.current_ma = np.asarray(sent, dtype=np.float64)
            self.applied = np.asarray(self.stimulator.intensity, dtype=np.float64)
            self.pulse_width_us = np.asarray(self.stimulator.pulse_widths_us, dtype=np.float64)
            self.delivered = np.asarray(self.stimulator.delivered_intensity, dtype=np.float64)
            late_s = self.clock.wait()
            self._check_operator()
            previous, self.sample = self.sample, self._fresh_sample(late_s)
            self._update_velocity(previous, self.sample)
        return self._measurement()

    def ticks(self, dt_s: float) -> int:
        """Loop ticks in a control period of ``dt_s`` s; one that is not a whole number of them stops stimulation
        and raises ``HardwareError``."""
        ticks = whole_ticks(dt_s, self.loop_period_s)
        if ticks is None:
            self.stop()
            raise HardwareError(f"control period {dt_s} s is not a whole number of the hardware loop's "
                                f"{self.loop_period_s} s ticks")  # fmt: skip
        return ticks

    def close(self) -> None:
        """Stop the stimulator and release both devices (safe to call twice)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.stimulator.close()
        except Exception as error:
            if getattr(error, "stop_unconfirmed", False):
                raise UnconfirmedStop(f"stimulator: {first_line(error)}") from error
            raise
        finally:
            try:
                self.angle_source.close()
            finally:
                self.collector.release()

    # --- safety --------------------------------------------------------------------------------------------
    def stop(self) -> None:
        """Stop stimulation; a failed stop is ignored only when the driver reports the device stopped (e.g. a port
        lost after an acknowledged stop); the episode is over, so automatic garbage collection is back on.

        Raises:
            UnconfirmedStop: the stop failed and the device may still stimulate (not acknowledged, or any other
                error while the driver does not report ``stop_confirmed``).
        """
        try:
            self.stimulator.stop()
        except Exception as error:  # a stop that was not proven must reach the operator, whatever raised
            if getattr(error, "stop_unconfirmed", False):
                raise UnconfirmedStop(f"stimulator: {first_line(error)}") from error
            if not getattr(self.stimulator, "stop_confirmed", False):
                raise UnconfirmedStop(f"stimulator: the stop failed ({first_line(error)}); stimulation may still be "
                                      f"on: {EMERGENCY_SWITCH}") from error  # fmt: skip
        finally:
            self.current_ma = np.zeros(len(self.channel_names))
            self.applied = np.zeros(len(self.channel_names))
            self.pulse_width_us = np.zeros(len(self.channel_names))
            self.delivered = np.zeros(len(self.channel_names))
            self.collector.release()

    def _guarded(self, call, *args):  # type: ignore[no-untyped-def]
        try:
            return call(*args)
        except Exception as error:
            self.stop()
            if isinstance(error, HardwareError):
                raise
            raise HardwareError(f"stimulator: {first_line(error)}") from error

    def _check_operator(self) -> None:
        if self.stop_event.is_set():
            self.stop()
            raise OperatorStop("stopped by the operator; stimulation is off")

    def _await_reading_after(self, time_s: float, timeout_s: float = 1.0) -> None:
        """Wait (at most ``timeout_s`` s) for a sample taken after ``time_s``: the reader thread was held up too
        while the collection ran, and the first tick must not find that stale sample."""
        deadline_s = self.clock.now() + timeout_s
        while self.clock.now() < deadline_s:
            sample = self._newest()  # a reader that failed stops stimulation and raises HardwareError
            if sample is not None and sample.time_s >= time_s:
                return
            self.clock.sleep(READING_POLL_S)

    def _newest(self) -> AngleSample | None:
        try:
            return self.angle_source.latest()
        except Exception as error:
            self.stop()
            raise HardwareError(f"angle sensor: {first_line(error)}") from error

    def _fresh_sample(self, late_s: float = 0.0) -> AngleSample:
        """The newest angle sample, checked; ``late_s``: how late this tick woke (s). After a tick at least
        ``LATE_TICK_S`` late, a stale sample gets ``grace_s(late_s)`` to be replaced before the check; the lateness is
        named in a stale stop, so that a stalled host can be told from a starved sensor."""
        sample = self._newest()
        now = self.clock.now()
        if late_s >= LATE_TICK_S and (sample is None or now - sample.time_s > self.max_sample_age_s):
            self.grace_uses += 1
            if sample is not None:  # the stale one counts: how close the loop came to a stop
                self.max_sample_age_seen_s = max(self.max_sample_age_seen_s, now - sample.time_s)
            self._await_reading_after(-math.inf if sample is None else math.nextafter(sample.time_s, math.inf),
                                      timeout_s=grace_s(late_s))  # fmt: skip
            sample = self._newest()
            now = self.clock.now()
        if sample is None or now - sample.time_s > self.max_sample_age_s:
            self.stop()
            age = "no reading yet" if sample is None else f"newest reading is {now - sample.time_s:.3f} s old"
            raise StaleSensorError(
                f"angle sensor: {age} (limit {self.max_sample_age_s} s; this tick woke {1e3 * late_s:.0f} ms late, "
                f"{self.angle_source.timeouts} sensor read(s) timed out so far; {reader_summary(self.angle_source)});"
                " stimulation stopped"
            )
        self.max_sample_age_seen_s = max(self.max_sample_age_seen_s, now - sample.time_s)
        if not math.isfinite(sample.angle_deg):
            self.stop()
            raise HardwareError(f"angle sensor: non-finite angle {sample.angle_deg}; stimulation stopped")
        return sample

    # --- measurement ---------------------------------------------------------------------------------------
    def _update_velocity(self, previous: AngleSample | None, sample: AngleSample) -> None:
        if previous is None or sample.time_s <= previous.time_s:
            return  # the same sample again: keep the filtered velocity
        self._velocity_deg_s = filtered_velocity(self._velocity_deg_s, previous.angle_deg, sample.angle_deg,
                                                 sample.time_s - previous.time_s)  # fmt: skip

    def _measurement(self) -> Measurement:
        assert self.sample is not None
        unknown = np.full(len(self.muscle_names), np.nan)
        return Measurement(
            time_s=self.clock.deadline_elapsed_s(),
            values=np.array([self.sample.angle_deg, self._velocity_deg_s]),
            activation=unknown,
            fitness=unknown.copy(),
            muscle_force_n=unknown.copy(),
            current_ma=self.current_ma.copy(),
            sensor_raw=dict(self.sample.raw),
            applied=self.applied.copy(),
            pulse_width_us=self.pulse_width_us.copy(),
            delivered=self.delivered.copy(),
        )

    def timing(self) -> JitterStats:
        """Loop jitter and overruns since the last reset."""
        return self.clock.stats()

    def sensing_stats(self) -> dict[str, float | int]:
        """The angle's health since the last reset: the oldest sample a tick found (ms, before any grace), the
        sensor reads that timed out and were retried (since the source started), the ticks that waited out a host
        pause, the collections that ran, and the reader's own diagnostics."""
        pauses = self.collector.pauses
        return {
            "angle_age_max_ms": 1e3 * self.max_sample_age_seen_s,
            "angle_timeouts": int(self.angle_source.timeouts),
            "angle_grace_uses": self.grace_uses,
            "gc_collections": pauses.collections,
            "gc_pause_max_ms": 1e3 * pauses.longest_s,
            **self.angle_source.reader_stats(),
        }


def grace_s(late_s: float) -> float:
    """How long (s) a tick that woke ``late_s`` late waits for a new angle: ``STALL_GRACE_S`` + the lateness, at most
    ``MAX_STALL_GRACE_S`` of it."""
    return STALL_GRACE_S + min(max(late_s, 0.0), MAX_STALL_GRACE_S)


def reader_summary(source: AngleSource) -> str:
    """The reader's diagnostics as ``name=value`` words, for a stale stop's message."""
    return "reader: " + ", ".join(f"{name}={value:.0f}" for name, value in source.reader_stats().items())


def whole_ticks(period_s: float, loop_period_s: float) -> int | None:
    """How many hardware-loop ticks of ``loop_period_s`` s make a control period of ``period_s`` s; None when it is
    not a whole number of them (at least one)."""
    ticks = round(period_s / loop_period_s)
    return ticks if ticks >= 1 and math.isclose(period_s, ticks * loop_period_s, rel_tol=1e-6) else None


def first_line(error: BaseException) -> str:
    """The first line of an error's message (its type's name if empty), for one-line user messages."""
    text = str(error).strip().splitlines()
    return text[0] if text else type(error).__name__
