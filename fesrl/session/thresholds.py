"""The motor-threshold and tolerance procedure, per channel, on the real driver (``session.threshold``).

For each channel in turn, after its go-ahead, the current rises from ``start_ma`` at ``rate_ma_s`` (default 1 mA/s:
the device's 2 mA steps of a RehaStim 1 every 2 s, 1 mA steps of a RehaStim 2 every 1 s, so a key pressed within an
operator's reaction time marks the level that caused what was seen) up to the channel's configured ceiling
(``stimulator.current_max_ma`` times ``stimulator.max_intensity``), never beyond. The operator presses

- ``m`` at the first visible contraction: the motor threshold (the current delivered when the key arrived);
- ``t`` at the highest level the volunteer tolerates: the ramp stops at once;
- any other key (``q``, Enter, ...) or Ctrl-C: stimulation stops at once and the session ends.

Reaching the ceiling ends the ramp with the ceiling as the tolerated level. The channel's range is then
``current_min_ma`` = the motor threshold and ``current_max_ma`` = the tolerated level less ``margin_fraction``
(default 10 %), rounded down to the device's current step (``channel_range``). The result goes to
``thresholds.json`` and ``session.json``, and a resumed session reuses it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fesrl.plants.collector import CollectorHold
from fesrl.plants.hardware import HardwareError, OperatorStop
from fesrl.session.console import EOF_KEY, OperatorConsole, Stage

THRESHOLDS_FILE = "thresholds.json"
MOTOR_KEY, TOLERANCE_KEY = "m", "t"


@dataclass(frozen=True)
class ChannelThreshold:
    """One channel's measured (or configured) levels and the range set from them (mA, us).

    Attributes:
        channel: the device channel (1-8).
        motor_threshold_ma: first visible contraction (mA).
        tolerated_ma: highest level tolerated (mA).
        current_min_ma, current_max_ma: the range the session stimulates in (mA).
        pulse_width_us: the channel's pulse width (us).
        source: ``operator`` (measured), ``configured`` (``stimulator.current_min_ma``/``current_max_ma``), or
            ``file:<path>``.
    """

    channel: int
    motor_threshold_ma: float
    tolerated_ma: float
    current_min_ma: float
    current_max_ma: float
    pulse_width_us: int
    source: str


def ramp_current_ma(elapsed_s: float, start_ma: float, rate_ma_s: float, ceiling_ma: float) -> float:
    """The ramp's target current ``elapsed_s`` s after it started (mA), at most ``ceiling_ma`` (pure)."""
    return min(start_ma + rate_ma_s * max(elapsed_s, 0.0), ceiling_ma)


def ramp_currents_ma(start_ma: float, rate_ma_s: float, ceiling_ma: float, step_ma: float,
                     tick_s: float) -> list[float]:  # fmt: skip
    """The currents a device delivers at each tick of a ramp run to its ceiling (mA, pure): ``ramp_current_ma`` at
    every ``tick_s`` from the start, rounded down to the device's ``step_ma`` (``fesrl.stim.pulses``, current
    modulation), until the target reaches the ceiling (that tick included)."""
    currents = []
    k = 0
    while True:
        target = ramp_current_ma(k * tick_s, start_ma, rate_ma_s, ceiling_ma)
        currents.append(math.floor(target / step_ma + 1e-9) * step_ma if step_ma > 0 else target)
        if target >= ceiling_ma:
            return currents
        k += 1


def channel_range(motor_ma: float, tolerated_ma: float, margin_fraction: float, step_ma: float) -> tuple[float, float]:
    """``(current_min_ma, current_max_ma)`` from the marks: the motor threshold, and the tolerated level less the
    margin rounded down to ``step_ma``; raises ``ValueError`` when nothing is left between them (pure)."""
    if not (math.isfinite(motor_ma) and math.isfinite(tolerated_ma) and 0.0 < motor_ma <= tolerated_ma):
        raise ValueError(f"need 0 < motor threshold <= tolerated level, got {motor_ma:g} and {tolerated_ma:g} mA")
    top = math.floor(tolerated_ma * (1.0 - margin_fraction) / step_ma + 1e-9) * step_ma
    if top <= motor_ma:
        raise ValueError(f"the tolerated level {tolerated_ma:g} mA less its {100 * margin_fraction:g} % margin is not "
                         f"above the motor threshold {motor_ma:g} mA: no range to stimulate in")  # fmt: skip
    return float(motor_ma), float(top)


def effective_ceiling_ma(current_max_ma: float, max_intensity: float, step_ma: float) -> float:
    """The highest current the driver delivers on a channel: its ``current_max_ma`` times the gate's
    ``max_intensity``, rounded down to ``step_ma`` (pure)."""
    return math.floor(current_max_ma * max_intensity / step_ma + 1e-9) * step_ma


def ramp_ceilings_ma(channels: Sequence[int], currents_max_ma: Sequence[float], max_intensity: float,
                     step_ma: float) -> list[float]:  # fmt: skip
    """Each channel's ramp ceiling (``effective_ceiling_ma``); raises ``ValueError`` (one line, naming the values)
    for a ceiling of 0 mA: nothing to ramp (pure)."""
    ceilings = []
    for channel, current_max in zip(channels, currents_max_ma, strict=True):
        ceiling = effective_ceiling_ma(float(current_max), max_intensity, step_ma)
        if ceiling <= 0:
            raise ValueError(f"channel {channel}: stimulator.max_intensity={max_intensity:g} x current_max_ma="
                             f"{float(current_max):g} is below one {step_ma:g} mA step of the device: the threshold "
                             "ramp has no current to rise to")  # fmt: skip
        ceilings.append(ceiling)
    return ceilings


@dataclass(frozen=True)
class RampSettings:
    """``session.threshold`` with the device's step and the loop's tick."""

    start_ma: float
    rate_ma_s: float
    margin_fraction: float
    step_ma: float
    tick_s: float = 0.02
    max_slew_per_s: float | None = None
    """The driver's slew limit (normalised intensity per s): the ramp never asks for a faster rise."""


def measure_channel(stimulator: Any, index: int, ceiling_ma: float, full_scale_ma: float, pulse_width_us: int,
                    settings: RampSettings, console: OperatorConsole, clock: Callable[[], float] = time.monotonic,
                    sleep: Callable[[float], None] = time.sleep) -> ChannelThreshold:  # fmt: skip
    """Ramp channel ``index`` of ``stimulator`` up to ``ceiling_ma`` until the operator's marks; the driver's range
    on that channel is 0..``full_scale_ma`` (intensity 1), so the current rises at ``rate_ma_s`` whatever
    ``max_intensity`` made the ceiling. Stimulation is stopped on every way out. Raises ``OperatorStop`` (a stop key,
    no go-ahead) or ``HardwareError``."""
    if not (ceiling_ma > 0 and full_scale_ma >= ceiling_ma):
        raise ValueError(f"need 0 < ceiling_ma <= full_scale_ma, got {ceiling_ma:g} and {full_scale_ma:g} mA")
    channel = int(stimulator.channels[index])
    n = len(stimulator.channels)
    motor: float | None = None
    tolerated: float | None = None
    delivered = shown = 0.0
    console.drain()
    console.say(f"threshold channel {channel}: the current rises from {settings.start_ma:g} mA by "
                f"{settings.rate_ma_s:g} mA/s up to {ceiling_ma:g} mA; press {MOTOR_KEY} at the first visible "
                f"contraction, {TOLERANCE_KEY} at the highest tolerated level, q to stop")  # fmt: skip
    try:
        stimulator.start()
        started = clock()
        sent = 0.0
        while True:
            target_ma = ramp_current_ma(clock() - started, settings.start_ma, settings.rate_ma_s, ceiling_ma)
            wanted = target_ma / full_scale_ma
            if settings.max_slew_per_s is not None:
                wanted = min(wanted, sent + settings.max_slew_per_s * settings.tick_s)
            intensity = np.zeros(n)
            intensity[index] = sent = wanted
            delivered = float(np.asarray(stimulator.set_intensity(intensity))[index])
            if delivered != shown:
                console.say(f"threshold channel {channel}: {delivered:g} mA")
                shown = delivered
            key = console.key(0.0) if console.reads_keys else None
            while key is not None:
                if key == MOTOR_KEY and motor is None and delivered > 0:
                    motor = delivered
                    console.say(f"threshold channel {channel}: motor threshold {motor:g} mA")
                elif key == TOLERANCE_KEY:
                    tolerated = delivered
                    break
                elif key != MOTOR_KEY:  # a stop key, or the scripted operator's input ended
                    what = "the operator's input ended" if key == EOF_KEY else f"key {key!r}"
                    raise OperatorStop(f"threshold channel {channel}: stopped by the operator ({what}) at "
                                       f"{delivered:g} mA; stimulation is off")  # fmt: skip
                key = console.key(0.0)
            if tolerated is not None:
                break
            if delivered >= ceiling_ma or target_ma >= ceiling_ma:
                tolerated = delivered
                console.say(f"threshold channel {channel}: reached the ceiling {ceiling_ma:g} mA")
                break
            sleep(settings.tick_s)
    finally:
        stimulator.stop()
    console.say(f"threshold channel {channel}: stimulation off; tolerated {tolerated:g} mA")
    if motor is None:
        raise HardwareError(f"threshold channel {channel}: no motor threshold marked below the tolerated "
                            f"{tolerated:g} mA (check the electrodes' placement); stimulation is off")  # fmt: skip
    try:
        low, high = channel_range(motor, tolerated, settings.margin_fraction, settings.step_ma)
    except ValueError as error:
        raise HardwareError(f"threshold channel {channel}: {error}") from None
    return ChannelThreshold(channel, motor, tolerated, low, high, int(pulse_width_us), "operator")


def measure_thresholds(stimulator: Any, ceilings_ma: Sequence[float], ramp_ranges: Sequence[Any],
                       settings: RampSettings, console: OperatorConsole, go_ahead: Callable[[Stage], None],
                       ) -> list[ChannelThreshold]:  # fmt: skip
    """Every channel in turn, each after its go-ahead (``go_ahead(stage)`` raises to decline); ``ramp_ranges``: the
    driver's ``CurrentRange`` per channel (0..``current_max_ma``)."""
    measured = []
    for index, (ceiling, ramp_range) in enumerate(zip(ceilings_ma, ramp_ranges, strict=True)):
        channel = int(stimulator.channels[index])
        duration = max(ceiling - settings.start_ma, 0.0) / settings.rate_ma_s
        go_ahead(Stage(f"threshold channel {channel}", (float(ceiling),), duration))
        collector = CollectorHold()  # no 80 ms collection while the ramp stimulates (docs/realtime.md), as in episodes
        collector.hold()
        try:
            measured.append(measure_channel(stimulator, index, float(ceiling), float(ramp_range.current_max_ma),
                                            int(ramp_range.pulse_width_us), settings, console))  # fmt: skip
        finally:
            collector.release()
    return measured


def to_json(thresholds: Sequence[ChannelThreshold]) -> list[dict[str, Any]]:
    return [asdict(t) for t in thresholds]


def from_json(values: Any, where: str) -> list[ChannelThreshold]:
    """Thresholds read back (``thresholds.json``); raises ``ValueError`` naming ``where``."""
    try:
        items = values["channels"] if isinstance(values, dict) else values
        return [ChannelThreshold(**item) for item in items]
    except (KeyError, TypeError) as error:
        raise ValueError(f"{where}: not a thresholds file ({error})") from None


def read_thresholds_file(path: Path) -> tuple[list[ChannelThreshold], dict[str, Any]]:
    """The thresholds in ``path`` and whose they are: ``{"subject": id or None, "device": record or None}``; raises
    ``ValueError`` naming ``path``."""
    import json

    try:
        values = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: unreadable ({error})") from None
    owner = values if isinstance(values, dict) else {}
    device = owner.get("device")
    return from_json(values, str(path)), {"subject": owner.get("subject"),
                                          "device": device if isinstance(device, dict) else None}  # fmt: skip


def read_thresholds(path: Path) -> list[ChannelThreshold]:
    return read_thresholds_file(path)[0]


def owner_problem(owner: dict[str, Any], subject_id: str | None, device_name: str, where: str) -> str | None:
    """Why thresholds recorded for ``owner`` (``read_thresholds_file``) must not be used for subject ``subject_id``
    on stimulator ``device_name``, in one line naming both values, or None (pure). A file without a subject or
    device record (an older ``fesrl threshold``) matches only a session without ``session.subject.id``."""
    saved_subject = owner.get("subject")
    if saved_subject != subject_id:
        return (f"{where}: thresholds of subject {saved_subject!r}, this session's session.subject.id={subject_id!r}: "
                "another person's ranges are never used (measure them again)")  # fmt: skip
    saved_device = (owner.get("device") or {}).get("name")
    if saved_device is not None and saved_device != device_name:
        return (f"{where}: thresholds measured on stimulator {saved_device!r}, this session's stimulator="
                f"{device_name!r}: currents differ between devices (measure them again)")  # fmt: skip
    return None


def write_thresholds(run_dir: Path, thresholds: Sequence[ChannelThreshold], device: dict[str, Any],
                     subject_id: str | None) -> Path:  # fmt: skip
    """``thresholds.json``: the channels, the device they were measured on and the subject's id (``owner_problem``
    refuses them for anyone else)."""
    from fesrl.logging.run_record import write_json_atomic

    path = run_dir / THRESHOLDS_FILE
    write_json_atomic(path, {"channels": to_json(thresholds), "device": device, "subject": subject_id})
    return path
