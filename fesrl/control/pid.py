"""PID baselines: the pure PID step and one ``Controller`` whose output map spreads its output over the channels.

The output map (``fesrl.control.pid_output``) is the task's, chosen in one place (``output_map_for``):

- ``vertical``: error in deg -> biceps intensity in [0, 1] (``Unipolar``).
- ``horizontal``: error in deg -> signed output in [-1, 1]; positive drives the biceps channel, negative the triceps
  (``SignedSplit``).
- ``cycling``: cadence error in RPM -> intensity in [0, 1], multiplied channel by channel by de Sousa et al.'s (2016)
  crank-angle muscle-selection pattern (``CyclingPattern``).

The PID (``pid_step``) uses conditional integration as anti-windup (the integrator is frozen while the output is
saturated and the error would push it further into saturation: Astrom & Hagglund, "Advanced PID Control", 2006,
sec. 3.5), a derivative on the low-pass filtered measurement rather than on the error (no kick on target steps), and
an output clamped to ``[output_min, output_max]``. The only tuned parameters are the three gains; ``bias`` is a fixed
feed-forward offset, 0 by default.

This module is pure: it imports no MuJoCo.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from fesrl.atomic_io import write_atomic
from fesrl.control.base import Transition
from fesrl.control.pid_output import CyclingPattern, OutputMap, output_map_for
from fesrl.envs.tasks import TaskSpec, arm_task, cycling_task, with_target_preview
from fesrl.packaged_config import packaged, scenario_control_period_s

SCENARIOS = ("vertical", "horizontal", "cycling")
PID_FILE_FORMAT = "fesrl-pid-v1"

DT_TOLERANCE_S = 1e-9
"""A gains file's ``dt_s`` matches a control period within this (s)."""


class PidFileError(ValueError):
    """A saved PID file that cannot be used (missing, broken, or for another scenario)."""


@dataclass(frozen=True)
class PidGains:
    """PID gains on the tracking error (deg for the arm, RPM for cycling).

    Attributes:
        kp: proportional gain, intensity per deg (or per RPM).
        ki: integral gain, intensity per (deg s) (or per (RPM s)).
        kd: derivative gain, intensity per (deg/s) (or per (RPM/s)), i.e. s/deg; acts on the filtered measurement.
    """

    kp: float
    ki: float
    kd: float

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"PID gain {name} must be finite and >= 0, got {value}")

    def as_array(self) -> np.ndarray:
        """``[kp, ki, kd]`` as float64, shape (3,)."""
        return np.array([self.kp, self.ki, self.kd], dtype=np.float64)

    @classmethod
    def from_array(cls, values: np.ndarray | list[float] | tuple[float, ...]) -> PidGains:
        """Gains from ``[kp, ki, kd]``."""
        kp, ki, kd = (float(v) for v in values)
        return cls(kp, ki, kd)


@dataclass(frozen=True)
class PidConfig:
    """The fixed (untuned) part of a PID.

    Attributes:
        output_min: lower clamp of the output (0 for a unipolar intensity, -1 for the horizontal arm's split).
        output_max: upper clamp of the output.
        derivative_filter_s: time constant (s) of the first-order low-pass on the measurement that the derivative
            acts on; 0 differentiates the raw measurement.
        bias: feed-forward offset added to the output before clamping (intensity); 0: the integrator carries the
            load (gravity on the vertical arm) by itself.
        target_lead_steps: the error is taken against the target this many control periods ahead (one of the
            observation's previews, ``TaskSpec.preview_steps``); 0: the target now.
    """

    output_min: float = 0.0
    output_max: float = 1.0
    derivative_filter_s: float = 0.0
    bias: float = 0.0
    target_lead_steps: int = 0

    def __post_init__(self) -> None:
        if not self.output_min < self.output_max:
            raise ValueError(f"output_min ({self.output_min}) must be < output_max ({self.output_max})")
        if not self.derivative_filter_s >= 0:
            raise ValueError(f"derivative_filter_s must be >= 0, got {self.derivative_filter_s}")
        if isinstance(self.target_lead_steps, bool) or not isinstance(self.target_lead_steps, int) \
                or self.target_lead_steps < 0:
            raise ValueError(f"target_lead_steps must be a whole number >= 0, got {self.target_lead_steps!r}")

    @classmethod
    def for_scenario(cls, scenario: str, **overrides: float) -> PidConfig:
        """The default config of ``scenario``: the output range of its output map (``output_map_for``: [-1, 1] for
        ``horizontal``'s signed split, else [0, 1]); the packaged derivative filter
        (``shipped_derivative_filter_s``)."""
        _check_scenario(scenario)
        output_min, output_max = output_map_for(scenario, default_control_period_s(scenario)).output_range
        default = cls(output_min, output_max, derivative_filter_s=shipped_derivative_filter_s(scenario))
        return replace(default, **overrides)


@dataclass(frozen=True)
class PidState:
    """PID memory between steps.

    Attributes:
        integral: time integral of the error (deg s or RPM s).
        filtered_measurement: low-pass filtered measurement (deg or RPM); ``None`` before the first step.
    """

    integral: float = 0.0
    filtered_measurement: float | None = None


def pid_step(
    state: PidState, error: float, measurement: float, dt_s: float, gains: PidGains, config: PidConfig
) -> tuple[float, PidState]:
    """One PID step.

    ``u = bias + kp * e + ki * integral(e) - kd * d(filtered measurement)/dt``, clamped to the output range. The
    derivative acts on the measurement (for a constant target ``de/dt = -dy/dt``), filtered by a first-order
    low-pass ``y_f += dt / (tau + dt) * (y - y_f)`` (backward Euler); on the first step the filter starts at the
    measurement, so the derivative is 0. Anti-windup by conditional integration: the new error is integrated unless
    the output would then be saturated and the error pushes it further out, in which case the integral is kept.

    Args:
        state: memory from the previous step.
        error: target - measurement (deg or RPM).
        measurement: the measured tracked quantity (deg or RPM).
        dt_s: time since the previous step (s), > 0.
        gains: the gains.
        config: output range, derivative filter, bias.

    Returns:
        ``(output, new_state)``; output in ``[output_min, output_max]``.
    """
    if not dt_s > 0:
        raise ValueError(f"dt_s must be > 0, got {dt_s}")
    previous = measurement if state.filtered_measurement is None else state.filtered_measurement
    alpha = dt_s / (config.derivative_filter_s + dt_s)
    filtered = previous + alpha * (measurement - previous)
    derivative = (filtered - previous) / dt_s
    fixed_part = config.bias + gains.kp * error - gains.kd * derivative
    integral = state.integral + error * dt_s
    unclamped = fixed_part + gains.ki * integral
    winding_up = (unclamped > config.output_max and error > 0) or (unclamped < config.output_min and error < 0)
    if winding_up:
        integral = state.integral
        unclamped = fixed_part + gains.ki * integral
    output = min(max(unclamped, config.output_min), config.output_max)
    return output, PidState(integral=integral, filtered_measurement=filtered)


def _check_scenario(scenario: str) -> None:
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; choose one of {', '.join(SCENARIOS)}")


def _task(scenario: str) -> TaskSpec:
    return cycling_task() if scenario == "cycling" else arm_task(scenario)


def file_config(config: PidConfig) -> dict[str, float]:
    """``config`` as a gains file records it: ``target_lead_steps`` only when there is a lead, so that a PID without
    one writes the file every ``fesrl-pid-v1`` reader knows (a file written before loads and saves back the same)."""
    values = asdict(config)
    if not config.target_lead_steps:
        del values["target_lead_steps"]
    return values


def lead_target_index(task: TaskSpec, lead_steps: int) -> int:
    """The observation entry of ``task``'s target ``lead_steps`` control periods ahead (0: the target itself);
    ``ValueError`` when the observation has no such preview."""
    if lead_steps == 0:
        return task.target_index
    if lead_steps not in task.preview_steps:
        raise ValueError(f"a PID leading the target by {lead_steps} control period(s) needs that preview in the "
                         f"observation, which has {list(task.preview_steps)}")  # fmt: skip
    return task.preview_indices[task.preview_steps.index(lead_steps)]


def shipped_gains(scenario: str) -> PidGains:
    """The shipped gains of ``scenario``: ``shipped_gains`` of the packaged
    ``configs/pairings/controller_scenario/pid_<scenario>.yaml``, the one place they are written."""
    _check_scenario(scenario)
    values = packaged("pairings", "controller_scenario", f"pid_{scenario}.yaml")["shipped_gains"]
    return PidGains(float(values["kp"]), float(values["ki"]), float(values["kd"]))


def shipped_derivative_filter_s(scenario: str) -> float:
    """The derivative filter (s) the CLI gives ``scenario``'s PID: its pairing file's, else
    ``controller/pid.yaml``'s."""
    _check_scenario(scenario)
    pairing = packaged("pairings", "controller_scenario", f"pid_{scenario}.yaml")
    return float(pairing.get("derivative_filter_s", packaged("controller", "pid.yaml")["derivative_filter_s"]))


def default_control_period_s(scenario: str) -> float:
    """``scenario``'s control period (s): ``env.control_period_s`` of the packaged
    ``configs/scenario/<scenario>.yaml``."""
    _check_scenario(scenario)
    return scenario_control_period_s(scenario)


class PidController:
    """A PID baseline implementing the ``Controller`` protocol for one scenario.

    Args:
        scenario: ``vertical``, ``horizontal`` or ``cycling``.
        gains: PID gains (per deg or per RPM); ``None`` for ``shipped_gains(scenario)``.
        dt_s: control period (s), ``env.unwrapped.dt``; ``None`` for the scenario's default.
        config: fixed PID settings; ``None`` for ``PidConfig.for_scenario(scenario)``.
        output_map: how the output becomes stimulation per channel (``fesrl.control.pid_output``); ``None`` for the
            scenario's, ``output_map_for(scenario, dt_s)`` (a cycling pattern read half a control period ahead).
        preview_steps: the target previews of the observations it is given (``TaskSpec.preview_steps``: the env's
            ``task.preview_steps``); ``config.target_lead_steps`` must be one of them.
    """

    def __init__(
        self,
        scenario: str,
        gains: PidGains | None = None,
        dt_s: float | None = None,
        config: PidConfig | None = None,
        output_map: OutputMap | None = None,
        preview_steps: tuple[int, ...] = (),
    ) -> None:
        _check_scenario(scenario)
        self.scenario = scenario
        self.gains = shipped_gains(scenario) if gains is None else gains
        self.dt_s = default_control_period_s(scenario) if dt_s is None else float(dt_s)
        if not self.dt_s > 0:
            raise ValueError(f"dt_s must be > 0, got {self.dt_s}")
        self.config = PidConfig.for_scenario(scenario) if config is None else config
        self.task = with_target_preview(_task(scenario), tuple(preview_steps))
        self.target_index = lead_target_index(self.task, self.config.target_lead_steps)
        """The observation entry the error is taken against: the target, or its preview ``target_lead_steps``
        ahead."""
        self.output_map = output_map_for(scenario, self.dt_s) if output_map is None else output_map
        self.channels = self.output_map.channels
        self.state = PidState()
        self.last_output = 0.0
        """The PID output of the last ``act`` (before the channel mapping)."""

    # --- Controller protocol --------------------------------------------------------------------------------
    def reset(self, obs: np.ndarray) -> None:
        """Forget the integral; the derivative filter starts at ``obs``'s measurement."""
        measured = float(np.asarray(obs, dtype=np.float64)[self.task.tracked_index])
        self.state = PidState(integral=0.0, filtered_measurement=measured)
        self.last_output = 0.0

    def act(self, obs: np.ndarray, explore: bool = False) -> np.ndarray:
        """Intensity per channel (float32, ``(channels,)``) for ``obs = [measured..., target]``; ``explore`` is
        ignored (a PID is deterministic)."""
        values = np.asarray(obs, dtype=np.float64)
        measured, target = float(values[self.task.tracked_index]), float(values[self.target_index])
        self.last_output, self.state = pid_step(
            self.state, target - measured, measured, self.dt_s, self.gains, self.config
        )
        return self.output_map.to_channels(self.last_output, values).astype(np.float32)

    def observe(self, transition: Transition) -> None:
        """A PID does not learn: nothing to record."""

    def learn(self) -> dict[str, float]:
        """A PID does not learn: no metrics."""
        return {}

    @property
    def pattern_lookahead_s(self) -> float:
        """The cycling pattern's lookahead (s); for the arm maps, which read no pattern, half a control period, what
        ``fesrl-pid-v1`` files have always recorded for them."""
        if isinstance(self.output_map, CyclingPattern):
            return self.output_map.lookahead_s
        return 0.5 * self.dt_s

    def save(self, path: Path) -> None:
        """Write scenario, gains, control period, config and the cycling pattern's lookahead as JSON, atomically
        (temporary file, then rename)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "format": PID_FILE_FORMAT,
            "scenario": self.scenario,
            "gains": asdict(self.gains),
            "dt_s": self.dt_s,
            "config": file_config(self.config),
            "pattern_lookahead_s": self.pattern_lookahead_s,
        }
        write_atomic(path, lambda f: f.write((json.dumps(payload, indent=2) + "\n").encode()))

    @classmethod
    def load(
        cls,
        path: Path,
        expected_scenario: str | None = None,
        expected_dt_s: float | None = None,
        preview_steps: tuple[int, ...] = (),
    ) -> PidController:
        """A controller from a file written by :meth:`save`, with its scenario's output map (``output_map_for``, a
        cycling pattern read at the file's ``pattern_lookahead_s``).

        Raises:
            PidFileError: the file is missing or broken (a value out of range included), or was written for another
                scenario than ``expected_scenario`` or tuned at another control period than ``expected_dt_s``
                (within 1e-9 s): gains are per step of the period they were tuned at.
        """
        try:
            payload = json.loads(Path(path).read_text())
        except (OSError, ValueError) as exc:
            raise PidFileError(f"cannot read PID file {path}: {type(exc).__name__}: {exc}") from exc
        if not isinstance(payload, dict) or payload.get("format") != PID_FILE_FORMAT:
            raise PidFileError(f"{path} is not a {PID_FILE_FORMAT} file")
        try:
            scenario = payload["scenario"]
            gains = PidGains(**payload["gains"])
            config = PidConfig(**payload["config"])
            dt_s, lookahead_s = float(payload["dt_s"]), float(payload["pattern_lookahead_s"])
        except (KeyError, TypeError, ValueError) as exc:
            raise PidFileError(f"PID file {path} has broken contents: {exc}") from exc
        if expected_scenario is not None and scenario != expected_scenario:
            raise PidFileError(f"PID file {path} is for scenario '{scenario}', expected '{expected_scenario}'")
        if config.target_lead_steps and config.target_lead_steps not in preview_steps:
            raise PidFileError(f"PID file {path} leads the target by {config.target_lead_steps} control period(s): "
                               f"set scenario.env.target_preview_s to include it (this run's previews: "
                               f"{list(preview_steps)} periods)")  # fmt: skip
        try:
            controller = cls(scenario, gains, dt_s, config, output_map_for(scenario, dt_s, lookahead_s),
                             preview_steps)  # fmt: skip
        except ValueError as exc:
            raise PidFileError(f"PID file {path} has broken contents: {exc}") from exc
        if expected_dt_s is not None and not abs(dt_s - expected_dt_s) <= DT_TOLERANCE_S:
            raise PidFileError(
                f"PID file {path} was tuned at dt_s={dt_s} s, this run's control period is {expected_dt_s} s "
                "(tune again at this period, or set scenario.env.control_period_s to the file's)"
            )
        return controller

    from_file = load
