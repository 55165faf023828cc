"""The stimulator inside the simulation: the device model between the env's safety gate and a simulated person.

Each control period the gate's intensity goes through the same device model the hardware drivers use
(``fesrl.stim.pulses``: modulation, current and pulse-width steps, floor, off rule, ceiling) to the pulses a device
would deliver (mA, us), and those become the intensity of the person's recruitment curves with the same strength
(``fesrl.physiology.strength_duration``, the person's reference channel and chronaxie). The slew limit is the
gate's, as on hardware; the device takes one command per control period, as the 50 Hz hardware loop re-sends the
held one (``docs/device_model.md``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fesrl.physiology.strength_duration import StimulusReference, channel_equivalent_intensities
from fesrl.stim.current import DEVICES, IDEAL, CurrentRange, device_name
from fesrl.stim.pulses import ChannelGrid, Pulses, check_modulation


class SimulatedStimulator:
    """A device model and a person's reference channel: ``deliver`` turns gated intensities into pulses and the
    intensity of the person's curves.

    Args:
        device: ``ideal``, ``rehastim1`` or ``rehastim2`` (``fesrl.stim.current.DEVICES``).
        modulation: ``current``, ``pulse_width`` or ``charge`` (``fesrl.stim.pulses.MODULATIONS``).
        current_ranges: one per channel, within the device's limits.
        reference: the person's reference channel and chronaxie.
        off_below: intensities under it are off (the gate's ``off_below``).

    Raises:
        ValueError: an unknown device or modulation, a range outside the device's limits.
    """

    def __init__(
        self,
        device: str,
        modulation: str,
        current_ranges: Sequence[CurrentRange],
        reference: StimulusReference,
        off_below: float,
    ) -> None:
        if device not in DEVICES:
            raise ValueError(f"stimulator.device={device!r} is not one of {', '.join(DEVICES)}")
        self.device = DEVICES[device]
        self.modulation = check_modulation(modulation)
        self.current_ranges = tuple(current_ranges)
        for current_range in self.current_ranges:
            current_range.check(self.device)
        self.reference, self.off_below = reference, float(off_below)
        self._grid = ChannelGrid(self.current_ranges, self.device, self.modulation)
        on_reference = all(
            (c.current_min_ma, c.current_max_ma, c.pulse_width_us)
            == (reference.current_min_ma, reference.current_max_ma, reference.pulse_width_us)
            for c in self.current_ranges
        )
        self.is_identity = self.device is IDEAL and self.modulation in ("current", "charge") and on_reference
        """The ideal device on the reference channel: the person gets the gate's intensity itself (no pulses; with
        any current, charge modulation is current modulation)."""

    @property
    def name(self) -> str:
        return device_name(self.device)

    def delivered_intensity(self, pulses: Pulses) -> np.ndarray:
        """The delivered pulses as a normalised intensity of the channels' ranges
        (``fesrl.stim.pulses.delivered_intensity``)."""
        return self._grid.delivered_intensity(pulses)

    def deliver(self, applied: np.ndarray) -> tuple[np.ndarray, Pulses | None]:
        """``(intensity of the person's curves, pulses delivered)`` for the gate's ``applied`` intensities;
        the pulses are ``None`` for the identity (``is_identity``)."""
        if self.is_identity:
            return applied, None
        currents, widths = self._grid.pulse_lists(np.asarray(applied, dtype=np.float64).tolist(), self.off_below)
        drive = channel_equivalent_intensities(currents, widths, self.reference)
        return drive, Pulses(np.array(currents), np.array(widths))
