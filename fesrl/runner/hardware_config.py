"""``scenario=real`` settings read from the config: the stimulator's, the current_range staircase, their checks."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

from omegaconf import DictConfig, OmegaConf

from fesrl.config import SELF, ConfigError, drives_device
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
    if not drives_device(cfg):
        return
    if OmegaConf.select(cfg, "controller.train.person") == SELF:
        raise ConfigError("controller.train.person=self pre-trains on the simulated person of a simulated session "
                          f"(stimulator=sim); stimulator={cfg.stimulator.name} drives a volunteer: use null or "
                          "population")  # fmt: skip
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
    if drives_device(cfg):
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
    from fesrl.stim.current import DEVICES, CurrentRange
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
    device = DEVICES[str(s.name)]
    current_ranges = []
    for lo, hi, width in zip(s.current_min_ma, s.current_max_ma, s.pulse_width_us, strict=True):
        try:
            current_range = CurrentRange(float(lo), float(hi), int(width))
            current_range.check(device)
        except ValueError as error:
            raise ConfigError(f"stimulator: {error}") from None
        current_ranges.append(current_range)
    max_charge_uc = charge_ceiling_uc(cfg)
    for index, current_range in enumerate(current_ranges):
        if current_range.max_charge_uc > max_charge_uc + 1e-9:
            raise ConfigError(f"stimulator: channel {channels[index]}: current_max_ma={current_range.current_max_ma} "
                              f"x pulse_width_us={current_range.pulse_width_us} is {current_range.max_charge_uc:g} uC "
                              f"per phase, above stimulator.max_charge_per_phase_uc={max_charge_uc:g}")  # fmt: skip
    limits = stimulation_limits(cfg, current_ranges)
    try:
        max_session_s = None if s.max_session_s is None else float(s.max_session_s)
        stimulator_class(str(s.name)).validate(channels, current_ranges, frequency_hz=float(s.frequency_hz),
                                     timeout_s=float(s.ack_timeout_s), max_session_s=max_session_s,
                                     deadman_s=float(s.deadman_s), max_charge_uc=max_charge_uc)  # fmt: skip
    except (TypeError, ValueError) as error:
        raise ConfigError(f"stimulator: {error}") from None
    return {
        "port": str(s.port), "channels": channels, "current_ranges": current_ranges,
        "frequency_hz": float(s.frequency_hz), "timeout_s": float(s.ack_timeout_s), "limits": limits,
        "max_session_s": max_session_s, "deadman_s": float(s.deadman_s), "max_charge_uc": max_charge_uc,
        "control_period_s": float(cfg.scenario.env.control_period_s),  # the driver's slew trusts no longer a dt_s
        "modulation": str(s.modulation),
    }  # fmt: skip


def charge_ceiling_uc(cfg: DictConfig) -> float:
    """``stimulator.max_charge_per_phase_uc`` (uC); above the default only with ``stimulator.allow_high_charge``."""
    from fesrl.stim.current import MAX_CHARGE_PER_PHASE_UC

    s = cfg.stimulator
    ceiling = float(s.max_charge_per_phase_uc)
    if not (math.isfinite(ceiling) and ceiling > 0):
        raise ConfigError(f"stimulator.max_charge_per_phase_uc={ceiling} must be > 0 (uC)")
    if ceiling > MAX_CHARGE_PER_PHASE_UC and s.allow_high_charge is not True:
        raise ConfigError(f"stimulator.max_charge_per_phase_uc={ceiling:g} is above the default "
                          f"{MAX_CHARGE_PER_PHASE_UC:g} uC: set stimulator.allow_high_charge=true to allow it "
                          "(docs/safety.md, Limits)")  # fmt: skip
    return ceiling


NO_SLEW_LIMIT_PER_S = 1e6
"""The slew rate of a channel the mA/s limit cannot constrain (``current_min_ma == current_max_ma``: every intensity
above ``off_below`` is the same current) when ``max_slew_per_s`` is null: the whole range in 1 us, no constraint on that
channel (``StimulationLimits`` takes finite rates only)."""


def stimulation_limits(cfg: DictConfig, current_ranges: Sequence[Any] | None = None) -> StimulationLimits:
    """The limits of the ``stimulator`` group, the same for the env's gate and the driver: ceiling, ``off_below``
    and the slew, per channel the tighter of ``max_slew_per_s`` and ``max_slew_ma_per_s`` (mA/s over the channel's
    ``current_max_ma - current_min_ma``; ``current_ranges`` default to the config's, and a driver opened on other
    ranges must get them from ``with_ranges``). A zero-span channel is constrained by ``max_slew_per_s`` only."""
    s = cfg.stimulator
    try:
        slew = None if s.max_slew_per_s is None else float(s.max_slew_per_s)
        ma_per_s = OmegaConf.select(cfg, "stimulator.max_slew_ma_per_s")
        if ma_per_s is not None:
            ma_per_s = float(ma_per_s)
            if not (math.isfinite(ma_per_s) and ma_per_s > 0):
                raise ValueError(f"max_slew_ma_per_s must be > 0 (mA/s) or null, got {ma_per_s}")
            spans = ([c.current_max_ma - c.current_min_ma for c in current_ranges] if current_ranges is not None
                     else [float(hi) - float(lo) for lo, hi in zip(s.current_min_ma, s.current_max_ma, strict=True)])
            unconstrained = NO_SLEW_LIMIT_PER_S if slew is None else slew
            slew = tuple(min(unconstrained, ma_per_s / span) if span > 0 else unconstrained for span in spans)
        off_below = float(OmegaConf.select(cfg, "stimulator.off_below", default=StimulationLimits.off_below))
        return StimulationLimits(float(s.max_intensity), slew, off_below)
    except (TypeError, ValueError) as error:
        raise ConfigError(f"stimulator: {error}") from None


def with_ranges(cfg: DictConfig, settings: dict[str, Any], current_ranges: Sequence[Any]) -> dict[str, Any]:
    """``settings`` (``stimulator_settings``) for a driver opened on ``current_ranges`` instead of the configured
    ones (the threshold ramp's 0..ceiling, the measured ranges): the ranges and the limits computed on them, the one
    place both change together."""
    ranges = list(current_ranges)
    return {**settings, "current_ranges": ranges, "limits": stimulation_limits(cfg, ranges)}
