"""The env and the controller a composed config describes; a bad value becomes a ``ConfigError``."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from fesrl.config import SELF, ConfigError, require_file
from fesrl.control.pid import PidConfig, PidController, PidFileError, PidGains
from fesrl.control.pid_output import output_map_for
from fesrl.envs.fes_env import FesEnv
from fesrl.envs.scenarios import make_env
from fesrl.envs.tasks import preview_steps_of, whole_periods


def model_scenario(cfg: DictConfig) -> str:
    """The simulated scenario of ``cfg``'s task and controller: the scenario itself, or the model a scenario names
    (``scenario=real``: ``scenario.model``, the vertical arm)."""
    return str(cfg.scenario.get("model") or cfg.scenario.name)


def env_kwargs(cfg: DictConfig) -> dict[str, Any]:
    """Keyword arguments of ``make_env`` from the scenario, person and stimulator groups."""
    env = OmegaConf.to_container(cfg.scenario.env, resolve=True)
    assert isinstance(env, dict)
    env["person"] = OmegaConf.to_container(cfg.person, resolve=True)
    env["max_intensity"] = float(cfg.stimulator.max_intensity)
    env["max_slew_per_s"] = cfg.stimulator.max_slew_per_s
    env["off_below"] = float(cfg.stimulator.off_below)
    env["modulation"] = str(cfg.stimulator.get("modulation", "charge"))
    if "device" in cfg.stimulator:  # stimulator=sim: the device model and the channels' range
        env["device"] = simulated_device(cfg)
        s = cfg.stimulator
        if any(s.get(key) is not None for key in ("current_min_ma", "current_max_ma", "pulse_width_us")):
            env["current_range"] = (s.current_min_ma, s.current_max_ma, s.pulse_width_us)
    return env


HARDWARE_DEFAULT_DEVICE = "rehastim1"
"""The device model of a simulated session (``scenario=real stimulator=sim``) unless ``stimulator.device`` names
one: the hardware default, so that a simulated session is the hardware session without the hardware."""


def simulated_device(cfg: DictConfig) -> str:
    """``stimulator.device`` of ``stimulator=sim``; null: ``ideal`` in a simulated scenario, the hardware default
    in a session (a scenario with a ``staircase``: ``scenario=real``)."""
    device = cfg.stimulator.get("device")
    if device is not None:
        return str(device)
    return HARDWARE_DEFAULT_DEVICE if "staircase" in cfg.scenario else "ideal"


def build_env(cfg: DictConfig) -> FesEnv:
    """The scenario's env; bad physiology values become a ``ConfigError``."""
    try:
        return make_env(model_scenario(cfg), **env_kwargs(cfg))
    except (ValueError, TypeError) as error:
        raise ConfigError(f"scenario {cfg.scenario.name}: {error}") from None


TRAINING_PERSON_SEED_BASE = 1_000_000
"""``person.seed`` of training-across-persons episode ``e`` of a run with seed ``s``: ``BASE + 10_000 * s + e``, never
one of the held-out evaluation persons (``fesrl.plants.population.HELD_OUT_SEEDS``)."""


def training_person_seed(run_seed: int, episode: int) -> int:
    """The drawn person of one training episode (``TRAINING_PERSON_SEED_BASE``)."""
    return TRAINING_PERSON_SEED_BASE + 10_000 * run_seed + episode


def envs_across_persons(cfg: DictConfig, kwargs: dict[str, Any], scenario: str) -> Callable[[int], FesEnv] | None:
    """``controller.train.person=population``: for each training episode, ``scenario``'s env (``make_env`` with
    ``kwargs``) on a freshly drawn person of the population's ranges; ``kwargs``' single person values (e.g. an
    identified strength and threshold) stay on top of every drawn person. None for ``controller.train.person=null``."""
    from fesrl.plants.person import preset_values

    choice = cfg.controller.train.get("person")
    if choice is None or choice == SELF:  # ``self``: the run's own person, as without it (a simulated scenario)
        return None
    ranges = preset_values(str(choice))
    seed = int(cfg.seed)

    def env_for(episode: int) -> FesEnv:
        person = {**ranges, "seed": training_person_seed(seed, episode)}
        return make_env(scenario, **{**kwargs, "person": person})

    return env_for


def pid_config(cfg: DictConfig) -> PidConfig:
    """Fixed PID settings: the output range of the scenario's output map, ``controller.derivative_filter_s`` (null:
    the scenario's shipped filter), ``controller.target_lead_s`` in control periods."""
    lead = whole_periods(float(cfg.controller.target_lead_s), float(cfg.scenario.env.control_period_s))
    settings: dict[str, Any] = {"target_lead_steps": lead}
    filter_s = cfg.controller.derivative_filter_s
    if filter_s is not None:
        settings["derivative_filter_s"] = float(filter_s)
    return PidConfig.for_scenario(model_scenario(cfg), **settings)


def preview_steps(cfg: DictConfig) -> tuple[int, ...]:
    """``scenario.env.target_preview_s`` in control periods: the previews of the env's observations."""
    return preview_steps_of(cfg.scenario.env.target_preview_s, float(cfg.scenario.env.control_period_s))


def build_pid(cfg: DictConfig, gains: PidGains | None = None) -> PidController:
    """The PID of ``cfg``: ``gains`` if given, else ``controller.gains`` (a file), else the shipped defaults; its
    output map is the scenario's task's (``output_map_for``)."""
    scenario = model_scenario(cfg)
    if gains is None:
        path = require_file(cfg, "controller.gains")
        if path is not None:
            return load_gains_file(cfg, path)
        shipped = cfg.controller.shipped_gains
        gains = PidGains(float(shipped.kp), float(shipped.ki), float(shipped.kd))
    dt_s = float(cfg.scenario.env.control_period_s)
    return PidController(scenario, gains, dt_s, pid_config(cfg), output_map_for(scenario, dt_s), preview_steps(cfg))


def load_gains_file(cfg: DictConfig, path: Path) -> PidController:
    """The PID of a gains file (``controller.gains``), which must be for the run's scenario and tuned at its
    control period; a ``ConfigError`` naming the file otherwise."""
    try:
        return PidController.load(path, expected_scenario=model_scenario(cfg),
                                  expected_dt_s=float(cfg.scenario.env.control_period_s),
                                  preview_steps=preview_steps(cfg))  # fmt: skip
    except PidFileError as error:
        raise ConfigError(f"controller.gains={path}: {error}") from None


def sac_config(cfg: DictConfig) -> Any:
    """``SACGRUConfig`` from ``controller.agent`` and the run's seed; bad values become a ``ConfigError``."""
    from fesrl.control.sac_gru_config import SACGRUConfig

    agent = OmegaConf.to_container(cfg.controller.agent, resolve=True)
    assert isinstance(agent, dict)
    agent["hidden_sizes"] = tuple(agent["hidden_sizes"])
    try:
        return SACGRUConfig(**agent, seed=int(cfg.seed))
    except (TypeError, ValueError) as error:
        raise ConfigError(f"controller.agent: {error}") from None


def new_sac(cfg: DictConfig, env: FesEnv) -> Any:
    """An untrained SAC agent for ``env``'s task and channels."""
    from fesrl.control.sac_gru import SACGRUAgent

    return SACGRUAgent(env.task, len(env.channel_names), sac_config(cfg))


def load_sac(path: Path, env: FesEnv, acting_only: bool = False) -> Any:
    """A trained agent from a checkpoint, checked against the env's task and channel count; ``acting_only``: for an
    evaluation (no replay read, no episode stored: ``SACGRUAgent.load``)."""
    from fesrl.control.sac_checkpoint import CheckpointError
    from fesrl.control.sac_gru import SACGRUAgent

    try:
        return SACGRUAgent.load(path, expected_task=env.task, expected_channels=len(env.channel_names),
                                acting_only=acting_only)  # fmt: skip
    except CheckpointError as error:
        raise ConfigError(f"controller.checkpoint={path}: {str(error).splitlines()[0]}") from None


def check_checkpoint(cfg: DictConfig, path: Path, label: str) -> Any:
    """The ``CheckpointInfo`` of ``path``, read cheaply before anything is written; a ``ConfigError`` (starting
    with ``label``) if it cannot be read, is for another scenario, or is of another controller than the config's
    (a ``sac_gru`` checkpoint under ``controller=sac_mlp`` would run the GRU and be recorded as ``sac_mlp``)."""
    from fesrl.control.sac_checkpoint import CheckpointError, read_checkpoint_info

    try:
        info = read_checkpoint_info(path)
    except CheckpointError as error:
        raise ConfigError(f"{label}: {str(error).splitlines()[0]}") from None
    scenario = model_scenario(cfg)
    if info.task.name != scenario:
        raise ConfigError(f"{label}: checkpoint is for task '{info.task.name}', expected '{scenario}'")
    use_gru = bool(cfg.controller.agent.use_gru)
    if info.config.use_gru != use_gru:
        raise ConfigError(
            f"{label}: checkpoint is a {info.controller_name} checkpoint (use_gru={str(info.config.use_gru).lower()}),"
            f" this command has controller={cfg.controller.name} (controller.agent.use_gru={str(use_gru).lower()})"
        )
    return info


def trained_pid(run_dir: Path, env: FesEnv, scenario: str) -> PidController:
    """The PID a tuning left in ``run_dir`` (``pid_gains.yaml``), checked against ``scenario`` and ``env.dt``."""
    return PidController.load(run_dir / "pid_gains.yaml", expected_scenario=scenario, expected_dt_s=env.dt,
                              preview_steps=env.task.preview_steps)  # fmt: skip


def trained_sac(run_dir: Path, env: FesEnv, scenario: str) -> Any:
    """The agent a training left in ``run_dir`` (``checkpoints/latest.pt``), checked against ``env``."""
    del scenario  # the checkpoint is checked against the env's task
    return load_sac(run_dir / "checkpoints" / "latest.pt", env, acting_only=True)
