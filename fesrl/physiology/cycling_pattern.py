"""de Sousa et al.'s (2016) crank-angle muscle-selection windows for FES cycling (pure numpy).

One definition shared by the cycling plant, its tests, the PID's cycling output map and the SAC action pattern.
Source: docs/reference/cycling.md (de Sousa's CyclingLibrary/profile.m).
"""

from __future__ import annotations

import numpy as np

CHANNEL_NAMES: tuple[str, ...] = (
    "rect_fem_r",
    "glut_max_r",
    "hamstrings_r",
    "rect_fem_l",
    "glut_max_l",
    "hamstrings_l",
)
"""The 6 stimulated muscles (de Sousa et al. 2016), one stimulation channel each, in channel order."""

RIGHT_WINDOWS_DEG: dict[str, tuple[float, float]] = {
    "rect_fem": (300.0, 40.0),
    "glut_max": (30.0, 100.0),
    "hamstrings": (70.0, 170.0),
}
"""Right-leg stimulation windows, ``(start, end)`` crank angle in deg; the left leg's are the right's plus 180 deg."""
LEFT_OFFSET_DEG = 180.0
PHASE_ADVANCE_DEG = 30.0
"""Windows move earlier by ``PHASE_ADVANCE_DEG * omega / PHASE_ADVANCE_REF_DEG_S`` (de Sousa's profile.m)."""
PHASE_ADVANCE_REF_DEG_S = 500.0
DEG_S_PER_RPM = 6.0
"""One RPM is 6 deg/s."""


def muscle_selection_pattern(crank_angle_deg: float | np.ndarray, cadence_rpm: float | np.ndarray = 0.0) -> np.ndarray:
    """de Sousa et al.'s (2016) on/off stimulation pattern at a crank angle.

    Right leg: quadriceps (rectus femoris) 300 -> 40 deg, gluteus maximus 30 -> 100 deg, hamstrings 70 -> 170 deg;
    left leg the same plus 180 deg. Every window starts and ends ``30 deg * omega / (500 deg/s)`` earlier.

    Args:
        crank_angle_deg: crank angle (deg), any real number, or an array of them.
        cadence_rpm: cadence (RPM), positive forward; sets the phase advance; broadcasts with the angle.

    Returns:
        shape ``(..., 6)`` (``(6,)`` for scalars), in ``CHANNEL_NAMES`` order: 1.0 inside a window (start included,
        end excluded), else 0.0.
    """
    angle, cadence = np.broadcast_arrays(np.asarray(crank_angle_deg, np.float64), np.asarray(cadence_rpm, np.float64))
    advance_deg = PHASE_ADVANCE_DEG * cadence * 6.0 / PHASE_ADVANCE_REF_DEG_S
    pattern = np.zeros((*angle.shape, len(CHANNEL_NAMES)))
    for i, channel in enumerate(CHANNEL_NAMES):
        muscle, side = channel.rsplit("_", 1)
        start, end = RIGHT_WINDOWS_DEG[muscle]
        offset = LEFT_OFFSET_DEG if side == "l" else 0.0
        width = (end - start) % 360.0
        into_window = (angle - (start + offset - advance_deg)) % 360.0
        pattern[..., i] = into_window < width
    return pattern


def crank_angle_ahead_deg(
    crank_angle_deg: float | np.ndarray, cadence_rpm: float | np.ndarray, lookahead_s: float
) -> float | np.ndarray:
    """Crank angle (deg) ``lookahead_s`` ahead at the current cadence (RPM): where a stimulation pattern is read."""
    return crank_angle_deg + cadence_rpm * DEG_S_PER_RPM * lookahead_s
