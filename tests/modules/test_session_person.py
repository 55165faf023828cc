"""A simulated session's volunteer is one person over the session, as the emulated person is: fatigue carries from
episode to episode (recovering over the session's rest), and the efficacy drift counts the session's stimulated
seconds across its episodes."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from fesrl.emulator.command import served_person
from fesrl.envs.fes_env import FesEnv
from fesrl.envs.scenarios import scenario_defaults
from fesrl.envs.tasks import arm_task
from fesrl.session_devices import SimulatedPerson

HOLD = {"trajectory": [[0.0, 60.0], [20.0, 60.0]]}


def session_env(plant: SimulatedPerson) -> FesEnv:
    defaults = scenario_defaults("vertical")
    return FesEnv(plant, arm_task("vertical"), defaults.training_targets, control_period_s=0.1, episode_s=20.0,
                  observation_bounds=defaults.observation_bounds, sensing=plant.person.sensing,
                  drift_clock=plant.drift_clock)  # fmt: skip


def stimulate(env: FesEnv, intensity: float, steps: int) -> None:
    env.reset(seed=0, options=HOLD)
    for _ in range(steps):
        env.step(np.array([intensity]))


@pytest.mark.parametrize("rest_s", [0.0, 120.0])
def test_fatigue_carries_over_the_session_and_recovers_in_its_rests(rest_s):
    person = served_person("population", 1000)
    plant = SimulatedPerson("vertical", person, device_model=None, rest_s=rest_s, random_initial_fitness=1.0)
    env = session_env(plant)
    stimulate(env, 0.9, 150)  # 15 s of strong stimulation
    tired = plant.fatigue.fitness
    assert tired.min() < 0.95
    env.reset(seed=0, options=HOLD)  # the next stage of the session
    carried = plant.fatigue.fitness
    if rest_s == 0.0:
        np.testing.assert_allclose(carried, tired)
    else:
        assert np.all(carried > tired) and np.all(carried < 1.0)  # recovered in part
    fresh = SimulatedPerson("vertical", person, device_model=None, rest_s=rest_s, random_initial_fitness=1.0)
    session_env(fresh).reset(seed=0, options=HOLD)
    assert np.all(fresh.fatigue.fitness == 1.0)  # the session's first episode: rested


def test_a_longer_rest_before_the_next_episode_recovers_more_once():
    person = served_person("population", 1001)
    tired = {}
    for rest_next in (None, 600.0):
        plant = SimulatedPerson("vertical", person, device_model=None, rest_s=120.0, random_initial_fitness=1.0)
        env = session_env(plant)
        stimulate(env, 0.9, 150)
        if rest_next is not None:
            plant.rest_next(rest_next)
        env.reset(seed=0, options=HOLD)
        tired[rest_next] = plant.fatigue.fitness
        if rest_next is not None:  # once: the episode after it rests rest_s again
            stimulate(env, 0.9, 150)
            expected = copy.deepcopy(plant.fatigue)
            expected.step(np.zeros_like(expected.fitness), 120.0)
            env.reset(seed=0, options=HOLD)
            np.testing.assert_allclose(plant.fatigue.fitness, expected.fitness)
    assert np.all(tired[600.0] > tired[None]) and np.all(tired[600.0] <= 1.0)


def test_the_efficacy_drift_counts_the_sessions_stimulated_seconds_across_envs():
    person = served_person("population", 1000)
    plant = SimulatedPerson("vertical", person, device_model=None, rest_s=120.0, random_initial_fitness=1.0)
    stimulate(session_env(plant), 0.5, 50)
    assert plant.drift_clock.stimulated_s == pytest.approx(5.0)
    stimulate(session_env(plant), 0.0, 30)  # off: the clock stands
    assert plant.drift_clock.stimulated_s == pytest.approx(5.0)
    stimulate(session_env(plant), 0.5, 20)  # another stage's env: the same session clock
    assert plant.drift_clock.stimulated_s == pytest.approx(7.0)


def test_the_threshold_ramp_fatigues_the_person_and_runs_the_drift_clock():
    from fesrl.session.thresholds import ramp_currents_ma

    currents = ramp_currents_ma(4.0, 1.0, 40.0, 2.0, 0.02)
    assert currents[0] == 4.0 and currents[-1] == 40.0 and len(currents) == 1801  # 36 s at 50 Hz, both ends
    assert all(c % 2.0 == 0.0 for c in currents) and currents == sorted(currents)
    assert ramp_currents_ma(4.0, 1.0, 5.0, 0.0, 0.5)[-1] == 5.0  # an ideal device: no steps
    person = served_person("population", 1001)
    plant = SimulatedPerson("vertical", person, device_model=None, rest_s=120.0, random_initial_fitness=1.0)
    seconds = plant.threshold_ramp(currents, 300, 0.02)
    assert seconds == pytest.approx(36.02) and plant.drift_clock.stimulated_s == pytest.approx(36.02)
    tired = plant.fatigue.fitness
    assert tired.min() < 0.97  # up to 40 mA: the ramp's end is full stimulation
    session_env(plant).reset(seed=0, options=HOLD)  # the staircase, after the session's rest
    assert np.all(plant.fatigue.fitness > tired) and plant.fatigue.fitness.min() < 1.0
