"""Action patterns: a state-dependent on/off mask applied to the policy's intensities, the same prior the PID has.

For cycling the PID baseline stimulates ``output * pattern(crank angle)`` with de Sousa et al.'s (2016) crank-angle
muscle-selection windows (``fesrl.physiology.cycling_pattern``). ``cycling_selection`` gives the
SAC agent the same windows: it chooses each muscle's intensity, and a muscle outside its window gets none. Without
them SAC kept antagonists partly on, which brakes the crank (docs/notes.md, "SAC-GRU"; README, "SAC-GRU on cycling").

A mask is a pure function of the physical observation, so the agent recomputes it for every stored transition and
the critics always see the intensities the muscles got.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from fesrl.envs.tasks import TaskSpec
from fesrl.physiology.cycling_pattern import crank_angle_ahead_deg, muscle_selection_pattern

ActionMask = Callable[[np.ndarray], np.ndarray]
"""``obs (..., obs_dim)`` in physical units -> mask ``(..., channels)`` in {0, 1}, float32."""

ACTION_PATTERNS = ("cycling_selection",)
"""Names accepted by :func:`action_mask`."""


def action_mask(name: str, task: TaskSpec, channels: int, lookahead_s: float) -> ActionMask:
    """The mask function called ``name`` for ``task``.

    Args:
        name: one of ``ACTION_PATTERNS``.
        task: the scenario's observation layout (``cycling_selection`` needs the cycling task).
        channels: stimulation channels (6 for cycling).
        lookahead_s: the pattern is read at the crank angle this far ahead (s), as the PID reads it (half its
            control period), so that a window opens on the step that reaches it.

    Raises:
        ValueError: an unknown name, or a pattern that does not fit the task.
    """
    if name not in ACTION_PATTERNS:
        raise ValueError(f"unknown action_pattern {name!r}; choose one of {list(ACTION_PATTERNS)} or null")
    if task.name != "cycling" or channels != 6 or len(task.periodic_indices) != 1:
        raise ValueError(f"action_pattern {name!r} needs the 6-channel cycling task, got {task.name} ({channels} ch)")
    if not np.isfinite(lookahead_s) or lookahead_s < 0:
        raise ValueError(f"action_pattern_lookahead_s must be finite and >= 0, got {lookahead_s}")
    angle_index, cadence_index = task.periodic_indices[0], task.tracked_index

    def cycling_selection(obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        cadence = obs[..., cadence_index]
        ahead_deg = crank_angle_ahead_deg(obs[..., angle_index], cadence, lookahead_s)
        return muscle_selection_pattern(ahead_deg, cadence).astype(np.float32)

    return cycling_selection


__all__ = ["ACTION_PATTERNS", "ActionMask", "action_mask"]
