"""Every check of a composed config that can run before anything is written."""

from __future__ import annotations

from pathlib import Path

import yaml
from omegaconf import DictConfig, OmegaConf

from fesrl.config import ConfigError, check_common
from fesrl.envs.fes_env import check_control_period
from fesrl.envs.scenarios import physics_timestep_s, simulated_scenario
from fesrl.runner.build import check_checkpoint
from fesrl.runner.controllers import controller_kind
from fesrl.runner.evaluation import evaluation_trajectories
from fesrl.runner.hardware_config import check_real, check_simulated_stimulator

RESUME_MUST_MATCH = ("seed", "scenario.name", "controller.name")
"""Settings a resumed run must share with the run it continues (the seed fixes the training trajectories)."""


def check(cfg: DictConfig) -> None:
    """Every check that can run before anything is written."""
    check_common(cfg)
    check_physics_step(cfg)
    if cfg.resume is not None:
        check_resume(cfg, Path(str(cfg.resume)))
    if cfg.scenario.name == "real":
        check_real(cfg)
    else:
        check_simulated_stimulator(cfg)
    controller_kind(cfg).check(cfg)
    evaluation_trajectories(cfg)


def check_physics_step(cfg: DictConfig) -> None:
    """``scenario.env.control_period_s`` is a whole number of the simulated plant's physics steps (2 ms); for
    ``scenario=real``, of the person's model's (pre-training and tuning run on it at the same period)."""
    period = float(cfg.scenario.env.control_period_s)
    try:
        check_control_period(period, physics_timestep_s(simulated_scenario(str(cfg.scenario.name))))
    except ValueError as error:
        raise ConfigError(f"scenario.env.{error}") from None


def check_resume(cfg: DictConfig, resumed: Path) -> None:
    """``resume=<run dir>``: a SAC run with a checkpoint of this controller and scenario, continued by ``train`` or
    ``run`` with the same seed."""
    if cfg.command not in ("train", "run"):
        raise ConfigError(f"resume={resumed}: only `fesrl train` and `fesrl run` continue a run, not {cfg.command}")
    checkpoint = resumed / "checkpoints" / "latest.pt"
    if not checkpoint.is_file():
        raise ConfigError(f"resume={resumed}: no checkpoints/latest.pt in that run directory")
    try:
        previous = OmegaConf.load(resumed / "config.yaml")
    except (OSError, ValueError, yaml.YAMLError):
        previous = None  # no readable config: the checkpoint's own checks (task, kind, channels) still apply
    for key in RESUME_MUST_MATCH if previous is not None else ():
        before, now = OmegaConf.select(previous, key), OmegaConf.select(cfg, key)
        if before is not None and before != now:
            raise ConfigError(f"resume={resumed} ran with {key}={before}, this command has {key}={now}")
    if not controller_kind(cfg).learns:
        raise ConfigError(f"resume={resumed}: controller={cfg.controller.name} is tuned, not trained; resume a SAC run")
    check_checkpoint(cfg, checkpoint, f"resume={resumed}")
