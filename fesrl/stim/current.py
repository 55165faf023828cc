"""A channel's current range and a device's limits and resolution (pure).

A channel's current range is its motor threshold ``current_min_ma`` (the smallest current that gives a visible
contraction), the largest current the volunteer tolerates ``current_max_ma``, both at a pulse width
``pulse_width_us``. ``DeviceCurrentLimits`` says what a stimulator can deliver and on which grid (``DEVICES``: the
ideal device of the simulation, RehaStim 1 and 2). What a device delivers for an intensity is
``fesrl.stim.pulses.stimulus_pulses``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fesrl.stim import sciencemode1 as sm1
from fesrl.stim import sciencemode2 as sm2

US_PER_MS = 1000.0
MAX_CHARGE_PER_PHASE_UC = 30.0
"""Default per-channel charge-per-phase ceiling (uC = mA x us / 1000). A project choice, not a standard's number:
IEC 60601-2-10 bounds a surface stimulator's energy per pulse (300 mJ into 500 ohm) and asks the operator's
attention above 2 mA/cm^2, but sets no charge per phase (docs/reference/stimulation_safety.md). 30 uC is 2.5 times
the default top of range (40 mA at 300 us: 12 uC) and half the devices' most (126-130 mA at 500 us: 63-65 uC);
above it a config needs ``stimulator.allow_high_charge=true``."""


@dataclass(frozen=True)
class DeviceCurrentLimits:
    """What a stimulator can deliver per channel.

    Attributes:
        name: the device, for error messages.
        max_current_ma: largest current, in mA.
        current_step_ma: currents are multiples of this, in mA (0: any current, the ``ideal`` device).
        min_pulse_width_us: smallest non-zero pulse width, in us.
        max_pulse_width_us: largest pulse width, in us.
        pulse_width_step_us: pulse widths are multiples of this, in us (0: any width).
    """

    name: str
    max_current_ma: float
    current_step_ma: float
    min_pulse_width_us: float
    max_pulse_width_us: float
    pulse_width_step_us: float = 1


REHASTIM1 = DeviceCurrentLimits(
    "RehaStim 1", sm1.MAX_CURRENT_MA, sm1.CURRENT_STEP_MA, sm1.MIN_PULSE_WIDTH_US, sm1.MAX_PULSE_WIDTH_US
)
"""0-126 mA in 2 mA steps, pulse width 20-500 us (docs/reference/sciencemode.md, ScienceMode 1 "Device limits")."""
REHASTIM2_CURRENT_STEP_MA = 1
"""StartChannelListMode carries the current as one byte in whole mA (docs/reference/sciencemode.md, command 32)."""
REHASTIM2 = DeviceCurrentLimits(
    "RehaStim 2", sm2.MAX_CURRENT_MA, REHASTIM2_CURRENT_STEP_MA, sm2.MIN_PULSE_WIDTH_US, sm2.MAX_PULSE_WIDTH_US
)
"""0-130 mA in 1 mA steps, pulse width 20-500 us (docs/reference/sciencemode.md, command 32; pysciencemode: 20 us)."""
IDEAL = DeviceCurrentLimits("ideal", math.inf, 0, 0, math.inf, 0)
"""The simulation's ideal stimulator: any current and pulse width, exactly as asked (``fesrl.stim.pulses``)."""
DEVICES = {"ideal": IDEAL, "rehastim1": REHASTIM1, "rehastim2": REHASTIM2}
"""The device models by name (``stimulator.device`` of ``stimulator=sim``; the drivers' own names)."""


def device_name(device: DeviceCurrentLimits) -> str:
    """The name of ``device`` in ``DEVICES`` (``ideal``, ``rehastim1``, ``rehastim2``)."""
    return next(name for name, known in DEVICES.items() if known is device)


@dataclass(frozen=True)
class CurrentRange:
    """One channel's current range, measured on the volunteer.

    Attributes:
        current_min_ma: motor threshold, in mA: the current for the smallest non-zero intensity.
        current_max_ma: current at intensity 1, in mA: never exceeded.
        pulse_width_us: pulse width for every pulse of the channel, in us.
    """

    current_min_ma: float
    current_max_ma: float
    pulse_width_us: int

    def __post_init__(self) -> None:
        lo, hi = self.current_min_ma, self.current_max_ma
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
            raise ValueError(f"need 0 <= current_min_ma <= current_max_ma (finite), got {lo} and {hi} mA")
        if isinstance(self.pulse_width_us, bool) or not isinstance(self.pulse_width_us, int | np.integer):
            raise ValueError(f"pulse_width_us must be an integer, got {self.pulse_width_us!r}")

    @property
    def max_charge_uc(self) -> float:
        """Charge per phase at ``current_max_ma`` (uC): the most this channel ever delivers per pulse phase."""
        return charge_per_phase_uc(self.current_max_ma, self.pulse_width_us)

    def violations(self, device: DeviceCurrentLimits, max_charge_uc: float | None = None) -> list[str]:
        """Every way this current range exceeds ``device``'s limits (and the charge-per-phase ceiling
        ``max_charge_uc`` in uC, ``None``: none), one sentence each (empty when acceptable)."""
        out = []
        if max_charge_uc is not None and self.max_charge_uc > max_charge_uc + 1e-9:
            out.append(f"current_max_ma={self.current_max_ma} at pulse_width_us={self.pulse_width_us} is "
                       f"{self.max_charge_uc:g} uC per phase, above the ceiling {max_charge_uc:g} uC")  # fmt: skip
        if self.current_max_ma > device.max_current_ma:
            out.append(f"current_max_ma={self.current_max_ma} above the {device.name} maximum {device.max_current_ma}")
        if not device.min_pulse_width_us <= self.pulse_width_us <= device.max_pulse_width_us:
            out.append(
                f"pulse_width_us={self.pulse_width_us} outside the {device.name} range"
                f" {device.min_pulse_width_us}..{device.max_pulse_width_us}"
            )
        return out

    def check(self, device: DeviceCurrentLimits, max_charge_uc: float | None = None) -> None:
        """Raise ``ValueError`` naming each limit of ``device`` (and the charge ceiling) this current range breaks."""
        problems = self.violations(device, max_charge_uc)
        if problems:
            raise ValueError("CurrentRange: " + "; ".join(problems))


def charge_per_phase_uc(current_ma: float | np.ndarray, pulse_width_us: float | np.ndarray) -> float | np.ndarray:
    """Charge of one pulse phase (uC): ``current_ma * pulse_width_us / 1000``."""
    return np.asarray(current_ma, dtype=np.float64) * np.asarray(pulse_width_us, dtype=np.float64) / US_PER_MS

