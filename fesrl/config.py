"""Checks on a composed experiment config: a wrong value fails before anything runs, with one line naming it."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from fesrl.config_schema import Range, RehaStimConfig

_POSITIVE = Range(low=0.0, low_open=True)

SELF = "self"
"""``controller.train.person=self``: pre-train on the run's own person; in a simulated session (``scenario=real
stimulator=sim``) the simulated volunteer instead of the fitted model: the oracle of the sim-to-real gap."""


def drives_device(cfg: DictConfig) -> bool:
    """Whether ``cfg``'s stimulator group is a device driver (a RehaStim or its emulator, on a port), not a simulated
    stimulator (``stimulator=sim``, a device model): decided by the group's schema, not by its name."""
    kind = OmegaConf.get_type(cfg.stimulator)
    return isinstance(kind, type) and issubclass(kind, RehaStimConfig)


class ConfigError(ValueError):
    """A user error in the config or the command line: printed as one line, exit code 2."""


class NothingToDo(Exception):
    """A command that would not change anything (``fesrl train resume=<dir>`` of a finished training): printed as one
    line, exit code 0, nothing written."""


def _get(cfg: DictConfig, key: str) -> Any:
    return OmegaConf.select(cfg, key, throw_on_missing=False)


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
    """Checks every command needs: the schema's types and ranges (``check_schema``), the person, the task's file."""
    check_schema(cfg)
    check_person(cfg)
    require_file(cfg, "task.trajectory")


def check_schema(node: DictConfig, prefix: str = "") -> None:
    """Every value of ``node`` and its sub-configs against the field it fills in ``fesrl.config_schema``: set (not
    ``???``), inside its ``Range``, a strict ``true``/``false``, one of its choices. OmegaConf checked the types when
    the config was composed."""
    node_type = OmegaConf.get_type(node)
    fields = {f.name: f for f in dataclasses.fields(node_type)} if dataclasses.is_dataclass(node_type) else {}
    for name in node:
        key = f"{prefix}{name}"
        if OmegaConf.is_missing(node, name):
            raise ConfigError(f"{key} must be set (it has no default)")
        value = node[name]
        if isinstance(value, DictConfig):
            check_schema(value, f"{key}.")
        spec = fields[name].metadata if name in fields else {}
        if "range" in spec and value is not None:
            check_range(key, value, spec["range"])
        if spec.get("strict_bool") and not isinstance(value, bool):
            raise ConfigError(f"{key}={value!r} must be true or false")
        if "choices" in spec and value not in spec["choices"]:
            shown = ", ".join("null" if c is None else str(c) for c in spec["choices"])
            raise ConfigError(f"{key}={value!r} is not one of {shown}")


def check_range(key: str, value: Any, allowed: Range) -> None:
    """``value`` is a finite number inside ``allowed`` (a ``fesrl.config_schema.Range``)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{key}={value!r} must be a number")
    if not math.isfinite(value):
        raise ConfigError(f"{key}={value!r} must be finite")
    low, high = allowed.low, allowed.high
    if low is not None and (value <= low if allowed.low_open else value < low):
        raise ConfigError(f"{key}={value!r} must be {'>' if allowed.low_open else '>='} {low}")
    if high is not None and value > high:
        raise ConfigError(f"{key}={value!r} must be <= {high}")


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
    """Checks of the PID controller's settings the schema cannot state: the gains file, the bounds' order."""
    require_file(cfg, "controller.gains")
    start = cfg.controller.tune.start_gains
    if start is not None:
        if set(start) != {"kp", "ki", "kd"}:
            raise ConfigError(f"controller.tune.start_gains={dict(start)} must have exactly kp, ki and kd")
        for gain in ("kp", "ki", "kd"):
            check_range(f"controller.tune.start_gains.{gain}", start[gain], _POSITIVE)
    bounds = cfg.controller.tune.log10_gain_bounds
    if not bounds.low < bounds.high:
        raise ConfigError(f"controller.tune.log10_gain_bounds: low={bounds.low} must be < high={bounds.high}")
    check_target_lead(cfg)


def check_target_lead(cfg: DictConfig) -> None:
    """``controller.target_lead_s`` is 0 or whole control periods that ``scenario.env.target_preview_s`` shows (the
    PID reads the target ahead from the observation)."""
    from fesrl.envs.tasks import preview_steps_of, whole_periods

    lead_s, period = float(cfg.controller.target_lead_s), float(cfg.scenario.env.control_period_s)
    if not lead_s:
        return
    try:
        lead = whole_periods(lead_s, period)
    except ValueError as error:
        raise ConfigError(f"controller.target_lead_s={lead_s}: {error}") from None
    previews = preview_steps_of(cfg.scenario.env.target_preview_s, period)  # checked before (check_physics_step)
    if lead not in previews:
        shown = list(cfg.scenario.env.target_preview_s)
        raise ConfigError(f"controller.target_lead_s={lead_s} must be one of scenario.env.target_preview_s={shown}: "
                          "the PID reads the target ahead from the observation (0: no lead)")  # fmt: skip


def check_sac(cfg: DictConfig) -> None:
    """Checks of the SAC controllers' settings the schema cannot state (``SACGRUConfig`` checks the agent's)."""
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
