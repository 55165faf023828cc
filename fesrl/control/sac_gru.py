"""The SAC-GRU agent of Wannawas et al.: a GRU state representation, SAC on top, hindsight relabelling.

Interaction phase: ``act`` steps the GRU and the actor (no autograd); ``observe`` stores the raw step. Learning phase
(``learn``, after each episode): train the GRU on the stored episodes, re-encode them all into a temporary buffer with
hindsight copies, then ``updates_per_episode`` SAC updates. ``use_gru=False`` is the ``sac_mlp`` ablation: the
representation is the normalised measured state, everything else is the same code path.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from fesrl.atomic_io import write_atomic
from fesrl.control.action_pattern import action_mask
from fesrl.control.base import Transition
from fesrl.control.replay import Episode, EpisodeReplay, build_flat_buffer, goal_features
from fesrl.control.sac import SACNets, SACOptimisers, SACUpdateConfig, sac_update
from fesrl.control.state_rep import ObservationScaler, StateRepresentation
from fesrl.envs.tasks import TaskSpec

CHECKPOINT_FORMAT = "fesrl.sac_gru/1"
"""Tag written into every checkpoint; a file without it is not ours."""


class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed here: broken file, other scenario, other channel count."""


@dataclass(frozen=True)
class CheckpointInfo:
    """What a checkpoint says about itself, read without building an agent (``read_checkpoint_info``).

    Attributes:
        task: the task it was trained on (its ``name`` is the scenario's).
        channels: its stimulation channel count.
        config: its agent settings (``config.use_gru``: ``sac_gru``, else the ``sac_mlp`` ablation).
        episodes_done: training episodes it holds.
    """

    task: TaskSpec
    channels: int
    config: SACGRUConfig
    episodes_done: int

    @property
    def controller_name(self) -> str:
        """The controller config that trains such a checkpoint: ``sac_gru`` or ``sac_mlp``."""
        return "sac_gru" if self.config.use_gru else "sac_mlp"


def _read_checkpoint(path: Path, mmap: bool = False) -> dict[str, Any]:
    """The saved state of a checkpoint (tensors memory-mapped with ``mmap``); ``CheckpointError`` if unreadable."""
    try:
        state = torch.load(Path(path), map_location="cpu", weights_only=True, mmap=mmap)
    except Exception as exc:  # any failure to read means the same to the caller
        raise CheckpointError(f"cannot read checkpoint {path}: {type(exc).__name__}: {exc}") from exc
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint")
    return state


def _checkpoint_task_and_config(path: Path, meta: object) -> tuple[TaskSpec, SACGRUConfig]:
    try:
        assert isinstance(meta, dict)
        saved_task = TaskSpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in meta["task"].items()})
        config = SACGRUConfig(**meta["config"])
    except (AssertionError, KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CheckpointError(f"checkpoint {path} has broken metadata: {exc}") from exc
    return saved_task, config


def read_checkpoint_info(path: Path) -> CheckpointInfo:
    """The metadata and counters of a checkpoint written by ``SACGRUAgent.save``: cheap (tensors are
    memory-mapped, not read), for checks before a run writes anything; ``CheckpointError`` if it is not one."""
    try:
        state = _read_checkpoint(path, mmap=True)
    except CheckpointError as error:
        if "cannot read" not in str(error):
            raise
        state = _read_checkpoint(path)  # not a zip-format file (mmap needs one): read it whole
    meta = state.get("meta")
    task, config = _checkpoint_task_and_config(path, meta)
    try:
        assert isinstance(meta, dict)
        counters = state["counters"]
        assert isinstance(counters, dict)
        return CheckpointInfo(task, int(meta["channels"]), config, int(counters["episodes_done"]))
    except (AssertionError, KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint {path} has broken metadata: {exc}") from exc


@dataclass(frozen=True)
class SACGRUConfig:
    """Hyper-parameters of :class:`SACGRUAgent`."""

    hidden_sizes: tuple[int, ...] = (256, 256)
    """Hidden layer widths of the actor and of each critic."""
    lr: float = 3e-4
    """Adam learning rate of actor and critics."""
    alpha_lr: float = 3e-4
    """Adam learning rate of the entropy temperature."""
    initial_alpha: float = 0.1
    """Entropy temperature before tuning."""
    gamma: float = 0.99
    """Discount factor per control step."""
    tau: float = 0.005
    """Polyak factor of the target critics."""
    target_entropy_per_channel: float = -1.0
    """Entropy the temperature tuning holds, per channel (nats; -1 is SAC's usual ``-action_dim`` in all). Lower
    would let the policy hold a channel nearer 0 intensity; every scenario keeps -1 (docs/notes.md, "SAC-GRU")."""
    batch_size: int = 256
    """Transitions per SAC update."""
    updates_per_episode: int = 1000
    """SAC updates in each learning phase."""
    buffer_capacity_steps: int = 200_000
    """Raw control steps kept in the replay (oldest episodes dropped first)."""
    gru_hidden: int = 20
    """GRU hidden units (20 in the paper)."""
    gru_epochs: int = 5
    """Passes over the stored episodes per learning phase when training the GRU."""
    gru_lr: float = 1e-3
    """Adam learning rate of the GRU's next-state prediction."""
    gru_bptt_steps: int = 50
    """Window of truncated back-propagation through time, control steps."""
    gru_batch_episodes: int = 16
    """Episodes per GRU minibatch."""
    her: bool = True
    """Add a hindsight copy of every transition (target := tracked value reached)."""
    use_gru: bool = True
    """False: the ``sac_mlp`` ablation, the networks see the normalised raw observation."""
    observation_input: bool = False
    """True: actor and critics see ``concat(z[t], s[t], target[t])``, the GRU's summary of the history *and* the
    normalised measurement itself (crank angle as sin/cos), not the summary alone (the paper). Ours, on for cycling
    (docs/notes.md, "SAC-GRU"). No effect with ``use_gru=False`` (the measurement is already the input)."""
    error_input: bool = False
    """True: the networks also see the tracking error at a fixed gain
    (:meth:`~fesrl.control.state_rep.ObservationScaler.error_feature`), recomputed for hindsight copies. Ours: the
    target and measurement, each normalised over its whole range, resolve a few RPM of error only weakly."""
    action_pattern: str | None = None
    """A state-dependent on/off mask on the policy's intensities (:mod:`fesrl.control.action_pattern`):
    ``cycling_selection``, the PID's crank-angle muscle-selection windows; None: every channel free (the paper)."""
    action_pattern_lookahead_s: float = 0.025
    """The pattern is read this far ahead along the crank (s): half the 0.05 s cycling control period, as the PID."""
    gru_episodes_per_epoch: int | None = None
    """At most this many stored episodes (drawn at random) per GRU epoch; None: all of them. Bounds the learning
    phase's GRU cost, which otherwise grows with the buffer (docs/notes.md, "SAC-GRU")."""
    warmup_episodes: int = 2
    """First episodes explored with uniform random actions instead of the policy."""
    seed: int = 0
    """Seed of the agent's own generators (initial weights, exploration, sampling)."""

    def __post_init__(self) -> None:
        for name in ("lr", "alpha_lr", "gru_lr", "initial_alpha"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if self.action_pattern is not None:
            from fesrl.control.action_pattern import ACTION_PATTERNS

            if self.action_pattern not in ACTION_PATTERNS:
                raise ValueError(f"unknown action_pattern {self.action_pattern!r}; choose one of "
                                 f"{', '.join(ACTION_PATTERNS)} or null")  # fmt: skip
        positive = ("batch_size", "buffer_capacity_steps", "gru_hidden", "gru_bptt_steps", "gru_batch_episodes")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not np.isfinite(self.target_entropy_per_channel):
            raise ValueError(f"target_entropy_per_channel must be finite, got {self.target_entropy_per_channel}")
        if self.gru_episodes_per_epoch is not None and self.gru_episodes_per_epoch <= 0:
            raise ValueError(f"gru_episodes_per_epoch must be > 0 or None, got {self.gru_episodes_per_epoch}")
        for name in ("updates_per_episode", "gru_epochs", "warmup_episodes"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.gamma < 1.0 or not 0.0 < self.tau <= 1.0:
            raise ValueError(f"need 0 <= gamma < 1 and 0 < tau <= 1, got gamma={self.gamma}, tau={self.tau}")
        if not self.hidden_sizes or min(self.hidden_sizes) <= 0:
            raise ValueError(f"hidden_sizes must be non-empty positive widths, got {self.hidden_sizes}")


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
            goal_dim = 2 if config.error_input else 1
            self.nets = SACNets.build(rep_dim + goal_dim, channels, config.hidden_sizes, config.initial_alpha)
        self.optimisers = SACOptimisers.build(self.nets, config.lr, config.alpha_lr)
        target_entropy = channels * config.target_entropy_per_channel
        self.update_config = SACUpdateConfig(config.gamma, config.tau, target_entropy=target_entropy)
        self.action_mask = None
        if config.action_pattern is not None:
            self.action_mask = action_mask(config.action_pattern, task, channels, config.action_pattern_lookahead_s)
        self.replay = EpisodeReplay(config.buffer_capacity_steps)
        self.episodes_done = 0
        self.updates_done = 0
        self._start_episode(None)

    # ----- interaction phase -------------------------------------------------------------------------------------

    def _start_episode(self, obs: np.ndarray | None) -> None:
        self._obs: list[np.ndarray] = [] if obs is None else [self._check_obs(obs)]
        self._actions: list[np.ndarray] = []
        self._rewards: list[float] = []
        self._terminated: list[bool] = []
        self._hidden = self.state_rep.initial_hidden() if self.state_rep else None
        self._pending: tuple[torch.Tensor, torch.Tensor] | None = None  # (features s[t], action a[t]) to commit

    def _check_obs(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape != (self.obs_dim,):
            raise ValueError(f"expected an observation of shape ({self.obs_dim},), got {obs.shape}")
        return obs

    def _close_episode(self) -> None:
        if self._actions:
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
                self._hidden = self.state_rep.advance(self._hidden, *self._pending)
            rep = self.state_rep.represent(self._hidden, features)
            if self.config.observation_input:
                rep = torch.cat([rep, features])
        else:
            rep = features
        tracked = obs[self.task.tracked_index : self.task.tracked_index + 1]
        target = obs[self.task.target_index : self.task.target_index + 1]
        goal = torch.from_numpy(goal_features(self.scaler, tracked, target, self.config.error_input)[0])
        return torch.cat([rep, goal])[None], features

    def act(self, obs: np.ndarray, explore: bool = False) -> np.ndarray:
        """Normalised intensity per channel in [0, 1], float64 ``(channels,)``.

        During the first ``warmup_episodes`` episodes, ``explore`` draws uniform random actions; later it samples
        the policy; otherwise the policy's mean ``sigmoid(mu)`` is applied. With an ``action_pattern`` the
        intensities are then multiplied by its mask at ``obs``.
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
        self._pending = (features, action)
        return action.numpy().astype(np.float64).clip(0.0, 1.0)

    def observe(self, transition: Transition) -> None:
        """Store the step; the *applied* action (after the safety gate) is what the GRU reads next."""
        if not self._obs:
            self._obs.append(self._check_obs(transition.obs))
        action = np.clip(np.asarray(transition.action, dtype=np.float32).reshape(self.channels), 0.0, 1.0)
        self._actions.append(action)
        self._rewards.append(float(transition.reward))
        self._terminated.append(bool(transition.terminated))
        self._obs.append(self._check_obs(transition.next_obs))
        features = torch.from_numpy(self.scaler.features(self._obs[-2]))
        self._pending = (features, torch.from_numpy(action))
        if transition.terminated or transition.truncated:
            self._close_episode()

    # ----- learning phase ----------------------------------------------------------------------------------------

    def _encode(self, episodes: Sequence[Episode]) -> list[np.ndarray]:
        if self.state_rep is None:
            return [self.scaler.features(e.obs) for e in episodes]
        encoded = self.state_rep.encode(episodes)
        if not self.config.observation_input:
            return encoded
        measured = [self.scaler.features(e.obs) for e in episodes]
        return [np.concatenate([z, m], axis=1) for z, m in zip(encoded, measured, strict=True)]

    def learn(self) -> dict[str, float]:
        """Train the GRU, rebuild the temporary buffer, run the SAC updates; mean metrics of the phase.

        Uses finished episodes only (an episode ends on ``terminated``/``truncated`` or at the next ``reset``).
        The SAC updates are skipped while the temporary buffer holds fewer than ``batch_size`` transitions.
        """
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
        buffer = build_flat_buffer(episodes, self._encode, self.scaler, c.her, c.error_input, self.action_mask)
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
        path = Path(path)
        write_atomic(path, lambda f: torch.save(self.state_dict(), f))

    @classmethod
    def load(cls, path: Path, expected_task: TaskSpec, expected_channels: int) -> SACGRUAgent:
        """Resume an agent saved by :meth:`save`.

        Raises:
            CheckpointError: the file is missing or broken, or was written for another task or channel count.
        """
        state = _read_checkpoint(path)
        meta = state.get("meta")
        saved_task, config = _checkpoint_task_and_config(path, meta)
        if saved_task.name != expected_task.name:
            raise CheckpointError(f"checkpoint {path} is for task '{saved_task.name}', expected '{expected_task.name}'")
        if meta["obs_dim"] != len(expected_task.obs_names):
            raise CheckpointError(
                f"checkpoint {path} has obs dim {meta['obs_dim']}, task '{expected_task.name}' has "
                f"{len(expected_task.obs_names)}"
            )
        if meta["channels"] != expected_channels:
            raise CheckpointError(f"checkpoint {path} has {meta['channels']} channel(s), expected {expected_channels}")
        if saved_task != expected_task:
            changed = [
                f.name
                for f in dataclasses.fields(TaskSpec)
                if getattr(saved_task, f.name) != getattr(expected_task, f.name)
            ]
            raise CheckpointError(f"checkpoint {path}: task '{expected_task.name}' differs in {', '.join(changed)}")
        agent = cls(expected_task, expected_channels, config)
        try:
            agent._load_state(state)
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise CheckpointError(f"checkpoint {path} is broken: {type(exc).__name__}: {exc}") from exc
        return agent

    def _load_state(self, state: dict[str, object]) -> None:
        self.nets.load_state_dict(state["nets"])  # type: ignore[arg-type]
        self.optimisers.load_state_dict(state["optimisers"])  # type: ignore[arg-type]
        if self.state_rep is not None:
            self.state_rep.load_state_dict(state["state_rep"])  # type: ignore[arg-type]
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
