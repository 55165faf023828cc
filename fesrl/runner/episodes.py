"""One episode of any controller with every step logged to its MCAP file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from fesrl import live
from fesrl.control.base import Controller
from fesrl.control.rollout import EpisodeResult, run_episode
from fesrl.envs.fes_env import FesEnv
from fesrl.eval.metrics import group_force_percent
from fesrl.live.status import LiveStatus
from fesrl.logging.mcap_log import EpisodeWriter
from fesrl.session.subject import session_metadata


def run_metadata(cfg: DictConfig, controller: str | None = None, **extra: str) -> dict[str, str]:
    """MCAP metadata record of a run's episode (``controller`` defaults to the config's)."""
    return {
        "scenario": str(cfg.scenario.name),
        "controller": str(controller or cfg.controller.name),
        "seed": str(cfg.seed),
        "config": OmegaConf.to_yaml(cfg, resolve=True),
        **session_metadata(),  # scenario=real: the subject, device and thresholds (fesrl.session.subject)
        **extra,
    }


class StepLogger:
    """Writes every step of an episode to its MCAP file (``run_episode``'s ``on_step`` hook).

    Everything comes from the step's ``info``, hardware extras included: ``current_ma`` (the current each channel
    delivered, mA) and ``sensor_raw`` (the readings behind the measurement, to ``/fes/sensor``).
    """

    def __init__(self, writer: EpisodeWriter, env: FesEnv) -> None:
        self.writer = writer
        self.measurement_names = env.plant.measurement_names
        self.channel_names = env.channel_names
        self.muscle_names = env.muscle_names

    def __call__(self, reward: float, info: dict[str, Any]) -> None:
        requested = np.asarray(info["stimulation_requested"], dtype=np.float64)
        if requested.shape != (len(self.channel_names),):
            requested = np.full(len(self.channel_names), np.nan)
        self.writer.write_step(
            info["time_s"],
            measured=dict(zip(self.measurement_names, map(float, info["measured"]), strict=True)),
            target=float(info["target"]),
            requested=requested,
            applied=info["stimulation_applied"],
            channel_names=self.channel_names,
            activation=info["activation"],
            fitness=info["fitness"],
            force_n=info["muscle_force_n"],
            muscle_names=self.muscle_names,
            reward_total=float(reward),
            reward_terms=info["reward_terms"],
            current_ma=info.get("current_ma"),
            pulse_width_us=info.get("pulse_width_us"),
        )
        raw = info.get("sensor_raw")
        if raw:
            self.writer.write_sensor(info["time_s"], raw)


def logged_episode(
    env: FesEnv,
    controller: Controller,
    path: Path,
    metadata: dict[str, str],
    *,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    explore: bool = False,
) -> EpisodeResult:
    """Run one episode and log every step to ``path`` (MCAP); the file is finished even if the episode fails."""
    path.parent.mkdir(parents=True, exist_ok=True)
    view, line = live.current(), live.status_line()  # this command's live view (it gets every logged message too)
    status = LiveStatus(env, view, line, live.stage) if view is not None or line is not None else None
    with EpisodeWriter(path, metadata, tee=view) as writer:
        logger = StepLogger(writer, env)

        def on_step(reward: float, info: dict[str, Any]) -> None:
            logger(reward, info)
            if status is not None:
                status(reward, info)

        try:
            return run_episode(env, controller, seed=seed, options=options, explore=explore, on_step=on_step)
        finally:
            if status is not None:
                status.close()


def channel_fitness_percent(env: FesEnv, path: Path) -> np.ndarray:
    """Mean % max force of each channel's muscles over the episode logged at ``path``, ``(T, C)``."""
    from fesrl.logging.mcap_read import read_episode

    episode = read_episode(path)
    return group_force_percent(episode.fitness, episode.muscle_names, env.plant.channel_muscles)
