"""What lies between a simulated person and the controller: IMU angle noise and bias drift, a delay before the
stimulation acts, and a slow drift of its efficacy over the session (electrode and skin changes). In the arm the
angle is read as the hardware loop reads it, at every 20 ms tick of a control period, and the velocity the controller
sees is estimated from those readings by the same filter as on a person (``filtered_velocity``), not the model's own.

Pure numpy; ``FesEnv`` applies it in the arm scenarios when the person's ``sensing`` settings are not all zero
(``fesrl.plants.person.Person.sensing``; the nominal person's are, so its numbers are untouched). Sources of the
ranges a population draws from: docs/population.md.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

GAIN_LIMITS = (0.5, 1.5)
"""Bounds of the efficacy factor a drift can reach (a session changing the response by more is not one session)."""
VELOCITY_FILTER_S = 0.05
"""Time constant of the angular-velocity estimate from IMU angles (s): a first-order low-pass of finite differences,
on a person (``fesrl.plants.hardware``) and for a simulated person alike. IMU angles differentiated at 50 Hz are
noisy; 50 ms keeps the filter well inside the elbow's FES bandwidth (activation T_a = 0.26 s)."""
READING_TICK_S = 0.02
"""How often the hardware loop reads the angle (s): ``scenario.loop_period_s``'s default, 50 Hz."""


def filtered_velocity(velocity_deg_s: float, previous_deg: float, angle_deg: float, dt_s: float,
                      filter_s: float = VELOCITY_FILTER_S) -> float:  # fmt: skip
    """The velocity estimate after a new angle reading ``dt_s`` s after the previous one (deg/s): the finite
    difference, low-passed with time constant ``filter_s``; unchanged when no time passed."""
    if dt_s <= 0.0:
        return velocity_deg_s
    raw = (angle_deg - previous_deg) / dt_s
    return velocity_deg_s + (1.0 - math.exp(-dt_s / filter_s)) * (raw - velocity_deg_s)


@dataclass(frozen=True)
class SensingSettings:
    """Sensing and actuation imperfections of one person's session.

    Attributes:
        angle_noise_deg: RMS of white noise on the measured elbow angle (deg); IMU angles: 0.5-2 deg.
        bias_drift_deg_per_sqrt_s: random-walk bias on the angle: its standard deviation after t seconds is this
            times ``sqrt(t)`` (deg per sqrt(s)).
        delay_s: time between a stimulation command and its effect on the muscles, in s (electromechanical delay
            plus sensing and transport latency); any value, not only whole control periods.
        gain_drift_per_min: the stimulation's efficacy changes by this fraction per minute of stimulation
            (``1 + drift * t / 60``, ``t`` the seconds stimulated so far, within ``GAIN_LIMITS``; ``DriftClock``).
    """

    angle_noise_deg: float = 0.0
    bias_drift_deg_per_sqrt_s: float = 0.0
    delay_s: float = 0.0
    gain_drift_per_min: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.angle_noise_deg <= 10.0:
            raise ValueError(f"angle_noise_deg must be in [0, 10] deg, got {self.angle_noise_deg}")
        if not 0.0 <= self.bias_drift_deg_per_sqrt_s <= 1.0:
            raise ValueError(f"bias_drift_deg_per_sqrt_s must be in [0, 1], got {self.bias_drift_deg_per_sqrt_s}")
        if isinstance(self.delay_s, bool) or not 0.0 <= self.delay_s <= 0.5:
            raise ValueError(f"delay_s must be in [0, 0.5] s, got {self.delay_s!r}")
        if not -0.2 <= self.gain_drift_per_min <= 0.2:
            raise ValueError(f"gain_drift_per_min must be in [-0.2, 0.2], got {self.gain_drift_per_min}")

    @property
    def active(self) -> bool:
        """Whether any imperfection is on (all zero: the env is the plant itself)."""
        return bool(self.angle_noise_deg or self.bias_drift_deg_per_sqrt_s or self.delay_s
                    or self.gain_drift_per_min)  # fmt: skip


@dataclass
class DriftClock:
    """The efficacy drift's clock: seconds with any channel stimulated so far. An episode's own (``Sensing``'s
    default, from 0 at each reset) or a session's, shared by its episodes (a simulated session's person), as the
    emulated person counts it over the whole session (``fesrl.emulator.command``)."""

    stimulated_s: float = 0.0


def efficacy_gain(time_s: float, gain_drift_per_min: float) -> float:
    """The stimulation's efficacy factor ``time_s`` into an episode (1 at its start), within ``GAIN_LIMITS``."""
    return float(min(max(1.0 + gain_drift_per_min * time_s / 60.0, GAIN_LIMITS[0]), GAIN_LIMITS[1]))


class Sensing:
    """One episode's imperfections: the stimulation in flight (``delay_s``) and the angle's bias.

    A delay of ``n`` whole control periods plus a fraction ``f`` of one (``f`` rounded to ``resolution_s``, the
    plant's physics step) means that in each period the muscles get the command of ``n + 1`` periods ago for ``f``
    seconds, then the command of ``n`` periods ago for the rest.

    Args:
        settings: the person's ``SensingSettings``.
        channels: stimulation channels.
        dt_s: control period (s).
        resolution_s: the shortest segment of a period the plant can apply (s): its physics step.
    """

    def __init__(self, settings: SensingSettings, channels: int, dt_s: float, resolution_s: float = 0.002,
                 tick_s: float = READING_TICK_S, clock: DriftClock | None = None) -> None:  # fmt: skip
        self.settings, self.channels, self.dt_s = settings, channels, dt_s
        self.clock = clock or DriftClock()
        """The drift's clock; a session's is shared and never reset here."""
        self._own_clock = clock is None
        self.ticks = max(1, round(dt_s / tick_s))
        """Angle readings per control period (the hardware loop's ticks)."""
        whole = math.floor(settings.delay_s / dt_s + 1e-9)
        fraction = round((settings.delay_s - whole * dt_s) / resolution_s) * resolution_s
        if fraction >= dt_s - 1e-12:
            whole, fraction = whole + 1, 0.0
        self.whole_periods, self.fraction_s = whole, fraction
        self._queue: deque[np.ndarray] = deque()
        self._bias_deg = 0.0
        self._reading: tuple[float, float] | None = None  # (time s, sensed angle deg) of the last reading
        self._true: tuple[float, float] | None = None  # (time s, true angle deg) at the last period's end
        self._velocity_deg_s = 0.0

    def reset(self) -> None:
        """A new episode: nothing in flight, no bias, no reading yet; an episode's own drift clock restarts."""
        if self._own_clock:
            self.clock.stimulated_s = 0.0
        self._queue = deque(np.zeros(self.channels) for _ in range(self.whole_periods + 1))
        self._bias_deg = 0.0
        self._reading, self._true, self._velocity_deg_s = None, None, 0.0

    def deliver(self, applied: np.ndarray) -> list[tuple[np.ndarray, float]]:
        """What reaches the muscles this period, as ``(intensity, seconds)`` segments summing to ``dt_s``: the
        commands of ``delay_s`` ago, times the efficacy after the clock's stimulated seconds, within [0, 1]; a
        period with any channel on advances the clock by ``dt_s``."""
        applied = np.asarray(applied, dtype=np.float64)
        self._queue.append(applied)
        older = self._queue.popleft()  # n + 1 periods ago
        newer = self._queue[0]  # n periods ago (``applied`` itself when n = 0)
        segments = [(older, self.fraction_s), (newer, self.dt_s - self.fraction_s)]
        drift = self.settings.gain_drift_per_min
        gain = efficacy_gain(self.clock.stimulated_s, drift) if drift else None
        if np.any(applied > 0.0):
            self.clock.stimulated_s += self.dt_s
        return [(u if gain is None else np.clip(u * gain, 0.0, 1.0), s) for u, s in segments if s > 0.0]

    def read_arm(self, values: np.ndarray, samples: list[tuple[float, float]], time_s: float,
                 rng: np.random.Generator) -> np.ndarray:  # fmt: skip
        """The arm's measurement as the hardware loop makes it: the angle read at each of the period's ``ticks``
        (the true angle at the tick, from ``samples``, the plant's ``(time s, angle deg)`` within the period, plus
        the reading's noise and the bias's random walk), the velocity from those readings (``filtered_velocity``), and
        ``[angle, velocity]`` of the last one; ``values`` is the plant's ``[angle, velocity]`` at ``time_s``, the
        period's end. At an episode's start (no reading yet) the angle is read once and the velocity is 0, as a person's
        plant starts it."""
        sensed = np.array(values, dtype=np.float64)
        if self._true is None:  # the first reading of the episode
            angle = self._read(float(values[0]), self.dt_s, rng)
            self._reading, self._true, self._velocity_deg_s = (time_s, angle), (time_s, float(values[0])), 0.0
            sensed[0], sensed[1] = angle, 0.0
            return sensed
        start_s = self._true[0]
        times = [self._true[0], *(t for t, _ in samples), time_s]
        angles = [self._true[1], *(a for _, a in samples), float(values[0])]
        tick_s = (time_s - start_s) / self.ticks
        for k in range(1, self.ticks + 1):
            tick = start_s + k * tick_s
            angle = self._read(float(np.interp(tick, times, angles)), tick_s, rng)
            assert self._reading is not None
            self._velocity_deg_s = filtered_velocity(self._velocity_deg_s, self._reading[1], angle,
                                                     tick - self._reading[0])  # fmt: skip
            self._reading = (tick, angle)
        self._true = (time_s, float(values[0]))
        sensed[0], sensed[1] = self._reading[1], self._velocity_deg_s
        return sensed

    def _read(self, angle_deg: float, seconds: float, rng: np.random.Generator) -> float:
        """One reading: the bias takes a random-walk step of ``seconds`` (the time since the last reading), then the
        noise; draws from ``rng`` only for the imperfections that are on."""
        s = self.settings
        if s.bias_drift_deg_per_sqrt_s:
            self._bias_deg += s.bias_drift_deg_per_sqrt_s * math.sqrt(seconds) * float(rng.standard_normal())
        noise = s.angle_noise_deg * float(rng.standard_normal()) if s.angle_noise_deg else 0.0
        return angle_deg + (self._bias_deg + noise)

    def sense(self, values: np.ndarray, index: int, rng: np.random.Generator) -> np.ndarray:
        """``values`` with the noisy, biased reading of entry ``index`` (the angle, deg); the bias takes one
        random-walk step of ``dt_s``. Draws from ``rng`` only for the imperfections that are on."""
        s = self.settings
        if not (s.angle_noise_deg or s.bias_drift_deg_per_sqrt_s):
            return values
        sensed = np.array(values, dtype=np.float64)
        sensed[index] = self._read(float(sensed[index]), self.dt_s, rng)
        return sensed
