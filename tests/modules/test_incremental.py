"""The incremental action: the policy sets a bounded change on the delivered intensity; the critic learns the code
of the change that was delivered."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fesrl.control.base import Transition
from fesrl.control.incremental import increment_codes, incremental_intensity, previous_intensities
from fesrl.control.replay import flatten_episodes
from fesrl.control.sac_gru import SACGRUAgent
from fesrl.control.sac_gru_config import SACGRUConfig

from .test_sac_gru import SPEC, TINY, FatiguingPlant, assert_identical

torch.set_num_threads(1)

unit = st.floats(0.0, 1.0)
steps = st.floats(0.01, 1.0)


@settings(max_examples=200, deadline=None)
@given(codes=arrays(np.float64, st.integers(1, 40), elements=unit), step=steps)
def test_a_change_is_never_beyond_the_step_and_its_code_comes_back(codes, step):
    delivered, previous = [], 0.0
    for code in codes:
        previous = float(incremental_intensity(np.array([previous]), np.array([code]), step)[0])
        delivered.append(previous)
    delivered = np.array(delivered)[:, None]
    before = previous_intensities(delivered)[:-1, 0]
    assert ((delivered[:, 0] >= 0) & (delivered[:, 0] <= 1)).all()
    assert (np.abs(delivered[:, 0] - before) <= step + 1e-6).all()
    recovered = increment_codes(delivered, step)[:, 0]
    free = (delivered[:, 0] > 1e-6) & (delivered[:, 0] < 1 - 1e-6)  # not held at a bound of [0, 1]
    np.testing.assert_allclose(recovered[free], codes[free], atol=1e-4)
    assert ((recovered >= 0) & (recovered <= 1)).all()


def test_a_delivered_change_beyond_the_step_is_coded_at_its_nearest_end():
    delivered = np.array([[0.5], [0.1], [0.1]], dtype=np.float32)  # a stop, say: 0.5 up, 0.4 down, then held
    np.testing.assert_allclose(increment_codes(delivered, 0.2)[:, 0], [1.0, 0.0, 0.5])


CONFIG = dataclasses.replace(TINY, incremental_step=0.2)


def run_steps(agent: SACGRUAgent, n: int, seed: int, gate: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` steps on the synthetic plant, the delivered intensity ``gate`` times the asked one: (asked, delivered)."""
    plant = FatiguingPlant(np.random.default_rng(seed), n)
    obs = plant.reset()
    agent.reset(obs)
    asked, delivered = [], []
    for _ in range(n):
        action = agent.act(obs, explore=True)
        applied = gate * action
        next_obs, reward, _, truncated = plant.step(applied)
        agent.observe(Transition(obs, applied, reward, next_obs, False, truncated))
        asked.append(action)
        delivered.append(applied)
        obs = next_obs
    return np.array(asked), np.array(delivered)


@pytest.mark.parametrize("warmup", [1, 0])  # uniform random codes, then the policy's samples
def test_the_agent_moves_each_channel_by_at_most_the_step_from_what_was_delivered(warmup):
    agent = SACGRUAgent(SPEC, 1, dataclasses.replace(CONFIG, warmup_episodes=warmup))
    asked, delivered = run_steps(agent, 40, seed=0, gate=0.5)
    before = np.concatenate([[[0.0]], delivered[:-1]])  # the base of each change: the last delivered intensity
    assert (np.abs(asked - before) <= 0.2 + 1e-9).all() and ((asked >= 0) & (asked <= 1)).all()
    assert np.unique(np.round(asked, 6)).size > 5  # it explores


def test_the_critic_learns_the_codes_of_the_delivered_changes_and_sees_the_last_delivered_intensity():
    agent = SACGRUAgent(SPEC, 1, CONFIG)
    run_steps(agent, 30, seed=1, gate=0.5)
    agent.reset(np.zeros(3, dtype=np.float32))
    (episode,) = agent.replay.episodes
    reps = agent._encode([episode])
    np.testing.assert_array_equal(reps[0][:, -1], previous_intensities(episode.actions)[:, 0])
    flat = flatten_episodes([episode], reps, SPEC, her=True, critic_actions=agent._critic_actions)
    np.testing.assert_array_equal(flat.actions, np.tile(increment_codes(episode.actions, 0.2), (2, 1)))
    assert agent.nets.actor.trunk[0].in_features == TINY.gru_hidden + 1 + 1  # GRU state, last intensity, target
    metrics = agent.learn()
    assert metrics["charts/sac_updates"] == TINY.updates_per_episode and np.isfinite(metrics["losses/qf1"])


def test_an_incremental_agent_saves_and_resumes(tmp_path: Path):
    agent = SACGRUAgent(SPEC, 1, CONFIG)
    run_steps(agent, 30, seed=2)
    agent.learn()
    agent.save(tmp_path / "agent.pt")
    loaded = SACGRUAgent.load(tmp_path / "agent.pt", SPEC, 1)
    assert loaded.config.incremental_step == 0.2
    assert_identical(agent, loaded)
    obs = np.array([40.0, 0.0, 70.0], dtype=np.float32)
    for each in (agent, loaded):
        each.reset(obs)
    np.testing.assert_array_equal(agent.act(obs), loaded.act(obs))


@pytest.mark.parametrize("step", [0.0, -0.1, 1.5, float("nan"), True])
def test_the_step_must_be_in_the_unit_interval(step):
    with pytest.raises(ValueError, match="incremental_step"):
        SACGRUConfig(incremental_step=step)


def test_the_incremental_action_refuses_an_action_pattern():
    with pytest.raises(ValueError, match="does not combine with action_pattern"):
        SACGRUConfig(incremental_step=0.2, action_pattern="cycling_selection")
