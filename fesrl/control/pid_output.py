"""How a PID's scalar output becomes stimulation per channel: the output maps, and the one registry of each task's.

- ``Unipolar``: one channel, the output itself (the vertical arm's biceps; output range [0, 1]).
- ``SignedSplit``: a signed output in [-1, 1]; positive drives the first channel (biceps), negative the second
  (triceps), the other channel 0 (the horizontal arm).
- ``CyclingPattern``: the output in [0, 1] times de Sousa et al.'s (2016) crank-angle muscle-selection pattern
  (``fesrl.physiology.cycling_pattern``), read ``lookahead_s`` ahead along the crank (6 channels).

``PID_OUTPUT_MAPS`` names the map of each task; ``output_map_for`` is the one place a map is chosen.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from fesrl.physiology.cycling_pattern import CHANNEL_NAMES, crank_angle_ahead_deg, muscle_selection_pattern

PatternFn = Callable[[float, float], np.ndarray]
"""``(crank_angle_deg, cadence_rpm) -> (6,)`` on/off stimulation pattern in channel order."""


@dataclass(frozen=True)
class Unipolar:
    """One channel: the output (intensity in [0, 1]) as it is."""

    channels: ClassVar[int] = 1
    output_range: ClassVar[tuple[float, float]] = (0.0, 1.0)
    """The PID output's clamp range (intensity)."""

    def to_channels(self, output: float, obs: np.ndarray) -> np.ndarray:
        """``[output]``, float64 ``(1,)``; ``obs`` is not read."""
        return np.array([output])


@dataclass(frozen=True)
class SignedSplit:
    """Two channels: a signed output in [-1, 1] split into ``[max(u, 0), max(-u, 0)]`` (biceps, triceps)."""

    channels: ClassVar[int] = 2
    output_range: ClassVar[tuple[float, float]] = (-1.0, 1.0)
    """The PID output's clamp range (signed intensity)."""

    def to_channels(self, output: float, obs: np.ndarray) -> np.ndarray:
        """``[biceps, triceps]`` intensities, one of them 0, float64 ``(2,)``; ``obs`` is not read."""
        return split_signed(output)


@dataclass(frozen=True)
class CyclingPattern:
    """Six channels: the output times the muscle-selection pattern at the crank angle ``lookahead_s`` ahead.

    Attributes:
        lookahead_s: how far ahead along the crank the pattern is read (s), at the measured cadence.
        pattern: ``(crank_angle_deg, cadence_rpm) -> (6,)``; de Sousa's by default (its windows move earlier with
            cadence).
        angle_index: index of the crank angle (deg) in the observation (``fesrl.envs.tasks.cycling_task``).
        cadence_index: index of the cadence (RPM) in the observation.
    """

    lookahead_s: float
    pattern: PatternFn = muscle_selection_pattern
    angle_index: int = 0
    cadence_index: int = 1

    channels: ClassVar[int] = len(CHANNEL_NAMES)
    output_range: ClassVar[tuple[float, float]] = (0.0, 1.0)
    """The PID output's clamp range (intensity)."""

    def to_channels(self, output: float, obs: np.ndarray) -> np.ndarray:
        """``output * pattern(angle ahead, cadence)``, float64 ``(6,)``, for ``obs`` in physical units."""
        crank_angle_deg, cadence_rpm = float(obs[self.angle_index]), float(obs[self.cadence_index])
        ahead_deg = crank_angle_ahead_deg(crank_angle_deg, cadence_rpm, self.lookahead_s)
        return output * np.asarray(self.pattern(ahead_deg, cadence_rpm), dtype=np.float64)


OutputMap = Unipolar | SignedSplit | CyclingPattern
"""A PID output map: ``to_channels(output, obs) -> (channels,)``, with ``channels`` and ``output_range``."""

PID_OUTPUT_MAPS: dict[str, Callable[[float], OutputMap]] = {
    "vertical": lambda lookahead_s: Unipolar(),
    "horizontal": lambda lookahead_s: SignedSplit(),
    "cycling": lambda lookahead_s: CyclingPattern(lookahead_s),
}
"""The output map of each task, by task name, from the cycling pattern's lookahead (s; the arm maps read none)."""


def output_map_for(task_name: str, dt_s: float, lookahead_s: float | None = None) -> OutputMap:
    """The PID output map of task ``task_name`` (``PID_OUTPUT_MAPS``) at control period ``dt_s`` (s).

    ``lookahead_s``: where a cycling pattern is read (s); ``None`` for half a control period, the middle of the
    interval over which the intensity is held.
    """
    if task_name not in PID_OUTPUT_MAPS:
        raise ValueError(f"unknown scenario {task_name!r}; choose one of {', '.join(PID_OUTPUT_MAPS)}")
    return PID_OUTPUT_MAPS[task_name](0.5 * float(dt_s) if lookahead_s is None else float(lookahead_s))


def split_signed(output: float) -> np.ndarray:
    """Horizontal arm: signed output in [-1, 1] -> ``[biceps, triceps]`` intensities, one of them 0."""
    return np.array([max(output, 0.0), max(-output, 0.0)])
