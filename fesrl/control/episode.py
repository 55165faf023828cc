"""One stored episode in physical units: the record the replay, the GRU and the agent share (numpy only)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Episode(NamedTuple):
    """One stored episode in physical units, as the agent saw it.

    Attributes:
        obs: observations ``s[0..T]``, ``[measured..., target]``, float32 ``(T + 1, obs_dim)``.
        actions: applied normalised intensities ``a[0..T-1]`` in [0, 1], float32 ``(T, channels)``.
        rewards: env rewards ``r[0..T-1]``, float32 ``(T,)``.
        terminated: True where a step ended in a terminal state, bool ``(T,)``.
    """

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray

    @property
    def num_steps(self) -> int:
        """Number of steps ``T``."""
        return len(self.actions)


__all__ = ["Episode"]
