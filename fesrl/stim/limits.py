"""The stimulation safety gate: the one place every stimulation command passes, in simulation and on hardware.

Whatever a controller outputs (NaN, inf, negative, huge, wrong shape), what leaves the gate is finite, within
``[0, max_intensity]`` per channel, 0 below ``off_below`` (off means off: 0 mA on a device) and, when a slew limit
is set, changes by at most ``max_slew_per_s * dt_s`` per step. Non-finite values become 0 (no stimulation), never the
maximum. The env's ``SafetyGate`` shapes the command once; a stimulator driver only re-applies the idempotent clamp
(``clamp_intensity``), so a gated command reaches the device unchanged (``docs/safety.md``, "Limits").

What counts as a number: Python ``int`` and ``float`` and numpy arrays or scalars of an integer or floating dtype
(``np.asarray(x).dtype.kind`` in ``"iuf"``). Anything else gives zero on every channel, never an exception and never
a conversion: strings and bytes (even ``"0.5"``), ``None``, containers that numpy cannot make one numeric array of,
object, complex, datetime64, timedelta64 and structured (void) arrays, and **bool**: ``True`` is not an intensity
(a mask or a flag passed by mistake), so a bool action stops stimulation rather than meaning "full".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

OFF_BELOW = 0.02
"""Default ``off_below``: an intensity under this is off (0 mA). SAC's squashed output never reaches exactly 0, and a
device maps any intensity > 0 to at least the motor threshold ``current_min_ma``, so without it the muscle gets the
threshold current all episode. 0.02 of the default 10-40 mA range is 0.6 mA, under one current step of either
RehaStim (1 and 2 mA): every intensity below it was sent as exactly ``current_min_ma`` anyway, so nothing of the
resolution above threshold is lost (``docs/safety.md``, "Limits")."""



@dataclass(frozen=True)
class StimulationLimits:
    """Configured limits in normalised intensity units (1 = the channel's configured maximum current).

    Attributes:
        max_intensity: ceiling per channel (one value for all channels, or one per channel), in (0, 1].
        max_slew_per_s: largest change of intensity per second (one value, or one per channel), or ``None`` for no
            slew limit. Rising and falling are both limited, except that a stop (all zero, or a channel falling
            under ``off_below``) is never delayed: see ``SafetyGate.apply``.
        off_below: an intensity under this is off (0, hence 0 mA), in [0, 1): ``OFF_BELOW``.
    """

    max_intensity: float | tuple[float, ...] = 1.0
    max_slew_per_s: float | tuple[float, ...] | None = None
    off_below: float = OFF_BELOW

    def __post_init__(self) -> None:
        ceilings = self.max_intensity if isinstance(self.max_intensity, tuple) else (self.max_intensity,)
        for value in ceilings:
            if not (math.isfinite(value) and 0.0 < value <= 1.0):
                raise ValueError(f"max_intensity must be in (0, 1], got {value}")
        slews = self.max_slew_per_s if isinstance(self.max_slew_per_s, tuple) else (self.max_slew_per_s,)
        for value in slews if self.max_slew_per_s is not None else ():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"max_slew_per_s must be > 0 or None, got {value}")
        if not (math.isfinite(self.off_below) and 0.0 <= self.off_below < 1.0):
            raise ValueError(f"off_below must be in [0, 1), got {self.off_below}")
        if any(self.off_below >= ceiling for ceiling in ceilings):
            raise ValueError(f"off_below={self.off_below} must be below max_intensity={self.max_intensity}")

    def ceilings(self, n_channels: int) -> np.ndarray:
        """Ceiling per channel, shape ``(n_channels,)``."""
        if isinstance(self.max_intensity, tuple):
            if len(self.max_intensity) != n_channels:
                raise ValueError(f"max_intensity has {len(self.max_intensity)} entries for {n_channels} channels")
            return np.asarray(self.max_intensity, dtype=np.float64)
        return np.full(n_channels, float(self.max_intensity))

    def slew_rates(self, n_channels: int) -> np.ndarray | None:
        """Slew limit per channel (intensity per s), shape ``(n_channels,)``; ``None`` when there is none."""
        if self.max_slew_per_s is None:
            return None
        if isinstance(self.max_slew_per_s, tuple):
            if len(self.max_slew_per_s) != n_channels:
                raise ValueError(f"max_slew_per_s has {len(self.max_slew_per_s)} entries for {n_channels} channels")
            return np.asarray(self.max_slew_per_s, dtype=np.float64)
        return np.full(n_channels, float(self.max_slew_per_s))


NUMERIC_KINDS = "iuf"
"""numpy dtype kinds the gate reads as intensities: signed and unsigned integers, floating point."""


def _all_real_numbers(sequence: list | tuple) -> bool:
    """Every element of a (nested) list or tuple is an int, a float or a numeric numpy scalar, never a bool."""
    try:
        items = np.asarray(sequence, dtype=object).reshape(-1)
    except Exception:  # ragged nesting numpy cannot hold, or an element raising: not a list of numbers
        return False
    return all(
        (type(item) in (int, float)) or (isinstance(item, np.generic) and item.dtype.kind in NUMERIC_KINDS)
        for item in items
    )


def numeric_request(requested: object, n_channels: int) -> np.ndarray | None:
    """``requested`` as ``n_channels`` float64 values (a single value broadcast), or ``None`` if it is not numeric.

    Values are not checked (NaN and inf pass through); the result is a fresh array. Never raises.
    """
    if type(requested) is np.ndarray and requested.dtype.kind == "f" and requested.shape == (n_channels,):
        return requested.astype(np.float64)  # the common case, a controller's float array (a copy)
    if isinstance(requested, (bool, str, bytes, bytearray, memoryview)):
        return None  # np.asarray reads "0.5" as text and a memoryview as bytes; a bool is never an intensity
    if isinstance(requested, (list, tuple)) and not _all_real_numbers(requested):
        return None  # numpy would turn [True, 0.5] into [1.0, 0.5]
    try:
        array = np.asarray(requested)
        if array.dtype.kind not in NUMERIC_KINDS or array.size not in (1, n_channels):
            return None
        with np.errstate(over="ignore"):  # a longdouble beyond float64 becomes inf, then 0
            values = np.array(array, dtype=np.float64).reshape(-1)  # a plain ndarray, even from a subclass
    except Exception:  # whatever a foreign object's __array__, __len__ or __float__ raises means "not numeric"
        return None
    return np.full(n_channels, values[0]) if values.size == 1 else values


def clamp_intensity(requested: object, ceilings: np.ndarray, off_below: float = 0.0) -> np.ndarray:
    """Pure part of the gate: finite, in ``[0, ceiling]``, 0 under ``off_below``, shape of ``ceilings``. Never raises.

    Idempotent: a result clamped again with the same arguments comes back unchanged.

    Args:
        requested: a controller's output; a single value is broadcast to every channel. Anything that is not
            numeric (see the module docstring) or has neither one value nor one per channel gives zero stimulation
            on every channel.
        ceilings: per-channel maxima, shape ``(channels,)``.
        off_below: values under it become 0 (off).
    """
    if type(requested) is np.ndarray and requested.shape == ceilings.shape and requested.dtype.kind == "f":
        values = requested.astype(np.float64)  # the common case, a controller's float array: skip the checks below
    else:
        values = numeric_request(requested, ceilings.shape[0])
        if values is None:
            return np.zeros_like(ceilings)
    values[~np.isfinite(values)] = 0.0
    values = np.minimum(np.maximum(values, 0.0, out=values), ceilings, out=values)
    values[values < off_below] = 0.0
    return values


class SafetyGate:
    """Stateful gate for one stimulator: clamps every command and applies the optional slew limit."""

    def __init__(self, n_channels: int, limits: StimulationLimits | None = None) -> None:
        self.limits = limits or StimulationLimits()
        self.n_channels = n_channels
        self.ceilings = self.limits.ceilings(n_channels)
        self.slew_rates = self.limits.slew_rates(n_channels)
        self._last = np.zeros(n_channels)

    def reset(self) -> None:
        """Forget the last command (the stimulator is off)."""
        self._last = np.zeros(self.n_channels)

    def apply(self, requested: object, dt_s: float) -> np.ndarray:
        """Safe intensities for a request, given ``dt_s`` s since the last command.

        A request of all zeros (a stop) goes through at once, slew limit or not: stopping is always safe; so does
        one channel requested at 0 or under ``off_below`` while others stay on. A channel switching on from off may
        step to ``off_below`` even when the slew allows less (otherwise a slow slew could never switch it on): on a
        device that step is to the motor threshold ``current_min_ma``, as it always was.
        """
        off_below = self.limits.off_below
        safe = clamp_intensity(requested, self.ceilings, off_below)
        if self.slew_rates is not None and np.any(safe > 0.0):
            step = self.slew_rates * (max(float(dt_s), 0.0) if math.isfinite(dt_s) else 0.0)
            rise = np.where(self._last < off_below, np.maximum(step, off_below), step)
            switched_off = safe == 0.0  # requested 0 (or under off_below): off at once, whatever the others do
            safe = np.clip(safe, self._last - step, self._last + rise)
            safe = np.clip(safe, 0.0, self.ceilings)
            safe[(safe < off_below) | switched_off] = 0.0
        self._last = safe
        return safe.copy()  # callers may keep or change what they get; the gate's memory stays its own
