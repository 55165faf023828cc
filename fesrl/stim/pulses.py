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

from collections.abc import Sequence
from dataclasses import dataclass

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


class ChannelGrid:
    """``stimulus_pulses`` for fixed channels, device and modulation, with the per-channel arrays built once (the
    simulation's hot path); ``pulses`` takes a float array of one intensity per channel and does not check it."""

    def __init__(self, current_ranges: Sequence[CurrentRange], device: DeviceCurrentLimits, modulation: str) -> None:
        self.current_ranges, self.device, self.modulation = tuple(current_ranges), device, check_modulation(modulation)
        self._lo = np.array([c.current_min_ma for c in current_ranges], dtype=np.float64)
        self._span = np.array([c.current_max_ma for c in current_ranges], dtype=np.float64) - self._lo
        self._width = np.array([c.pulse_width_us for c in current_ranges], dtype=np.float64)
        top = np.minimum(self._lo + self._span, device.max_current_ma)
        self._ceiling = floor_to_step(top, device.current_step_ma, tolerance=0.0)  # never above the range's top

    def pulses(self, values: np.ndarray, off_below: float) -> Pulses:
        """The pulses for ``values`` (float64, shape ``(channels,)``); see ``stimulus_pulses``."""
        device = self.device
        on = np.isfinite(values) & (values > 0.0) & (values >= off_below)
        u = np.where(on, np.minimum(values, 1.0), 0.0)
        asked_current = self._lo + u * self._span
        if self.modulation == "pulse_width":
            current = self._ceiling
        else:
            current = np.clip(floor_to_step(asked_current, device.current_step_ma), 0.0, self._ceiling)
        if self.modulation == "current":
            pulse_width = self._width
        else:
            asked_charge = asked_current * self._width  # mA x us
            exact = np.divide(asked_charge, current, out=np.zeros_like(current), where=current > 0)
            pulse_width = floor_to_step(exact, device.pulse_width_step_us)
            pulse_width = np.clip(pulse_width, device.min_pulse_width_us, device.max_pulse_width_us)
            # At the device's shortest pulse the charge may exceed the ask: then the current comes down instead.
            over = pulse_width * current > asked_charge + _ROUNDING_TOLERANCE
            if np.any(over):
                lower = floor_to_step(asked_charge / pulse_width, device.current_step_ma)
                current = np.where(over, lower, current)
        live = on & (current > 0) & (pulse_width > 0)
        return Pulses(np.where(live, current, 0.0), np.where(live, pulse_width, 0.0))

    def delivered_intensity(self, pulses: Pulses) -> np.ndarray:
        """``delivered_intensity`` for these channels (float64, shape ``(channels,)``)."""
        return charge_intensity(pulses, self._lo, self._lo + self._span, self._width)


def charge_intensity(pulses: Pulses, current_min_ma: np.ndarray, current_max_ma: np.ndarray,
                     pulse_width_us: np.ndarray) -> np.ndarray:
    """The normalised intensity whose asked charge the pulses deliver: ``(q - q_min) / (q_max - q_min)`` with
    ``q = current x pulse width`` (mA x us) and the range's ``q_min``, ``q_max``, in [0, 1]; 0 where a channel is
    off."""
    q_min, q_max = current_min_ma * pulse_width_us, current_max_ma * pulse_width_us
    charge = pulses.current_ma * pulses.pulse_width_us
    span = np.where(q_max > q_min, q_max - q_min, 1.0)
    return np.where(charge > 0, np.clip((charge - q_min) / span, 0.0, 1.0), 0.0)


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

