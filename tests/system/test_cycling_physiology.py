"""The cycling env under FES physiology: API, cadence against intensity, fatigue."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import fesrl  # noqa: F401
from fesrl.physiology.cycling_pattern import muscle_selection_pattern
from fesrl.plants.cycling_model import pedal_constraint_error_m


def ride(env: gym.Env, intensity: float, seconds: float, start_rpm: float = 40.0) -> np.ndarray:
    """Cadence (RPM) at every step of a ride at constant intensity inside the selection windows."""
    obs, _ = env.reset(seed=0, options={"trajectory": [[0.0, start_rpm], [seconds, start_rpm]]})
    cadence = []
    for _ in range(round(seconds / env.unwrapped.dt)):
        obs, *_ = env.step(intensity * muscle_selection_pattern(float(obs[0]), float(obs[1])))
        cadence.append(float(obs[1]))
    return np.array(cadence)


def test_cycling_check_env_channels_and_observation() -> None:
    env = gym.make("fesrl/Cycling-v0", episode_s=3.0)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.channel_names == (
        "rect_fem_r", "glut_max_r", "hamstrings_r", "rect_fem_l", "glut_max_l", "hamstrings_l",
    )  # fmt: skip
    assert env.action_space.shape == (6,) and len(env.unwrapped.muscle_names) == 18
    obs, _ = env.reset(seed=0, options={"trajectory": "cadence_steps"})
    assert obs[0] == 0.0 and abs(obs[1] - 35.0) < 0.5 and obs[2] == 35.0  # right pedal at the top, at speed


def test_cadence_rises_with_intensity_and_constraints_hold() -> None:
    env = gym.make("fesrl/Cycling-v0", fatigue=None)
    means = [ride(env, x, 30.0)[100:].mean() for x in (0.5, 0.7, 1.0)]
    assert means[0] < means[1] < means[2], means
    cadence = ride(env, 0.7, 60.0)
    assert cadence[100:].mean() >= 30.0 and cadence[100:].min() > 15.0  # turns continuously, >= 30 RPM sustained
    plant = env.unwrapped.plant
    assert pedal_constraint_error_m(plant.model, plant.data) < 0.002


@pytest.mark.slow
def test_fatigue_slows_the_crank_at_constant_stimulation() -> None:
    env = gym.make("fesrl/Cycling-v0", fatigue="riener")
    cadence = ride(env, 0.8, 150.0)
    assert cadence[-400:].mean() < cadence[100:500].mean() - 3.0
