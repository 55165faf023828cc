"""The device model: what a stimulator delivers for a normalised intensity (pure; one function for every path).

The hardware drivers (``fesrl.stim.stimulator``) and the simulation (``fesrl.envs.stimulation``) call
``stimulus_pulses``, so the delivered command is computed once, by one piece of code. A channel's range
(``CurrentRange``: motor threshold ``current_min_ma``, tolerated ``current_max_ma``, both at ``pulse_width_us``)
spans the charge per pulse ``q_min = current_min_ma * pulse_width_us`` .. ``q_max = current_max_ma *
pulse_width_us``; an intensity ``u`` in ``[off_below, 1]`` asks for ``q = q_min + u * (q_max - q_min)``, and the
modulation says how the device makes it (``docs/device_model.md``):

- ``current``: the current ``current_min_ma + u * (current_max_ma - current_min_ma)`` rounded *down* to the device's
  current step, at the range's pulse width (RehaStim 1 at 10-40 mA: 16 currents);
- ``pulse_width``: the current fixed at ``current_max_ma`` (on the device's grid), the pulse width ``q / current``
  rounded down to the device's pulse-width step (1 us: 10-40 mA at 300 us gives 75-300 us, 226 widths);
- ``charge``: the current as ``current`` gives it, the pulse width ``q / current`` rounded down: the finest
  charge steps (current and pulse width both move).

Whatever the modulation: an intensity under ``off_below`` (or non-finite, or not above 0) is off, 0 mA and 0 us;
above 1 counts as 1; the charge never exceeds the asked ``q`` (rounding is always down), so never ``q_max``; the
current never exceeds ``current_max_ma`` nor the device's maximum; the pulse width stays within the device's range.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from fesrl.stim.current import CurrentRange, DeviceCurrentLimits

MODULATIONS = ("current", "pulse_width", "charge")
"""What the intensity modulates (``stimulator.modulation``)."""
_ROUNDING_TOLERANCE = 1e-9
"""Slack before rounding down, so that e.g. ``10 + 0.5 * 30`` computed as 24.999999999 still gives 25 mA."""


@dataclass(frozen=True)
class Pulses:
    """What each channel delivers: current (mA) and pulse width (us), both 0 where the channel is off.

    Attributes:
        current_ma: per channel, shape ``(channels,)``.
        pulse_width_us: per channel, shape ``(channels,)``.
    """

    current_ma: np.ndarray
    pulse_width_us: np.ndarray

    @property
    def charge_uc(self) -> np.ndarray:
        """Charge per phase of each channel (uC = mA x us / 1000)."""
        return self.current_ma * self.pulse_width_us / 1000.0


def check_modulation(modulation: str) -> str:
    """``modulation`` if it is one of ``MODULATIONS``, else ``ValueError`` naming it."""
    if modulation not in MODULATIONS:
        raise ValueError(f"modulation={modulation!r} is not one of {', '.join(MODULATIONS)}")
    return modulation


def floor_to_step(values: np.ndarray, step: float, tolerance: float = _ROUNDING_TOLERANCE) -> np.ndarray:
    """``values`` rounded down to multiples of ``step`` (``step`` 0: unchanged), ``tolerance`` steps of slack."""
    if step <= 0:
        return values
    return np.floor(values / step + tolerance) * step


def stimulus_pulses(
    intensity: object,
    current_ranges: Sequence[CurrentRange],
    device: DeviceCurrentLimits,
    modulation: str = "current",
    off_below: float = 0.0,
) -> Pulses:
    """The pulses a device delivers for normalised intensities (see the module docstring).

    Args:
        intensity: one value per channel (array-like, shape ``(channels,)``), normally the ``SafetyGate`` output.
            Non-finite and non-positive values, and values under ``off_below``, are off; values above 1 count as 1.
        current_ranges: one per channel, in the same order; each within ``device``'s limits.
        device: the stimulator's resolution and limits (``fesrl.stim.current.DEVICES``).
        modulation: one of ``MODULATIONS``.
        off_below: intensities under it are off (``fesrl.stim.limits.OFF_BELOW`` on every path).

    Raises:
        ValueError: wrong number of values, a range outside the device's limits, an unknown modulation.
    """
    check_modulation(modulation)
    for current_range in current_ranges:
        current_range.check(device)
    values = np.array(intensity, dtype=np.float64).reshape(-1)
    if values.shape != (len(current_ranges),):
        raise ValueError(f"{values.size} intensities for {len(current_ranges)} channels")
    return ChannelGrid(current_ranges, device, modulation).pulses(values, off_below)


class _Channel(NamedTuple):
    """One channel's constants (mA, mA, us, mA, mA): its range's bottom, span and pulse width, the highest current on
    the device's grid within the range's top and the device's maximum, and the range's top."""

    lo: float
    span: float
    width: float
    ceiling: float
    hi: float


class ChannelGrid:
    """``stimulus_pulses`` for fixed channels, device and modulation, with the per-channel constants built once (the
    simulation's hot path: a few channels, so plain floats per channel rather than array operations); ``pulses``
    takes one float intensity per channel and does not check it."""

    def __init__(self, current_ranges: Sequence[CurrentRange], device: DeviceCurrentLimits, modulation: str) -> None:
        self.current_ranges, self.device, self.modulation = tuple(current_ranges), device, check_modulation(modulation)
        self._channels = tuple(
            _Channel(
                lo=float(c.current_min_ma),
                span=float(c.current_max_ma) - float(c.current_min_ma),
                width=float(c.pulse_width_us),
                ceiling=_floor(min(float(c.current_max_ma), float(device.max_current_ma)),
                               float(device.current_step_ma), 0.0),
                hi=float(c.current_max_ma),
            )
            for c in self.current_ranges
        )
        self._current_step = float(device.current_step_ma)
        self._width_step = float(device.pulse_width_step_us)
        self._width_low, self._width_high = float(device.min_pulse_width_us), float(device.max_pulse_width_us)

    def pulses(self, values: np.ndarray, off_below: float) -> Pulses:
        """The pulses for ``values`` (one float per channel); see ``stimulus_pulses``."""
        currents, widths = self.pulse_lists(values.tolist(), off_below)
        return Pulses(np.array(currents), np.array(widths))

    def pulse_lists(self, values: Sequence[float], off_below: float) -> tuple[list[float], list[float]]:
        """``pulses`` as two lists, currents (mA) and pulse widths (us)."""
        currents, widths = [], []
        for value, (lo, span, width, ceiling, _) in zip(values, self._channels, strict=True):
            current, pulse_width = self._channel_pulse(value, off_below, lo, span, width, ceiling)
            currents.append(current)
            widths.append(pulse_width)
        return currents, widths

    def _channel_pulse(self, value: float, off_below: float, lo: float, span: float, width: float,
                       ceiling: float) -> tuple[float, float]:  # fmt: skip
        """``(mA, us)`` of one channel (module docstring), ``(0, 0)`` when off."""
        if not (math.isfinite(value) and value > 0.0 and value >= off_below):
            return 0.0, 0.0
        asked_current = lo + min(value, 1.0) * span
        if self.modulation == "pulse_width":
            current = ceiling
        else:
            current = min(max(_floor(asked_current, self._current_step), 0.0), ceiling)
        if self.modulation == "current":
            pulse_width = width
        else:
            asked_charge = asked_current * width  # mA x us
            exact = asked_charge / current if current > 0 else 0.0
            pulse_width = min(max(_floor(exact, self._width_step), self._width_low), self._width_high)
            # At the device's shortest pulse the charge may exceed the ask: then the current comes down instead.
            if pulse_width * current > asked_charge + _ROUNDING_TOLERANCE:
                current = _floor(asked_charge / pulse_width, self._current_step)
        if current > 0 and pulse_width > 0:
            return current, pulse_width
        return 0.0, 0.0

    def delivered_intensity(self, pulses: Pulses) -> np.ndarray:
        """``delivered_intensity`` for these channels (float64, shape ``(channels,)``)."""
        out = []
        for current, pulse_width, (lo, _, width, _, hi) in zip(
            pulses.current_ma.tolist(), pulses.pulse_width_us.tolist(), self._channels, strict=True
        ):
            out.append(_charge_fraction(current * pulse_width, lo * width, hi * width))
        return np.array(out)


def _floor(value: float, step: float, tolerance: float = _ROUNDING_TOLERANCE) -> float:
    """``floor_to_step`` of one float."""
    if step <= 0:
        return value
    return math.floor(value / step + tolerance) * step


def _charge_fraction(charge: float, q_min: float, q_max: float) -> float:
    """``(charge - q_min) / (q_max - q_min)`` in [0, 1]; 0 for no charge (off)."""
    if charge <= 0:
        return 0.0
    return min(max((charge - q_min) / (q_max - q_min if q_max > q_min else 1.0), 0.0), 1.0)


def charge_intensity(pulses: Pulses, current_min_ma: np.ndarray, current_max_ma: np.ndarray,
                     pulse_width_us: np.ndarray) -> np.ndarray:
    """The normalised intensity whose asked charge the pulses deliver: ``(q - q_min) / (q_max - q_min)`` with
    ``q = current x pulse width`` (mA x us) and the range's ``q_min``, ``q_max``, in [0, 1]; 0 where a channel is
    off."""
    q_min, q_max = current_min_ma * pulse_width_us, current_max_ma * pulse_width_us
    charge = pulses.current_ma * pulses.pulse_width_us
    return np.array([_charge_fraction(*q) for q in zip(charge.tolist(), q_min.tolist(), q_max.tolist(), strict=True)])


def delivered_intensity(pulses: Pulses, current_ranges: Sequence[CurrentRange]) -> np.ndarray:
    """What the device delivered, as a normalised intensity of each channel's range (shape ``(channels,)``): the
    intensity whose asked charge (module docstring) the delivered pulses carry, so that rounding down, the floor and
    the off rule show. An ideal device under ``current`` or ``charge`` modulation delivers the intensity asked; 0 for
    a channel that is off and for one at its floor ``current_min_ma``. What a learner is trained on
    (``Transition.action``)."""
    lo = np.array([c.current_min_ma for c in current_ranges], dtype=np.float64)
    hi = np.array([c.current_max_ma for c in current_ranges], dtype=np.float64)
    width = np.array([c.pulse_width_us for c in current_ranges], dtype=np.float64)
    return charge_intensity(pulses, lo, hi, width)

def intensity_to_current_ma(
    intensity: object, current_ranges: Sequence[CurrentRange], device: DeviceCurrentLimits, off_below: float = 0.0
) -> np.ndarray:
    """Integer current per channel under ``current`` modulation (mA, shape ``(channels,)``): 0 under ``off_below``,
    else ``current_min_ma + intensity * (current_max_ma - current_min_ma)`` rounded down to the device's step, at
    most ``current_max_ma`` and the device's maximum (``stimulus_pulses``; for a device with integer steps)."""
    return stimulus_pulses(intensity, current_ranges, device, "current", off_below).current_ma.astype(np.int64)

