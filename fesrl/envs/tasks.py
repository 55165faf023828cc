"""Tasks: what a scenario's observation means, and its reward.

A task is pure: it never touches MuJoCo or a device. The env asks it for the reward of a step; the SAC agent asks the
same functions again when it relabels a transition with a hindsight target, so both always agree.

Rewards follow the paper (Wannawas et al., "Neuromuscular RL to actuate human limbs through FES") read as a
penalty, ``r = -|err| / error_scale - cost(a)``. The paper writes ``sqrt(err^2) - cost``; its intent is a penalty.
``error_scale`` (deg or RPM) is ours: it makes one ``error_scale`` of tracking error cost as much as full stimulation
on every channel, and keeps rewards of order 1-10 so that critics need no reward normalisation.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

StimulationCost = Literal["square", "mean"]


@dataclass(frozen=True)
class TaskSpec:
    """Layout and scales of one scenario's observation ``[measured..., target, previews...]``, all float32, physical
    units.

    Attributes:
        name: scenario name (``vertical``, ``horizontal``, ``cycling``).
        obs_names: one name per observation entry, units in the name.
        obs_low: lower end of each entry's physical range, used for the observation space and normalisation.
        obs_high: upper end of each entry's physical range.
        tracked_index: index of the measured entry that the target refers to (angle for the arm, cadence for cycling).
        target_index: index of the target entry.
        periodic_indices: entries that are angles in deg wrapping at 360 (the crank angle); learners should encode
            them as (sin, cos).
        error_scale: tracking error (in the tracked entry's unit) that costs 1 reward unit.
        stimulation_cost: ``square`` (vertical arm: ``a^2``, one channel) or ``mean`` (``mean(a)`` over channels).
        unit: unit of the tracked quantity, for tables (``deg`` or ``RPM``).
        change_weight: weight of an optional stimulation-change cost ``mean_c |a[t] - a[t-1]|`` (0, the paper's
            reward, by default); it discourages chattering stimulation, which the paper's RL did not show.
        preview_steps: the target this many control periods ahead, one observation entry each after the target
            (none, the paper's observation, by default; ``with_target_preview``). The reward uses the target alone.
    """

    name: str
    obs_names: tuple[str, ...]
    obs_low: tuple[float, ...]
    obs_high: tuple[float, ...]
    tracked_index: int
    target_index: int
    periodic_indices: tuple[int, ...]
    error_scale: float
    stimulation_cost: StimulationCost
    unit: str
    change_weight: float = 0.0
    preview_steps: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if not self.change_weight >= 0:
            raise ValueError(f"change_weight must be >= 0, got {self.change_weight}")
        steps = self.preview_steps
        if any(not isinstance(k, int) or k < 1 for k in steps) or any(b <= a for a, b in itertools.pairwise(steps)):
            raise ValueError(f"preview_steps must be increasing whole numbers >= 1, got {steps}")
        if self.preview_indices and self.preview_indices[-1] >= len(self.obs_names):
            raise ValueError(f"preview_steps {steps} need {len(steps)} observation entries after the target")
        n = len(self.obs_names)
        if len(self.obs_low) != n or len(self.obs_high) != n:
            raise ValueError(f"obs_low/obs_high need {n} entries, got {len(self.obs_low)}/{len(self.obs_high)}")
        if self.error_scale <= 0:
            raise ValueError(f"error_scale must be > 0, got {self.error_scale}")
        if self.stimulation_cost not in ("square", "mean"):
            raise ValueError(f"stimulation_cost must be 'square' or 'mean', got {self.stimulation_cost!r}")

    @property
    def preview_indices(self) -> tuple[int, ...]:
        """Observation entries of the previewed targets, in ``preview_steps`` order (right after the target)."""
        return tuple(range(self.target_index + 1, self.target_index + 1 + len(self.preview_steps)))

    @property
    def goal_indices(self) -> tuple[int, ...]:
        """Entries the controller is given rather than measures: the target, then its previews."""
        return (self.target_index, *self.preview_indices)


def with_target_preview(spec: TaskSpec, preview_steps: tuple[int, ...]) -> TaskSpec:
    """``spec`` with the target ``preview_steps`` control periods ahead appended to the observation (after the
    target, which must be its last entry), each with the target's range; ``spec`` itself without previews."""
    if not preview_steps:
        return spec
    if spec.preview_steps or spec.target_index != len(spec.obs_names) - 1:
        raise ValueError(f"task '{spec.name}' already has previews or its target is not its last entry")
    name = spec.obs_names[spec.target_index]
    count = len(preview_steps)
    return dataclasses.replace(
        spec,
        obs_names=spec.obs_names + tuple(f"{name}_ahead_{k}_steps" for k in preview_steps),
        obs_low=spec.obs_low + (spec.obs_low[spec.target_index],) * count,
        obs_high=spec.obs_high + (spec.obs_high[spec.target_index],) * count,
        preview_steps=tuple(int(k) for k in preview_steps),
    )


MAX_PREVIEW_S = 5.0
"""Longest target preview accepted (s); ours: it bounds the observation, and is many times the arm's response to a
step (activation time constant 0.26 s), so a longer one shows only changes a controller need not act on yet."""


def whole_periods(seconds: float, control_period_s: float) -> int:
    """``seconds`` as a whole number of control periods; ``ValueError`` when it is not one."""
    count = round(float(seconds) / control_period_s)
    if abs(count * control_period_s - float(seconds)) > 1e-9:
        raise ValueError(f"{seconds} s is not a whole number of control periods ({control_period_s:g} s)")
    return count


def preview_steps_of(preview_s: Sequence[float], control_period_s: float) -> tuple[int, ...]:
    """``target_preview_s`` as whole control periods; ``ValueError`` naming the value that is not a whole number of
    periods, not increasing, or outside (0, ``MAX_PREVIEW_S``]."""
    shown = f"target_preview_s={list(preview_s)}"
    steps: list[int] = []
    for seconds in preview_s:
        if not 0.0 < float(seconds) <= MAX_PREVIEW_S:
            raise ValueError(f"{shown}: {seconds} must be in (0, {MAX_PREVIEW_S:g}] s")
        try:
            count = whole_periods(seconds, control_period_s)
        except ValueError as error:
            raise ValueError(f"{shown}: {error}") from None
        if steps and count <= steps[-1]:
            raise ValueError(f"{shown} must increase")
        steps.append(count)
    return tuple(steps)


def reward_terms(
    tracked: np.ndarray | float,
    target: np.ndarray | float,
    stimulation: np.ndarray,
    spec: TaskSpec,
    previous_stimulation: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Reward of a step, term by term; broadcasts over leading batch dimensions.

    Args:
        tracked: measured value of the tracked quantity (deg or RPM), shape ``(...)``.
        target: its target, same unit and shape.
        stimulation: applied normalised intensity per channel in [0, 1], shape ``(..., channels)``.
        spec: the task.
        previous_stimulation: the step before's applied intensity, same shape as ``stimulation`` (zeros at an
            episode's start); used only when ``spec.change_weight > 0``.

    Returns:
        ``{"tracking": -|err|/error_scale, "stimulation": -cost, "total": sum}``, each of shape ``(...)``, plus
        ``"change"`` (``-change_weight * mean|a - a_prev|``) when ``spec.change_weight > 0``.
    """
    error = np.abs(np.subtract(tracked, target, dtype=np.float64))
    stim = np.asarray(stimulation, dtype=np.float64)
    per_channel = stim * stim if spec.stimulation_cost == "square" else stim
    cost = np.add.reduce(per_channel, axis=-1) / stim.shape[-1]
    tracking = -error / spec.error_scale
    if spec.change_weight == 0.0:
        return {"tracking": tracking, "stimulation": -cost, "total": tracking - cost}
    previous = np.zeros_like(stim) if previous_stimulation is None else np.asarray(previous_stimulation, np.float64)
    change = -spec.change_weight * np.add.reduce(np.abs(stim - previous), axis=-1) / stim.shape[-1]
    return {"tracking": tracking, "stimulation": -cost, "change": change, "total": tracking - cost + change}


ARM_ANGLE_RANGE_DEG = (0.0, 130.0)
"""Elbow flexion range of ``myoelbow_1dof6muscles`` (joint ``r_elbow_flex``: 0 to 2.26893 rad)."""

ARM_VELOCITY_RANGE_DEG_S = (-600.0, 600.0)
"""Normalisation range for elbow velocity; FES-driven elbows stay well inside it."""

CADENCE_RANGE_RPM = (-20.0, 100.0)
"""Normalisation range for cadence; FES cycling runs at about 30-60 RPM (de Sousa et al. 2016)."""


def arm_task(name: str, error_scale_deg: float = 2.0, change_weight: float = 0.0) -> TaskSpec:
    """Arm task: ``[elbow_angle_deg, elbow_velocity_deg_s, target_angle_deg]``.

    The vertical arm pays ``a^2`` for stimulation (one channel), the horizontal arm ``mean(a)`` (two channels), as
    in the paper.
    """
    cost: StimulationCost = "square" if name == "vertical" else "mean"
    return TaskSpec(
        name=name,
        obs_names=("elbow_angle_deg", "elbow_velocity_deg_s", "target_angle_deg"),
        obs_low=(ARM_ANGLE_RANGE_DEG[0], ARM_VELOCITY_RANGE_DEG_S[0], ARM_ANGLE_RANGE_DEG[0]),
        obs_high=(ARM_ANGLE_RANGE_DEG[1], ARM_VELOCITY_RANGE_DEG_S[1], ARM_ANGLE_RANGE_DEG[1]),
        tracked_index=0,
        target_index=2,
        periodic_indices=(),
        error_scale=error_scale_deg,
        stimulation_cost=cost,
        change_weight=change_weight,
        unit="deg",
    )


def cycling_task(error_scale_rpm: float = 2.0, change_weight: float = 0.0) -> TaskSpec:
    """Cycling task: ``[crank_angle_deg, cadence_rpm, target_cadence_rpm]``, crank angle in [0, 360)."""
    return TaskSpec(
        name="cycling",
        obs_names=("crank_angle_deg", "cadence_rpm", "target_cadence_rpm"),
        obs_low=(0.0, CADENCE_RANGE_RPM[0], CADENCE_RANGE_RPM[0]),
        obs_high=(360.0, CADENCE_RANGE_RPM[1], CADENCE_RANGE_RPM[1]),
        tracked_index=1,
        target_index=2,
        periodic_indices=(0,),
        error_scale=error_scale_rpm,
        stimulation_cost="mean",
        change_weight=change_weight,
        unit="RPM",
    )
