"""Physiological sanity of the simulated arm, through the gymnasium env (real MuJoCo)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import fesrl  # noqa: F401  (registers the envs)


def hold(env: gym.Env, action: list[float], seconds: float) -> tuple[np.ndarray, dict]:
    """Apply a constant action for ``seconds``; returns the last observation and info."""
    obs, info = None, None
    for _ in range(round(seconds / env.unwrapped.dt)):
        obs, _, _, _, info = env.step(np.asarray(action, dtype=np.float32))
    return obs, info


def steady_angle(env: gym.Env, action: list[float], seconds: float = 6.0) -> float:
    env.reset(seed=0, options={"trajectory": [[0.0, 50.0], [seconds + 1.0, 50.0]]})
    obs, _ = hold(env, action, seconds)
    return float(obs[0])


def test_vertical_zero_stimulation_hangs_at_rest() -> None:
    env = gym.make("fesrl/ArmVertical-v0")
    env.reset(seed=3)  # random initial angle
    obs, info = hold(env, [0.0], 5.0)
    assert obs[0] <= 10.0 and abs(obs[1]) < 1.0
    assert np.all(info["activation"] == 0.0)


def test_vertical_fatigue_sags_the_angle_and_rest_recovers_fitness() -> None:
    env = gym.make("fesrl/ArmVertical-v0", fatigue="riener", episode_s=200.0)
    env.reset(seed=0, options={"trajectory": [[0.0, 70.0], [200.0, 70.0]]})
    # The recruited pool's activation drives fatigue: 60 s at intensity 0.5 costs the biceps a clear part of their
    # force and the elbow sags; 60 s of rest gives part of it back.
    early, info_early = hold(env, [0.5], 5.0)
    late, info_late = hold(env, [0.5], 60.0)
    biceps = [env.unwrapped.muscle_names.index(m) for m in ("BIClong", "BICshort", "BRA")]
    assert np.all(info_late["fitness"][biceps] < info_early["fitness"][biceps] - 0.05)
    assert late[0] < early[0] - 3.0, (early[0], late[0])
    tired = info_late["fitness"][biceps]
    _, rested = hold(env, [0.0], 60.0)
    assert np.all(rested["fitness"][biceps] > tired + 0.04)


def test_pool_fatigue_drive_fatigues_much_faster() -> None:
    fitness = {}
    for drive in ("muscle", "pool"):
        env = gym.make("fesrl/ArmVertical-v0", fatigue="riener", fatigue_drive=drive)
        env.reset(seed=0, options={"trajectory": [[0.0, 70.0], [90.0, 70.0]]})
        _, info = hold(env, [0.5], 60.0)
        fitness[drive] = info["fitness"][env.unwrapped.muscle_names.index("BIClong")]
    assert fitness["pool"] < fitness["muscle"] - 0.1, fitness  # measured 0.75 against 0.92


def test_vertical_3cc_fatigue_also_declines() -> None:
    env = gym.make("fesrl/ArmVertical-v0", fatigue="3cc", episode_s=100.0)
    env.reset(seed=0, options={"trajectory": [[0.0, 70.0], [100.0, 70.0]]})
    _, info = hold(env, [0.8], 60.0)
    biceps = env.unwrapped.muscle_names.index("BIClong")
    assert info["fitness"][biceps] < 0.95
    assert info["fitness"][env.unwrapped.muscle_names.index("TRIlong")] == 1.0  # unstimulated


def test_horizontal_biceps_flex_triceps_extend() -> None:
    env = gym.make("fesrl/ArmHorizontal-v0", fatigue=None)
    rest = steady_angle(env, [0.0, 0.0])  # passive muscle forces balance near 19 deg
    assert steady_angle(env, [0.7, 0.0]) > rest + 30.0
    assert steady_angle(env, [0.0, 0.7]) < min(rest - 10.0, 1.0)  # the triceps pull it to the 0 deg limit


@pytest.mark.parametrize("push_nm", [0.5, -0.5])
def test_horizontal_co_contraction_stiffens_the_elbow(push_nm: float) -> None:
    env = gym.make("fesrl/ArmHorizontal-v0", fatigue=None)

    def deflection(action: list[float]) -> float:
        before = steady_angle(env, action)
        plant = env.unwrapped.plant
        plant.data.qfrc_applied[plant._qvel] = push_nm
        obs, _ = hold(env, action, 3.0)
        plant.data.qfrc_applied[:] = 0.0
        return abs(float(obs[0]) - before)

    relaxed = deflection([0.0, 0.0])
    assert deflection([0.8, 0.8]) < relaxed
    assert deflection([1.0, 1.0]) < 0.5 * relaxed
