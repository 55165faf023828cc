"""What muscle pattern a cycling controller stimulates: mean intensity per channel against crank angle (pure numpy).

The paper's claim: RL "learns ... muscle selection patterns" that other controllers must be given. These functions
measure the pattern a controller applied in an evaluation episode, and how much of each muscle's stimulation fell
inside de Sousa et al.'s (2016) windows (``fesrl.physiology.cycling_pattern``), which the PID is handed.

Pairing: the intensity applied during step t is matched to the crank angle at the start of that step (the logged
angle after step t - 1), so a 40 RPM step (12 deg per 50 ms) does not shift the pattern; step 0 is left out.
"""

from __future__ import annotations

import numpy as np

from fesrl.physiology.cycling_pattern import CHANNEL_NAMES, RIGHT_WINDOWS_DEG, muscle_selection_pattern

PROFILE_BINS = 36
"""Crank-angle bins of ``crank_angle_profile``: 10 deg each."""


def _step_pairs(crank_angle_deg: np.ndarray, stimulation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(angle at the start of each step (deg), (T-1,), intensity applied in it, (T-1, C))``."""
    angle = np.asarray(crank_angle_deg, dtype=np.float64)
    stim = np.asarray(stimulation, dtype=np.float64).reshape(len(angle), -1)
    if len(angle) < 2:
        raise ValueError(f"a muscle pattern needs at least 2 samples, got {len(angle)}")
    return np.mod(angle[:-1], 360.0), stim[1:]


def crank_angle_profile(
    crank_angle_deg: np.ndarray, stimulation: np.ndarray, bins: int = PROFILE_BINS
) -> tuple[np.ndarray, np.ndarray]:
    """Mean applied intensity of each channel in equal crank-angle bins over 0-360 deg.

    Args:
        crank_angle_deg: crank angle after each step (deg), ``(T,)``.
        stimulation: intensity applied in each step, ``(T, C)``.
        bins: number of bins (>= 1).

    Returns:
        bin centres (deg), ``(bins,)``, and the mean intensity per bin and channel, ``(bins, C)`` (NaN in a bin the
        crank never passed).
    """
    if bins < 1:
        raise ValueError(f"bins must be >= 1, got {bins}")
    angle, stim = _step_pairs(crank_angle_deg, stimulation)
    index = np.minimum((angle / 360.0 * bins).astype(int), bins - 1)
    counts = np.bincount(index, minlength=bins).astype(np.float64)
    sums = np.stack([np.bincount(index, weights=stim[:, c], minlength=bins) for c in range(stim.shape[1])], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = sums / counts[:, None]
    centres = (np.arange(bins) + 0.5) * 360.0 / bins
    return centres, mean


def window_share(crank_angle_deg: np.ndarray, cadence_rpm: np.ndarray, stimulation: np.ndarray) -> np.ndarray:
    """Share of each channel's stimulation (summed intensity) applied inside its de Sousa window, ``(6,)``, in
    ``fesrl.physiology.cycling_pattern.CHANNEL_NAMES`` order; NaN for a channel never stimulated.

    The windows are placed as the PID places them at the step's cadence (they move earlier with cadence).
    Stimulating every angle alike gives ``uniform_window_share()``; de Sousa's pattern itself gives 1.

    Args:
        crank_angle_deg: crank angle after each step (deg), ``(T,)``.
        cadence_rpm: cadence after each step (RPM), ``(T,)``.
        stimulation: intensity applied in each step, ``(T, 6)``.
    """
    angle, stim = _step_pairs(crank_angle_deg, stimulation)
    cadence = np.asarray(cadence_rpm, dtype=np.float64)[:-1]
    inside = muscle_selection_pattern(angle, cadence)
    total = stim.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, (stim * inside).sum(axis=0) / total, np.nan)


def uniform_window_share() -> np.ndarray:
    """Each channel's window width / 360 deg, ``(6,)``: the ``window_share`` of stimulation blind to the angle."""
    windows = [RIGHT_WINDOWS_DEG[name.rsplit("_", 1)[0]] for name in CHANNEL_NAMES]
    return np.asarray([((end - start) % 360.0) / 360.0 for start, end in windows])
