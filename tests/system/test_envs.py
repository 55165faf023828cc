"""The registered gymnasium environments: API, determinism, the safety gate, trajectories."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import fesrl  # noqa: F401
from fesrl.envs.trajectories import TrajectoryError

ARM_IDS = ["fesrl/ArmVertical-v0", "fesrl/ArmHorizontal-v0"]


@pytest.mark.parametrize("env_id", ARM_IDS)
def test_check_env_passes(env_id: str) -> None:
    check_env(gym.make(env_id, episode_s=5.0).unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", ARM_IDS)
def test_same_seed_same_episode(env_id: str) -> None:
    def run(seed: int) -> np.ndarray:
        env = gym.make(env_id, episode_s=10.0)
        obs, _ = env.reset(seed=seed)
        rows, done = [obs], False
        rng = np.random.default_rng(0)
        while not done:
            obs, reward, terminated, truncated, _ = env.step(rng.uniform(0, 1, env.action_space.shape))
            rows.append(np.append(obs, reward))
            done = terminated or truncated
        return np.concatenate(rows)

    assert np.array_equal(run(7), run(7))
    assert not np.array_equal(run(7), run(8))


def test_spaces_channels_and_info() -> None:
    env = gym.make("fesrl/ArmHorizontal-v0", episode_s=5.0)
    obs, info = env.reset(seed=0)
    assert env.action_space.shape == (2,) and env.action_space.low.min() == 0 and env.action_space.high.max() == 1
    assert env.unwrapped.channel_names == ("biceps", "triceps")
    assert env.unwrapped.dt == pytest.approx(0.1)
    assert obs.dtype == np.float32 and obs.shape == (3,)
    obs, reward, _, _, info = env.step(np.array([0.3, 0.1], dtype=np.float32))
    for key in ("fitness", "activation", "muscle_force_n", "target", "stimulation_applied", "reward_terms"):
        assert key in info
    assert info["fitness"].shape == (6,) and np.all((info["fitness"] >= 0) & (info["fitness"] <= 1))
    assert obs[2] == pytest.approx(info["target"])
    assert reward == pytest.approx(sum(info["reward_terms"].values()))


def test_episode_truncates_at_its_length() -> None:
    env = gym.make("fesrl/ArmVertical-v0", episode_s=3.0)
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        steps += 1
        done = terminated or truncated
    assert steps == 30 and truncated and not terminated


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, -5.0, 1e12])
def test_unsafe_actions_go_through_the_gate(bad: float) -> None:
    env = gym.make("fesrl/ArmHorizontal-v0", episode_s=5.0, max_intensity=0.7)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([bad, 0.2]))
    expected = 0.7 if bad == 1e12 else 0.0
    assert info["stimulation_applied"].tolist() == pytest.approx([expected, 0.2])
    assert np.all(np.isfinite(info["activation"]))


def test_test_trajectory_sets_episode_length_and_starts_at_rest() -> None:
    env = gym.make("fesrl/ArmVertical-v0")
    obs, info = env.reset(seed=0, options={"trajectory": "square_70_20"})
    assert env.unwrapped.trajectory_name == "square_70_20"
    assert 0.0 <= obs[0] <= 10.0 and abs(obs[1]) < 1.0  # settled at rest, near full extension
    assert np.all(info["fitness"] == 1.0)  # rested
    assert round(180.0 / env.unwrapped.dt) == env.unwrapped._steps_left


def test_custom_trajectory_and_bad_trajectory() -> None:
    env = gym.make("fesrl/ArmVertical-v0")
    env.reset(seed=0, options={"trajectory": np.array([[0.0, 40.0], [2.0, 60.0]])})
    obs, *_ = env.step(np.zeros(1))
    assert obs[2] == pytest.approx(41.0)
    with pytest.raises(TrajectoryError, match="increase strictly"):
        env.reset(options={"trajectory": [[0.0, 40.0], [0.0, 60.0]]})
    with pytest.raises(TrajectoryError, match="unknown trajectory 'ramp' for horizontal"):
        gym.make("fesrl/ArmHorizontal-v0").reset(options={"trajectory": "ramp"})


def test_fatigue_keyword_chooses_the_model() -> None:
    assert type(gym.make("fesrl/ArmVertical-v0", fatigue="3cc").unwrapped.plant.fatigue).__name__ == (
        "ThreeCompartmentFatigue"
    )
    assert type(gym.make("fesrl/ArmVertical-v0", fatigue=None).unwrapped.plant.fatigue).__name__ == "NoFatigue"
    with pytest.raises(ValueError, match="unknown fatigue model 'tired'"):
        gym.make("fesrl/ArmVertical-v0", fatigue="tired")


def test_stimulation_change_cost_matches_the_batch_recomputation() -> None:
    """The env's reward and the hindsight recomputation (``reward_terms`` over a whole episode) agree."""
    from fesrl.envs.tasks import reward_terms

    env = gym.make("fesrl/ArmHorizontal-v0", episode_s=3.0, stimulation_change_weight=0.5)
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(0)
    observations, actions, rewards, done = [obs], [], [], False
    while not done:
        obs, reward, terminated, truncated, info = env.step(rng.uniform(0, 1, 2))
        observations.append(obs)
        actions.append(info["stimulation_applied"])
        rewards.append(reward)
        done = terminated or truncated
        assert "change" in info["reward_terms"]
    observations, actions = np.array(observations), np.array(actions)
    previous = np.vstack([np.zeros((1, 2)), actions[:-1]])
    task = env.unwrapped.task
    batch = reward_terms(observations[1:, 0], observations[:-1, 2], actions, task, previous)["total"]
    assert batch == pytest.approx(np.array(rewards), abs=1e-4)  # float32 observations
    plain_task = gym.make("fesrl/ArmHorizontal-v0", stimulation_change_weight=0.0).unwrapped.task
    plain = reward_terms(observations[1:, 0], observations[:-1, 2], actions, plain_task)["total"]
    assert np.mean(batch) < np.mean(plain)


@pytest.mark.parametrize(
    ("env_id", "period"),
    [("fesrl/ArmVertical-v0", 0.003), ("fesrl/ArmVertical-v0", 0.0001), ("fesrl/Cycling-v0", 0.051),
     ("fesrl/ArmHorizontal-v0", 1.2)],
)  # fmt: skip
def test_control_period_off_the_physics_step_is_refused(env_id: str, period: float) -> None:
    with pytest.raises(ValueError, match=f"control_period_s={period} must be"):
        gym.make(env_id, control_period_s=period)


def test_control_period_multiple_of_the_physics_step_keeps_env_and_physics_time_together() -> None:
    env = gym.make("fesrl/ArmVertical-v0", control_period_s=0.006, episode_s=1.0).unwrapped
    assert env.plant.timestep_s == 0.002
    env.reset(seed=0)
    for _ in range(100):
        env.step(np.zeros(1))
    assert env.time_s == pytest.approx(0.6) and env.plant.time_s == pytest.approx(0.6)
