"""``scenario=real`` settings read from the config: the stimulator's, the current_range staircase, their checks."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

from omegaconf import DictConfig, OmegaConf

from fesrl.config import ConfigError
from fesrl.envs.identification import StaircaseSchedule
from fesrl.plants.hardware import whole_ticks
from fesrl.stim.limits import StimulationLimits

HARDWARE_STIMULATORS = ("rehastim1", "rehastim2")


def check_real(cfg: DictConfig) -> None:
    """Checks of a ``scenario=real`` config, before any device is opened; ``stimulator=sim`` (a simulated session:
    ``person`` is the volunteer) needs no device settings."""
    if cfg.stimulator.name not in (*HARDWARE_STIMULATORS, "sim"):
        raise ConfigError(f"scenario=real needs stimulator=rehastim1|rehastim2|sim, not {cfg.stimulator.name}")
    if cfg.command == "tune":
        raise ConfigError("scenario=real: `fesrl train scenario=real controller=pid` tunes on the fitted model")
    staircase_schedule(cfg)
    if cfg.stimulator.name == "sim":
        return
    for key in ("stimulator.port", "scenario.sensor.upper_arm_port", "scenario.sensor.forearm_port"):
        value = OmegaConf.select(cfg, key)
        if not isinstance(value, str) or not value:
            raise ConfigError(f"{key}={value!r} must be a port path or URL")
    loop = float(cfg.scenario.loop_period_s)
    period = float(cfg.scenario.env.control_period_s)
    if whole_ticks(period, float(loop)) is None:
        raise ConfigError(f"scenario.env.control_period_s={period} must be a whole number of "
                          f"scenario.loop_period_s={loop} ticks")  # fmt: skip
    sensor = cfg.scenario.sensor
    axis = [float(a) for a in sensor.axis]
    if len(axis) != 3 or not all(math.isfinite(a) for a in axis) or not any(axis):
        raise ConfigError(f"scenario.sensor.axis={list(sensor.axis)} must be 3 finite numbers, not all 0 (the elbow "
                          "axis in the forearm sensor's frame)")  # fmt: skip
    if not sensor.timeout_s <= sensor.max_sample_age_s / 2:
        raise ConfigError(f"scenario.sensor.timeout_s={sensor.timeout_s} must be at most half of "
                          f"scenario.sensor.max_sample_age_s={sensor.max_sample_age_s}: a read that times out is "
                          "retried, and the retry must fit before the angle is stale")  # fmt: skip
    stimulator_settings(cfg)
    for key in ("stimulator.port", "scenario.sensor.upper_arm_port", "scenario.sensor.forearm_port"):
        value = str(OmegaConf.select(cfg, key))
        if "://" not in value and not os.path.exists(value):  # a device or pty path; URLs are pyserial's to check
            raise ConfigError(f"{key}={value}: no such device (is it plugged in, or `fesrl emulate` running?)")


def check_simulated_stimulator(cfg: DictConfig) -> None:
    """A hardware stimulator is only for ``scenario=real``."""
    if cfg.stimulator.name != "sim":
        raise ConfigError(f"stimulator={cfg.stimulator.name} drives a person: use it with scenario=real")


def staircase_schedule(cfg: DictConfig) -> StaircaseSchedule:
    """The open-loop staircase recorded for identification (``scenario.staircase``)."""
    c = cfg.scenario.staircase
    try:
        return StaircaseSchedule(tuple(float(x) for x in c.levels), float(c.hold_s), float(c.rest_s))
    except (TypeError, ValueError) as error:
        raise ConfigError(f"scenario.staircase: {error}") from None


def stimulator_settings(cfg: DictConfig) -> dict[str, Any]:
    """Keyword arguments of ``make_stimulator`` from the ``stimulator`` group, checked against the device."""
    from fesrl.stim.current import REHASTIM1, REHASTIM2, CurrentRange
    from fesrl.stim.rehastim import stimulator_class

    s = cfg.stimulator
    channels = list(s.channels) if isinstance(s.channels, Sequence) and not isinstance(s.channels, str) else None
    if not channels or any(isinstance(c, bool) or not isinstance(c, int) or not 1 <= c <= 8 for c in channels) \
            or channels != sorted(set(channels)):  # fmt: skip
        raise ConfigError(f"stimulator.channels={s.channels} must be device channels 1-8, strictly ascending")
    per_channel = {"current_min_ma": s.current_min_ma, "current_max_ma": s.current_max_ma,
                   "pulse_width_us": s.pulse_width_us}  # fmt: skip
    for key, values in per_channel.items():
        if len(values) != len(channels):
            raise ConfigError(f"stimulator.{key} has {len(values)} entries for {len(channels)} channels")
    device = REHASTIM1 if s.name == "rehastim1" else REHASTIM2
    current_ranges = []
    for lo, hi, width in zip(s.current_min_ma, s.current_max_ma, s.pulse_width_us, strict=True):
        try:
            current_range = CurrentRange(float(lo), float(hi), int(width))
            current_range.check(device)
        except ValueError as error:
            raise ConfigError(f"stimulator: {error}") from None
        current_ranges.append(current_range)
    try:
        slew = None if s.max_slew_per_s is None else float(s.max_slew_per_s)
        limits = StimulationLimits(float(s.max_intensity), slew)
        max_session_s = None if s.max_session_s is None else float(s.max_session_s)
        stimulator_class(str(s.name)).validate(channels, current_ranges, frequency_hz=float(s.frequency_hz),
                                     timeout_s=float(s.ack_timeout_s), max_session_s=max_session_s)  # fmt: skip
    except (TypeError, ValueError) as error:
        raise ConfigError(f"stimulator: {error}") from None
    return {
        "port": str(s.port), "channels": channels, "current_ranges": current_ranges,
        "frequency_hz": float(s.frequency_hz), "timeout_s": float(s.ack_timeout_s), "limits": limits,
        "max_session_s": None if s.max_session_s is None else float(s.max_session_s),
    }  # fmt: skip
