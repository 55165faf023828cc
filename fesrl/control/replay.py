"""Replay: raw episodes kept for good, flat transitions rebuilt from them at every learning phase.

Wannawas et al. (Sec. "RL Training", learning phase): after the GRU is trained, the stored experience is fed to it
to turn raw observations into representations; the converted tuples go into a *temporary* buffer, augmented with
hindsight copies (Andrychowicz et al. 2017) whose target is the state actually reached. So the persistent buffer
keeps raw episodes (:class:`EpisodeReplay`) and :func:`flatten_episodes` builds the temporary one.

Hindsight copies relabel the whole episode with the target trajectory it actually achieved: the copy of step ``t``
has ``target[t] := tracked(s[t+1])``, its reward recomputed with :func:`~fesrl.envs.tasks.reward_terms` (so only the
stimulation cost is left), and ``next_target := tracked(s[t+2])``, the relabelled target of step ``t + 1``, so that
the bootstrapped value belongs to the same relabelled trajectory; at the last step, where ``s[T+1]`` does not exist,
the reached value is held (``next_target := tracked(s[T])``). This relies on the env's reward convention
``r[t] = reward_terms(tracked(s[t+1]), target(s[t]), a[t])``: the step's reward compares the state reached with the
target the agent was shown.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
import torch

from fesrl.control.action_pattern import ActionMask
from fesrl.control.episode import Episode
from fesrl.control.sac import SACBatch
from fesrl.control.state_rep import ObservationScaler
from fesrl.envs.tasks import TaskSpec, reward_terms


class EpisodeReplay:
    """Raw episodes, oldest dropped first once more than ``capacity_steps`` steps are stored.

    Args:
        capacity_steps: most control steps kept (the newest episode is always kept whole).
    """

    def __init__(self, capacity_steps: int) -> None:
        if capacity_steps <= 0:
            raise ValueError(f"capacity_steps must be > 0, got {capacity_steps}")
        self.capacity_steps = capacity_steps
        self.episodes: list[Episode] = []

    @property
    def num_steps(self) -> int:
        """Control steps stored."""
        return sum(e.num_steps for e in self.episodes)

    def add(self, episode: Episode) -> None:
        """Store ``episode`` (at least one step), then evict the oldest until within capacity."""
        steps = episode.num_steps
        if steps == 0 or len(episode.obs) != steps + 1 or len(episode.rewards) != steps:
            raise ValueError(f"an episode needs T >= 1 actions, T rewards and T + 1 observations, got {steps} actions")
        self.episodes.append(episode)
        while len(self.episodes) > 1 and self.num_steps > self.capacity_steps:
            self.episodes.pop(0)

    def state_dict(self) -> dict[str, object]:
        """Episodes as tensors (loadable with ``torch.load(weights_only=True)``)."""
        return {
            "capacity_steps": self.capacity_steps,
            "episodes": [[torch.from_numpy(np.ascontiguousarray(x)) for x in e] for e in self.episodes],
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Inverse of :meth:`state_dict`."""
        self.capacity_steps = int(state["capacity_steps"])  # type: ignore[arg-type]
        self.episodes = [Episode(*(t.numpy().copy() for t in e)) for e in state["episodes"]]  # type: ignore[union-attr]


class FlatTransitions(NamedTuple):
    """Temporary flat buffer: one row per (real or hindsight) transition; ``N`` rows.

    Attributes:
        reps: representation ``z[t]`` (GRU) or normalised measured state (MLP), float32 ``(N, rep_dim)``.
        targets: target of step ``t``, physical unit, float32 ``(N,)``.
        actions: applied normalised intensities, float32 ``(N, channels)``.
        rewards: float32 ``(N,)``; hindsight rows recomputed with ``reward_terms``.
        next_reps: ``z[t+1]``, float32 ``(N, rep_dim)``.
        next_targets: target of step ``t + 1``, float32 ``(N,)``.
        dones: 1.0 where the step was terminal, float32 ``(N,)``.
        hindsight: True for relabelled copies, bool ``(N,)``.
        tracked: tracked value measured at step ``t`` (physical unit), float32 ``(N,)``.
        next_tracked: tracked value at step ``t + 1``, float32 ``(N,)``.
        masks: action mask at step ``t`` (1 where a channel may be stimulated), float32 ``(N, channels)``.
        next_masks: action mask at step ``t + 1``, float32 ``(N, channels)``.
        previews: the target previews of step ``t`` (``TaskSpec.preview_steps``), float32 ``(N, previews)``.
        next_previews: those of step ``t + 1``, float32 ``(N, previews)``.
    """

    reps: np.ndarray
    targets: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_reps: np.ndarray
    next_targets: np.ndarray
    dones: np.ndarray
    hindsight: np.ndarray
    tracked: np.ndarray
    next_tracked: np.ndarray
    masks: np.ndarray
    next_masks: np.ndarray
    previews: np.ndarray
    next_previews: np.ndarray


def hindsight_targets(episode: Episode, spec: TaskSpec, offset_steps: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Relabelled ``target[t] = tracked(s[t+k])`` and ``next_target[t] = tracked(s[t+1+k])`` for ``k =
    offset_steps`` (1: the state reached), the last reached value held past the episode's end.

    Returns:
        Two float32 arrays of shape ``(T,)``.
    """
    if offset_steps < 1:
        raise ValueError(f"offset_steps must be >= 1, got {offset_steps}")
    tracked = episode.obs[:, spec.tracked_index].astype(np.float32)
    steps = episode.num_steps
    ahead = np.minimum(np.arange(steps) + offset_steps, steps)
    return tracked[ahead], tracked[np.minimum(ahead + 1, steps)]


def flatten_episodes(
    episodes: Sequence[Episode],
    reps: Sequence[np.ndarray],
    spec: TaskSpec,
    her: bool,
    action_mask: ActionMask | None = None,
    her_offset_steps: int = 1,
    critic_actions: Callable[[Episode], np.ndarray] | None = None,
) -> FlatTransitions:
    """Real transitions of every episode, then (if ``her``) one hindsight copy of each.

    Args:
        episodes: stored episodes.
        reps: per episode, the representation of every observation, ``(T_i + 1, rep_dim)``.
        spec: the task (indices and the reward).
        her: add hindsight copies.
        her_offset_steps: the copies' target is the value reached this many steps ahead (``hindsight_targets``).
        action_mask: the agent's action pattern (masks of ones without one); a hindsight copy keeps its step's
            masks, which depend on the measurement only.
        critic_actions: the action column the critics learn from, per episode ``(T_i, channels)``; None: the
            stored (delivered) intensities. The rewards are always the delivered intensities'.

    Returns:
        The flat transitions, real rows first.
    """
    parts: list[FlatTransitions] = []
    for episode, rep in zip(episodes, reps, strict=True):
        if len(rep) != len(episode.obs):
            raise ValueError(f"{len(rep)} representations for {len(episode.obs)} observations")
        target = episode.obs[:, spec.target_index].astype(np.float32)
        tracked = episode.obs[:, spec.tracked_index].astype(np.float32)
        previews = episode.obs[:, list(spec.preview_indices)].astype(np.float32)
        if action_mask is None:
            masks = np.ones((len(episode.obs), episode.actions.shape[1]), dtype=np.float32)
        else:
            masks = action_mask(episode.obs)
        parts.append(
            FlatTransitions(
                reps=rep[:-1],
                targets=target[:-1],
                actions=episode.actions if critic_actions is None else critic_actions(episode),
                rewards=episode.rewards.astype(np.float32),
                next_reps=rep[1:],
                next_targets=target[1:],
                dones=episode.terminated.astype(np.float32),
                hindsight=np.zeros(episode.num_steps, dtype=bool),
                tracked=tracked[:-1],
                next_tracked=tracked[1:],
                masks=masks[:-1],
                next_masks=masks[1:],
                previews=previews[:-1],
                next_previews=previews[1:],
            )
        )
    if her:
        for real, episode in zip(list(parts), episodes, strict=True):
            reached, next_reached = hindsight_targets(episode, spec, her_offset_steps)
            ahead = [hindsight_targets(episode, spec, her_offset_steps + k) for k in spec.preview_steps]
            previews = np.stack([now for now, _ in ahead], axis=1) if ahead else real.previews
            next_previews = np.stack([then for _, then in ahead], axis=1) if ahead else real.next_previews
            previous = np.concatenate([np.zeros_like(episode.actions[:1]), episode.actions[:-1]])
            reward = reward_terms(episode.obs[1:, spec.tracked_index], reached, episode.actions, spec, previous)
            reward = reward["total"]
            parts.append(
                real._replace(
                    targets=reached,
                    rewards=reward.astype(np.float32),
                    next_targets=next_reached,
                    hindsight=np.ones(episode.num_steps, dtype=bool),
                    previews=previews,
                    next_previews=next_previews,
                )
            )
    return FlatTransitions(*(np.concatenate(column) for column in zip(*parts, strict=True)))


def goal_features(
    scaler: ObservationScaler, tracked: np.ndarray, target: np.ndarray, error_input: bool,
    previews: np.ndarray | None = None,
) -> np.ndarray:
    """What the networks see of the target: ``target_norm``, then (if ``error_input``) the error feature, then each
    preview's ``target_norm``.

    Args:
        scaler: the task's normalisation.
        tracked: measured tracked value (physical unit), shape ``(N,)``.
        target: target (same unit), shape ``(N,)``.
        error_input: add :meth:`ObservationScaler.error_feature`.
        previews: the target ahead (same unit), shape ``(N, previews)``; None: none.

    Returns:
        float32 ``(N, 1 + error_input + previews)``.
    """
    columns = [scaler.target_norm(target)]
    if error_input:
        columns.append(scaler.error_feature(tracked, target))
    if previews is not None:
        columns.extend(scaler.target_norm(previews[:, k]) for k in range(previews.shape[1]))
    return np.stack(columns, axis=-1)


class FlatBuffer:
    """The temporary buffer as tensors, sampled uniformly with replacement.

    Args:
        transitions: flat transitions.
        scaler: normalises the targets; the network input is ``concat(rep, goal_features)``.
        error_input: the goal features include the tracking-error feature.
    """

    def __init__(self, transitions: FlatTransitions, scaler: ObservationScaler, error_input: bool = False) -> None:
        self.transitions = transitions
        t = transitions
        goal = goal_features(scaler, t.tracked, t.targets, error_input, t.previews)
        next_goal = goal_features(scaler, t.next_tracked, t.next_targets, error_input, t.next_previews)
        self.obs = torch.from_numpy(np.concatenate([t.reps, goal], axis=1))
        self.next_obs = torch.from_numpy(np.concatenate([t.next_reps, next_goal], axis=1))
        self.actions = torch.from_numpy(np.ascontiguousarray(transitions.actions, dtype=np.float32))
        self.rewards = torch.from_numpy(transitions.rewards)
        self.dones = torch.from_numpy(transitions.dones)
        self.masks = torch.from_numpy(np.ascontiguousarray(transitions.masks, dtype=np.float32))
        self.next_masks = torch.from_numpy(np.ascontiguousarray(transitions.next_masks, dtype=np.float32))

    def __len__(self) -> int:
        return len(self.rewards)

    def sample(self, batch_size: int, generator: torch.Generator | None = None) -> SACBatch:
        """``batch_size`` rows drawn uniformly with replacement."""
        index = torch.randint(len(self), (batch_size,), generator=generator)
        return SACBatch(
            self.obs[index], self.actions[index], self.rewards[index], self.next_obs[index], self.dones[index],
            self.masks[index], self.next_masks[index],
        )  # fmt: skip


Encoder = Callable[[Sequence[Episode]], list[np.ndarray]]
"""Maps episodes to per-observation representations ``(T_i + 1, rep_dim)`` (the GRU, or plain normalisation)."""


def build_flat_buffer(
    episodes: Sequence[Episode],
    encode: Encoder,
    scaler: ObservationScaler,
    her: bool,
    error_input: bool = False,
    action_mask: ActionMask | None = None,
    her_offset_steps: int = 1,
    critic_actions: Callable[[Episode], np.ndarray] | None = None,
) -> FlatBuffer:
    """Re-encode ``episodes`` with ``encode`` and build the temporary buffer (with hindsight copies if ``her``)."""
    flat = flatten_episodes(episodes, encode(episodes), scaler.spec, her, action_mask, her_offset_steps,
                            critic_actions)  # fmt: skip
    return FlatBuffer(flat, scaler, error_input)
