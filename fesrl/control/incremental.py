"""The incremental action: the policy sets the change of each channel's intensity, not the intensity itself.

The policy's squashed output ``code`` in [0, 1] is a change of ``(2 code - 1) * step`` on the intensity delivered
at the previous action (0 at an episode's start), so a policy cannot move a channel faster than ``step`` per action
whatever it outputs: smooth by construction (the slew limit of the stimulator, 2 /s at 10 Hz, is a step of 0.2).
The critic learns from the change that was delivered, coded back the same way. Pure functions; shapes
``(..., channels)``.
"""

from __future__ import annotations

import numpy as np


def incremental_intensity(previous: np.ndarray, code: np.ndarray, step: float) -> np.ndarray:
    """The intensity a policy output ``code`` asks for: ``previous + (2 code - 1) * step`` within [0, 1]."""
    return np.clip(np.asarray(previous, dtype=np.float64) + (2.0 * np.asarray(code, np.float64) - 1.0) * step, 0, 1)


def previous_intensities(delivered: np.ndarray) -> np.ndarray:
    """``(T + 1, channels)``: before each of ``T + 1`` observations, the intensity delivered at the step before it
    (zeros before the first)."""
    delivered = np.asarray(delivered, dtype=np.float32)
    return np.concatenate([np.zeros_like(delivered[:1]), delivered])


def increment_codes(delivered: np.ndarray, step: float) -> np.ndarray:
    """The policy output that asks for each step's delivered change, ``(T, channels)`` in [0, 1]; the inverse of
    :func:`incremental_intensity` wherever the change is within ``step``, its nearest end beyond it."""
    delivered = np.asarray(delivered, dtype=np.float32)
    change = delivered - previous_intensities(delivered)[:-1]
    return np.clip(change / np.float32(2.0 * step) + np.float32(0.5), 0.0, 1.0).astype(np.float32)
