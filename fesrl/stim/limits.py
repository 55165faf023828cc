"""The stimulation safety gate: the one place every stimulation command passes, in simulation and on hardware.

Whatever a controller outputs (NaN, inf, negative, huge, wrong shape), what leaves the gate is finite, within
``[0, max_intensity]`` per channel and, when a slew limit is set, changes by at most ``max_slew_per_s * dt_s`` per
step. Non-finite values become 0 (no stimulation), never the maximum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StimulationLimits:
    """Configured limits in normalised intensity units (1 = the channel's configured maximum current).

    Attributes:
        max_intensity: ceiling per channel (one value for all channels, or one per channel), in (0, 1].
        max_slew_per_s: largest change of intensity per second, or ``None`` for no slew limit. Rising and falling
            are both limited, except that a stop (all zero) is never delayed: see ``SafetyGate.apply``.
    """

    max_intensity: float | tuple[float, ...] = 1.0
    max_slew_per_s: float | None = None

    def __post_init__(self) -> None:
        ceilings = self.max_intensity if isinstance(self.max_intensity, tuple) else (self.max_intensity,)
        for value in ceilings:
            if not (math.isfinite(value) and 0.0 < value <= 1.0):
                raise ValueError(f"max_intensity must be in (0, 1], got {value}")
        if self.max_slew_per_s is not None and not (math.isfinite(self.max_slew_per_s) and self.max_slew_per_s > 0):
            raise ValueError(f"max_slew_per_s must be > 0 or None, got {self.max_slew_per_s}")

    def ceilings(self, n_channels: int) -> np.ndarray:
        """Ceiling per channel, shape ``(n_channels,)``."""
        if isinstance(self.max_intensity, tuple):
            if len(self.max_intensity) != n_channels:
                raise ValueError(f"max_intensity has {len(self.max_intensity)} entries for {n_channels} channels")
            return np.asarray(self.max_intensity, dtype=np.float64)
        return np.full(n_channels, float(self.max_intensity))


def clamp_intensity(requested: object, ceilings: np.ndarray) -> np.ndarray:
    """Pure part of the gate: finite, in ``[0, ceiling]``, shape of ``ceilings``.

    Args:
        requested: anything array-like; a scalar is broadcast to every channel. Non-numeric or wrongly shaped input
            gives zero stimulation on every channel.
        ceilings: per-channel maxima, shape ``(channels,)``.
    """
    if isinstance(requested, np.ndarray) and requested.shape == ceilings.shape:
        values = requested.astype(np.float64)  # the common case, a controller's array: skip the checks below
    else:
        try:
            values = np.asarray(requested, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            return np.zeros_like(ceilings)
        if values.size == 1:
            values = np.full(ceilings.shape, values[0])
        if values.shape != ceilings.shape:
            return np.zeros_like(ceilings)
    values[~np.isfinite(values)] = 0.0
    return np.minimum(np.maximum(values, 0.0, out=values), ceilings, out=values)


class SafetyGate:
    """Stateful gate for one stimulator: clamps every command and applies the optional slew limit."""

    def __init__(self, n_channels: int, limits: StimulationLimits | None = None) -> None:
        self.limits = limits or StimulationLimits()
        self.n_channels = n_channels
        self.ceilings = self.limits.ceilings(n_channels)
        self._last = np.zeros(n_channels)

    def reset(self) -> None:
        """Forget the last command (the stimulator is off)."""
        self._last = np.zeros(self.n_channels)

    def apply(self, requested: object, dt_s: float) -> np.ndarray:
        """Safe intensities for a request, given ``dt_s`` s since the last command.

        A request of all zeros (a stop) goes through at once, slew limit or not: stopping is always safe.
        """
        safe = clamp_intensity(requested, self.ceilings)
        slew = self.limits.max_slew_per_s
        if slew is not None and np.any(safe > 0.0):
            step = slew * max(float(dt_s), 0.0) if math.isfinite(dt_s) else 0.0
            safe = np.clip(safe, self._last - step, self._last + step)
            safe = np.clip(safe, 0.0, self.ceilings)
        self._last = safe
        return safe.copy()  # callers may keep or change what they get; the gate's memory stays its own
