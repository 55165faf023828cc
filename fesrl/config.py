"""Checks on a composed experiment config: a wrong value fails before anything runs, with one line naming it."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from fesrl.envs.trajectories import MAX_TRAJECTORY_S


class ConfigError(ValueError):
    """A user error in the config or the command line: printed as one line, exit code 2."""


class NothingToDo(Exception):
    """A command that would not change anything (``fesrl train resume=<dir>`` of a finished training): printed as one
    line, exit code 0, nothing written."""


def _get(cfg: DictConfig, key: str) -> Any:
    return OmegaConf.select(cfg, key, throw_on_missing=False)


def require_number(
    cfg: DictConfig,
    key: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    integer: bool = False,
    optional: bool = False,
) -> float | int | None:
    """The number at ``key``, checked against its type and range; raises ``ConfigError`` naming the value."""
    value = _get(cfg, key)
    if value is None and optional:
        return None
    kind = "an integer" if integer else "a number"
    if isinstance(value, bool) or not isinstance(value, int | float) or (integer and not isinstance(value, int)):
        raise ConfigError(f"{key}={value!r} must be {kind}")
    if not math.isfinite(value):
        raise ConfigError(f"{key}={value!r} must be finite")
    if low is not None and (value <= low if low_open else value < low):
        raise ConfigError(f"{key}={value!r} must be {'>' if low_open else '>='} {low}")
    if high is not None and value > high:
        raise ConfigError(f"{key}={value!r} must be <= {high}")
    return value


def require_bool(cfg: DictConfig, key: str) -> bool:
    """The boolean at ``key`` (``true``/``false`` on the command line; not a string, not a number)."""
    value = _get(cfg, key)
    if not isinstance(value, bool):
        raise ConfigError(f"{key}={value!r} must be true or false")
    return value


def require_choice(cfg: DictConfig, key: str, choices: tuple[Any, ...]) -> Any:
    """The value at ``key``, one of ``choices``."""
    value = _get(cfg, key)
    if value not in choices:
        raise ConfigError(f"{key}={value!r} is not one of {', '.join(map(str, choices))}")
    return value


def require_file(cfg: DictConfig, key: str, optional: bool = True) -> Path | None:
    """An existing file named at ``key`` (relative paths from the directory the command was started in)."""
    value = _get(cfg, key)
    if value is None and optional:
        return None
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{key}={value!r} must be a file path")
    path = Path(value).expanduser()
    if not path.is_file():
        raise ConfigError(f"{key}={value}: no such file")
    return path


def check_common(cfg: DictConfig) -> None:
    """Checks every command needs: seed, scenario env settings, stimulator limits, task trajectory."""
    require_number(cfg, "seed", low=0, integer=True)
    require_bool(cfg, "progress")
    check_person(cfg)
    require_number(cfg, "scenario.env.control_period_s", low=0.0, low_open=True, high=1.0)
    require_number(cfg, "scenario.env.episode_s", low=0.0, low_open=True, high=MAX_TRAJECTORY_S)
    require_number(cfg, "scenario.env.error_scale", low=0.0, low_open=True)
    require_number(cfg, "scenario.env.stimulation_change_weight", low=0.0)
    require_number(cfg, "scenario.env.crank_load_nm_s_rad", low=0.0, optional=True)  # cycling only
    require_number(cfg, "stimulator.max_intensity", low=0.0, low_open=True, high=1.0)
    require_number(cfg, "stimulator.max_slew_per_s", low=0.0, low_open=True, optional=True)
    require_file(cfg, "task.trajectory")


def check_person(cfg: DictConfig) -> None:
    """The ``person`` group builds a valid ``Person`` (types, ranges, known keys)."""
    from fesrl.plants.person import person_from_mapping

    values = OmegaConf.to_container(cfg.person, resolve=True) if cfg.get("person") is not None else None
    if not isinstance(values, dict):
        raise ConfigError(f"person={values!r} must be a person config (configs/person/*.yaml)")
    try:
        person_from_mapping(values)
    except ValueError as error:
        raise ConfigError(str(error) if str(error).startswith("person") else f"person: {error}") from None


def check_pid(cfg: DictConfig) -> None:
    """Checks of the PID controller's settings (gains, tuning budget, bounds)."""
    for scenario in ("vertical", "horizontal", "cycling"):
        for gain in ("kp", "ki", "kd"):
            require_number(cfg, f"controller.default_gains.{scenario}.{gain}", low=0.0)
    require_file(cfg, "controller.gains")
    require_number(cfg, "controller.derivative_filter_s", low=0.0, optional=True)
    require_number(cfg, "controller.tune.evaluations", low=1, integer=True)
    require_number(cfg, "controller.tune.episodes_per_evaluation", low=1, integer=True)
    require_number(cfg, "controller.tune.episode_s", low=0.0, low_open=True)
    require_number(cfg, "controller.tune.sigma0", low=0.0, low_open=True)
    require_number(cfg, "controller.tune.workers", low=1, integer=True)
    require_number(cfg, "controller.tune.tv_weight", low=0.0)
    if _get(cfg, "controller.tune.start_gains") is not None:
        for gain in ("kp", "ki", "kd"):
            require_number(cfg, f"controller.tune.start_gains.{gain}", low=0.0, low_open=True)
    low, high = _get(cfg, "controller.tune.log10_gain_bounds.low"), _get(cfg, "controller.tune.log10_gain_bounds.high")
    for key in ("low", "high"):
        require_number(cfg, f"controller.tune.log10_gain_bounds.{key}", low=-12.0, high=6.0)
    if not low < high:
        raise ConfigError(f"controller.tune.log10_gain_bounds: low={low} must be < high={high}")


def check_sac(cfg: DictConfig) -> None:
    """Checks of the SAC controllers' training settings (the agent's own config validates the rest)."""
    require_number(cfg, "controller.train.episodes", low=1, integer=True)
    require_number(cfg, "controller.train.checkpoint_every", low=1, integer=True)
    person = cfg.controller.train.get("person")
    if person is not None and person != "population":
        raise ConfigError(f"controller.train.person={person!r} must be null or population")
    require_file(cfg, "controller.checkpoint")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def trajectory_from_csv(path: Path) -> Any:
    """Read a ``time_s,target`` CSV as an ``(N, 2)`` array; raises ``ConfigError``. The header row is optional
    (``numpy.savetxt`` writes none) and a UTF-8 byte-order mark is accepted; the values are checked by
    ``fesrl.envs.trajectories.validate_trajectory`` when the scenario's target range is known (``check_trajectory``)."""
    import numpy as np

    try:
        text = path.read_text(encoding="utf-8-sig")
        rows = [line for line in text.splitlines() if line.strip()]
        if rows and not _is_number(rows[0].split(",")[0].strip()):
            header = [c.strip() for c in rows[0].split(",")]
            if header[:2] != ["time_s", "target"]:
                raise ConfigError(f"task.trajectory={path}: header must be 'time_s,target', got {rows[0]!r}")
            rows = rows[1:]
        return np.array([[float(c) for c in row.split(",")[:2]] for row in rows]).reshape(len(rows), -1)
    except (OSError, ValueError, IndexError, UnicodeDecodeError) as error:
        if isinstance(error, ConfigError):
            raise
        raise ConfigError(f"task.trajectory={path}: cannot read as time_s,target CSV ({error})") from None
