"""GRU state representation: normalisation, encode == step-by-step acting, training on a fatiguing plant."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fesrl.control.replay import Episode
from fesrl.control.state_rep import ObservationScaler, StateRepresentation, pad_episodes
from fesrl.envs.tasks import arm_task, cycling_task, reward_terms

torch.set_num_threads(1)

SPEC = arm_task("vertical")
DT_S = 0.1
"""Control period of the synthetic plant, s."""
TAU_S = 0.3
"""Time constant of the first-order angle response, s."""
REST_DEG = 10.0
"""Angle without stimulation, deg."""
GAIN_DEG = 120.0
"""Angle gained at full stimulation by a fresh muscle, deg."""
FATIGUE_PER_S = 0.15
"""Fitness lost per second at full stimulation (fraction of the current fitness)."""
RECOVERY_PER_S = 0.01
"""Fitness recovered per second towards 1."""


def fatiguing_episode(rng: np.random.Generator, steps: int) -> Episode:
    """``y' = (REST + GAIN * fitness * a - y) / TAU``, fitness decaying under stimulation; random held actions."""
    y, fitness = REST_DEG, 1.0
    actions = np.repeat(rng.uniform(0.2, 1.0, steps // 10 + 1), 10)[:steps, None].astype(np.float32)
    targets = np.repeat(rng.uniform(20.0, 100.0, steps // 25 + 1), 25)[: steps + 1]
    obs = [[y, 0.0, targets[0]]]
    for t in range(steps):
        a = float(actions[t, 0])
        dy = (REST_DEG + GAIN_DEG * fitness * a - y) / TAU_S
        y += DT_S * dy
        fitness += DT_S * (-FATIGUE_PER_S * a * fitness + RECOVERY_PER_S * (1.0 - fitness))
        obs.append([y, dy, targets[t + 1]])
    obs_arr = np.asarray(obs, dtype=np.float32)
    rewards = reward_terms(obs_arr[1:, 0], obs_arr[:-1, 2], actions, SPEC)["total"].astype(np.float32)
    return Episode(obs_arr, actions, rewards, np.zeros(steps, dtype=bool))


def test_scaler_normalises_to_unit_range_and_encodes_periodic_angles() -> None:
    arm = ObservationScaler(SPEC)
    np.testing.assert_allclose(arm.features(np.array([0.0, 600.0, 50.0])), [-1.0, 1.0])
    np.testing.assert_allclose(arm.features(np.array([[65.0, 0.0, 0.0]])), [[0.0, 0.0]])
    assert arm.target_norm(130.0) == pytest.approx(1.0)

    cycling = ObservationScaler(cycling_task())
    assert cycling.feature_dim == 3  # cadence, sin(crank), cos(crank)
    f = cycling.features(np.array([[90.0, 40.0, 30.0], [450.0, 40.0, 30.0]]))
    np.testing.assert_allclose(f[0], [0.0, 1.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(f[0], f[1], atol=1e-5)  # 450 deg wraps to 90 deg
    assert f.dtype == np.float32


def test_pad_episodes_shapes_and_lengths() -> None:
    feats, acts, lengths = pad_episodes([np.ones((4, 2)), np.ones((7, 2))], [np.ones((3, 1)), np.ones((6, 1))])
    assert feats.shape == (2, 7, 2) and acts.shape == (2, 6, 1)
    assert lengths.tolist() == [3, 6]
    assert feats[0, 4:].abs().sum() == 0 and acts[0, 3:].abs().sum() == 0


def test_encode_matches_step_by_step_acting_and_the_zero_action_start() -> None:
    torch.manual_seed(0)
    rep = StateRepresentation(SPEC, channels=1, hidden_size=8)
    rng = np.random.default_rng(0)
    episodes = [fatiguing_episode(rng, 30), fatiguing_episode(rng, 17)]  # different lengths: padding
    encoded = rep.encode(episodes)
    assert [z.shape for z in encoded] == [(31, 8), (18, 8)]
    for episode, z in zip(episodes, encoded, strict=True):
        hidden = rep.initial_hidden()
        for t in range(len(episode.obs)):
            features = torch.from_numpy(rep.scaler.features(episode.obs[t]))
            torch.testing.assert_close(torch.from_numpy(z[t]), rep.represent(hidden, features), atol=1e-5, rtol=1e-5)
            if t < episode.num_steps:
                hidden = rep.advance(hidden, features, torch.from_numpy(episode.actions[t]))
    # z[0] is the paper's initialisation: the initial state fed with a zero action from a zero hidden state.
    x = torch.cat([torch.from_numpy(rep.scaler.features(episodes[0].obs[0])), torch.zeros(1)]).view(1, 1, -1)
    with torch.no_grad():
        z0 = rep.model.gru(x, torch.zeros(1, 1, 8))[1].view(-1)
    torch.testing.assert_close(torch.from_numpy(encoded[0][0]), z0, atol=1e-6, rtol=1e-6)


def test_representation_depends_only_on_the_past() -> None:
    torch.manual_seed(0)
    rep = StateRepresentation(SPEC, channels=1, hidden_size=8)
    episode = fatiguing_episode(np.random.default_rng(1), 20)
    changed = episode._replace(obs=episode.obs.copy(), actions=episode.actions.copy())
    changed.obs[12:, :2] += 5.0
    changed.actions[12:] = 0.0
    changed.obs[:, 2] = 99.0  # the target is never read
    z, z_changed = rep.encode([episode, changed])
    np.testing.assert_array_equal(z[:12], z_changed[:12])
    assert not np.allclose(z[12:], z_changed[12:])


def test_training_reduces_prediction_loss_on_a_fatiguing_plant() -> None:
    torch.manual_seed(0)
    rep = StateRepresentation(SPEC, channels=1, hidden_size=20, lr=3e-3)
    rng = np.random.default_rng(0)
    train = [fatiguing_episode(rng, 150) for _ in range(12)]
    held_out = [fatiguing_episode(rng, 150) for _ in range(4)]
    before = rep.prediction_loss(held_out)
    metrics = rep.train(train, epochs=30, bptt_steps=50, batch_episodes=6, generator=torch.Generator().manual_seed(0))
    after = rep.prediction_loss(held_out)
    assert metrics["losses/gru_prediction"] < metrics["losses/gru_prediction_first"]
    assert after < 0.1 * before, (before, after)


def test_training_is_reproducible_and_handles_empty_input() -> None:
    episodes = [fatiguing_episode(np.random.default_rng(3), 40) for _ in range(3)]

    def trained() -> list[torch.Tensor]:
        torch.manual_seed(0)
        rep = StateRepresentation(SPEC, channels=1, hidden_size=6)
        rep.train(episodes, epochs=2, bptt_steps=15, batch_episodes=2, generator=torch.Generator().manual_seed(4))
        return [p.detach().clone() for p in rep.model.parameters()]

    assert all(torch.equal(a, b) for a, b in zip(trained(), trained(), strict=True))
    assert StateRepresentation(SPEC, channels=1).train([], epochs=3, bptt_steps=10, batch_episodes=2) == {}
    assert StateRepresentation(SPEC, channels=1).encode([]) == []


def test_episodes_per_epoch_bounds_the_training_work() -> None:
    # 3 episodes of 40 steps in windows of 15: 3 Adam steps per episode and epoch.
    episodes = [fatiguing_episode(np.random.default_rng(s), 40) for s in range(3)]

    def adam_steps(episodes_per_epoch: int | None) -> int:
        rep = StateRepresentation(SPEC, channels=1, hidden_size=6)
        rep.train(episodes, epochs=2, bptt_steps=15, batch_episodes=1, episodes_per_epoch=episodes_per_epoch)
        return int(next(iter(rep.optimiser.state.values()))["step"])

    assert adam_steps(None) == 2 * 3 * 3
    assert adam_steps(1) == 2 * 1 * 3
    assert adam_steps(10) == 2 * 3 * 3
