"""First-order muscle activation dynamics under FES: ``dA/dt = (u - A) / T_a``.

FES-evoked contractions are slower than voluntary ones; cocofest's Veltink-1992 model uses ``T_a = 0.26 s``
(docs/reference/physiology.md), whereas MuJoCo's default muscle dynamics use 10 ms / 40 ms.
"""

from __future__ import annotations

import math

import numpy as np

ACTIVATION_TIME_CONSTANT_S = 0.26
"""Default activation time constant ``T_a`` in s (cocofest ``veltink1992``)."""


def step_activation(
    activation: np.ndarray,
    target: np.ndarray,
    dt_s: float,
    time_constant_s: float = ACTIVATION_TIME_CONSTANT_S,
) -> np.ndarray:
    """Exact solution of ``dA/dt = (u - A) / T_a`` over ``dt_s`` with ``u`` held constant.

    Args:
        activation: activation ``A`` at the start of the interval, any shape, in [0, 1].
        target: activation target ``u`` (from recruitment), same shape.
        dt_s: interval in s, >= 0.
        time_constant_s: ``T_a`` in s, > 0.

    Returns:
        activation at the end of the interval.
    """
    decay = np.exp(-dt_s / time_constant_s)
    return target + (np.asarray(activation, dtype=np.float64) - target) * decay


def mean_activation(
    activation: np.ndarray,
    target: np.ndarray,
    dt_s: float,
    time_constant_s: float = ACTIVATION_TIME_CONSTANT_S,
) -> np.ndarray:
    """Time average of the exact activation trajectory over ``dt_s`` (what the muscle sees between updates).

    ``mean = u + (A0 - u) * T_a / dt * (1 - exp(-dt / T_a))``; tends to ``A0`` as ``dt -> 0``.
    """
    a0 = np.asarray(activation, dtype=np.float64)
    if dt_s <= 0.0:
        return a0.copy()
    ratio = time_constant_s / dt_s * (1.0 - np.exp(-dt_s / time_constant_s))
    return target + (a0 - target) * ratio


def advance_activation(
    activation: np.ndarray, target: np.ndarray, dt_s: float, time_constant_s: float = ACTIVATION_TIME_CONSTANT_S
) -> tuple[np.ndarray, np.ndarray]:
    """``(mean_activation, step_activation)`` over ``dt_s`` > 0 in one pass (the plants' hot path)."""
    decay = math.exp(-dt_s / time_constant_s)
    offset = activation - target
    return target + offset * (time_constant_s / dt_s * (1.0 - decay)), target + offset * decay
