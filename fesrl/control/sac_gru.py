"""The SAC-GRU agent of Wannawas et al.: a GRU state representation, SAC on top, hindsight relabelling.

Interaction phase: ``act`` steps the GRU and the actor (no autograd); ``observe`` stores the raw step. Learning phase
(``learn``, after each episode): train the GRU on the stored episodes, re-encode them all into a temporary buffer with
hindsight copies, then ``updates_per_episode`` SAC updates. ``use_gru=False`` is the ``sac_mlp`` ablation: the
representation is the normalised measured state, everything else is the same code path.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from fesrl.atomic_io import write_atomic
from fesrl.control.action_pattern import action_mask
from fesrl.control.base import Transition
from fesrl.control.incremental import increment_codes, incremental_intensity, previous_intensities
from fesrl.control.replay import Episode, EpisodeReplay, build_flat_buffer, goal_features
from fesrl.control.sac import SACNets, SACOptimisers, SACUpdateConfig, sac_update
from fesrl.control.sac_checkpoint import CHECKPOINT_FORMAT, CheckpointError, checked_checkpoint
from fesrl.control.sac_gru_config import SACGRUConfig
from fesrl.control.state_rep import ObservationScaler, StateRepresentation
from fesrl.envs.tasks import TaskSpec


class SACGRUAgent:
    """SAC-GRU (or SAC-MLP) controller implementing :class:`~fesrl.control.base.Controller`.

    Args:
        task: the scenario's observation layout and reward.
        channels: stimulation channels (action dimension).
        config: hyper-parameters; ``config.seed`` fixes every random choice the agent makes.
    """

    def __init__(self, task: TaskSpec, channels: int, config: SACGRUConfig | None = None) -> None:
        if channels <= 0:
            raise ValueError(f"channels must be > 0, got {channels}")
        self.task, self.channels = task, channels
        self.config = config = config or SACGRUConfig()
        self.obs_dim = len(task.obs_names)
        self.scaler = ObservationScaler(task)
        self._preview_indices = list(task.preview_indices)  # read at every act()
        np_seed, torch_seed, init_seed = np.random.SeedSequence(config.seed).generate_state(3)
        self.rng = np.random.default_rng(int(np_seed))
        self.torch_rng = torch.Generator().manual_seed(int(torch_seed))
        # Initial weights come from torch's global RNG; fork it so that the caller's stream is untouched.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(init_seed))
            self.state_rep = (
                StateRepresentation(task, channels, config.gru_hidden, config.gru_lr) if config.use_gru else None
            )
            rep_dim = self.scaler.feature_dim
            if config.use_gru:
                rep_dim = config.gru_hidden + (self.scaler.feature_dim if config.observation_input else 0)
            goal_dim = (2 if config.error_input else 1) + len(task.preview_steps)
            if config.incremental_step is not None:
                rep_dim += channels  # the intensity delivered at the previous action
            self.nets = SACNets.build(rep_dim + goal_dim, channels, config.hidden_sizes, config.initial_alpha)
        self.optimisers = SACOptimisers.build(self.nets, config.lr, config.alpha_lr)
        target_entropy = channels * config.target_entropy_per_channel
        self.update_config = SACUpdateConfig(
            config.gamma, config.tau, target_entropy=target_entropy, smooth_temporal=config.smooth_temporal,
            smooth_spatial=config.smooth_spatial, smooth_sigma=config.smooth_sigma,
        )  # fmt: skip
        self.action_mask = None
        if config.action_pattern is not None:
            self.action_mask = action_mask(config.action_pattern, task, channels, config.action_pattern_lookahead_s)
        self.replay = EpisodeReplay(config.buffer_capacity_steps)
        self.episodes_done = 0
        self.updates_done = 0
        self._warned_unobserved = False
        self.acting_only = False
        """Loaded to act (``load(..., acting_only=True)``): no replay, episodes are not stored, no learning."""
        self._start_episode(None)

    # ----- interaction phase -------------------------------------------------------------------------------------

    def _start_episode(self, obs: np.ndarray | None) -> None:
        self._obs: list[np.ndarray] = [] if obs is None else [self._check_obs(obs)]
        self._actions: list[np.ndarray] = []
        self._rewards: list[float] = []
        self._terminated: list[bool] = []
        self._hidden = self.state_rep.initial_hidden() if self.state_rep else None
        self._pending: tuple[torch.Tensor, torch.Tensor] | None = None  # (features s[t], action a[t]) to commit
        self._pending_observed = True  # False while _pending holds the asked action: no observe() came yet
        self._last_delivered = np.zeros(self.channels)  # the incremental action's base

    def _check_obs(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape != (self.obs_dim,):
            raise ValueError(f"expected an observation of shape ({self.obs_dim},), got {obs.shape}")
        return obs

    def _close_episode(self) -> None:
        if self._actions and not self.acting_only:
            self.replay.add(
                Episode(
                    obs=np.stack(self._obs),
                    actions=np.stack(self._actions),
                    rewards=np.asarray(self._rewards, dtype=np.float32),
                    terminated=np.asarray(self._terminated, dtype=bool),
                )
            )
            self.episodes_done += 1
        self._start_episode(None)

    def reset(self, obs: np.ndarray) -> None:
        """Start an episode at ``obs`` (an unfinished one before it is stored as it is)."""
        self._close_episode()
        self._start_episode(obs)

    def _policy_input(self, obs: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """``concat(z[t], goal[t])`` ``(1, input_dim)`` and ``s[t]``'s features; commits the last step."""
        features = torch.from_numpy(self.scaler.features(obs))
        if self.state_rep is not None:
            if self._pending is not None:
                if not self._pending_observed:
                    self._warn_unobserved()
                self._hidden = self.state_rep.advance(self._hidden, *self._pending)
            rep = self.state_rep.represent(self._hidden, features)
            if self.config.observation_input:
                rep = torch.cat([rep, features])
        else:
            rep = features
        if self.config.incremental_step is not None:
            rep = torch.cat([rep, torch.from_numpy(self._last_delivered.astype(np.float32))])
        tracked = obs[self.task.tracked_index : self.task.tracked_index + 1]
        target = obs[self.task.target_index : self.task.target_index + 1]
        previews = obs[None, self._preview_indices]
        goal = torch.from_numpy(goal_features(self.scaler, tracked, target, self.config.error_input, previews)[0])
        return torch.cat([rep, goal])[None], features

    def act(self, obs: np.ndarray, explore: bool = False) -> np.ndarray:
        """Normalised intensity per channel in [0, 1], float64 ``(channels,)``.

        During the first ``warmup_episodes`` episodes, ``explore`` draws uniform random actions; later it samples
        the policy; otherwise the policy's mean ``sigmoid(mu)`` is applied. With an ``action_pattern`` the
        intensities are then multiplied by its mask at ``obs``; with an ``incremental_step`` the output is a change
        on the intensity delivered at the last step (``fesrl.control.incremental``).
        """
        obs = self._check_obs(obs)
        policy_input, features = self._policy_input(obs)
        if explore and self.episodes_done < self.config.warmup_episodes:
            action = torch.from_numpy(self.rng.uniform(0.0, 1.0, self.channels).astype(np.float32))
        else:
            with torch.no_grad():
                if explore:
                    action = self.nets.actor.sample(policy_input, self.torch_rng)[0][0]
                else:
                    action = self.nets.actor.deterministic(policy_input)[0]
        if self.action_mask is not None:
            action = action * torch.from_numpy(self.action_mask(obs))
        intensity = action.numpy().astype(np.float64).clip(0.0, 1.0)
        if self.config.incremental_step is not None:  # the output is a change on the last delivered intensity
            intensity = incremental_intensity(self._last_delivered, intensity, self.config.incremental_step)
            self._last_delivered = intensity  # until observe() says what was delivered
            action = torch.from_numpy(intensity.astype(np.float32))
        self._pending, self._pending_observed = (features, action), False
        return intensity

    def _warn_unobserved(self) -> None:
        """A loop that acts without ``observe``: the GRU reads the intensity asked, not the one delivered."""
        if not self._warned_unobserved:
            self._warned_unobserved = True
            warnings.warn("SACGRUAgent.act() again without observe(): the GRU reads the intensity it asked for; pass "
                          "the delivered one, observe(Transition(obs, info['stimulation_delivered'], ...))",
                          stacklevel=4)  # fmt: skip

    def observe(self, transition: Transition) -> None:
        """Store the step; its action, the intensity *delivered* (after the safety gate and the device model), is what
        the GRU reads next and what the replay and the critic learn from."""
        if not self._obs:
            self._obs.append(self._check_obs(transition.obs))
        action = np.clip(np.asarray(transition.action, dtype=np.float32).reshape(self.channels), 0.0, 1.0)
        self._actions.append(action)
        self._rewards.append(float(transition.reward))
        self._terminated.append(bool(transition.terminated))
        self._obs.append(self._check_obs(transition.next_obs))
        features = torch.from_numpy(self.scaler.features(self._obs[-2]))
        self._pending, self._pending_observed = (features, torch.from_numpy(action)), True
        self._last_delivered = action.astype(np.float64)
        if transition.terminated or transition.truncated:
            self._close_episode()

    # ----- learning phase ----------------------------------------------------------------------------------------

    def _encode(self, episodes: Sequence[Episode]) -> list[np.ndarray]:
        if self.state_rep is None:
            encoded = [self.scaler.features(e.obs) for e in episodes]
        else:
            encoded = self.state_rep.encode(episodes)
            if self.config.observation_input:
                measured = [self.scaler.features(e.obs) for e in episodes]
                encoded = [np.concatenate([z, m], axis=1) for z, m in zip(encoded, measured, strict=True)]
        if self.config.incremental_step is None:
            return encoded
        return [np.concatenate([z, previous_intensities(e.actions)], axis=1)
                for z, e in zip(encoded, episodes, strict=True)]  # fmt: skip

    def _critic_actions(self, episode: Episode) -> np.ndarray:
        """The policy outputs that asked for the episode's delivered intensities (incremental action)."""
        assert self.config.incremental_step is not None
        return increment_codes(episode.actions, self.config.incremental_step)

    def learn(self) -> dict[str, float]:
        """Train the GRU, rebuild the temporary buffer, run the SAC updates; mean metrics of the phase.

        Uses finished episodes only (an episode ends on ``terminated``/``truncated`` or at the next ``reset``).
        The SAC updates are skipped while the temporary buffer holds fewer than ``batch_size`` transitions.
        """
        if self.acting_only:
            raise RuntimeError("this agent was loaded to act (acting_only=True): it has no replay to learn from")
        episodes = self.replay.episodes
        if not episodes:
            return {}
        start = time.perf_counter()
        metrics: dict[str, float] = {}
        c = self.config
        if self.state_rep is not None:
            metrics |= self.state_rep.train(
                episodes, c.gru_epochs, c.gru_bptt_steps, c.gru_batch_episodes, self.torch_rng,
                episodes_per_epoch=c.gru_episodes_per_epoch,
            )  # fmt: skip
        critic_actions = None if c.incremental_step is None else self._critic_actions
        buffer = build_flat_buffer(episodes, self._encode, self.scaler, c.her, c.error_input, self.action_mask,
                                   her_offset_steps=c.her_offset_steps, critic_actions=critic_actions)  # fmt: skip
        metrics["charts/buffer_transitions"] = float(len(buffer))
        if len(buffer) >= self.config.batch_size and self.config.updates_per_episode > 0:
            update_start = time.perf_counter()
            sums: dict[str, float] = {}
            for _ in range(self.config.updates_per_episode):
                batch = buffer.sample(self.config.batch_size, self.torch_rng)
                for key, value in sac_update(
                    self.nets, self.optimisers, batch, self.update_config, self.torch_rng
                ).items():
                    sums[key] = sums.get(key, 0.0) + value
            metrics |= {key: value / self.config.updates_per_episode for key, value in sums.items()}
            self.updates_done += self.config.updates_per_episode
            metrics["perf/sac_updates_per_s"] = self.config.updates_per_episode / (time.perf_counter() - update_start)
        metrics["charts/sac_updates"] = float(self.updates_done)
        metrics["perf/learn_s"] = time.perf_counter() - start
        return metrics

    # ----- checkpoints -------------------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, object]:
        """Everything needed to resume exactly, as tensors and plain Python values."""
        return {
            "format": CHECKPOINT_FORMAT,
            "meta": {
                "task": dataclasses.asdict(self.task),
                "obs_dim": self.obs_dim,
                "channels": self.channels,
                "config": dataclasses.asdict(self.config),
            },
            "nets": self.nets.state_dict(),
            "optimisers": self.optimisers.state_dict(),
            "state_rep": self.state_rep.state_dict() if self.state_rep else None,
            "replay": self.replay.state_dict(),
            "rng": {"numpy": self.rng.bit_generator.state, "torch": self.torch_rng.get_state()},
            "counters": {"episodes_done": self.episodes_done, "updates_done": self.updates_done},
            "current_episode": {
                "obs": [torch.from_numpy(o) for o in self._obs],
                "actions": [torch.from_numpy(a) for a in self._actions],
                "rewards": list(self._rewards),
                "terminated": list(self._terminated),
                "hidden": self._hidden,
                "pending": self._pending,
            },
        }

    def save(self, path: Path) -> None:
        """Write the checkpoint to ``path`` atomically (temporary file in the same folder, then ``os.replace``)."""
        if self.acting_only:
            raise RuntimeError("this agent was loaded to act (acting_only=True): saving it would drop its replay")
        path = Path(path)
        write_atomic(path, lambda f: torch.save(self.state_dict(), f))

    @classmethod
    def load(cls, path: Path, expected_task: TaskSpec, expected_channels: int,
             acting_only: bool = False) -> SACGRUAgent:  # fmt: skip
        """Resume an agent saved by :meth:`save`; ``acting_only``: to act only (an evaluation), without reading the
        replay buffer, and never storing an episode (``acting_only``).

        Raises:
            CheckpointError: the file is missing or broken, or was written for another task or channel count.
        """
        config, state = checked_checkpoint(path, expected_task, expected_channels)
        agent = cls(expected_task, expected_channels, config)
        try:
            agent._load_state(state, acting_only)
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise CheckpointError(f"checkpoint {path} is broken: {type(exc).__name__}: {exc}") from exc
        return agent

    def _load_state(self, state: dict[str, object], acting_only: bool = False) -> None:
        self.nets.load_state_dict(state["nets"])  # type: ignore[arg-type]
        self.optimisers.load_state_dict(state["optimisers"])  # type: ignore[arg-type]
        if self.state_rep is not None:
            self.state_rep.load_state_dict(state["state_rep"])  # type: ignore[arg-type]
        self.acting_only = acting_only
        if not acting_only:
            self.replay.load_state_dict(state["replay"])  # type: ignore[arg-type]
        rng = state["rng"]
        self.rng.bit_generator.state = rng["numpy"]  # type: ignore[index]
        self.torch_rng.set_state(rng["torch"])  # type: ignore[index]
        self.episodes_done = int(state["counters"]["episodes_done"])  # type: ignore[index]
        self.updates_done = int(state["counters"]["updates_done"])  # type: ignore[index]
        current = state["current_episode"]
        self._obs = [t.numpy().copy() for t in current["obs"]]  # type: ignore[index]
        self._actions = [t.numpy().copy() for t in current["actions"]]  # type: ignore[index]
        self._rewards = list(current["rewards"])  # type: ignore[index]
        self._terminated = list(current["terminated"])  # type: ignore[index]
        self._hidden = current["hidden"]  # type: ignore[index]
        self._pending = current["pending"]  # type: ignore[index]
