"""The gymnasium environment joining one plant and one task: the interface every controller drives.

Each step: the requested stimulation passes the safety gate (``fesrl.stim.limits``), the device model turns it into
the pulses a stimulator delivers and the intensity of the person's curves they equal (``fesrl.envs.stimulation``;
on hardware the driver runs the same device model), the plant holds it for one control period, and the task turns
the measurement into the observation ``[measured..., target]`` (float32, physical units; with a target preview,
``TaskSpec.preview_steps``, the target that many steps ahead after it) and the reward. The reward of a step
compares the measurement *after* the step with the target the controller was given *before* it (in the observation
it acted on), so a hindsight copy with ``target[t] := measured[t+1]`` has zero tracking error.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from fesrl.envs.stimulation import SimulatedStimulator
from fesrl.envs.tasks import TaskSpec, reward_terms
from fesrl.envs.trajectories import (
    RandomTrajectoryConfig,
    TrajectoryError,
    duration_s,
    random_trajectory,
    target_at,
    test_trajectory,
    validate_trajectory,
)
from fesrl.plants.base import Measurement, Plant
from fesrl.plants.sensing import DriftClock, Sensing, SensingSettings
from fesrl.stim.limits import SafetyGate, StimulationLimits, numeric_request

TIME_EPSILON_S = 1e-9
MAX_CONTROL_PERIOD_S = 1.0
"""Longest control period in s: the tasks' dynamics (activation 0.26 s, cadence) need at least one action a second."""


def check_control_period(control_period_s: float, timestep_s: float | None) -> None:
    """Raise ``ValueError`` unless ``control_period_s`` is in (0, 1] s and a whole number of physics steps.

    A period that is not a multiple of ``timestep_s`` (``None``: a plant without one, real hardware) would make
    the env's time and the physics' time drift apart; a tiny one would take as many steps of the env as of physics.
    """
    if not 0.0 < control_period_s <= MAX_CONTROL_PERIOD_S:
        raise ValueError(f"control_period_s={control_period_s} must be in (0, {MAX_CONTROL_PERIOD_S}] s")
    if timestep_s is None:
        return
    steps = round(control_period_s / timestep_s)
    if steps < 1 or abs(steps * timestep_s - control_period_s) > TIME_EPSILON_S:
        raise ValueError(
            f"control_period_s={control_period_s} must be a whole multiple of the physics step ({timestep_s} s)"
        )


def target_preview_bounds(task: TaskSpec, bounds: Sequence[float]) -> tuple[float, ...]:
    """Observation bounds of ``task``: ``bounds`` as given, or, given for the observation without the target's
    previews, with the target's bound repeated for each preview."""
    bounds = tuple(float(b) for b in bounds)
    missing = len(task.obs_names) - len(bounds)
    if missing == len(task.preview_steps) and missing > 0:
        bounds += (bounds[task.target_index],) * missing
    if len(bounds) != len(task.obs_names):
        raise ValueError(f"{len(bounds)} observation bounds for the {len(task.obs_names)} entries of '{task.name}'")
    return bounds


class FesEnv(gym.Env):
    """FES tracking task on a plant.

    Args:
        plant: the simulated (or real) limb.
        task: observation layout and reward.
        training_targets: random training trajectories.
        control_period_s: time between actions in s (``env.unwrapped.dt``), at most 1 s and, for a plant with a
            ``timestep_s`` (MuJoCo), a whole multiple of it (``ValueError`` otherwise).
        episode_s: length of a random training episode in s (the paper's 90 s).
        limits: the safety gate's limits.
        observation_bounds: ``(low, high)`` of the observation space (wider than the normalisation ranges).
        sensing: the person's sensing and actuation imperfections (``fesrl.plants.sensing``); None or all zero:
            none, the plant's measurement is the observation. Else, in the arm, the angle is read at the hardware
            loop's 20 ms ticks and the velocity estimated from the readings (``Sensing.read_arm``).
        stimulator: the device model between the gate and a simulated plant (``fesrl.envs.stimulation``); None:
            the plant gets the gate's intensity (a hardware plant, whose driver runs the same device model).
        drift_clock: the efficacy drift's clock, shared by a session's episodes; None: each episode's own.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        plant: Plant,
        task: TaskSpec,
        training_targets: RandomTrajectoryConfig,
        control_period_s: float,
        episode_s: float = 90.0,
        limits: StimulationLimits | None = None,
        observation_bounds: tuple[tuple[float, ...], tuple[float, ...]] | None = None,
        sensing: SensingSettings | None = None,
        stimulator: SimulatedStimulator | None = None,
        drift_clock: DriftClock | None = None,
    ) -> None:
        timestep_s = getattr(plant, "timestep_s", None)  # a MuJoCo plant's physics step; None on hardware
        check_control_period(control_period_s, timestep_s)
        if not episode_s >= control_period_s:
            raise ValueError(f"episode_s must be >= control_period_s ({control_period_s}), got {episode_s}")
        self.plant = plant
        self.task = task
        self.scenario = task.name
        self.training_targets = training_targets
        self.dt = float(control_period_s)
        self.episode_s = float(episode_s)
        self.channel_names = tuple(plant.channel_names)
        self.muscle_names = tuple(plant.muscle_names)
        self.gate = SafetyGate(len(self.channel_names), limits)
        self.stimulator = stimulator
        n_ch = len(self.channel_names)
        self.action_space = gym.spaces.Box(0.0, 1.0, shape=(n_ch,), dtype=np.float32)
        low, high = observation_bounds or (task.obs_low, task.obs_high)
        low, high = target_preview_bounds(task, low), target_preview_bounds(task, high)
        self._obs_low = np.asarray(low, dtype=np.float32)
        self._obs_high = np.asarray(high, dtype=np.float32)
        self.observation_space = gym.spaces.Box(self._obs_low, self._obs_high, dtype=np.float32)
        self._previews = tuple(zip(task.preview_indices, task.preview_steps, strict=True))  # (entry, steps ahead)
        self.trajectory = np.array([[0.0, 0.0], [self.episode_s, 0.0]])
        self.trajectory_name = "random"
        self.time_s = 0.0
        self._steps_left = 0
        self._previous_applied = np.zeros(len(self.channel_names))
        self._sensing = None
        self._readings: list[tuple[float, float]] | None = None
        if sensing is not None and sensing.active:
            self._sensing = Sensing(sensing, n_ch, self.dt, resolution_s=timestep_s or self.dt, clock=drift_clock)
            if task.obs_names[:2] == ("elbow_angle_deg", "elbow_velocity_deg_s") and hasattr(plant, "span_readings"):
                self._readings = plant.span_readings = []

    # --- gymnasium API --------------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode.

        ``options["trajectory"]`` selects a test trajectory by name (rested muscles, default initial state) or
        takes a user's ``(N, 2)`` array of ``(time_s, target)`` points; without it a random training trajectory
        of ``episode_s`` s from a random initial state.
        """
        super().reset(seed=seed)
        choice = (options or {}).get("trajectory")
        randomize = choice is None
        if choice is None:
            self.trajectory, self.trajectory_name = (
                random_trajectory(self.np_random, self.training_targets, self.episode_s),
                "random",
            )
        elif isinstance(choice, str):
            self.trajectory, self.trajectory_name = test_trajectory(self.scenario, choice), choice
        else:
            low, high = self.task.obs_low[self.task.target_index], self.task.obs_high[self.task.target_index]
            self.trajectory, self.trajectory_name = validate_trajectory(choice, low, high), "custom"
        if duration_s(self.trajectory) < self.dt:
            raise TrajectoryError(f"trajectory lasts {duration_s(self.trajectory)} s, less than one step ({self.dt})")
        self._steps_left = round(duration_s(self.trajectory) / self.dt)
        # Targets at every control step, looked up by index on the hot path.
        self._targets = target_at(self.trajectory, np.arange(self._steps_left + 1) * self.dt)
        self._step_index = 0
        self.gate.reset()
        self._previous_applied = np.zeros(len(self.channel_names))
        self.time_s = 0.0
        measurement = self.plant.reset(self.np_random, randomize=randomize, target=float(self._targets[0]))
        if self._sensing is not None:
            self._sensing.reset()
            measurement = self._sensed(measurement)
        zero = np.zeros(len(self.channel_names))
        target = float(self._targets[0])
        info = self._info(measurement, zero, zero, None, target)
        info["stimulation_delivered"] = zero
        return self._observation(measurement, target), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        requested = numeric_request(action, len(self.channel_names))  # parsed once: for the gate and for the log
        applied = self.gate.apply(requested, self.dt)  # None (not numeric) gives zero stimulation
        drive, pulses = applied, None
        if self.stimulator is not None:  # the device model: pulses (mA, us), as the person's curves' intensity
            drive, pulses = self.stimulator.deliver(applied)
        if self._sensing is None:
            measurement = self.plant.apply(drive, self.dt)
        else:  # the person's imperfections: a delay and an efficacy drift in, a noisy biased angle out
            readings = self._readings
            if readings is not None:
                readings.clear()
            segments = self._sensing.deliver(drive)
            for k, (delivered, seconds) in enumerate(segments):
                measurement = self.plant.apply(delivered, seconds)
                if readings is not None and k < len(segments) - 1:  # a segment's end within the period
                    readings.append((measurement.time_s, float(measurement.values[0])))
            measurement = self._sensed(measurement)
        if pulses is not None:
            measurement.current_ma, measurement.pulse_width_us = pulses.current_ma, pulses.pulse_width_us
        if measurement.applied is not None:  # hardware: what the device delivered, after the driver's limits
            applied = np.asarray(measurement.applied, dtype=np.float64)
        delivered = applied  # the delivered pulses as an intensity of the channels' ranges: what a learner reads
        if pulses is not None:
            delivered = self.stimulator.delivered_intensity(pulses)
        elif measurement.delivered is not None:
            delivered = np.asarray(measurement.delivered, dtype=np.float64)
        self._step_index += 1
        self.time_s = self._step_index * self.dt
        self._steps_left -= 1
        given_target = float(self._targets[min(self._step_index - 1, len(self._targets) - 1)])
        target = float(self._targets[min(self._step_index, len(self._targets) - 1)])
        obs = self._observation(measurement, target)
        terms = reward_terms(
            measurement.values[self.task.tracked_index], given_target, applied, self.task, self._previous_applied
        )
        self._previous_applied = applied
        truncated = self._steps_left <= 0
        logged = np.full(len(applied), np.nan) if requested is None else requested  # NaN: the action was not numeric
        info = self._info(measurement, logged, applied, terms, target)
        info["stimulation_delivered"] = delivered
        return obs, float(terms["total"]), False, truncated, info

    def close(self) -> None:
        self.gate.reset()
        self.plant.close()

    # --- helpers --------------------------------------------------------------------------------------------
    def _sensed(self, measurement: Measurement) -> Measurement:
        assert self._sensing is not None
        if self._readings is not None:  # the arm: the angle read at the loop's ticks, the velocity from the readings
            values = self._sensing.read_arm(measurement.values, self._readings, measurement.time_s, self.np_random)
        else:
            values = self._sensing.sense(measurement.values, self.task.tracked_index, self.np_random)
        return measurement if values is measurement.values else dataclasses.replace(measurement, values=values)

    def _observation(self, measurement: Measurement, target: float) -> np.ndarray:
        obs = np.empty(len(self._obs_low), dtype=np.float32)
        obs[: len(measurement.values)] = measurement.values
        obs[self.task.target_index] = target
        last = len(self._targets) - 1  # past the trajectory's end its last target is held
        for index, ahead in self._previews:
            obs[index] = self._targets[min(self._step_index + ahead, last)]
        return np.minimum(np.maximum(obs, self._obs_low), self._obs_high)

    def _info(
        self,
        measurement: Measurement,
        requested: object,
        applied: np.ndarray,
        terms: dict[str, np.ndarray] | None,
        target: float,
    ) -> dict[str, Any]:
        try:
            requested_array = np.asarray(requested, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            requested_array = np.full(len(self.channel_names), np.nan)
        return {
            "time_s": self.time_s,
            "target": target,
            "measured": measurement.values,
            "stimulation_requested": requested_array,
            "stimulation_applied": applied,
            "activation": measurement.activation,
            "fitness": measurement.fitness,
            "muscle_force_n": measurement.muscle_force_n,
            "reward_terms": {k: float(v) for k, v in terms.items() if k != "total"} if terms else {},
            "current_ma": measurement.current_ma,  # the current each channel delivered (mA; None: ideal device)
            "pulse_width_us": measurement.pulse_width_us,  # the pulse width each channel delivered (us)
            "sensor_raw": measurement.sensor_raw,  # hardware: the raw readings behind the measurement
        }
