"""Strength-duration: a pulse of current ``I`` (mA) and width ``PW`` (us) as the intensity it equals on a person's
reference channel (pure).

Nerve excitation follows Weiss's charge law, ``Q_th = I_rh * (PW + c)`` (rheobase ``I_rh``, chronaxie ``c``), the
same curve as Lapicque's ``I_th = I_rh * (1 + c / PW)`` (Geddes 2004, IEEE TBME 51:176). A pulse's strength as a
multiple of its own threshold is therefore ``I * PW / (PW + c)`` up to a person's constant: a longer pulse needs less
current but more charge. A person's recruitment curves (``fesrl.physiology.recruitment``) are stated over the
normalised intensity of a reference channel (``StimulusReference``: intensity 0 at ``current_min_ma``, 1 at
``current_max_ma``, both at ``pulse_width_us``); any delivered pulse is mapped onto it with the same strength.
Sources and values: docs/reference/device.md.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

CHRONAXIE_US = 460.0
"""Default chronaxie (us): the strength-duration time constant of human motor axons, 459 +/- 126 us (compound muscle
action potentials, Weiss's formula fitted; Mogyoros, Kiernan, Burke 1996, Brain 119:439)."""


@dataclass(frozen=True)
class StimulusReference:
    """The channel a person's recruitment curves are stated on, and the person's chronaxie.

    Attributes:
        current_min_ma: the current of intensity 0 (mA) at ``pulse_width_us``.
        current_max_ma: the current of intensity 1 (mA) at ``pulse_width_us``.
        pulse_width_us: the reference pulse width (us).
        chronaxie_us: the person's chronaxie (us), ``CHRONAXIE_US``.
    """

    current_min_ma: float = 10.0
    current_max_ma: float = 40.0
    pulse_width_us: float = 300.0
    chronaxie_us: float = CHRONAXIE_US

    def __post_init__(self) -> None:
        lo, hi = self.current_min_ma, self.current_max_ma
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi):
            raise ValueError(f"stimulus: need 0 <= current_min_ma < current_max_ma, got {lo} and {hi} mA")
        if not 0.0 < self.pulse_width_us <= 1000.0:
            raise ValueError(f"stimulus.pulse_width_us must be in (0, 1000] us, got {self.pulse_width_us}")
        if not 0.0 < self.chronaxie_us <= 5000.0:
            raise ValueError(f"stimulus.chronaxie_us must be in (0, 5000] us, got {self.chronaxie_us}")


def equivalent_intensity(
    current_ma: np.ndarray | float, pulse_width_us: np.ndarray | float, reference: StimulusReference
) -> np.ndarray:
    """The reference channel's intensity with the same strength as pulses of ``current_ma`` at ``pulse_width_us``.

    ``I_eq = I * PW / (PW + c) * (PW_ref + c) / PW_ref`` mA at the reference width, then ``(I_eq - current_min_ma)
    / (current_max_ma - current_min_ma)``: at the reference width the linear map itself. Negative below the
    reference's intensity 0 (off, 0 mA or 0 us: ``-current_min_ma / span``), which recruits nothing; above 1 for
    stronger pulses (the recruitment curve saturates). Any shape; arguments broadcast.
    """
    current = np.asarray(current_ma, dtype=np.float64)
    width = np.asarray(pulse_width_us, dtype=np.float64)
    c = reference.chronaxie_us
    strength = np.divide(current * width, width + c)  # mA, up to the person's constant; 0 where off
    reference_ma = strength * (reference.pulse_width_us + c) / reference.pulse_width_us
    return (reference_ma - reference.current_min_ma) / (reference.current_max_ma - reference.current_min_ma)


def channel_equivalent_intensities(
    current_ma: Sequence[float], pulse_width_us: Sequence[float], reference: StimulusReference
) -> np.ndarray:
    """``equivalent_intensity`` of a few channels' pulses, one float each (the simulation's hot path): the same
    numbers, in the same order of operations, without array operations on tiny arrays."""
    c, reference_width = reference.chronaxie_us, reference.pulse_width_us
    lo, span = reference.current_min_ma, reference.current_max_ma - reference.current_min_ma
    widened = reference_width + c
    out = []
    for current, width in zip(current_ma, pulse_width_us, strict=True):
        strength = current * width / (width + c)
        out.append((strength * widened / reference_width - lo) / span)
    return np.array(out)
