"""The SAC-GRU agent end to end on a synthetic fatiguing plant: protocol, reproducibility, checkpoints, learning."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from fesrl.control.base import Controller, Transition
from fesrl.control.replay import FlatBuffer, flatten_episodes
from fesrl.control.sac_checkpoint import CheckpointError, read_checkpoint_info
from fesrl.control.sac_gru import SACGRUAgent
from fesrl.control.sac_gru_config import SACGRUConfig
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
FATIGUE_PER_S = 0.05
"""Fitness lost per second at full stimulation (fraction of the current fitness)."""
RECOVERY_PER_S = 0.01
"""Fitness recovered per second towards 1."""
TARGET_HOLD_STEPS = 25
"""Steps each random target is held."""

TINY = SACGRUConfig(
    hidden_sizes=(32, 32),
    batch_size=32,
    updates_per_episode=10,
    gru_hidden=8,
    gru_epochs=1,
    gru_bptt_steps=10,
    warmup_episodes=1,
    seed=3,
)


class FatiguingPlant:
    """``y' = (REST + GAIN * fitness * a - y) / TAU`` with fitness decaying under stimulation; observation
    ``[angle_deg, velocity_deg_s, target_deg]`` as in the vertical-arm task; random held targets."""

    def __init__(self, rng: np.random.Generator, steps: int) -> None:
        self.rng, self.steps = rng, steps

    def reset(self) -> np.ndarray:
        self.t, self.y, self.velocity, self.fitness = 0, REST_DEG, 0.0, 1.0
        n = self.steps // TARGET_HOLD_STEPS + 1
        self.targets = np.repeat(self.rng.uniform(20.0, 100.0, n), TARGET_HOLD_STEPS)[: self.steps + 1]
        return self.obs()

    def obs(self) -> np.ndarray:
        return np.array([self.y, self.velocity, self.targets[self.t]], dtype=np.float32)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, float, bool]:
        """Returns ``next_obs, reward, |error| in deg, truncated``."""
        a = float(np.clip(action[0], 0.0, 1.0))
        target = self.targets[self.t]
        self.velocity = (REST_DEG + GAIN_DEG * self.fitness * a - self.y) / TAU_S
        self.y += DT_S * self.velocity
        self.fitness += DT_S * (-FATIGUE_PER_S * a * self.fitness + RECOVERY_PER_S * (1.0 - self.fitness))
        self.t += 1
        reward = float(reward_terms(self.y, target, np.array([a]), SPEC)["total"])
        return self.obs(), reward, abs(self.y - target), self.t >= self.steps


def run_episode(agent: SACGRUAgent, plant: FatiguingPlant, explore: bool, gate: float = 1.0) -> float:
    """One episode; ``gate`` scales the action like a safety gate would. Returns the mean |error| in deg."""
    obs = plant.reset()
    agent.reset(obs)
    errors = []
    while True:
        applied = gate * agent.act(obs, explore)
        next_obs, reward, error, truncated = plant.step(applied)
        agent.observe(Transition(obs, applied, reward, next_obs, False, truncated))
        errors.append(error)
        obs = next_obs
        if truncated:
            return float(np.mean(errors))


def train(agent: SACGRUAgent, episodes: int, plant_seed: int = 0, steps: int = 30) -> None:
    plant = FatiguingPlant(np.random.default_rng(plant_seed), steps)
    for _ in range(episodes):
        run_episode(agent, plant, explore=True)
        agent.learn()


def parameters(agent: SACGRUAgent) -> list[torch.Tensor]:
    tensors = [
        t
        for net in ("actor", "qf1", "qf2", "qf1_target", "qf2_target")
        for t in getattr(agent.nets, net).state_dict().values()
    ]
    tensors.append(agent.nets.log_alpha.detach())
    if agent.state_rep is not None:
        tensors += list(agent.state_rep.model.state_dict().values())
    return tensors


def assert_identical(a: SACGRUAgent, b: SACGRUAgent) -> None:
    pa, pb = parameters(a), parameters(b)
    assert len(pa) == len(pb)
    assert all(torch.equal(x, y) for x, y in zip(pa, pb, strict=True))


def test_agent_is_a_controller_and_acts_in_unit_interval() -> None:
    agent = SACGRUAgent(cycling_task(), channels=6, config=TINY)
    assert isinstance(agent, Controller)
    obs = np.array([359.0, 1e4, -50.0], dtype=np.float32)  # far outside the ranges
    agent.reset(obs)
    for explore in (False, True, True):
        action = agent.act(obs, explore)
        assert action.shape == (6,) and action.dtype == np.float64
        assert ((action >= 0.0) & (action <= 1.0)).all()
    with pytest.raises(ValueError, match="shape"):
        agent.act(np.zeros(4))


def test_config_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="batch_size"):
        SACGRUConfig(batch_size=0)
    with pytest.raises(ValueError, match="gamma"):
        SACGRUConfig(gamma=1.0)
    with pytest.raises(ValueError, match="target_entropy_per_channel"):
        SACGRUConfig(target_entropy_per_channel=float("nan"))
    with pytest.raises(ValueError, match="gru_episodes_per_epoch"):
        SACGRUConfig(gru_episodes_per_epoch=0)


def test_temperature_tuning_holds_the_configured_entropy_per_channel() -> None:
    assert SACGRUAgent(cycling_task(), 6, TINY).update_config.target_entropy == -6.0  # SAC's -action_dim
    agent = SACGRUAgent(cycling_task(), 6, dataclasses.replace(TINY, target_entropy_per_channel=-3.0))
    assert agent.update_config.target_entropy == -18.0


@pytest.mark.parametrize(("observation_input", "error_input"), [(False, False), (True, False), (True, True)])
def test_acting_agrees_with_re_encoding_the_stored_episode_with_gated_actions(
    observation_input: bool, error_input: bool
) -> None:
    # The GRU must read the *applied* action (here halved by a "gate"), online and when re-encoding; with
    # observation_input / error_input the networks also see the normalised measurement / the error feature, in
    # both paths alike.
    config = dataclasses.replace(TINY, observation_input=observation_input, error_input=error_input)
    agent = SACGRUAgent(SPEC, 1, config)
    plant = FatiguingPlant(np.random.default_rng(0), 20)
    obs = plant.reset()
    agent.reset(obs)
    acted = []
    for _ in range(20):
        action = agent.act(obs)
        acted.append(action)
        next_obs, reward, _, truncated = plant.step(0.5 * action)
        agent.observe(Transition(obs, 0.5 * action, reward, next_obs, False, truncated))
        obs = next_obs
    episode = agent.replay.episodes[-1]
    np.testing.assert_allclose(episode.actions, 0.5 * np.array(acted), rtol=1e-6)
    z = torch.from_numpy(agent.state_rep.encode([episode])[0][:-1])
    if observation_input:
        z = torch.cat([z, torch.from_numpy(agent.scaler.features(episode.obs[:-1]))], dim=1)
    assert torch.equal(torch.from_numpy(agent._encode([episode])[0][:-1]), z)
    flat = flatten_episodes([episode], agent._encode([episode]), SPEC, her=False)
    buffer = FlatBuffer(flat, agent.scaler, error_input)
    target = torch.from_numpy(agent.scaler.target_norm(episode.obs[:-1, SPEC.target_index]))[:, None]
    goal = [target]
    if error_input:
        error_deg = episode.obs[:-1, SPEC.target_index] - episode.obs[:-1, SPEC.tracked_index]
        goal.append(torch.from_numpy(np.tanh(error_deg / (4.0 * SPEC.error_scale)).astype(np.float32))[:, None])
    net_input = torch.cat([z, *goal], dim=1)
    assert agent.nets.actor.trunk[0].in_features == net_input.shape[1]
    torch.testing.assert_close(buffer.obs, net_input)
    with torch.no_grad():
        recomputed = agent.nets.actor.deterministic(net_input).numpy()
    np.testing.assert_allclose(recomputed, np.array(acted), atol=1e-5)


@pytest.mark.parametrize("use_gru", [True, False])
def test_same_seed_gives_identical_weights(use_gru: bool) -> None:
    config = dataclasses.replace(TINY, use_gru=use_gru)
    a, b, c = (
        SACGRUAgent(SPEC, 1, config),
        SACGRUAgent(SPEC, 1, config),
        SACGRUAgent(SPEC, 1, dataclasses.replace(config, seed=4)),
    )
    for agent in (a, b, c):
        train(agent, 2)
    assert a.updates_done == 20
    assert_identical(a, b)
    assert not torch.equal(parameters(a)[0], parameters(c)[0])


@pytest.mark.parametrize("use_gru", [True, False])
def test_resumed_agent_matches_uninterrupted(tmp_path: Path, use_gru: bool) -> None:
    config = dataclasses.replace(TINY, use_gru=use_gru)
    plant_rng_seed = 11
    uninterrupted = SACGRUAgent(SPEC, 1, config)
    plant = FatiguingPlant(np.random.default_rng(plant_rng_seed), 30)
    for _ in range(3):
        run_episode(uninterrupted, plant, explore=True)
        uninterrupted.learn()

    first = SACGRUAgent(SPEC, 1, config)
    plant = FatiguingPlant(np.random.default_rng(plant_rng_seed), 30)
    for _ in range(2):
        run_episode(first, plant, explore=True)
        first.learn()
    first.save(tmp_path / "agent.pt")
    del first
    resumed = SACGRUAgent.load(tmp_path / "agent.pt", SPEC, 1)
    assert resumed.episodes_done == 2
    run_episode(resumed, plant, explore=True)
    resumed.learn()

    assert_identical(uninterrupted, resumed)
    for a, b in zip(
        uninterrupted.optimisers.state_dict().values(), resumed.optimisers.state_dict().values(), strict=True
    ):
        for sa, sb in zip(a["state"].values(), b["state"].values(), strict=True):
            assert torch.equal(sa["exp_avg"], sb["exp_avg"])
    assert uninterrupted.episodes_done == resumed.episodes_done == 3


def test_save_load_round_trip_is_atomic_and_complete(tmp_path: Path) -> None:
    agent = SACGRUAgent(SPEC, 1, TINY)
    train(agent, 2)
    path = tmp_path / "ckpt" / "agent.pt"
    agent.save(path)
    agent.save(path)  # overwriting is fine
    assert sorted(p.name for p in path.parent.iterdir()) == ["agent.pt"]
    loaded = SACGRUAgent.load(path, SPEC, 1)
    assert loaded.config == agent.config and loaded.updates_done == agent.updates_done
    assert_identical(agent, loaded)
    assert len(loaded.replay.episodes) == 2
    for ea, eb in zip(agent.replay.episodes, loaded.replay.episodes, strict=True):
        np.testing.assert_array_equal(ea.obs, eb.obs)
    obs = np.array([40.0, 0.0, 70.0], dtype=np.float32)
    agent.reset(obs)
    loaded.reset(obs)
    np.testing.assert_array_equal(agent.act(obs), loaded.act(obs))
    np.testing.assert_array_equal(agent.act(obs, explore=True), loaded.act(obs, explore=True))


def test_load_names_the_mismatch(tmp_path: Path) -> None:
    path = tmp_path / "agent.pt"
    SACGRUAgent(SPEC, 1, TINY).save(path)
    with pytest.raises(CheckpointError, match="task 'vertical', expected 'cycling'"):
        SACGRUAgent.load(path, cycling_task(), 1)
    with pytest.raises(CheckpointError, match="1 channel\\(s\\), expected 2"):
        SACGRUAgent.load(path, SPEC, 2)
    with pytest.raises(CheckpointError, match="error_scale"):
        SACGRUAgent.load(path, arm_task("vertical", error_scale_deg=5.0), 1)

    broken = tmp_path / "broken.pt"
    broken.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(CheckpointError, match="cannot read"):
        SACGRUAgent.load(broken, SPEC, 1)
    with pytest.raises(CheckpointError, match="cannot read"):
        SACGRUAgent.load(tmp_path / "missing.pt", SPEC, 1)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(CheckpointError, match="not a"):
        SACGRUAgent.load(other, SPEC, 1)
    assert issubclass(CheckpointError, ValueError)


@pytest.mark.parametrize("use_gru", [True, False])
def test_checkpoint_info_is_read_without_building_an_agent(tmp_path: Path, use_gru: bool) -> None:
    agent = SACGRUAgent(SPEC, 1, dataclasses.replace(TINY, use_gru=use_gru))
    train(agent, 2)
    path = tmp_path / "agent.pt"
    agent.save(path)
    info = read_checkpoint_info(path)
    assert info.task == SPEC and info.channels == 1 and info.config == agent.config and info.episodes_done == 2
    assert info.controller_name == ("sac_gru" if use_gru else "sac_mlp")
    broken = tmp_path / "broken.pt"
    broken.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(CheckpointError, match="cannot read"):
        read_checkpoint_info(broken)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(CheckpointError, match="not a"):
        read_checkpoint_info(other)
    torch.save({"format": "fesrl.sac_gru/1", "meta": {"task": {}}}, other)
    with pytest.raises(CheckpointError, match="broken metadata"):
        read_checkpoint_info(other)


def test_a_paper_sized_agent_acts_within_the_channel_range() -> None:
    # Its latency (target: under 1 ms) is measured by scripts/bench_learning.py, not asserted here.
    agent = SACGRUAgent(SPEC, 1, SACGRUConfig())  # paper-sized: GRU(20), 256x256 actor
    obs = np.array([40.0, 0.0, 70.0], dtype=np.float32)
    agent.reset(obs)
    actions = np.array([agent.act(obs, explore=True) for _ in range(20)])
    assert actions.shape == (20, 1)
    assert np.all((actions >= 0.0) & (actions <= 1.0)) and np.unique(actions).size > 1  # explores


@pytest.mark.slow
def test_short_training_lowers_tracking_error() -> None:
    config = SACGRUConfig(
        hidden_sizes=(64, 64),
        batch_size=64,
        updates_per_episode=200,
        gru_epochs=3,
        gamma=0.9,
        lr=1e-3,
        alpha_lr=1e-3,
        warmup_episodes=2,
        seed=0,
    )

    def evaluate(agent: SACGRUAgent) -> float:
        plant = FatiguingPlant(np.random.default_rng(123), 100)
        return float(np.mean([run_episode(agent, plant, explore=False) for _ in range(3)]))

    agent = SACGRUAgent(SPEC, 1, config)
    untrained = evaluate(agent)
    train(agent, episodes=6, plant_seed=1000, steps=100)
    trained = evaluate(agent)
    # Untrained: ~23 deg; after 6 episodes (~4 s) about 2-3 deg on seeds 0-3.
    assert trained < 0.3 * untrained, (untrained, trained)


def test_action_pattern_masks_acting_and_every_stored_transition() -> None:
    from fesrl.control.action_pattern import action_mask
    from fesrl.physiology.cycling_pattern import muscle_selection_pattern

    spec = cycling_task()
    config = dataclasses.replace(TINY, action_pattern="cycling_selection", warmup_episodes=0)
    agent = SACGRUAgent(spec, 6, config)
    rng = np.random.default_rng(0)
    obs = np.array([10.0, 40.0, 40.0], dtype=np.float32)
    agent.reset(obs)
    for _ in range(40):
        action = agent.act(obs, explore=True)
        ahead = obs[0] + obs[1] * 6.0 * config.action_pattern_lookahead_s  # as the PID reads its pattern
        mask = muscle_selection_pattern(ahead, obs[1])
        assert (action[mask == 0] == 0).all() and (action[mask == 1] > 0).all()
        next_obs = np.array([(obs[0] + rng.uniform(5, 20)) % 360, rng.uniform(20, 50), 40.0], dtype=np.float32)
        agent.observe(Transition(obs, action, -1.0, next_obs, False, False))
        obs = next_obs
    agent.reset(obs)
    episode = agent.replay.episodes[-1]
    flat = flatten_episodes([episode], agent._encode([episode]), spec, her=True, action_mask=agent.action_mask)
    expected = action_mask("cycling_selection", spec, 6, 0.025)(episode.obs[:-1])
    np.testing.assert_array_equal(flat.masks, np.tile(expected, (2, 1)))
    assert (flat.actions[flat.masks == 0] == 0).all()
    assert agent.learn()["charts/sac_updates"] == TINY.updates_per_episode
    with pytest.raises(ValueError, match="needs the 6-channel cycling task"):
        SACGRUAgent(SPEC, 1, config)
    with pytest.raises(ValueError, match="unknown action_pattern"):
        SACGRUAgent(spec, 6, dataclasses.replace(config, action_pattern="nosuch"))


def test_acting_only_agent_reads_no_replay_and_stores_no_episode(tmp_path: Path) -> None:
    agent = SACGRUAgent(SPEC, 1, TINY)
    train(agent, 2)
    path = tmp_path / "agent.pt"
    agent.save(path)
    acting = SACGRUAgent.load(path, SPEC, 1, acting_only=True)
    assert_identical(agent, acting)
    assert acting.replay.episodes == [] and acting.acting_only
    plant = FatiguingPlant(np.random.default_rng(5), 30)
    run_episode(acting, plant, explore=False)
    run_episode(acting, plant, explore=False)
    assert acting.replay.episodes == []
    with pytest.raises(RuntimeError, match="loaded to act"):
        acting.learn()
    with pytest.raises(RuntimeError, match="loaded to act"):
        acting.save(tmp_path / "other.pt")
    # it acts as the full agent does on the same steps
    full = SACGRUAgent.load(path, SPEC, 1)
    assert run_episode(full, FatiguingPlant(np.random.default_rng(6), 30), explore=False) == run_episode(
        acting, FatiguingPlant(np.random.default_rng(6), 30), explore=False
    )


def test_the_gru_reads_the_observed_action_and_acting_without_observing_warns() -> None:
    obs = np.array([40.0, 0.0, 70.0], dtype=np.float32)
    a, b = SACGRUAgent(SPEC, 1, TINY), SACGRUAgent(SPEC, 1, TINY)
    for agent, delivered in ((a, 0.0), (b, 1.0)):
        agent.reset(obs)
        agent.act(obs)
        agent.observe(Transition(obs, np.array([delivered]), 0.0, obs, False, False))
    assert not np.array_equal(a.act(obs), b.act(obs))  # the same asked action, different delivered ones
    with pytest.warns(UserWarning, match="without observe"):
        a.act(obs)
