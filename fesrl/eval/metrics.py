"""Tracking and stimulation metrics of one episode: pure functions on numpy arrays.

Units follow the tracked quantity: deg for the arm, RPM for cycling.
"""

from __future__ import annotations

import numpy as np

from fesrl.control.rollout import rmse  # one definition, shared with tuning and training

__all__ = ["episode_metrics", "hold_segments", "max_overshoot", "rmse", "total_variation"]

TARGET_CHANGE_THRESHOLD = 2.0
"""A target moving by more than this (deg or RPM) between two samples, or ramping to a new hold, starts a segment
whose overshoot is measured."""




def hold_segments(target: np.ndarray, tolerance: float = 1e-6) -> list[tuple[int, int]]:
    """Index ranges ``[start, stop)`` where the target holds constant, in order."""
    target = np.asarray(target, dtype=np.float64)
    constant = np.abs(np.diff(target)) <= tolerance
    segments, start = [], None
    for i, flat in enumerate(constant):
        if flat and start is None:
            start = i
        elif not flat and start is not None:
            segments.append((start, i + 1))
            start = None
    if start is not None:
        segments.append((start, len(target)))
    return segments


def max_overshoot(measured: np.ndarray, target: np.ndarray) -> float:
    """Largest overshoot past a new hold target, over all holds reached after a change (0 if none).

    For each hold that follows a rise, overshoot is ``max(measured - target)`` over the hold; after a fall,
    ``max(target - measured)``. Never negative.
    """
    measured = np.asarray(measured, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    worst = 0.0
    for start, stop in hold_segments(target):
        if start == 0:
            continue
        direction = np.sign(target[start] - target[max(start - 1, 0)])
        if direction == 0:
            previous = target[:start]
            changed = np.nonzero(np.abs(previous - target[start]) > TARGET_CHANGE_THRESHOLD)[0]
            if changed.size == 0:
                continue
            direction = np.sign(target[start] - previous[changed[-1]])
        excess = direction * (measured[start:stop] - target[start:stop])
        worst = max(worst, float(np.max(excess, initial=0.0)))
    return worst


def total_variation(stimulation: np.ndarray) -> float:
    """Stimulation total variation ``sum_t sum_c |a[t+1, c] - a[t, c]|``; ``stimulation`` of shape ``(T, C)``."""
    stimulation = np.asarray(stimulation, dtype=np.float64).reshape(len(stimulation), -1)
    return float(np.sum(np.abs(np.diff(stimulation, axis=0))))


def episode_metrics(measured: np.ndarray, target: np.ndarray, stimulation: np.ndarray) -> dict[str, float]:
    """The runner's per-trajectory metrics: RMSE, maximum overshoot and stimulation total variation."""
    return {
        "rmse": rmse(measured, target),
        "max_overshoot": max_overshoot(measured, target),
        "stimulation_total_variation": total_variation(stimulation),
    }
