"""Measurements of a simulated person against the calibration targets (``docs/simulated_person.md``).

Each function runs the real env (MuJoCo, the person's physiology) open loop and returns plain numbers; the
calibration tests and ``scripts/physiology_card.py`` share them, so the card shows what the tests check.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fesrl.envs.fes_env import FesEnv
from fesrl.envs.scenarios import make_env
from fesrl.physiology.cycling_pattern import muscle_selection_pattern

CONSTANT_INTENSITY = 0.8
"""Intensity of the constant-stimulation fatigue test (normalised)."""


def _hold_trajectory(seconds: float, target: float) -> list[list[float]]:
    return [[0.0, target], [seconds + 1.0, target]]


def channel_action(env: FesEnv, intensity: float, observation: np.ndarray) -> np.ndarray:
    """The open-loop action of ``intensity``: cycling through de Sousa's windows, the biceps alone on an arm."""
    if env.task.name == "cycling":
        return intensity * muscle_selection_pattern(float(observation[0]), float(observation[1]))
    action = np.zeros(len(env.channel_names))
    action[0] = intensity
    return action


def rest_trace_deg(scenario: str, start_deg: float, seconds: float = 5.0, **env_kwargs: Any) -> np.ndarray:
    """Elbow angle (deg) after each control step of zero stimulation, released at ``start_deg`` from rest."""
    env = make_env(scenario, **env_kwargs)
    env.reset(seed=0, options={"trajectory": _hold_trajectory(seconds, 50.0)})
    plant = env.plant
    plant.data.qpos[plant._qpos] = np.radians(start_deg)
    plant.data.qvel[:] = 0.0
    angles = []
    for _ in range(round(seconds / env.dt)):
        observation, *_ = env.step(np.zeros(len(env.channel_names)))
        angles.append(float(observation[0]))
    return np.array(angles)


def rest_angle_deg(scenario: str, start_deg: float, seconds: float = 5.0, **env_kwargs: Any) -> float:
    """Elbow angle (deg) after ``seconds`` of zero stimulation from ``start_deg`` (at rest, velocity 0)."""
    return float(rest_trace_deg(scenario, start_deg, seconds, **env_kwargs)[-1])


def steady_value(env: FesEnv, intensity: float, seconds: float = 8.0, start: float = 50.0) -> float:
    """Mean measured value (elbow angle in deg, or cadence in RPM) over the last 2 s of a constant ``intensity``."""
    observation, _ = env.reset(seed=0, options={"trajectory": _hold_trajectory(seconds, start)})
    values = []
    steps = round(seconds / env.dt)
    for step in range(steps):
        observation, *_ = env.step(channel_action(env, intensity, observation))
        if step >= steps - round(2.0 / env.dt):
            values.append(float(observation[1] if env.task.name == "cycling" else observation[0]))
    return float(np.mean(values))


def steady_curve(scenario: str, intensities: np.ndarray, **env_kwargs: Any) -> np.ndarray:
    """Steady value at each constant intensity, fatigue off."""
    env = make_env(scenario, **{**env_kwargs, "fatigue": None})
    return np.array([steady_value(env, float(x)) for x in intensities])


def intensity_to_hold(scenario: str, value: float, **env_kwargs: Any) -> float:
    """Smallest constant intensity whose steady value reaches ``value`` (bisection to 0.005), fatigue off; 1.0+ if
    none does (``inf``)."""
    env = make_env(scenario, **{**env_kwargs, "fatigue": None})
    if steady_value(env, 1.0) < value:
        return float("inf")
    low, high = 0.0, 1.0
    while high - low > 0.005:
        middle = 0.5 * (low + high)
        low, high = (middle, high) if steady_value(env, middle) < value else (low, middle)
    return high


@dataclass(frozen=True)
class FatigueCourse:
    """Force of the stimulated muscles under constant stimulation, then at rest.

    Attributes:
        time_s: sample times (s) from the start of the stimulation.
        force_n: active force capacity of the stimulated muscles, ``sum(F0 * activation * fitness)`` in N
            (isometric: force-length and force-velocity factors left out, so a moving limb does not blur it).
        fitness: mean fitness of the stimulated muscles.
        stimulated_s: how long the stimulation lasted (s); rest follows.
    """

    time_s: np.ndarray
    force_n: np.ndarray
    fitness: np.ndarray
    stimulated_s: float

    def halving_time_s(self) -> float:
        """First time after the peak that the force falls to half the peak (``inf`` if never while stimulated)."""
        force = self.force_n[self.time_s <= self.stimulated_s]
        peak = int(np.argmax(force))
        below = np.flatnonzero(force[peak:] <= 0.5 * force[peak])
        return float(self.time_s[peak + below[0]]) if below.size else float("inf")

    def recovered_fraction(self, rest_s: float = 180.0) -> float:
        """Fraction of the fitness lost during the stimulation that is back after ``rest_s`` s of rest."""
        at_end = float(np.interp(self.stimulated_s, self.time_s, self.fitness))
        after = float(np.interp(self.stimulated_s + rest_s, self.time_s, self.fitness))
        return (after - at_end) / max(1.0 - at_end, 1e-9)


def fatigue_course(
    scenario: str,
    intensity: float = CONSTANT_INTENSITY,
    stimulated_s: float = 240.0,
    rest_s: float = 180.0,
    **env_kwargs: Any,
) -> FatigueCourse:
    """Constant ``intensity`` for ``stimulated_s`` on rested muscles, then ``rest_s`` of no stimulation.

    Every channel gets ``intensity`` (cycling too: the force of continuously stimulated muscles, as in the FES
    studies the targets come from).
    """
    env = make_env(scenario, episode_s=stimulated_s + rest_s, **env_kwargs)
    total = stimulated_s + rest_s
    env.reset(seed=0, options={"trajectory": _hold_trajectory(total, 50.0 if scenario != "cycling" else 35.0)})
    plant = env.plant
    stimulated = list(plant._stimulated_ids)
    max_force = plant.model.actuator_gainprm[stimulated, 2]
    times, force, fitness = [], [], []
    on = np.full(len(env.channel_names), intensity)
    for step in range(round(total / env.dt)):
        t = (step + 1) * env.dt
        _, _, _, _, info = env.step(on if t <= stimulated_s + 1e-9 else np.zeros_like(on))
        times.append(t)
        force.append(float(np.sum(max_force * info["activation"][stimulated] * info["fitness"][stimulated])))
        fitness.append(float(np.mean(info["fitness"][stimulated])))
    return FatigueCourse(np.array(times), np.array(force), np.array(fitness), stimulated_s)


def reachable_after_fatigue(scenario: str, fitness: np.ndarray, seconds: float = 6.0, **env_kwargs: Any) -> float:
    """Highest value (deg or RPM) that full intensity reaches with the stimulated muscles at ``fitness``.

    Arm: the peak elbow angle over ``seconds`` of full biceps stimulation; cycling: the mean cadence over the
    last 2 s of the selection pattern at full intensity, started at 35 RPM.
    """
    env = make_env(scenario, **env_kwargs)
    observation, _ = env.reset(seed=0, options={"trajectory": _hold_trajectory(seconds, 35.0)})
    env.plant.fatigue.reset(np.asarray(fitness, dtype=np.float64))
    values = []
    for _ in range(round(seconds / env.dt)):
        observation, *_ = env.step(channel_action(env, 1.0, observation))
        values.append(float(observation[1] if scenario == "cycling" else observation[0]))
    if scenario == "cycling":
        return float(np.mean(values[-round(2.0 / env.dt) :]))
    return float(np.max(values))


def end_of_test_fitness(env: FesEnv, controller: Any, trajectory: str) -> np.ndarray:
    """Fitness of the stimulated muscles at the end of test ``trajectory`` run closed loop by ``controller``."""
    from fesrl.control.rollout import run_episode

    last: dict[str, Any] = {}
    run_episode(env, controller, options={"trajectory": trajectory}, on_step=lambda _, info: last.update(info))
    return np.asarray(last["fitness"])[list(env.plant._stimulated_ids)]
