"""Soft Actor-Critic with a sigmoid-squashed Gaussian policy (actions are normalised intensities in [0, 1]).

Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and Applications" (arXiv:1812.05905): twin Q networks,
Polyak-averaged target networks, automatic entropy tuning. The paper we follow (Wannawas et al.) squashes the
policy with a sigmoid instead of SAC's tanh, so the log-probability carries the sigmoid's Jacobian:
``log pi(a) = log N(u; mu, sigma) - sum log sigmoid'(u)`` with ``a = sigmoid(u)`` and
``log sigmoid'(u) = log s(u) + log(1 - s(u)) = -softplus(-u) - softplus(u)`` (stable for any ``u``).

The update is a function, ``sac_update(nets, optimisers, batch, config) -> dict``, so that it can be tested alone.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

LOG_STD_MIN = -5.0
"""Lower bound of the policy's pre-squash log standard deviation (as in CleanRL's SAC)."""

LOG_STD_MAX = 2.0
"""Upper bound of the policy's pre-squash log standard deviation."""

LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)
"""``log sqrt(2 pi)``, the Gaussian log-density's constant."""


class SACBatch(NamedTuple):
    """A minibatch of transitions as the networks see them.

    Attributes:
        obs: policy/critic inputs, shape ``(batch, obs_dim)``.
        actions: applied normalised intensities in [0, 1], shape ``(batch, channels)``.
        rewards: shape ``(batch,)``.
        next_obs: inputs after the step, shape ``(batch, obs_dim)``.
        dones: 1.0 where the step ended in a terminal state (no bootstrap), else 0.0, shape ``(batch,)``.
        masks: action pattern at ``obs`` (``fesrl.control.action_pattern``): the policy's intensities are
            multiplied by it before the critics see them, shape ``(batch, channels)``; None: no pattern.
        next_masks: the same at ``next_obs``.
    """

    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    dones: torch.Tensor
    masks: torch.Tensor | None = None
    next_masks: torch.Tensor | None = None


def relu_trunk(in_dim: int, hidden_sizes: tuple[int, ...]) -> nn.Sequential:
    """``Linear + ReLU`` layers ``in_dim -> hidden_sizes...`` (empty: the identity)."""
    layers: list[nn.Module] = []
    for width in hidden_sizes:
        layers += [nn.Linear(in_dim, width), nn.ReLU()]
        in_dim = width
    return nn.Sequential(*layers)


def mlp(in_dim: int, hidden_sizes: tuple[int, ...], out_dim: int) -> nn.Sequential:
    """ReLU multilayer perceptron ``in_dim -> hidden_sizes... -> out_dim`` with a linear output."""
    width = hidden_sizes[-1] if hidden_sizes else in_dim
    return nn.Sequential(*relu_trunk(in_dim, hidden_sizes), nn.Linear(width, out_dim))


def sigmoid_log_jacobian(u: torch.Tensor) -> torch.Tensor:
    """``log sigmoid'(u) = log s(u) + log(1 - s(u))``, element-wise and stable for large ``|u|``."""
    return -F.softplus(-u) - F.softplus(u)


def squashed_log_prob(
    u: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor, mask: torch.Tensor | None = None
) -> torch.Tensor:
    """Log density of ``a = sigmoid(u)``, ``u ~ N(mean, exp(log_std)^2)`` per channel, summed over channels.

    Args:
        u: pre-squash values, shape ``(batch, channels)``.
        mean: Gaussian means, same shape.
        log_std: Gaussian log standard deviations, same shape.
        mask: 1 where a channel is free, 0 where an action pattern zeroes it (its intensity, hence its density, does
            not count); None: every channel counts.

    Returns:
        ``log p(a)`` with respect to Lebesgue measure on ``[0, 1]^channels``, shape ``(batch,)``.
    """
    z = (u - mean) * torch.exp(-log_std)
    per_channel = -0.5 * z.pow(2) - log_std - LOG_SQRT_2PI - sigmoid_log_jacobian(u)
    if mask is not None:
        per_channel = per_channel * mask
    return per_channel.sum(-1)


class QNetwork(nn.Module):
    """Soft Q function ``Q(obs, action) -> (batch,)``."""

    def __init__(self, obs_dim: int, channels: int, hidden_sizes: tuple[int, ...]) -> None:
        super().__init__()
        self.net = mlp(obs_dim + channels, hidden_sizes, 1)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q values, shape ``(batch,)``, for ``obs (batch, obs_dim)`` and ``action (batch, channels)``."""
        return self.net(torch.cat([obs, action], dim=-1)).squeeze(-1)


class SigmoidGaussianActor(nn.Module):
    """Gaussian policy over pre-squash ``u``, squashed into [0, 1] by a sigmoid."""

    def __init__(self, obs_dim: int, channels: int, hidden_sizes: tuple[int, ...]) -> None:
        super().__init__()
        self.trunk = relu_trunk(obs_dim, hidden_sizes)
        width = hidden_sizes[-1] if hidden_sizes else obs_dim
        self.mean = nn.Linear(width, channels)
        self.log_std = nn.Linear(width, channels)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Pre-squash mean and log std, each ``(batch, channels)``, log std squashed into its bounds."""
        features = self.trunk(obs)
        log_std = torch.tanh(self.log_std(features))
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (log_std + 1.0)
        return self.mean(features), log_std

    def sample(
        self, obs: torch.Tensor, generator: torch.Generator | None = None, mask: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised sample and its log density.

        Args:
            obs: shape ``(batch, obs_dim)``.
            generator: source of the Gaussian noise.
            mask: the free channels (``squashed_log_prob``); the action itself is not masked here.

        Returns:
            ``action`` in (0, 1), shape ``(batch, channels)``, and ``log_prob`` of that action under the squashed
            density (change of variables through the sigmoid), shape ``(batch,)``.
        """
        mean, log_std = self(obs)
        noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
        u = mean + log_std.exp() * noise
        return torch.sigmoid(u), squashed_log_prob(u, mean, log_std, mask)

    def deterministic(self, obs: torch.Tensor) -> torch.Tensor:
        """The squashed mean ``sigmoid(mu)``, shape ``(batch, channels)``."""
        return torch.sigmoid(self(obs)[0])


@dataclass
class SACNets:
    """Everything SAC learns.

    Attributes:
        actor: the policy.
        qf1: first soft Q network.
        qf2: second soft Q network.
        qf1_target: Polyak average of ``qf1``; never trained directly.
        qf2_target: Polyak average of ``qf2``.
        log_alpha: log of the entropy temperature, a scalar leaf tensor.
    """

    actor: SigmoidGaussianActor
    qf1: QNetwork
    qf2: QNetwork
    qf1_target: QNetwork
    qf2_target: QNetwork
    log_alpha: torch.Tensor

    @classmethod
    def build(cls, obs_dim: int, channels: int, hidden_sizes: tuple[int, ...], initial_alpha: float = 1.0) -> SACNets:
        """Fresh networks (initialised from torch's global RNG: seed it, or wrap in ``fork_rng``)."""
        qf1 = QNetwork(obs_dim, channels, hidden_sizes)
        qf2 = QNetwork(obs_dim, channels, hidden_sizes)
        qf1_target, qf2_target = copy.deepcopy(qf1), copy.deepcopy(qf2)
        for target in (qf1_target, qf2_target):
            target.requires_grad_(False)
        log_alpha = torch.tensor(math.log(initial_alpha), requires_grad=True)
        actor = SigmoidGaussianActor(obs_dim, channels, hidden_sizes)
        return cls(actor, qf1, qf2, qf1_target, qf2_target, log_alpha)

    def state_dict(self) -> dict[str, object]:
        """All parameters, target networks included."""
        return {
            "actor": self.actor.state_dict(),
            "qf1": self.qf1.state_dict(),
            "qf2": self.qf2.state_dict(),
            "qf1_target": self.qf1_target.state_dict(),
            "qf2_target": self.qf2_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Inverse of :meth:`state_dict`."""
        for name in ("actor", "qf1", "qf2", "qf1_target", "qf2_target"):
            getattr(self, name).load_state_dict(state[name])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])  # type: ignore[arg-type]


@dataclass
class SACOptimisers:
    """One Adam per learner: the actor, both critics together, and the temperature."""

    actor: torch.optim.Optimizer
    critic: torch.optim.Optimizer
    alpha: torch.optim.Optimizer

    @classmethod
    def build(cls, nets: SACNets, lr: float, alpha_lr: float) -> SACOptimisers:
        """Adam optimisers over ``nets``' trainable parameters."""
        critic_params = list(nets.qf1.parameters()) + list(nets.qf2.parameters())
        return cls(
            actor=torch.optim.Adam(nets.actor.parameters(), lr=lr),
            critic=torch.optim.Adam(critic_params, lr=lr),
            alpha=torch.optim.Adam([nets.log_alpha], lr=alpha_lr),
        )

    def state_dict(self) -> dict[str, object]:
        """Optimiser states (Adam moments and step counts)."""
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(), "alpha": self.alpha.state_dict()}

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Inverse of :meth:`state_dict`."""
        for name in ("actor", "critic", "alpha"):
            getattr(self, name).load_state_dict(state[name])


@dataclass(frozen=True)
class SACUpdateConfig:
    """Hyper-parameters of one SAC update."""

    gamma: float = 0.99
    """Discount factor per control step."""
    tau: float = 0.005
    """Polyak factor: ``target <- tau * online + (1 - tau) * target`` after every update."""
    target_entropy: float = -1.0
    """Entropy the temperature tunes towards; ``-channels`` (Haarnoja et al. 2018)."""
    autotune: bool = True
    """Learn the temperature; if False, ``alpha = exp(log_alpha)`` stays at its initial value."""
    smooth_temporal: float = 0.0
    """CAPS temporal weight (Mysore et al. 2021, "Regularizing action policies for smooth control with reinforcement
    learning"): the actor's loss adds it times the mean distance between its mean actions at ``obs`` and ``next_obs``;
    0: off (the paper's SAC)."""
    smooth_spatial: float = 0.0
    """CAPS spatial weight: the mean distance between its mean actions at ``obs`` and at ``obs`` plus Gaussian noise
    of ``smooth_sigma``; 0: off."""
    smooth_sigma: float = 0.05
    """Standard deviation of the spatial term's input noise, in the networks' normalised input units."""


def polyak_update(online: nn.Module, target: nn.Module, tau: float) -> None:
    """``target <- tau * online + (1 - tau) * target``, in place."""
    with torch.no_grad():
        for p_target, p in zip(target.parameters(), online.parameters(), strict=True):
            p_target.lerp_(p, tau)


def free_channel_target(target_entropy: float, masks: torch.Tensor | None) -> float | torch.Tensor:
    """The temperature's entropy target per sample: ``target_entropy`` (all channels) scaled to the channels an action
    pattern leaves free, as the log-probabilities count only those; unchanged where every channel is free."""
    if masks is None:
        return target_entropy
    channels = masks.shape[-1]
    free = masks.sum(-1)
    return torch.where(free == channels, torch.full_like(free, target_entropy), target_entropy * free / channels)


def smoothness_loss(
    actor: SigmoidGaussianActor, batch: SACBatch, config: SACUpdateConfig, generator: torch.Generator | None = None
) -> torch.Tensor | None:
    """CAPS's temporal and spatial terms (``SACUpdateConfig.smooth_*``) on the actor's mean action (sigmoid(mu),
    masked as the critics see it), or None when both weights are 0: mean Euclidean distances over the batch."""
    if config.smooth_temporal <= 0.0 and config.smooth_spatial <= 0.0:
        return None
    now = actor.deterministic(batch.obs)
    if batch.masks is not None:
        now = now * batch.masks
    loss = now.new_zeros(())
    if config.smooth_temporal > 0.0:
        after = actor.deterministic(batch.next_obs)
        if batch.next_masks is not None:
            after = after * batch.next_masks
        loss = loss + config.smooth_temporal * (now - after).norm(dim=-1).mean()
    if config.smooth_spatial > 0.0:
        noise = torch.randn(batch.obs.shape, generator=generator, dtype=batch.obs.dtype) * config.smooth_sigma
        near = actor.deterministic(batch.obs + noise)
        if batch.masks is not None:
            near = near * batch.masks
        loss = loss + config.smooth_spatial * (now - near).norm(dim=-1).mean()
    return loss


def sac_update(
    nets: SACNets,
    optimisers: SACOptimisers,
    batch: SACBatch,
    config: SACUpdateConfig,
    generator: torch.Generator | None = None,
) -> dict[str, float]:
    """One gradient step on the critics, the actor and the temperature, then a Polyak step on the targets.

    Args:
        nets: networks, updated in place.
        optimisers: their optimisers.
        batch: minibatch of transitions.
        config: discount, Polyak factor, target entropy.
        generator: source of the policy's sampling noise (the agent's own, for reproducibility).

    Returns:
        ``losses/qf1``, ``losses/qf2``, ``losses/actor``, ``losses/alpha``, ``charts/alpha``, ``charts/entropy``
        (minus the mean log-probability of the actor's fresh samples), ``charts/q_mean``.
    """
    alpha = nets.log_alpha.exp().detach()

    with torch.no_grad():
        next_actions, next_log_prob = nets.actor.sample(batch.next_obs, generator, batch.next_masks)
        if batch.next_masks is not None:
            next_actions = next_actions * batch.next_masks
        next_q = torch.min(nets.qf1_target(batch.next_obs, next_actions), nets.qf2_target(batch.next_obs, next_actions))
        soft_next_v = next_q - alpha * next_log_prob
        q_target = batch.rewards + config.gamma * (1.0 - batch.dones) * soft_next_v

    q1 = nets.qf1(batch.obs, batch.actions)
    q2 = nets.qf2(batch.obs, batch.actions)
    qf1_loss = F.mse_loss(q1, q_target)
    qf2_loss = F.mse_loss(q2, q_target)
    optimisers.critic.zero_grad(set_to_none=True)
    (qf1_loss + qf2_loss).backward()
    optimisers.critic.step()

    # Freeze the critics while the actor learns: their weight gradients would be wasted work (about a fifth of
    # the update) and would linger until the next critic step.
    nets.qf1.requires_grad_(False)
    nets.qf2.requires_grad_(False)
    actions, log_prob = nets.actor.sample(batch.obs, generator, batch.masks)
    if batch.masks is not None:
        actions = actions * batch.masks
    q_pi = torch.min(nets.qf1(batch.obs, actions), nets.qf2(batch.obs, actions))
    actor_loss = (alpha * log_prob - q_pi).mean()
    smoothness = smoothness_loss(nets.actor, batch, config, generator)
    if smoothness is not None:
        actor_loss = actor_loss + smoothness
    optimisers.actor.zero_grad(set_to_none=True)
    actor_loss.backward()
    optimisers.actor.step()
    nets.qf1.requires_grad_(True)
    nets.qf2.requires_grad_(True)

    # Important: detach log_prob, the temperature loss must not move the actor.
    target_entropy = free_channel_target(config.target_entropy, batch.masks)
    alpha_loss = -(nets.log_alpha * (log_prob.detach() + target_entropy)).mean()
    if config.autotune:
        optimisers.alpha.zero_grad(set_to_none=True)
        alpha_loss.backward()
        optimisers.alpha.step()

    polyak_update(nets.qf1, nets.qf1_target, config.tau)
    polyak_update(nets.qf2, nets.qf2_target, config.tau)

    return {
        "losses/qf1": qf1_loss.item(),
        "losses/qf2": qf2_loss.item(),
        "losses/actor": actor_loss.item(),
        "losses/alpha": alpha_loss.item(),
        "charts/alpha": nets.log_alpha.exp().item(),
        "charts/entropy": -log_prob.mean().item(),
        "charts/q_mean": q1.mean().item(),
    }
