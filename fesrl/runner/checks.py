"""Every check of a composed config that can run before anything is written."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf

from fesrl.config import ConfigError, NothingToDo, check_common, drives_device
from fesrl.envs.fes_env import check_control_period
from fesrl.envs.scenarios import physics_timestep_s
from fesrl.runner.build import check_checkpoint, model_scenario, preview_steps, sac_config
from fesrl.runner.controllers import controller_kind
from fesrl.runner.evaluation import evaluation_trajectories
from fesrl.runner.hardware_config import check_real, check_simulated_stimulator

RESUME_MUST_MATCH = ("seed", "scenario.name", "controller.name")
"""Settings a resumed run must share with the run it continues (the seed fixes the training trajectories)."""
RESUME_FIXED_GROUPS = ("scenario.env", "person", "stimulator")
"""Groups of ``config.yaml`` whose every value (nested ones too) a resumed run must keep: the episodes it trains on
(length, control period, reward), the simulated person and the stimulator's limits. The agent's settings
(``controller.agent.*``) are compared with the checkpoint's own: it is built from those, so a new value would be
ignored."""


def check(cfg: DictConfig) -> None:
    """Every check that can run before anything is written."""
    check_common(cfg)
    check_physics_step(cfg)
    resumed = None if cfg.resume is None else check_resume(cfg, Path(str(cfg.resume)))
    if cfg.scenario.name == "real":
        check_session(cfg)  # first: a run that cannot get its go-ahead is refused before any device is looked at
        check_real(cfg)
    else:
        check_simulated_stimulator(cfg)
        if cfg.command == "threshold":
            raise ConfigError("fesrl threshold measures a person's thresholds: use it with scenario=real")
    controller_kind(cfg).check(cfg)
    evaluation_trajectories(cfg)
    episodes = int(cfg.controller.train.episodes) if cfg.controller.get("train") is not None else None
    if resumed is not None and cfg.command == "train" and cfg.scenario.name != "real" and episodes is not None:
        if resumed.episodes_done >= episodes:
            raise NothingToDo(
                f"resume={cfg.resume}: nothing left to do: its checkpoint has {resumed.episodes_done} training "
                f"episode(s), controller.train.episodes={episodes}; raise controller.train.episodes to train on"
            )


def check_session(cfg: DictConfig) -> None:
    """``session.*`` of ``scenario=real`` (``fesrl.session``): a subject record without personal data, a go-ahead
    that can be given (``session.go_ahead=ask`` needs a terminal: this refusal comes before any device opens), a
    thresholds file that exists, and ``fesrl threshold`` with a device and an operator."""
    from fesrl.config import require_file
    from fesrl.session.console import check_go_ahead_mode, stdin_is_terminal
    from fesrl.session.subject import subject_problem

    subject = OmegaConf.to_container(cfg.session.subject, resolve=True)
    problem = subject_problem(subject if isinstance(subject, dict) else {})
    if problem is not None:
        raise ConfigError(problem)
    from_file = require_file(cfg, "session.threshold.from_file")
    hardware = drives_device(cfg)
    if from_file is not None and hardware:  # another subject's or device's ranges: refused before any device opens
        from fesrl.session.threshold_stage import check_owner

        check_owner(cfg, from_file, f"session.threshold.from_file={from_file}")
    if cfg.command == "threshold" and not hardware:
        raise ConfigError("fesrl threshold needs a stimulator (stimulator=rehastim1|rehastim2): a simulated person's "
                          "thresholds are its model's")  # fmt: skip
    if cfg.command == "threshold" and cfg.session.go_ahead == "auto":
        raise ConfigError("fesrl threshold needs an operator to mark the levels: session.go_ahead=ask (a terminal) "
                          "or session.go_ahead=stdin (a scripted operator), not auto")  # fmt: skip
    why = check_go_ahead_mode(str(cfg.session.go_ahead), stdin_is_terminal()) if hardware else None
    if why is not None:
        raise ConfigError(why)


def check_physics_step(cfg: DictConfig) -> None:
    """``scenario.env.control_period_s`` is a whole number of the simulated plant's physics steps (2 ms); for
    ``scenario=real``, of the person's model's (pre-training and tuning run on it at the same period)."""
    period = float(cfg.scenario.env.control_period_s)
    try:
        check_control_period(period, physics_timestep_s(model_scenario(cfg)))
        preview_steps(cfg)
    except ValueError as error:
        raise ConfigError(f"scenario.env.{error}") from None


def check_resume(cfg: DictConfig, resumed: Path) -> Any:
    """``resume=<run dir>``: a SAC run with a checkpoint of this controller and scenario, continued by ``train`` or
    ``run`` with the same seed, episode settings (``RESUME_FIXED_GROUPS``) and agent settings; returns the
    checkpoint's ``CheckpointInfo``."""
    if cfg.command not in ("train", "run"):
        raise ConfigError(f"resume={resumed}: only `fesrl train` and `fesrl run` continue a run, not {cfg.command}")
    if cfg.scenario.name == "real":
        return check_real_resume(cfg, resumed)
    checkpoint = resumed / "checkpoints" / "latest.pt"
    if not checkpoint.is_file():
        raise ConfigError(f"resume={resumed}: no checkpoints/latest.pt in that run directory")
    previous = previous_config(resumed)  # None: the checkpoint's own checks (task, kind, channels) still apply
    for key in RESUME_MUST_MATCH if previous is not None else ():
        before, now = OmegaConf.select(previous, key), OmegaConf.select(cfg, key)
        if before is not None and before != now:
            raise ConfigError(f"resume={resumed} ran with {key}={before}, this command has {key}={now}")
    if not controller_kind(cfg).learns:
        raise ConfigError(f"resume={resumed}: controller={cfg.controller.name} is tuned, not trained; resume a SAC run")
    compare_groups(cfg, previous, resumed)
    info = check_checkpoint(cfg, checkpoint, f"resume={resumed}")
    saved, now_config = dataclasses.asdict(info.config), dataclasses.asdict(sac_config(cfg))
    for name in sorted(set(saved) & set(now_config)):
        refuse_change(resumed, "seed" if name == "seed" else f"controller.agent.{name}", saved[name], now_config[name],
                      " (the checkpoint's agent and optimisers keep theirs)")  # fmt: skip
    return info


def previous_config(resumed: Path) -> DictConfig | None:
    """The resumed run's ``config.yaml`` (None when unreadable)."""
    try:
        loaded = OmegaConf.load(resumed / "config.yaml")
    except (OSError, ValueError, yaml.YAMLError):
        return None
    return loaded if isinstance(loaded, DictConfig) else None


def compare_groups(cfg: DictConfig, previous: DictConfig | None, resumed: Path, groups: tuple[str, ...] = (),
                   skip_suffixes: tuple[str, ...] = ()) -> None:  # fmt: skip
    """Refuse a change of any value of ``RESUME_FIXED_GROUPS`` (and ``groups``), keys ending in ``skip_suffixes``
    left out."""
    for group in (*RESUME_FIXED_GROUPS, *groups) if previous is not None else ():
        before_group, now_group = OmegaConf.select(previous, group), OmegaConf.select(cfg, group)
        if not isinstance(before_group, DictConfig) or not isinstance(now_group, DictConfig):
            continue
        before_values = flatten(OmegaConf.to_container(before_group, resolve=True))
        now_values = flatten(OmegaConf.to_container(now_group, resolve=True))
        for name in sorted(set(before_values) | set(now_values)):
            if not name.endswith(skip_suffixes):
                refuse_change(resumed, f"{group}.{name}", before_values.get(name), now_values.get(name))


REAL_RESUME_GROUPS = ("scenario.staircase", "scenario.identification", "scenario.finetune", "controller.train",
                      "controller.tune", "session.subject", "session.threshold")  # fmt: skip
"""A resumed session keeps its recipe too: the staircase, identification, fine-tuning and budgets, the subject and
the threshold procedure. The device paths
(``*port``: a re-plugged USB adapter may change them) and ``scenario.sensor.*`` may differ."""


def check_real_resume(cfg: DictConfig, resumed: Path) -> Any:
    """``resume=<run dir>`` of a ``scenario=real`` session: its ``session.json`` readable, the same controller,
    seed and recipe; ``NothingToDo`` when it was evaluated already. Returns its ``SessionProgress``."""
    from fesrl.session_progress import ProgressError, read_progress

    try:
        progress = read_progress(resumed)
    except ProgressError as error:
        raise ConfigError(f"resume={resumed}: {error}") from None
    if progress is None:
        raise ConfigError(f"resume={resumed}: no session.json: not a scenario=real session directory")
    previous = previous_config(resumed)
    for key in RESUME_MUST_MATCH if previous is not None else ():
        before, now = OmegaConf.select(previous, key), OmegaConf.select(cfg, key)
        if before is not None and before != now:
            raise ConfigError(f"resume={resumed} ran with {key}={before}, this command has {key}={now}")
    compare_groups(cfg, previous, resumed, REAL_RESUME_GROUPS, skip_suffixes=("port",))
    if progress.thresholds and drives_device(cfg) and (resumed / "thresholds.json").is_file():
        from fesrl.session.threshold_stage import check_owner

        check_owner(cfg, resumed / "thresholds.json", f"resume={resumed}")  # even when config.yaml is unreadable
    checkpoint = resumed / "checkpoints" / "latest.pt"
    if controller_kind(cfg).learns and checkpoint.is_file():
        check_checkpoint(cfg, checkpoint, f"resume={resumed}")
    if progress.evaluated or (cfg.command == "train" and progress.prepared and (
            not controller_kind(cfg).learns or progress.finetune_episodes >= int(cfg.scenario.finetune.episodes))):
        raise NothingToDo(f"resume={resumed}: nothing left to do: that session finished ({progress.describe()})")
    return progress


def flatten(values: Any, prefix: str = "") -> dict[str, Any]:
    """``{"a.b": value}`` for every leaf of nested mappings (a non-mapping is its own leaf under ``prefix``)."""
    if not isinstance(values, dict):
        return {prefix: values}
    flat: dict[str, Any] = {}
    for key, value in values.items():
        flat.update(flatten(value, f"{prefix}.{key}" if prefix else str(key)))
    return flat


def refuse_change(resumed: Path, key: str, before: Any, now: Any, why: str = "") -> None:
    """``ConfigError`` if a setting of the resumed run changed (numbers compared as numbers, lists as tuples)."""

    def plain(value: Any) -> Any:
        if isinstance(value, list | tuple):
            return tuple(plain(v) for v in value)
        return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else value

    if plain(before) != plain(now):
        raise ConfigError(f"resume={resumed} ran with {key}={before}, this command has {key}={now}{why}")
