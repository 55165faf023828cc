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

import contextlib
from dataclasses import replace
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from fesrl.plants.hardware import HardwareError, first_line
from fesrl.session.console import OperatorConsole, Stage
from fesrl.session.thresholds import (
    THRESHOLDS_FILE,
    ChannelThreshold,
    RampSettings,
    effective_ceiling_ma,
    measure_thresholds,
    read_thresholds,
    write_thresholds,
)
from fesrl.session_progress import SessionProgress, record_progress, record_session

PROTOCOLS = {"rehastim1": "ScienceMode 1", "rehastim2": "ScienceMode 2"}


def device_record(cfg: DictConfig, stimulator: Any = None) -> dict[str, Any]:
    """The stimulator of the session: name, port, protocol and what the driver reports of its firmware."""
    name = str(cfg.stimulator.name)
    record: dict[str, Any] = {"name": name, "protocol": PROTOCOLS.get(name, "simulated")}
    if name == "sim":
        return record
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


def with_thresholds(settings: dict[str, Any], thresholds: list[ChannelThreshold], used_s: float) -> dict[str, Any]:
    """The session driver's settings: the thresholds' ranges, and ``max_session_s`` less the ``used_s`` s the
    threshold stage stimulated (its own driver counted them)."""
    from fesrl.stim.current import CurrentRange

    ranges = [CurrentRange(t.current_min_ma, t.current_max_ma, t.pulse_width_us) for t in thresholds]
    limit = settings.get("max_session_s")
    if limit is not None and used_s > 0:
        if used_s >= limit:
            raise HardwareError(f"the threshold stage used the whole max_session_s={limit:g} s of stimulation")
        limit = limit - used_s
    return {**settings, "current_ranges": ranges, "max_session_s": limit}


def measure_on_device(cfg: DictConfig, settings: dict[str, Any], console: OperatorConsole,
                      go_ahead: Any) -> tuple[list[ChannelThreshold], float]:  # fmt: skip
    """The procedure on its own driver; returns the thresholds and the seconds it stimulated."""
    from fesrl.stim.current import CurrentRange
    from fesrl.stim.errors import StimulatorError
    from fesrl.stim.rehastim import make_stimulator, stimulator_class, stop_on_signals

    step = stimulator_class(str(cfg.stimulator.name)).device.current_step_ma
    max_intensity = float(cfg.stimulator.max_intensity)
    ceilings = [effective_ceiling_ma(r.current_max_ma, max_intensity, step) for r in settings["current_ranges"]]
    ramp_ranges = [CurrentRange(0.0, float(r.current_max_ma), r.pulse_width_us) for r in settings["current_ranges"]]
    threshold = cfg.session.threshold
    slew = cfg.stimulator.max_slew_per_s
    ramp = RampSettings(float(threshold.start_ma), float(threshold.rate_ma_s), float(threshold.margin_fraction),
                        float(step), float(cfg.scenario.loop_period_s),
                        None if slew is None else float(slew))  # fmt: skip
    try:
        stimulator = make_stimulator(str(cfg.stimulator.name), **{**settings, "current_ranges": ramp_ranges})
    except (StimulatorError, OSError, ValueError) as error:
        raise HardwareError(f"stimulator {cfg.stimulator.port}: {first_line(error)}") from error
    try:
        with stop_on_signals(stimulator):
            measured = measure_thresholds(stimulator, ceilings, [r.pulse_width_us for r in ramp_ranges], ramp,
                                          console, go_ahead)  # fmt: skip
        used = float(getattr(stimulator, "stimulated_s", 0.0) or 0.0)
    except (StimulatorError, OSError) as error:
        raise HardwareError(f"threshold: stimulator: {first_line(error)}") from error
    finally:
        with contextlib.suppress(StimulatorError, OSError):
            stimulator.close()
    return measured, used


def session_thresholds(cfg: DictConfig, run_dir: Path, progress: SessionProgress, console: OperatorConsole,
                       settings: dict[str, Any], go_ahead: Any) -> tuple[list[ChannelThreshold], float]:  # fmt: skip
    """The session's thresholds (module docstring), recorded in ``thresholds.json`` and ``session.json``; returns
    them with the seconds of stimulation the procedure used (0 when none ran)."""
    used = 0.0
    saved = run_dir / THRESHOLDS_FILE
    source_file = cfg.session.threshold.from_file
    if progress.thresholds and saved.is_file():
        thresholds = _read(saved)
        check_against(thresholds, settings, str(saved))
        console.say(f"thresholds: reused from {saved} (start a new session if the electrodes were moved)")
    elif source_file is not None:
        path = Path(str(source_file))
        thresholds = [replace(t, source=f"file:{path}") for t in _read(path)]
        check_against(thresholds, settings, f"session.threshold.from_file={path}")
        console.say(f"thresholds: from {path}")
    elif console.mode == "auto" or not bool(cfg.session.threshold.procedure):
        thresholds = configured_thresholds(settings)
        why = "session.go_ahead=auto: no operator to mark them" if console.mode == "auto" else \
            "session.threshold.procedure=false"  # fmt: skip
        console.say(f"thresholds: stimulator.current_min_ma/current_max_ma as configured ({why})")
    else:
        thresholds, used = measure_on_device(cfg, settings, console, go_ahead)
    for t in thresholds:
        console.say(f"channel {t.channel}: range {t.current_min_ma:g}-{t.current_max_ma:g} mA at {t.pulse_width_us} "
                    f"us (motor threshold {t.motor_threshold_ma:g} mA, tolerated {t.tolerated_ma:g} mA; {t.source})")
    write_thresholds(run_dir, thresholds, device_record(cfg))
    record_session(run_dir, thresholds=[vars(t) for t in thresholds])
    record_progress(run_dir, thresholds=True)
    return thresholds, used


def _read(path: Path) -> list[ChannelThreshold]:
    try:
        return read_thresholds(path)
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


__all__ = ["Stage", "device_record", "session_thresholds", "simulated_thresholds", "with_thresholds"]
