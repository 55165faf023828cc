"""State representation: a GRU that summarises the history of (state, stimulation) into a Markovian state.

Wannawas et al. (Sec. "Our RL system", Fig. 1b): a GRU with 20 hidden units reads ``concat(s[t], a[t])``; a linear
layer after it maps the hidden state to ``s[t+1]`` while it is trained; its hidden state is what the agent sees.

Our reading, fixed here so that acting, encoding and training agree:

* the GRU reads only the *measured* part of the observation, never the target (nor its previews): the target is
  exogenous, and a hidden state that had seen it would contradict a hindsight copy whose target was replaced;
* training (teacher forcing on stored episodes): ``h[t] = GRU(h[t-1], [s[t], a[t]])`` with ``h[-1] = 0``, and
  ``head(h[t])`` predicts ``s[t+1]``; truncated BPTT over windows of ``bptt_steps``, the hidden state carried
  (detached) from one window to the next so that each window starts from the full history;
* representation at time ``t``, before ``a[t]`` is chosen: ``z[t] = GRU(h[t-1], [s[t], 0])``. At ``t = 0`` this
  is the paper's "feed the initial state with a zero action"; later it is the same rule with the real history, so
  that ``z[t]`` has seen the current measurement ``s[t]`` and everything before it, and nothing of the future.

Observations are normalised with the fixed ranges of the :class:`~fesrl.envs.tasks.TaskSpec` (to [-1, 1]);
periodic entries (crank angle, deg) become ``(sin, cos)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from fesrl.control.episode import Episode
from fesrl.envs.tasks import TaskSpec

ERROR_FEATURE_SCALES = 4.0
"""Reward error scales at which the error feature reaches tanh(1) = 0.76 (8 RPM or deg at the default 2); ours."""


class ObservationScaler:
    """Fixed normalisation of a task's observation ``[measured..., target, previews...]``.

    Args:
        spec: the task; its ``obs_low``/``obs_high`` map each non-periodic entry to [-1, 1].
    """

    def __init__(self, spec: TaskSpec) -> None:
        self.spec = spec
        n = len(spec.obs_names)
        self.measured_indices = tuple(i for i in range(n) if i not in spec.goal_indices)
        self._linear = np.array([i for i in self.measured_indices if i not in spec.periodic_indices], dtype=int)
        self._periodic = np.array([i for i in self.measured_indices if i in spec.periodic_indices], dtype=int)
        low, high = np.asarray(spec.obs_low, np.float64), np.asarray(spec.obs_high, np.float64)
        self._low, self._span = low, np.where(high > low, high - low, 1.0)
        self.feature_dim = len(self._linear) + 2 * len(self._periodic)

    def _scale(self, values: np.ndarray, index: int | np.ndarray) -> np.ndarray:
        return 2.0 * (values - self._low[index]) / self._span[index] - 1.0

    def features(self, obs: np.ndarray) -> np.ndarray:
        """Normalised measured state.

        Args:
            obs: physical observations, shape ``(..., obs_dim)``.

        Returns:
            float32, shape ``(..., feature_dim)``: the linear entries in [-1, 1] (in observation order), then
            ``sin`` and ``cos`` of each periodic entry (deg).
        """
        obs = np.asarray(obs, dtype=np.float64)
        linear = self._scale(obs[..., self._linear], self._linear)
        angles = np.deg2rad(obs[..., self._periodic])
        return np.concatenate([linear, np.sin(angles), np.cos(angles)], axis=-1).astype(np.float32)

    def target_norm(self, target: np.ndarray | float) -> np.ndarray:
        """Target (tracked quantity's unit) scaled to [-1, 1] by the target entry's range, float32, same shape."""
        return self._scale(np.asarray(target, dtype=np.float64), self.spec.target_index).astype(np.float32)

    def error_feature(self, tracked: np.ndarray | float, target: np.ndarray | float) -> np.ndarray:
        """``tanh((target - tracked) / (ERROR_FEATURE_SCALES * error_scale))``, float32, same shape.

        The tracking error at a gain fixed by the reward's ``error_scale`` (0.125 per RPM or deg at the default
        2), where the target and measurement entries, normalised over their whole ranges, differ by 0.017 per unit.
        """
        error = np.subtract(target, tracked, dtype=np.float64) / (ERROR_FEATURE_SCALES * self.spec.error_scale)
        return np.tanh(error).astype(np.float32)


def pad_episodes(
    features: Sequence[np.ndarray], actions: Sequence[np.ndarray]
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Stack episodes of possibly different lengths, zero-padded at the end.

    Args:
        features: per episode, normalised measured states, shape ``(T_i + 1, feature_dim)``.
        actions: per episode, applied actions, shape ``(T_i, channels)``.

    Returns:
        ``features (B, T + 1, feature_dim)``, ``actions (B, T, channels)`` with ``T = max T_i``, and ``lengths``
        ``(B,)`` (the ``T_i``).
    """
    lengths = torch.tensor([len(a) for a in actions], dtype=torch.long)
    horizon = int(lengths.max())
    feats = torch.zeros(len(features), horizon + 1, features[0].shape[-1])
    acts = torch.zeros(len(actions), horizon, actions[0].shape[-1])
    for i, (f, a) in enumerate(zip(features, actions, strict=True)):
        feats[i, : len(f)] = torch.from_numpy(np.asarray(f, dtype=np.float32))
        acts[i, : len(a)] = torch.from_numpy(np.asarray(a, dtype=np.float32))
    return feats, acts, lengths


class GRUModel(nn.Module):
    """GRU over ``[features, action]`` and a linear head from hidden state to next normalised measured state."""

    def __init__(self, feature_dim: int, channels: int, hidden_size: int) -> None:
        super().__init__()
        self.feature_dim, self.channels, self.hidden_size = feature_dim, channels, hidden_size
        self.gru = nn.GRU(feature_dim + channels, hidden_size, batch_first=True)
        self.head = nn.Linear(hidden_size, feature_dim)


class StateRepresentation:
    """The GRU, its optimiser, and the three ways the agent uses it: act, encode, train.

    Args:
        spec: the task, for normalisation.
        channels: stimulation channels.
        hidden_size: GRU hidden units (20 in the paper).
        lr: Adam learning rate of the prediction loss.
    """

    def __init__(self, spec: TaskSpec, channels: int, hidden_size: int = 20, lr: float = 1e-3) -> None:
        self.scaler = ObservationScaler(spec)
        self.model = GRUModel(self.scaler.feature_dim, channels, hidden_size)
        self.optimiser = torch.optim.Adam(self.model.parameters(), lr=lr)

    @property
    def hidden_size(self) -> int:
        """Width of the representation."""
        return self.model.hidden_size

    def initial_hidden(self) -> torch.Tensor:
        """``h[-1] = 0``, shape ``(1, 1, hidden)`` (layers, batch, hidden)."""
        return torch.zeros(1, 1, self.hidden_size)

    @torch.no_grad()
    def advance(self, hidden: torch.Tensor, features: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """``h[t] = GRU(h[t-1], [s[t], a[t]])`` once ``a[t]`` was applied; shapes ``(1,1,H)``, ``(F,)``, ``(C,)``."""
        x = torch.cat([features, action]).view(1, 1, -1)
        return self.model.gru(x, hidden)[1]

    @torch.no_grad()
    def represent(self, hidden: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        """``z[t] = GRU(h[t-1], [s[t], 0])``, shape ``(H,)``, from ``h[t-1] (1,1,H)`` and ``s[t] (F,)``."""
        x = torch.cat([features, features.new_zeros(self.model.channels)]).view(1, 1, -1)
        return self.model.gru(x, hidden)[1].view(-1)

    @torch.no_grad()
    def encode(self, episodes: Sequence[Episode]) -> list[np.ndarray]:
        """Representations ``z[0..T]`` of whole episodes, batched, no grad.

        Args:
            episodes: stored episodes (``obs (T+1, obs_dim)``, ``actions (T, channels)``).

        Returns:
            Per episode, float32 ``(T_i + 1, hidden)``.
        """
        if not episodes:
            return []
        feats, acts, lengths = pad_episodes(
            [self.scaler.features(e.obs) for e in episodes], [e.actions for e in episodes]
        )
        batch, horizon = acts.shape[:2]
        hidden_real, _ = self.model.gru(torch.cat([feats[:, :-1], acts], dim=-1))  # h[0..T-1]
        hidden_prev = torch.cat([torch.zeros(batch, 1, self.hidden_size), hidden_real], dim=1)  # h[-1..T-1]
        zero_action = torch.zeros(batch, horizon + 1, self.model.channels)
        x = torch.cat([feats, zero_action], dim=-1).reshape(batch * (horizon + 1), 1, -1)
        z = self.model.gru(x, hidden_prev.reshape(1, batch * (horizon + 1), -1))[1]
        z = z.view(batch, horizon + 1, -1).numpy()
        return [z[i, : int(n) + 1].copy() for i, n in enumerate(lengths)]

    def _loss(
        self,
        feats: torch.Tensor,
        acts: torch.Tensor,
        lengths: torch.Tensor,
        start: int,
        stop: int,
        hidden: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Masked MSE of ``head(h[t])`` against ``s[t+1]`` for ``t`` in ``[start, stop)``; returns loss, weight, h."""
        out, hidden = self.model.gru(torch.cat([feats[:, start:stop], acts[:, start:stop]], dim=-1), hidden)
        error = (self.model.head(out) - feats[:, start + 1 : stop + 1]).pow(2).mean(-1)
        mask = (torch.arange(start, stop)[None, :] < lengths[:, None]).to(error.dtype)
        weight = mask.sum()
        return (error * mask).sum() / weight.clamp(min=1.0), weight, hidden

    @torch.no_grad()
    def prediction_loss(self, episodes: Sequence[Episode]) -> float:
        """Mean squared one-step prediction error of normalised ``s[t+1]`` over ``episodes`` (teacher forcing)."""
        feats, acts, lengths = pad_episodes(
            [self.scaler.features(e.obs) for e in episodes], [e.actions for e in episodes]
        )
        loss, _, _ = self._loss(feats, acts, lengths, 0, acts.shape[1], torch.zeros(1, len(episodes), self.hidden_size))
        return loss.item()

    def train(
        self,
        episodes: Sequence[Episode],
        epochs: int,
        bptt_steps: int,
        batch_episodes: int,
        generator: torch.Generator | None = None,
        *,
        episodes_per_epoch: int | None = None,
    ) -> dict[str, float]:
        """Fit the next-state prediction on stored episodes with truncated BPTT.

        Each epoch visits every episode once (or ``episodes_per_epoch`` of them, drawn without replacement), in
        minibatches of ``batch_episodes`` episodes in random order; each minibatch runs through its episodes in
        windows of ``bptt_steps`` steps, one Adam step per window, the hidden state carried across windows without
        gradient.

        Args:
            episodes: stored episodes.
            epochs: passes over ``episodes``.
            bptt_steps: window length of truncated back-propagation through time (control steps).
            batch_episodes: episodes per minibatch.
            generator: source of the shuffling.
            episodes_per_epoch: at most this many episodes per epoch; None: all.

        Returns:
            ``losses/gru_prediction`` (mean over the last epoch's windows) and ``losses/gru_prediction_first``
            (first epoch), empty if there is nothing to train on.
        """
        if not episodes or epochs <= 0:
            return {}
        epoch_losses: list[float] = []
        for _ in range(epochs):
            total, count = 0.0, 0.0
            order = torch.randperm(len(episodes), generator=generator).tolist()[:episodes_per_epoch]
            for first in range(0, len(order), batch_episodes):
                chosen = [episodes[i] for i in order[first : first + batch_episodes]]
                feats, acts, lengths = pad_episodes(
                    [self.scaler.features(e.obs) for e in chosen], [e.actions for e in chosen]
                )
                hidden = torch.zeros(1, len(chosen), self.hidden_size)
                for start in range(0, acts.shape[1], bptt_steps):
                    stop = min(start + bptt_steps, acts.shape[1])
                    loss, weight, hidden = self._loss(feats, acts, lengths, start, stop, hidden)
                    hidden = hidden.detach()
                    if weight.item() == 0.0:  # every episode of this minibatch already ended
                        continue
                    self.optimiser.zero_grad(set_to_none=True)
                    loss.backward()
                    self.optimiser.step()
                    total += loss.item() * weight.item()
                    count += weight.item()
            epoch_losses.append(total / max(count, 1.0))
        return {"losses/gru_prediction": epoch_losses[-1], "losses/gru_prediction_first": epoch_losses[0]}

    def state_dict(self) -> dict[str, object]:
        """Model and optimiser state."""
        return {"model": self.model.state_dict(), "optimiser": self.optimiser.state_dict()}

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Inverse of :meth:`state_dict`."""
        self.model.load_state_dict(state["model"])  # type: ignore[arg-type]
        self.optimiser.load_state_dict(state["optimiser"])  # type: ignore[arg-type]


__all__ = ["GRUModel", "ObservationScaler", "StateRepresentation", "pad_episodes"]
