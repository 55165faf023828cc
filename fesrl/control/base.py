"""The one protocol every controller implements, ours or a wrapper around a third party's."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Transition:
    """One control step as the controller saw it.

    Attributes:
        obs: observation before the step, ``[measured..., target]`` in physical units, shape ``(obs_dim,)``.
        action: stimulation actually delivered, normalised [0, 1], shape ``(channels,)``: after the safety gate and
            the device model (``info["stimulation_delivered"]``, ``fesrl.stim.pulses.delivered_intensity``), what the
            GRU, the replay and the critic of a learner read.
        reward: reward of the step.
        next_obs: observation after the step.
        terminated: the episode ended by a terminal state (never, in the FES tasks so far).
        truncated: the episode ended by its time limit.
    """

    obs: np.ndarray
    action: np.ndarray
    reward: float
    next_obs: np.ndarray
    terminated: bool
    truncated: bool


@runtime_checkable
class Controller(Protocol):
    """A stimulation controller: observation in, normalised intensity per channel out."""

    def reset(self, obs: np.ndarray) -> None:
        """Start an episode whose first observation is ``obs``."""

    def act(self, obs: np.ndarray, explore: bool = False) -> np.ndarray:
        """Normalised intensity per channel for observation ``obs``; ``explore`` samples during training."""

    def observe(self, transition: Transition) -> None:
        """Record one step (learners store it; fixed controllers ignore it)."""

    def learn(self) -> dict[str, float]:
        """Learning phase at the end of an episode; returns namespaced metrics (``losses/qf1``...), maybe empty."""

    def save(self, path: Path) -> None:
        """Write everything needed to act again into ``path`` (a file), atomically."""
