"""Tracking-error measures shared by every layer (pure numpy): the rollout, tuning, training and the metrics."""

from __future__ import annotations

import numpy as np


def rmse(measured: np.ndarray, target: np.ndarray) -> float:
    """Root-mean-square of ``measured - target`` (same unit); both of shape ``(T,)``."""
    error = np.asarray(measured, dtype=np.float64) - np.asarray(target, dtype=np.float64)
    if error.size == 0:
        raise ValueError("rmse of an empty episode")
    return float(np.sqrt(np.mean(error**2)))
