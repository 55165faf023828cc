"""Run one episode of any ``Controller`` on an ``FesEnv`` and score it: shared by tuning, training and evaluation."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fesrl.control.base import Controller, Transition
from fesrl.measures import rmse


@dataclass(frozen=True)
class EpisodeResult:
    """One episode, step by step; entry ``t`` is the state *after* step ``t`` (as the reward sees it).

    Attributes:
        time_s: time of each sample (s), shape ``(T,)``.
        measured: tracked quantity (deg or RPM), shape ``(T,)``.
        target: its target at the same time, shape ``(T,)``.
        stimulation: stimulation applied after the safety gate, normalised, shape ``(T, channels)``.
        rewards: reward of each step, shape ``(T,)``.
        observations: every observation including the first, shape ``(T + 1, obs_dim)``.
        trajectory_name: ``random``, a test trajectory's name, or ``custom``.
    """

    time_s: np.ndarray
    measured: np.ndarray
    target: np.ndarray
    stimulation: np.ndarray
    rewards: np.ndarray
    observations: np.ndarray
    trajectory_name: str

    @property
    def rmse(self) -> float:
        """Root-mean-square tracking error over the episode (deg or RPM)."""
        return rmse(self.measured, self.target)

    @property
    def episode_return(self) -> float:
        """Sum of the rewards."""
        return float(np.sum(self.rewards))


def run_episode(
    env: Any,
    controller: Controller,
    *,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    explore: bool = False,
    on_step: Callable[[float, dict[str, Any]], None] | None = None,
) -> EpisodeResult:
    """Run ``controller`` on ``env`` until the episode ends, feeding it every ``Transition``.

    ``controller.learn()`` is not called: when to learn is the caller's choice.

    Args:
        env: an ``FesEnv`` or a gymnasium wrapper around one (its ``unwrapped`` gives the task).
        controller: any ``Controller``.
        seed: passed to ``env.reset`` (selects the random trajectory and initial state).
        options: passed to ``env.reset``, e.g. ``{"trajectory": "ramp"}``.
        explore: passed to ``controller.act``.
        on_step: called with ``(reward, info)`` after every step (the runner logs the step to MCAP there).

    Returns:
        the episode's arrays.
    """
    task = env.unwrapped.task
    observations, times, measured, targets, stimulation, rewards = [], [], [], [], [], []
    try:  # stimulation stops when the episode ends, however it ends, before the caller closes its log
        obs, _ = env.reset(seed=seed, options=options)
        controller.reset(obs)
        observations.append(obs)
        done = False
        while not done:
            action = controller.act(obs, explore=explore)
            next_obs, reward, terminated, truncated, info = env.step(action)
            if on_step is not None:
                on_step(float(reward), info)
            applied = np.asarray(info["stimulation_applied"], dtype=np.float64)
            delivered = np.asarray(info.get("stimulation_delivered", applied), dtype=np.float64)
            controller.observe(Transition(obs, delivered, float(reward), next_obs, terminated, truncated))
            times.append(info["time_s"])
            measured.append(float(info["measured"][task.tracked_index]))
            targets.append(float(next_obs[task.target_index]))
            stimulation.append(applied)
            rewards.append(float(reward))
            observations.append(next_obs)
            obs, done = next_obs, terminated or truncated
    finally:
        stop_stimulation(env)
    return EpisodeResult(
        time_s=np.asarray(times),
        measured=np.asarray(measured),
        target=np.asarray(targets),
        stimulation=np.asarray(stimulation),
        rewards=np.asarray(rewards),
        observations=np.asarray(observations),
        trajectory_name=env.unwrapped.trajectory_name,
    )


def stop_stimulation(env: Any) -> None:
    """Stop the env's stimulation if its plant can (a person's: ``HardwarePlant.stop``, acknowledged by the device).

    Called when an episode ends, normally or by any exception (``act``, a step callback, logging, the plant itself):
    the stimulator must not wait for its dead-man while the error unwinds, and the stop must come before the
    episode's log is closed. A failed stop raises, chained to the error that ended the episode.
    """
    stop = getattr(getattr(env.unwrapped, "plant", None), "stop", None)
    if callable(stop):
        stop()
