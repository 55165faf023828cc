"""SAC core: the sigmoid-squashed density, action bounds, and one update's bookkeeping."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from fesrl.control.sac import (
    SACBatch,
    SACNets,
    SACOptimisers,
    SACUpdateConfig,
    SigmoidGaussianActor,
    sac_update,
    sigmoid_log_jacobian,
    squashed_log_prob,
)

torch.set_num_threads(1)

EXPECTED_METRICS = {"losses/qf1", "losses/qf2", "losses/actor", "losses/alpha", "charts/alpha", "charts/entropy"}


def normal_cdf(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.vectorize(math.erf)(x / math.sqrt(2.0)))


@pytest.mark.parametrize(("mean", "std"), [(0.0, 1.0), (1.5, 0.4), (-2.0, 2.5)])
def test_squashed_log_prob_matches_numerical_density(mean: float, std: float) -> None:
    # P(A <= a) = Phi((logit(a) - mean) / std); its finite-difference derivative is the density of A = sigmoid(U).
    a = np.linspace(0.02, 0.98, 49)
    step = 1e-6

    def cdf(x: np.ndarray) -> np.ndarray:
        return normal_cdf((np.log(x / (1.0 - x)) - mean) / std)

    numerical = (cdf(a + step) - cdf(a - step)) / (2.0 * step)
    u = torch.logit(torch.tensor(a, dtype=torch.float64))[:, None]
    log_p = squashed_log_prob(u, torch.full_like(u, mean), torch.full_like(u, math.log(std)))
    np.testing.assert_allclose(log_p.exp().numpy(), numerical, rtol=1e-5, atol=1e-7)


def test_squashed_density_integrates_to_one() -> None:
    a = torch.linspace(1e-7, 1.0 - 1e-7, 200_001, dtype=torch.float64)
    u = torch.logit(a)[:, None]
    density = squashed_log_prob(u, torch.full_like(u, 0.7), torch.full_like(u, math.log(1.3))).exp()
    assert torch.trapezoid(density, a).item() == pytest.approx(1.0, abs=1e-4)


def test_sigmoid_log_jacobian_is_stable() -> None:
    u = torch.tensor([-200.0, -30.0, 0.0, 30.0, 200.0])
    jac = sigmoid_log_jacobian(u)
    assert torch.isfinite(jac).all()
    s = torch.sigmoid(torch.tensor(0.0))
    assert jac[2].item() == pytest.approx(math.log(s * (1 - s)))
    np.testing.assert_allclose(jac[[0, 4]].numpy(), [-200.0, -200.0], rtol=1e-6)


def test_sample_log_prob_agrees_with_density_of_the_sample() -> None:
    actor = SigmoidGaussianActor(obs_dim=3, channels=2, hidden_sizes=(16,))
    obs = torch.randn(64, 3, generator=torch.Generator().manual_seed(0))
    action, log_prob = actor.sample(obs, torch.Generator().manual_seed(1))
    mean, log_std = actor(obs)
    expected = squashed_log_prob(torch.logit(action.double()), mean.double(), log_std.double())
    np.testing.assert_allclose(log_prob.detach().numpy(), expected.detach().numpy(), rtol=1e-3, atol=1e-3)


def test_actions_stay_in_unit_interval_for_extreme_inputs() -> None:
    torch.manual_seed(0)
    actor = SigmoidGaussianActor(obs_dim=4, channels=3, hidden_sizes=(32, 32))
    obs = torch.cat([torch.randn(256, 4) * 1e4, torch.zeros(1, 4)])
    with torch.no_grad():
        sampled, log_prob = actor.sample(obs, torch.Generator().manual_seed(0))
        mean_action = actor.deterministic(obs)
    for action in (sampled, mean_action):
        assert action.shape == (257, 3)
        assert bool(((action >= 0.0) & (action <= 1.0)).all())
    assert not torch.isnan(log_prob).any()


def make_batch(obs_dim: int, channels: int, size: int, seed: int) -> SACBatch:
    g = torch.Generator().manual_seed(seed)
    return SACBatch(
        obs=torch.randn(size, obs_dim, generator=g),
        actions=torch.rand(size, channels, generator=g),
        rewards=torch.randn(size, generator=g),
        next_obs=torch.randn(size, obs_dim, generator=g),
        dones=torch.zeros(size),
    )


def test_sac_update_metrics_and_polyak_targets() -> None:
    torch.manual_seed(0)
    nets = SACNets.build(obs_dim=5, channels=2, hidden_sizes=(32, 32))
    optimisers = SACOptimisers.build(nets, lr=1e-3, alpha_lr=1e-3)
    config = SACUpdateConfig(gamma=0.9, tau=0.1, target_entropy=-2.0)
    target_before = [p.clone() for p in nets.qf1_target.parameters()]
    alpha_before = nets.log_alpha.item()

    metrics = sac_update(nets, optimisers, make_batch(5, 2, 32, 0), config, torch.Generator().manual_seed(0))

    assert EXPECTED_METRICS <= metrics.keys()
    assert all(math.isfinite(v) for v in metrics.values())
    assert nets.log_alpha.item() != alpha_before
    for old, target, online in zip(target_before, nets.qf1_target.parameters(), nets.qf1.parameters(), strict=True):
        torch.testing.assert_close(target, 0.9 * old + 0.1 * online)
        assert target.grad is None
    assert metrics["charts/alpha"] == pytest.approx(math.exp(nets.log_alpha.item()))


def test_sac_update_is_reproducible_with_a_generator() -> None:
    def run() -> list[torch.Tensor]:
        torch.manual_seed(0)
        nets = SACNets.build(obs_dim=3, channels=1, hidden_sizes=(16,))
        optimisers = SACOptimisers.build(nets, lr=1e-3, alpha_lr=1e-3)
        g = torch.Generator().manual_seed(7)
        for i in range(5):
            sac_update(nets, optimisers, make_batch(3, 1, 16, i), SACUpdateConfig(), g)
        return [p.detach().clone() for p in nets.actor.parameters()]

    for a, b in zip(run(), run(), strict=True):
        assert torch.equal(a, b)


def test_sac_learns_a_one_step_bandit() -> None:
    # gamma = 0: Q is the reward itself, r = -10 (a - 0.7)^2; the policy mean must move to 0.7.
    torch.manual_seed(0)
    nets = SACNets.build(obs_dim=1, channels=1, hidden_sizes=(32, 32), initial_alpha=0.01)
    optimisers = SACOptimisers.build(nets, lr=3e-3, alpha_lr=1e-3)
    config = SACUpdateConfig(gamma=0.0, tau=0.05, target_entropy=-1.0, autotune=False)
    g = torch.Generator().manual_seed(0)
    for _ in range(400):
        actions = torch.rand(128, 1, generator=g)
        batch = SACBatch(
            torch.zeros(128, 1), actions, -10.0 * (actions[:, 0] - 0.7) ** 2, torch.zeros(128, 1), torch.ones(128)
        )
        sac_update(nets, optimisers, batch, config, g)
    with torch.no_grad():
        assert nets.actor.deterministic(torch.zeros(1, 1)).item() == pytest.approx(0.7, abs=0.05)


def test_masks_of_ones_change_nothing_and_masks_reach_the_critics() -> None:
    def updated(masks: torch.Tensor | None) -> list[torch.Tensor]:
        torch.manual_seed(0)
        nets = SACNets.build(obs_dim=4, channels=3, hidden_sizes=(16, 16))
        optimisers = SACOptimisers.build(nets, lr=1e-3, alpha_lr=1e-3)
        batch = make_batch(4, 3, 32, seed=1)._replace(masks=masks, next_masks=masks)
        for _ in range(3):
            sac_update(nets, optimisers, batch, SACUpdateConfig(), torch.Generator().manual_seed(2))
        return [p.detach().clone() for net in (nets.actor, nets.qf1, nets.qf2) for p in net.parameters()]

    plain, ones = updated(None), updated(torch.ones(32, 3))
    assert all(torch.equal(a, b) for a, b in zip(plain, ones, strict=True))
    half = torch.ones(32, 3)
    half[:, 1] = 0.0
    assert not all(torch.equal(a, b) for a, b in zip(plain, updated(half), strict=True))


def test_caps_smoothness_is_off_by_default_and_pulls_mean_actions_together() -> None:
    from fesrl.control.sac import smoothness_loss

    torch.manual_seed(0)
    nets = SACNets.build(obs_dim=4, channels=2, hidden_sizes=(32, 32))
    batch = make_batch(4, 2, 64, 1)
    assert smoothness_loss(nets.actor, batch, SACUpdateConfig()) is None
    temporal = SACUpdateConfig(smooth_temporal=1.0)
    before = smoothness_loss(nets.actor, batch, temporal).item()
    expected = (nets.actor.deterministic(batch.obs) - nets.actor.deterministic(batch.next_obs)).norm(dim=-1).mean()
    assert before == pytest.approx(expected.item()) and before > 0
    spatial = SACUpdateConfig(smooth_spatial=2.0, smooth_sigma=0.1)
    assert smoothness_loss(nets.actor, batch, spatial, torch.Generator().manual_seed(0)).item() > 0
    # gradient steps on the term alone shrink it
    optimiser = torch.optim.Adam(nets.actor.parameters(), lr=1e-2)
    for _ in range(50):
        optimiser.zero_grad()
        smoothness_loss(nets.actor, batch, temporal).backward()
        optimiser.step()
    assert smoothness_loss(nets.actor, batch, temporal).item() < 0.5 * before


def test_caps_changes_the_actor_update_only_when_on() -> None:
    def actor_after(config: SACUpdateConfig) -> list[torch.Tensor]:
        torch.manual_seed(0)
        nets = SACNets.build(obs_dim=3, channels=1, hidden_sizes=(16,))
        optimisers = SACOptimisers.build(nets, lr=1e-3, alpha_lr=1e-3)
        sac_update(nets, optimisers, make_batch(3, 1, 16, 0), config, torch.Generator().manual_seed(7))
        return [p.detach().clone() for p in nets.actor.parameters()]

    plain, zero, on = actor_after(SACUpdateConfig()), actor_after(SACUpdateConfig(smooth_temporal=0.0)), actor_after(
        SACUpdateConfig(smooth_temporal=5.0)
    )
    assert all(torch.equal(a, b) for a, b in zip(plain, zero, strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(plain, on, strict=True))


def test_masked_channels_count_neither_in_the_entropy_nor_in_its_target() -> None:
    from fesrl.control.sac import free_channel_target, squashed_log_prob

    g = torch.Generator().manual_seed(0)
    u, mean = torch.randn(4, 3, generator=g), torch.randn(4, 3, generator=g)
    log_std = torch.full((4, 3), -0.5)
    mask = torch.tensor([[1.0, 1.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1.0, 1.0]])
    full = squashed_log_prob(u, mean, log_std)
    masked = squashed_log_prob(u, mean, log_std, mask)
    per_channel = [squashed_log_prob(u[:, [c]], mean[:, [c]], log_std[:, [c]]) for c in range(3)]
    torch.testing.assert_close(masked[1], per_channel[0][1])
    assert masked[2].item() == 0.0 and masked[0].item() == full[0].item()
    torch.testing.assert_close(masked[3], per_channel[1][3] + per_channel[2][3])
    target = free_channel_target(-3.0, mask)
    assert target.tolist() == [-3.0, -1.0, 0.0, -2.0]
    assert free_channel_target(-3.0, None) == -3.0
