"""Tracking and stimulation metrics of one episode: pure functions on numpy arrays.

Units follow the tracked quantity: deg for the arm, RPM for cycling ("unit" below). Stimulation is the normalised
intensity in [0, 1] applied after the safety gate, ``(T, C)`` for T control steps and C channels.

Target changes: the test trajectories are holds joined by ramps or 0.5-2 s steps. A *target step* is a hold (the
target constant for at least two samples) whose level differs by more than ``TARGET_CHANGE_THRESHOLD`` from the
level before the change (the previous hold's, or the first sample's). Overshoot and settling are measured over that
hold, from the sample where the target reaches its new level: a ramp tracked closely has no overshoot and settles
at once; a step is measured from the end of its short transition.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fesrl.measures import rmse  # one definition, shared with tuning and training

__all__ = [
    "episode_metrics",
    "error_split",
    "final_force_percent",
    "first_last_rmse",
    "group_force_percent",
    "hold_segments",
    "mae",
    "max_overshoot",
    "overshoots",
    "rmse",
    "settling_times",
    "stimulation_energy",
    "stimulation_rms",
    "target_steps",
    "total_variation",
]

TARGET_CHANGE_THRESHOLD = 2.0
"""A hold whose level differs from the level before it by more than this (deg or RPM) follows a target step."""
OVERSHOOT_COUNT_THRESHOLD = 2.0
"""An overshoot larger than this (deg or RPM) is counted in ``overshoot_count``: the reward's error scale."""
SETTLING_BAND = 2.0
"""Absolute settling band (deg or RPM): settled once ``|error|`` stays within ``max(this, 5 % of the step)``."""
SETTLING_BAND_FRACTION = 0.05
"""Relative settling band, as a fraction of the step size."""
SLOW_ERROR_WINDOW_S = 1.5
"""Window of the centred moving average that splits the tracking error into a slow part and a ripple (s): one
crank revolution at 40 RPM, the middle of the cycling test's 30-45 RPM; for the arm, well above its ~0.3 s
response time."""
FATIGUE_WINDOW_S = 60.0
"""Window (s) of ``first_last_rmse``: tracking in the first and the last minute of a test, fresh and tired muscles
(the paper's claim that RL "maintains control performance over long periods")."""
SETTLING_MIN_S = 1.0
"""A step counts as settled only if it then stays in the band for at least this long (s) before the hold ends: a
limit cycle that happens to cross the band on the hold's last samples has not settled."""


@dataclass(frozen=True)
class TargetStep:
    """A hold that follows a target change.

    Attributes:
        start: first sample of the hold (the target has reached its new level).
        stop: one past its last sample.
        previous: target level before the change (unit).
        level: target level of the hold (unit).
    """

    start: int
    stop: int
    previous: float
    level: float

    @property
    def size(self) -> float:
        """Signed step size ``level - previous`` (unit)."""
        return self.level - self.previous


def hold_segments(target: np.ndarray, tolerance: float = 1e-6) -> list[tuple[int, int]]:
    """Index ranges ``[start, stop)`` where the target holds constant (two samples or more), in order."""
    target = np.asarray(target, dtype=np.float64)
    constant = np.abs(np.diff(target)) <= tolerance
    segments, start = [], None
    for i, flat in enumerate(constant):
        if flat and start is None:
            start = i
        elif not flat and start is not None:
            segments.append((start, i + 1))
            start = None
    if start is not None:
        segments.append((start, len(target)))
    return segments


def target_steps(target: np.ndarray, threshold: float = TARGET_CHANGE_THRESHOLD) -> list[TargetStep]:
    """The holds that follow a target change larger than ``threshold`` (unit), in order; see the module docstring."""
    target = np.asarray(target, dtype=np.float64)
    steps, previous = [], float(target[0]) if target.size else math.nan
    for start, stop in hold_segments(target):
        level = float(target[start])
        if start > 0 and abs(level - previous) > threshold:
            steps.append(TargetStep(start, stop, previous, level))
        previous = level
    return steps


def mae(measured: np.ndarray, target: np.ndarray) -> float:
    """Mean absolute error ``mean|measured - target|`` (unit); both of shape ``(T,)``."""
    error = np.asarray(measured, dtype=np.float64) - np.asarray(target, dtype=np.float64)
    if error.size == 0:
        raise ValueError("mae of an empty episode")
    return float(np.mean(np.abs(error)))


def overshoots(measured: np.ndarray, target: np.ndarray) -> list[float]:
    """Overshoot past the new level of each target step (unit, never negative), in order.

    After a rise it is ``max(measured - target)`` over the hold, after a fall ``max(target - measured)``.
    """
    measured = np.asarray(measured, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    result = []
    for step in target_steps(target):
        excess = np.sign(step.size) * (measured[step.start : step.stop] - target[step.start : step.stop])
        result.append(float(np.max(excess, initial=0.0)))
    return result


def max_overshoot(measured: np.ndarray, target: np.ndarray) -> float:
    """Largest overshoot over all target steps (unit); 0 when the target never changes."""
    return max(overshoots(measured, target), default=0.0)


def settling_times(
    time_s: np.ndarray,
    measured: np.ndarray,
    target: np.ndarray,
    band: float = SETTLING_BAND,
    band_fraction: float = SETTLING_BAND_FRACTION,
    min_settled_s: float = SETTLING_MIN_S,
) -> list[tuple[float, bool]]:
    """Settling time of each target step: ``(seconds, settled)``, in order.

    A step has settled at the first sample of its hold from which ``|measured - target|`` stays within
    ``max(band, band_fraction * |step size|)`` to the end of the hold, provided that leaves at least
    ``min_settled_s`` of the hold; the time counts from the hold's first sample. A step that never settles gets the
    hold's whole duration (a lower bound) and ``settled=False``.

    Args:
        time_s: sample times (s), ``(T,)``.
        measured: tracked quantity (unit), ``(T,)``.
        target: its target (unit), ``(T,)``.
        band: absolute band (unit).
        band_fraction: band as a fraction of the step size.
        min_settled_s: shortest stay in the band (s) that counts as settled.
    """
    time_s = np.asarray(time_s, dtype=np.float64)
    error = np.abs(np.asarray(measured, dtype=np.float64) - np.asarray(target, dtype=np.float64))
    result = []
    for step in target_steps(target):
        limit = max(band, band_fraction * abs(step.size))
        outside = np.nonzero(error[step.start : step.stop] > limit)[0]
        settled_from = step.start if outside.size == 0 else step.start + int(outside[-1]) + 1
        last = step.stop - 1
        if settled_from <= last and time_s[last] - time_s[settled_from] >= min_settled_s - _TIME_TOLERANCE_S:
            result.append((float(time_s[settled_from] - time_s[step.start]), True))
        else:
            result.append((float(time_s[last] - time_s[step.start]), False))
    return result


_TIME_TOLERANCE_S = 1e-9


def error_split(measured: np.ndarray, target: np.ndarray, window_samples: int) -> tuple[float, float]:
    """RMS of the slow error and of the ripple (unit).

    The slow error is the centred moving average of ``measured - target`` over ``window_samples`` samples (shorter
    at the ends, never zero-padded); the ripple is the error minus it. For cycling the slow part is how well the
    mean cadence is held, the ripple the speed variation within each revolution.

    Args:
        measured: tracked quantity, ``(T,)``.
        target: its target, ``(T,)``.
        window_samples: moving-average window, samples (>= 1).
    """
    if window_samples < 1:
        raise ValueError(f"window_samples must be >= 1, got {window_samples}")
    error = np.asarray(measured, dtype=np.float64) - np.asarray(target, dtype=np.float64)
    kernel = np.ones(min(window_samples, max(len(error), 1)))  # "same" returns the longer of the two
    slow = np.convolve(error, kernel, mode="same") / np.convolve(np.ones_like(error), kernel, mode="same")
    return float(np.sqrt(np.mean(slow**2))), float(np.sqrt(np.mean((error - slow) ** 2)))


def first_last_rmse(
    time_s: np.ndarray, measured: np.ndarray, target: np.ndarray, window_s: float = FATIGUE_WINDOW_S
) -> tuple[float, float] | None:
    """RMSE (unit) over the first ``window_s`` and over the last ``window_s`` of an episode; None when it is
    shorter than two windows (they would overlap).

    Args:
        time_s: sample times (s), ``(T,)``, increasing.
        measured: tracked quantity, ``(T,)``.
        target: its target, ``(T,)``.
        window_s: window length (s), > 0.
    """
    if window_s <= 0:
        raise ValueError(f"window_s must be > 0, got {window_s}")
    time_s = np.asarray(time_s, dtype=np.float64)
    if len(time_s) < 2 or time_s[-1] - time_s[0] < 2 * window_s - _TIME_TOLERANCE_S:
        return None
    first = time_s < time_s[0] + window_s - _TIME_TOLERANCE_S  # the same number of samples as the last window
    last = time_s > time_s[-1] - window_s + _TIME_TOLERANCE_S
    measured, target = np.asarray(measured), np.asarray(target)
    return rmse(measured[first], target[first]), rmse(measured[last], target[last])


def _channels(stimulation: np.ndarray) -> np.ndarray:
    return np.asarray(stimulation, dtype=np.float64).reshape(len(stimulation), -1)


def total_variation(stimulation: np.ndarray) -> float:
    """Stimulation total variation ``sum_t sum_c |a[t+1, c] - a[t, c]|`` (intensity); ``stimulation`` ``(T, C)``."""
    return float(np.sum(np.abs(np.diff(_channels(stimulation), axis=0))))


def stimulation_rms(stimulation: np.ndarray) -> float:
    """Root-mean-square intensity over all channels and steps, ``sqrt(mean_{t,c} a[t, c]^2)`` (intensity)."""
    return float(np.sqrt(np.mean(_channels(stimulation) ** 2)))


def stimulation_energy(stimulation: np.ndarray, dt_s: float) -> float:
    """Stimulation energy ``sum_t sum_c a[t, c]^2 * dt_s`` in normalised units (intensity^2 s).

    Each intensity is held for one control period ``dt_s`` (s). A proxy of the electrical energy delivered (at a
    fixed pulse width into a resistive load it grows with the current squared): it compares controllers on one
    scenario, not across devices.
    """
    return float(np.sum(_channels(stimulation) ** 2) * dt_s)


def group_force_percent(
    fitness: np.ndarray, muscle_names: Sequence[str], channel_muscles: Sequence[Sequence[str]]
) -> np.ndarray:
    """% max force of each channel's muscle group: ``100 * mean`` fitness of its muscles, ``(T, C)``.

    Args:
        fitness: per-muscle fitness (1 = rested, fraction of the active force left), ``(T, M)``.
        muscle_names: names of the M columns.
        channel_muscles: for each channel, the muscles it stimulates.
    """
    fitness = np.asarray(fitness, dtype=np.float64).reshape(len(fitness), -1)
    columns = [fitness[:, [list(muscle_names).index(m) for m in group]].mean(axis=1) for group in channel_muscles]
    return 100.0 * np.column_stack(columns) if columns else np.zeros((len(fitness), 0))


def final_force_percent(force_percent: np.ndarray, channel_names: Sequence[str]) -> dict[str, float]:
    """``{channel: % max force of its muscles at the last sample}`` from ``group_force_percent``'s ``(T, C)``."""
    force_percent = np.asarray(force_percent, dtype=np.float64)
    return {name: float(force_percent[-1, c]) for c, name in enumerate(channel_names)}


def _mean_or_none(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def episode_metrics(
    measured: np.ndarray,
    target: np.ndarray,
    stimulation: np.ndarray,
    *,
    time_s: np.ndarray | None = None,
    dt_s: float | None = None,
    force_percent: np.ndarray | None = None,
    channel_names: Sequence[str] = (),
) -> dict[str, object]:
    """Every per-trajectory metric of an evaluation episode, as written to ``metrics.json``.

    Always: ``rmse``, ``mae``, ``max_overshoot``, ``overshoot_count`` (steps overshooting by more than
    ``OVERSHOOT_COUNT_THRESHOLD``), ``target_step_count``, ``stimulation_total_variation``, ``stimulation_rms``.
    With ``time_s``: ``settling_time_mean_s``, ``settling_time_max_s`` (over target steps; an unsettled step counts
    with its hold's duration, see ``settling_times``; None when the target never steps), ``unsettled_steps``, and
    the error split at ``SLOW_ERROR_WINDOW_S`` (``error_split``): ``slow_error_rms`` and ``ripple_rms``, with
    ``mean_error`` (signed, measured - target); for episodes of two ``FATIGUE_WINDOW_S`` or more,
    ``rmse_first_minute``, ``rmse_last_minute`` and their ratio ``last_first_rmse_ratio`` (``first_last_rmse``;
    None when the first minute is exact).
    With ``dt_s``: ``stimulation_energy`` (intensity^2 s). With ``force_percent`` ``(T, C)``:
    ``final_force_percent`` by channel.

    Args:
        measured: tracked quantity (unit), ``(T,)``.
        target: its target (unit), ``(T,)``.
        stimulation: applied intensity, ``(T, C)``.
        time_s: sample times (s), ``(T,)``.
        dt_s: control period (s).
        force_percent: % max force of each channel's muscles, ``(T, C)``.
        channel_names: the C channel names (for ``final_force_percent``).
    """
    steps = overshoots(measured, target)
    metrics: dict[str, object] = {
        "rmse": rmse(measured, target),
        "mae": mae(measured, target),
        "max_overshoot": max(steps, default=0.0),
        "overshoot_count": sum(o > OVERSHOOT_COUNT_THRESHOLD for o in steps),
        "target_step_count": len(steps),
        "stimulation_total_variation": total_variation(stimulation),
        "stimulation_rms": stimulation_rms(stimulation),
    }
    if time_s is not None:
        settling = settling_times(time_s, measured, target)
        seconds = [s for s, _ in settling]
        metrics["settling_time_mean_s"] = _mean_or_none(seconds)
        metrics["settling_time_max_s"] = max(seconds, default=None)
        metrics["unsettled_steps"] = sum(not settled for _, settled in settling)
        period_s = float(np.median(np.diff(time_s))) if len(time_s) > 1 else SLOW_ERROR_WINDOW_S
        window = max(1, round(SLOW_ERROR_WINDOW_S / period_s))
        metrics["slow_error_rms"], metrics["ripple_rms"] = error_split(measured, target, window)
        metrics["mean_error"] = float(np.mean(np.subtract(measured, target, dtype=np.float64)))
        split = first_last_rmse(time_s, measured, target)
        if split is not None:
            metrics["rmse_first_minute"], metrics["rmse_last_minute"] = split
            metrics["last_first_rmse_ratio"] = split[1] / split[0] if split[0] > 0 else None
    if dt_s is not None:
        metrics["stimulation_energy"] = stimulation_energy(stimulation, dt_s)
    if force_percent is not None:
        metrics["final_force_percent"] = final_force_percent(force_percent, channel_names)
    return metrics
