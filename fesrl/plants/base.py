"""The Plant protocol: whatever the stimulation acts on, a simulated limb or a person through a stimulator."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass(slots=True)
class Measurement:
    """What a plant reports after a control period.

    Attributes:
        time_s: plant time at the measurement, in s since reset.
        values: measured quantities in physical units, in the order of ``Plant.measurement_names``
            (arm: elbow angle in deg, velocity in deg/s; cycling: crank angle in deg, cadence in RPM).
        activation: per-muscle activation in [0, 1] (fraction of the muscle's maximal isometric force being
            driven, before fatigue), shape ``(muscles,)``; NaN where unknown (hardware).
        fitness: per-muscle fitness in [0, 1] (fraction of active force still available); NaN where unknown.
        muscle_force_n: per-muscle tension in N (active + passive), NaN where unknown.
        current_ma: hardware only: the current each channel delivered during the period (mA), ``(channels,)``;
            ``None`` in simulation.
        sensor_raw: hardware only: the raw sensor readings behind ``values`` (e.g. IMU quaternion components), by
            name; empty in simulation.
        applied: hardware only: the normalised intensity each channel delivered (after the driver's limits; what the
            env logs as applied), ``(channels,)``; ``None`` in simulation (the gate's output is what was applied).
        pulse_width_us: hardware only: the pulse width each channel delivered (us, 0 where off), ``(channels,)``.
        delivered: hardware only: the delivered pulses as a normalised intensity of each channel's range
            (``fesrl.stim.pulses.delivered_intensity``), ``(channels,)``.
    """

    time_s: float
    values: np.ndarray
    activation: np.ndarray
    fitness: np.ndarray
    muscle_force_n: np.ndarray
    current_ma: np.ndarray | None = None
    sensor_raw: dict[str, float] = field(default_factory=dict)
    applied: np.ndarray | None = None
    pulse_width_us: np.ndarray | None = None
    delivered: np.ndarray | None = None


class Plant(Protocol):
    """A limb driven by stimulation, advanced one control period at a time."""

    channel_names: tuple[str, ...]
    """Stimulation channels, in the order of the stimulation vector."""
    channel_muscles: tuple[tuple[str, ...], ...]
    """For each channel, the muscles it stimulates (names from ``muscle_names``)."""
    muscle_names: tuple[str, ...]
    """Muscles reported in ``Measurement`` arrays."""
    measurement_names: tuple[str, ...]
    """Names (with units) of ``Measurement.values``."""

    def reset(self, rng: np.random.Generator, randomize: bool, target: float | None = None) -> Measurement:
        """Start again: a random initial state drawn from ``rng`` if ``randomize``, else the rested default state.

        ``target`` is the trajectory's first target; a plant may start a test there (the crank at the first
        cadence, as if a motor had brought it up to speed).
        """

    def apply(self, stimulation: np.ndarray, dt_s: float) -> Measurement:
        """Hold ``stimulation`` (normalised, already through the safety gate) for ``dt_s`` s and measure."""

    def close(self) -> None:
        """Release resources (and, on hardware, stop the stimulator)."""
