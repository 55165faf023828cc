"""The thresholds of a session (its first stimulating stage) from the config: measured on the device, read from a
file, reused on resume, or configured; and the ``fesrl threshold`` command.

Where they come from, in order: a resumed session's ``thresholds.json``; ``session.threshold.from_file``;
``session.go_ahead=auto`` or ``session.threshold.procedure=false``: ``stimulator.current_min_ma`` and
``current_max_ma`` as configured (no operator to mark them); else the procedure (``fesrl.session.thresholds``) on its
own driver, opened with the range 0..ceiling on each channel and closed (stopped) before the session's driver opens
with the measured ranges. A simulated session (``stimulator=sim``) records the simulated person's normalised
recruitment threshold instead (there are no mA).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from fesrl.config import ConfigError, drives_device
from fesrl.plants.hardware import HardwareError, UnconfirmedStop, first_line
from fesrl.runner.hardware_config import with_ranges
from fesrl.session.console import OperatorConsole, Stage
from fesrl.session.thresholds import (
    THRESHOLDS_FILE,
    ChannelThreshold,
    RampSettings,
    measure_thresholds,
    owner_problem,
    ramp_ceilings_ma,
    read_thresholds_file,
    write_thresholds,
)
from fesrl.session_progress import SessionProgress, record_progress, record_session

PROTOCOLS = {"rehastim1": "ScienceMode 1", "rehastim2": "ScienceMode 2"}


def device_record(cfg: DictConfig, stimulator: Any = None) -> dict[str, Any]:
    """The stimulator of the session: name, port, protocol and what the driver reports of its firmware."""
    name = str(cfg.stimulator.name)
    record: dict[str, Any] = {"name": name, "protocol": PROTOCOLS.get(name, "simulated")}
    if not drives_device(cfg):  # a simulated stimulator: its device model
        from fesrl.runner.build import simulated_device

        record["device_model"] = simulated_device(cfg)
        record["modulation"] = str(cfg.stimulator.modulation)
        return record
    record["modulation"] = str(cfg.stimulator.modulation)
    record["port"] = str(cfg.stimulator.port)
    for key in ("firmware", "protocol_version"):
        value = getattr(stimulator, key, None) if stimulator is not None else None
        record[key] = "not reported by the device" if value is None else str(value)
    record["driver"] = type(stimulator).__name__ if stimulator is not None else None
    return record


def configured_thresholds(settings: dict[str, Any]) -> list[ChannelThreshold]:
    """``stimulator.current_min_ma``/``current_max_ma`` as the session's thresholds (source ``configured``)."""
    return [ChannelThreshold(int(ch), float(r.current_min_ma), float(r.current_max_ma), float(r.current_min_ma),
                             float(r.current_max_ma), int(r.pulse_width_us), "configured")
            for ch, r in zip(settings["channels"], settings["current_ranges"], strict=True)]  # fmt: skip


def check_against(thresholds: list[ChannelThreshold], settings: dict[str, Any], where: str) -> None:
    """Thresholds read back must fit this config: the same channels and pulse widths, within its ceilings."""
    for t, channel, r in zip(thresholds, settings["channels"], settings["current_ranges"], strict=False):
        if t.channel != channel or t.pulse_width_us != r.pulse_width_us or t.current_max_ma > r.current_max_ma:
            raise HardwareError(f"{where}: channel {t.channel} ({t.current_min_ma:g}-{t.current_max_ma:g} mA at "
                                f"{t.pulse_width_us} us) does not fit stimulator.channels/pulse_width_us/"
                                "current_max_ma of this config")  # fmt: skip
    if len(thresholds) != len(settings["channels"]):
        raise HardwareError(f"{where}: {len(thresholds)} channel(s) for {len(settings['channels'])} configured")


def subject_id(cfg: DictConfig) -> str | None:
    value = cfg.session.subject.id
    return None if value is None else str(value)


def check_owner(cfg: DictConfig, path: Path, where: str) -> None:
    """``ConfigError`` (one line, exit 2) unless the thresholds in ``path`` are this session's subject's, measured on
    this config's stimulator (``owner_problem``); an unreadable file is left to its reader."""
    try:
        _, owner = read_thresholds_file(path)
    except ValueError:
        return
    problem = owner_problem(owner, subject_id(cfg), str(cfg.stimulator.name), where)
    if problem is not None:
        raise ConfigError(problem)


def with_thresholds(cfg: DictConfig, settings: dict[str, Any], thresholds: list[ChannelThreshold],
                    used_s: float) -> dict[str, Any]:  # fmt: skip
    """The session driver's settings: the thresholds' ranges with the limits computed on them (``with_ranges``: the
    mA/s slew holds on the ranges the session drives), and ``max_session_s`` less the ``used_s`` s already
    stimulated (the threshold stage's driver, a resumed session's earlier processes)."""
    from fesrl.stim.current import CurrentRange

    ranges = [CurrentRange(t.current_min_ma, t.current_max_ma, t.pulse_width_us) for t in thresholds]
    limit = settings.get("max_session_s")
    if limit is not None and used_s > 0:
        if used_s >= limit:
            raise HardwareError(f"the session already stimulated {used_s:.0f} s: the whole max_session_s={limit:g} s "
                                "of stimulation is used")  # fmt: skip
        limit = limit - used_s
    return {**with_ranges(cfg, settings, ranges), "max_session_s": limit}


def measure_on_device(cfg: DictConfig, settings: dict[str, Any], console: OperatorConsole, go_ahead: Any,
                      used: Callable[[float], None] | None = None) -> tuple[list[ChannelThreshold], float]:  # fmt: skip
    """The procedure on its own driver; returns the thresholds and the seconds it stimulated (also given to
    ``used(s)`` on every way out, once the driver is closed). A stop the device did not acknowledge, during the
    ramp or on close, is ``UnconfirmedStop`` (the CLI's emergency-switch line and exit code), whatever else was
    unwinding; a ceiling of 0 mA is a ``ConfigError`` before the driver opens."""
    from fesrl.stim.current import CurrentRange
    from fesrl.stim.errors import StimulatorError
    from fesrl.stim.rehastim import make_stimulator, stimulator_class, stop_on_signals

    step = stimulator_class(str(cfg.stimulator.name)).device.current_step_ma
    ranges = settings["current_ranges"]
    try:
        ceilings = ramp_ceilings_ma(settings["channels"], [r.current_max_ma for r in ranges],
                                    float(cfg.stimulator.max_intensity), float(step))  # fmt: skip
    except ValueError as error:
        raise ConfigError(f"session.threshold: {error}") from None
    ramp_ranges = [CurrentRange(0.0, float(r.current_max_ma), r.pulse_width_us) for r in ranges]
    # The ramp raises the current at the channel's pulse width, whatever the session's modulation: the range it
    # measures is in mA at that width, which every modulation maps its charge onto (fesrl.stim.pulses).
    ramp_settings = {**with_ranges(cfg, settings, ramp_ranges), "modulation": "current"}
    rates = ramp_settings["limits"].slew_rates(len(ramp_ranges))
    threshold = cfg.session.threshold
    ramp = RampSettings(float(threshold.start_ma), float(threshold.rate_ma_s), float(threshold.margin_fraction),
                        float(step), float(cfg.scenario.loop_period_s),
                        None if rates is None else float(min(rates)))  # fmt: skip
    try:
        stimulator = make_stimulator(str(cfg.stimulator.name), **ramp_settings)
    except (StimulatorError, OSError, ValueError) as error:
        raise HardwareError(f"stimulator {cfg.stimulator.port}: {first_line(error)}") from error
    try:
        try:
            with stop_on_signals(stimulator):
                measured = measure_thresholds(stimulator, ceilings, ramp_ranges, ramp, console, go_ahead)
        finally:
            close_ramp_driver(stimulator)
    except (StimulatorError, OSError) as error:
        if getattr(error, "stop_unconfirmed", False):
            raise UnconfirmedStop(f"threshold: stimulator: {first_line(error)}") from error
        raise HardwareError(f"threshold: stimulator: {first_line(error)}") from error
    finally:
        seconds = float(getattr(stimulator, "stimulated_s", 0.0) or 0.0)
        if used is not None:
            used(seconds)
    return measured, seconds


def close_ramp_driver(stimulator: Any) -> None:
    """Close the ramp's driver: an unconfirmed stop is raised (``UnconfirmedStop``, replacing whatever unwinds: the
    device may still stimulate); any other failure of the close is logged only (the stop was acknowledged)."""
    import logging

    try:
        stimulator.close()
    except Exception as error:
        if getattr(error, "stop_unconfirmed", False):
            raise UnconfirmedStop(f"threshold: stimulator: {first_line(error)}") from error
        logging.getLogger(__name__).error("threshold: closing the stimulator: %s", first_line(error))


def session_thresholds(cfg: DictConfig, run_dir: Path, progress: SessionProgress, console: OperatorConsole,
                       settings: dict[str, Any], go_ahead: Any) -> tuple[list[ChannelThreshold], float]:  # fmt: skip
    """The session's thresholds (module docstring), recorded in ``thresholds.json`` and ``session.json``; returns
    them with the seconds of stimulation the procedure used (0 when none ran)."""
    used = 0.0
    saved = run_dir / THRESHOLDS_FILE
    source_file = cfg.session.threshold.from_file
    if progress.thresholds and saved.is_file():
        check_owner(cfg, saved, f"resume: {saved}")
        thresholds = _read(saved)
        check_against(thresholds, settings, str(saved))
        console.say(f"thresholds: reused from {saved} (start a new session if the electrodes were moved)")
    elif source_file is not None:
        path = Path(str(source_file))
        check_owner(cfg, path, f"session.threshold.from_file={path}")
        thresholds = [replace(t, source=f"file:{path}") for t in _read(path)]
        check_against(thresholds, settings, f"session.threshold.from_file={path}")
        console.say(f"thresholds: from {path}")
    elif console.mode == "auto" or not bool(cfg.session.threshold.procedure):
        thresholds = configured_thresholds(settings)
        why = "session.go_ahead=auto: no operator to mark them" if console.mode == "auto" else \
            "session.threshold.procedure=false"  # fmt: skip
        console.say(f"thresholds: stimulator.current_min_ma/current_max_ma as configured ({why})")
    else:
        def record_used(seconds: float) -> None:  # on every way out: a resumed session counts the ramp's seconds
            if seconds > 0:
                record_progress(run_dir, stimulated_s=progress.stimulated_s + seconds,
                                last_stimulation_end=time.time())  # fmt: skip

        thresholds, used = measure_on_device(cfg, settings, console, go_ahead, record_used)
    for t in thresholds:
        console.say(f"channel {t.channel}: range {t.current_min_ma:g}-{t.current_max_ma:g} mA at {t.pulse_width_us} "
                    f"us (motor threshold {t.motor_threshold_ma:g} mA, tolerated {t.tolerated_ma:g} mA; {t.source})")
    write_thresholds(run_dir, thresholds, device_record(cfg), subject_id(cfg))
    record_session(run_dir, thresholds=[vars(t) for t in thresholds])
    record_progress(run_dir, thresholds=True)
    return thresholds, used


def _read(path: Path) -> list[ChannelThreshold]:
    try:
        return read_thresholds_file(path)[0]
    except ValueError as error:
        raise HardwareError(str(error)) from None


def simulated_thresholds(person: Any, max_intensity: float) -> list[dict[str, Any]]:
    """A simulated session's thresholds: the simulated person's normalised recruitment threshold, and the configured
    ``stimulator.max_intensity`` as the tolerated level (no mA in simulation)."""
    return [{"channel": "biceps", "motor_threshold_intensity": float(person.arm.recruitment.threshold),
             "tolerated_intensity": float(max_intensity), "source": "simulated person"}]  # fmt: skip


def go_ahead_stage(console: OperatorConsole, budget: str) -> Any:
    """``go_ahead(stage)`` for the procedure: the console's prompt with ``budget``."""
    return lambda stage: console.go_ahead(stage, budget)


__all__ = ["Stage", "check_owner", "device_record", "session_thresholds", "simulated_thresholds", "with_thresholds"]
