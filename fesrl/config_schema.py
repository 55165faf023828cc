"""The experiment config's schema: typed dataclasses in Hydra's ConfigStore, with the range of every number.

Each group's YAML files start from one of these (``defaults: [/schema/<group>@_here_: <kind>, _self_]``), so
OmegaConf refuses a value of the wrong type or an unknown key while the config is composed, and
``fesrl.config.check_schema`` refuses a number outside the range its field declares, before anything is written. A
default lives in one place: here when several files share it, else in the one YAML file that sets it (fields without
a default here are ``MISSING`` and must be set there). The SAC agent's fields and defaults are
``fesrl.control.sac_gru_config.SACGRUConfig``'s own.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from fesrl.control.sac_gru_config import SACGRUConfig
from fesrl.envs.fes_env import MAX_CONTROL_PERIOD_S
from fesrl.envs.trajectories import MAX_TRAJECTORY_S


@dataclass(frozen=True)
class Range:
    """The values a number may take: finite, ``low <= x`` (``low < x`` when ``low_open``), ``x <= high``."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False


def number(default: Any = MISSING, *, low: float | None = None, high: float | None = None,
           low_open: bool = False) -> Any:  # fmt: skip
    """A numeric field with its range (checked by ``fesrl.config.check_schema``)."""
    return field(default=default, metadata={"range": Range(low, high, low_open)})


def positive(default: Any = MISSING, high: float | None = None) -> Any:
    """A number > 0 (and <= ``high``)."""
    return number(default, low=0.0, low_open=True, high=high)


def at_least(low: float, default: Any = MISSING) -> Any:
    """A number >= ``low``."""
    return number(default, low=low)


def strict_bool(default: bool) -> Any:
    """A switch that takes only ``true``/``false``: OmegaConf's ``bool`` also turns ``2`` or ``yes`` into true."""
    return field(default=default, metadata={"strict_bool": True})


def choice(default: Any, *choices: Any) -> Any:
    """A value that must be one of ``choices``."""
    return field(default=default, metadata={"choices": choices})


# --- top level ------------------------------------------------------------------------------------------------


@dataclass
class ExperimentConfig:
    """``config.yaml``: the groups and the settings of every command."""

    scenario: Any = MISSING
    controller: Any = MISSING
    stimulator: Any = MISSING
    person: Any = MISSING  # a person preset (configs/person), checked by fesrl.plants.person.person_from_mapping
    task: Any = MISSING
    profile_name: str = MISSING
    seed: int = at_least(0, 0)
    """One seed fixes everything: trajectories, initial states, CMA-ES, networks."""
    progress: Any = strict_bool(True)  # noqa: RUF009 (a field() with metadata, as number() is)
    """tqdm bars (off by themselves when stderr is not a terminal)."""
    resume: str | None = None
    """``train``/``run``: a previous run directory to continue from."""
    command: str = "run"
    """Set by the ``fesrl <command>`` entry point."""
    session: SessionConfig = field(default_factory=lambda: SessionConfig())
    """``scenario=real``: the operator's session (go-ahead, rests, thresholds, IMU check, subject record)."""
    live: LiveConfig = field(default_factory=lambda: LiveConfig())
    """The live view (Foxglove WebSocket) and the terminal status line (``fesrl.live``; docs/live_view.md)."""


@dataclass
class LiveConfig:
    """``live``: watching a run as it happens (``fesrl.live``)."""

    enabled: Any = choice(None, None, True, False)  # noqa: RUF009
    """null: on for ``scenario=real`` (devices, emulator, simulated person), off otherwise; true/false to choose."""
    host: str = "127.0.0.1"
    """Interface to listen on; anything but loopback (e.g. ``0.0.0.0``) is an explicit override, with a warning."""
    port: int = number(8765, low=0, high=65535)
    """TCP port; 0 picks a free one; a port in use falls back to a free one with a note."""
    queue_size: int = number(1024, low=1, high=1_000_000)
    """Messages waiting for the publishing thread; more are dropped (a slow viewer never delays a tick)."""
    status_line: Any = choice(None, None, True, False)  # noqa: RUF009
    """Terminal status line during episodes; null: on for ``scenario=real`` on devices when stdout is a terminal."""


# --- the operator's session (scenario=real; fesrl.session) ----------------------------------------------------


@dataclass
class SubjectConfig:
    """``session.subject``: who is stimulated with what; no personal data beyond ``id`` (``fesrl.session.subject``)."""

    id: str | None = None
    """A pseudonymous id (letters, digits, ``-`` ``_`` ``.``; 1-32 characters, no spaces: never a name)."""
    arm: str | None = choice(None, None, "left", "right")
    electrode_type: str | None = None
    """e.g. ``self-adhesive hydrogel``."""
    electrode_size: str | None = None
    """e.g. ``50x50 mm``."""
    placement: str | None = None
    """e.g. ``biceps: motor point and distal third``."""
    operator: str | None = None
    """The operator's id (same format as ``id``)."""
    notes: str | None = None


@dataclass
class ThresholdConfig:
    """``session.threshold``: the motor-threshold and tolerance ramp per channel (``fesrl.session.thresholds``)."""

    procedure: Any = strict_bool(True)  # noqa: RUF009
    """Measure the thresholds as the session's first stimulating stage; false: ``stimulator.current_min_ma`` and
    ``current_max_ma`` as configured."""
    start_ma: float = at_least(0.0, 4.0)
    """Where the ramp starts (mA, below any motor threshold)."""
    rate_ma_s: float = positive(1.0, high=5.0)
    """How fast the ramp rises (mA/s), in the device's current steps."""
    margin_fraction: float = number(0.1, low=0.0, high=0.5)
    """``current_max_ma`` is the tolerated level less this fraction (rounded down to the device's step)."""
    from_file: str | None = None
    """A ``thresholds.json`` (e.g. of ``fesrl threshold``) to use instead of measuring."""


@dataclass
class SessionConfig:
    """``session``: the operator's session of ``scenario=real`` (``fesrl.session``)."""

    go_ahead: str = choice("ask", "ask", "stdin", "auto")
    """``ask``: a key on the terminal before every stimulating stage; ``stdin``: answers read from a pipe (a scripted
    operator); ``auto``: given without asking (the explicit opt-out of a non-interactive run; thresholds as
    configured)."""
    rest_s: float = number(120.0, low=0.0, high=3600.0)
    """Rest between stimulating stages (s; docs/safety.md); a simulated session does not wait, but its person
    recovers from fatigue for this long between episodes (``fesrl.session_devices.SimulatedPerson``)."""
    rest_before_tests_s: float | None = number(None, low=0.0, high=3600.0)
    """Rest before the first test trajectory (s) instead of ``rest_s``; null: ``rest_s``. A longer one lets a
    controller that fine-tuned on the person start its tests from muscles as rested as one that did not
    (docs/sim_to_real.md "Fatigue at the tests")."""
    imu_calibration: str = choice("require", "require", "ignore")
    """``require``: refuse to stimulate while a BNO055's CALIB_STAT is below ``imu_min_level``; ``ignore``: go on."""
    imu_min_level: int = number(1, low=0, high=3)
    """The lowest CALIB_STAT level (0-3) accepted for the system, gyroscope and accelerometer of each IMU."""
    subject: SubjectConfig = field(default_factory=SubjectConfig)
    threshold: ThresholdConfig = field(default_factory=ThresholdConfig)


# --- scenario -------------------------------------------------------------------------------------------------


@dataclass
class EnvConfig:
    """``scenario.env``: the episodes and the reward (``fesrl.envs.fes_env.FesEnv``)."""

    control_period_s: float = positive(high=MAX_CONTROL_PERIOD_S)
    episode_s: float = positive(90.0, high=MAX_TRAJECTORY_S)
    """Random training episodes (the paper's 90 s)."""
    error_scale: float = positive(2.0)
    """Tracking error (deg or RPM) that costs one reward unit."""
    stimulation_change_weight: float = at_least(0.0, 2.0)
    """Reward cost on mean|a[t]-a[t-1]|; 0 is the paper's reward."""
    target_preview_s: list[float] = field(default_factory=list)
    """The target this far ahead (s, whole control periods, increasing, at most 5 s) in the observation; [] is the
    paper's observation (``fesrl.envs.tasks.with_target_preview``)."""


@dataclass
class CyclingEnvConfig(EnvConfig):
    """Cycling's ``scenario.env``: also the viscous trainer load on the crank (N m s/rad)."""

    crank_load_nm_s_rad: float = at_least(0.0)


@dataclass
class ScenarioConfig:
    """``scenario``: a simulated scenario's name (its plant and task), episodes and test trajectories."""

    name: str = MISSING
    env: EnvConfig = field(default_factory=EnvConfig)
    test_trajectories: list[str] = MISSING


@dataclass
class CyclingScenarioConfig(ScenarioConfig):
    """``scenario=cycling``."""

    env: CyclingEnvConfig = field(default_factory=CyclingEnvConfig)


@dataclass
class SensorConfig:
    """``scenario.sensor`` of ``scenario=real``: the two BNO055 IMUs."""

    upper_arm_port: str = MISSING
    forearm_port: str = MISSING
    reference_angle_deg: float = number(low=0.0, high=130.0)
    axis: list[float] = MISSING
    alignment_samples: int = at_least(1)
    rate_hz: float = positive()
    max_sample_age_s: float = positive()
    timeout_s: float = positive()


@dataclass
class StaircaseConfig:
    """``scenario.staircase``: the open-loop staircase recorded for identification (intensities, s)."""

    levels: list[float] = MISSING
    hold_s: float = MISSING
    rest_s: float = MISSING


@dataclass
class IdentificationConfig:
    """``scenario.identification``: the CMA-ES fit of the person's strength and threshold."""

    max_evaluations: int = at_least(1)


@dataclass
class FinetuneConfig:
    """``scenario.finetune``: SAC-GRU's episodes on the person (count, s each) and how it learns from them
    (``fesrl.control.finetuning``)."""

    episodes: int = at_least(0)
    episode_s: float = positive()
    updates_per_episode: int | None = at_least(0, None)
    pretraining_episodes_kept: int | None = at_least(0, None)


@dataclass
class RealScenarioConfig(ScenarioConfig):
    """``scenario=real``: a person through a stimulator and two IMUs (``fesrl.real_session``)."""

    model: str = choice("vertical", "vertical")
    """The simulated scenario that models the person (task, test trajectories, PID gains, pre-training)."""
    loop_period_s: float = positive(high=1.0)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    staircase: StaircaseConfig = field(default_factory=StaircaseConfig)
    identification: IdentificationConfig = field(default_factory=IdentificationConfig)
    finetune: FinetuneConfig = field(default_factory=FinetuneConfig)


# --- controller -----------------------------------------------------------------------------------------------


@dataclass
class GainsConfig:
    """PID gains per deg or per RPM of error (``fesrl.control.pid.PidGains``)."""

    kp: float = at_least(0.0)
    ki: float = at_least(0.0)
    kd: float = at_least(0.0)


@dataclass
class GainBoundsConfig:
    """The CMA-ES search box, in log10 of each gain."""

    low: float = number(low=-12.0, high=6.0)
    high: float = number(low=-12.0, high=6.0)


@dataclass
class TuneConfig:
    """``controller.tune``: the CMA-ES search (``fesrl.control.pid_tuning.tune_pid``)."""

    evaluations: int = at_least(1)
    episodes_per_evaluation: int = at_least(1)
    episode_s: float = positive()
    sigma0: float = positive()
    workers: int = at_least(1)
    tv_weight: float = at_least(0.0)
    log10_gain_bounds: GainBoundsConfig = field(default_factory=GainBoundsConfig)
    start_gains: Any = None
    """``{kp, ki, kd}``, each > 0 (the search is in log10-gain space), checked by ``fesrl.config.check_pid``.
    Untyped: OmegaConf 2.3 cannot merge a command-line mapping into a typed node that is null."""


@dataclass
class PidControllerConfig:
    """``controller=pid`` (``kind`` picks ``fesrl.runner.controllers.KINDS["pid"]``)."""

    name: str = MISSING
    kind: str = "pid"
    gains: str | None = None
    derivative_filter_s: float | None = at_least(0.0, 0.0)
    """Low-pass (s) before the derivative; null: the scenario's shipped one (its pairing, else 0)."""
    target_lead_s: float = at_least(0.0, 0.0)
    """The error against the target this far ahead (s; one of ``scenario.env.target_preview_s``); 0: the target."""
    shipped_gains: GainsConfig = field(default_factory=GainsConfig)
    tune: TuneConfig = field(default_factory=TuneConfig)


@dataclass
class TrainConfig:
    """``controller.train``: SAC training episodes, checkpoints, and the person each episode runs on."""

    episodes: int = at_least(1)
    checkpoint_every: int = at_least(1)
    person: str | None = choice(None, None, "population", "self")
    """``population``: every episode on a freshly drawn person; ``self``: a simulated session's pre-training on its
    own simulated person (the oracle, ``fesrl.real_session.pretraining_env``); null: ``person``."""


def agent_schema() -> type:
    """``controller.agent``: ``SACGRUConfig``'s fields and defaults (its ``seed`` is the run's), as a mutable
    dataclass for OmegaConf (a frozen one would make the node read-only); ``SACGRUConfig`` checks the values."""
    hints = typing.get_type_hints(SACGRUConfig)
    fields = []
    for f in dataclasses.fields(SACGRUConfig):
        if f.name == "seed":
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        hint = hints[f.name]
        if typing.get_origin(hint) is tuple:  # OmegaConf keeps sequences as lists
            hint, default = list[typing.get_args(hint)[0]], list(default)
        fields.append((f.name, hint, field(default_factory=lambda d=default: d) if isinstance(default, list)
                       else field(default=default)))  # fmt: skip
    return dataclasses.make_dataclass("AgentConfig", fields)


AgentConfig = agent_schema()
AgentConfig.__module__, AgentConfig.__qualname__ = __name__, "AgentConfig"  # picklable, like the others


@dataclass
class SacControllerConfig:
    """``controller=sac_gru|sac_mlp`` (``kind`` picks ``fesrl.runner.controllers.KINDS["sac"]``)."""

    name: str = MISSING
    kind: str = "sac"
    checkpoint: str | None = None
    train: TrainConfig = field(default_factory=TrainConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)


# --- stimulator, task -----------------------------------------------------------------------------------------


@dataclass
class StimulatorConfig:
    """``stimulator=sim``: the safety gate's limits, as on hardware (``fesrl.stim.limits``)."""

    name: str = MISSING
    max_intensity: float = positive(1.0, high=1.0)
    """Normalised ceiling per channel, in (0, 1]."""
    max_slew_per_s: float | None = positive(None)
    """Largest intensity change per s, or null."""
    off_below: float = number(0.02, low=0.0, high=0.5)
    """An intensity under this is off (0 mA), in [0, 0.5]: ``fesrl.stim.limits.OFF_BELOW``."""
    modulation: str = choice("charge", "current", "pulse_width", "charge")
    """What the intensity modulates: the current, the pulse width at a fixed current, or both
    (``fesrl.stim.pulses``)."""


@dataclass
class SimStimulatorConfig(StimulatorConfig):
    """``stimulator=sim``: the device model between the gate and the simulated person (``fesrl.envs.stimulation``)."""

    device: str | None = choice(None, None, "ideal", "rehastim1", "rehastim2")
    """The device model: null for the scenario's (``ideal`` in the simulated scenarios, the hardware default
    ``rehastim1`` in a simulated session, ``scenario=real``)."""
    current_min_ma: float | None = number(None, low=0.0)
    """Every channel's current at the smallest intensity (mA); null: the person's reference (``person.stimulus``)."""
    current_max_ma: float | None = positive(None)
    """Every channel's current at intensity 1 (mA); null: the person's reference."""
    pulse_width_us: int | None = positive(None, high=500)
    """Every channel's pulse width (us); null: the person's reference."""


@dataclass
class EmulatorConfig:
    """``stimulator.emulator``: the person ``fesrl emulate`` serves (checked by
    ``fesrl.emulator.command.PersonConfig``)."""

    person: str = MISSING
    """A person preset (``nominal``, ``population``)."""
    person_seed: int = MISSING
    channel: int = MISSING
    duration_s: float | None = MISSING


@dataclass
class RehaStimConfig(StimulatorConfig):
    """``stimulator=rehastim1|rehastim2`` (``_rehastim_base.yaml`` sets the values; the device checks them)."""

    port: str = MISSING
    channels: list[Any] = MISSING
    current_min_ma: list[float] = MISSING
    current_max_ma: list[float] = MISSING
    pulse_width_us: list[int] = MISSING
    frequency_hz: float = positive()
    ack_timeout_s: float = positive(0.1, high=0.25)
    """Each command's ack wait (s); ``ack_timeout_s x (1 + STOP_ATTEMPTS)`` must be at most ``deadman_s``
    (``fesrl.stim.stimulator.ACK_TIMEOUT_S``), so at most 0.25 s under the largest ``deadman_s``."""
    max_session_s: float | None = positive(None)
    """Stimulation time (s with any channel above 0 mA) after which the session's stimulation ends."""
    deadman_s: float = positive(0.45, high=1.0)
    """Stop stimulation when the control loop sent no update for this long (s): ``fesrl.stim.stimulator.DEADMAN_S``."""
    max_slew_ma_per_s: float | None = positive(None)
    """Largest current change per s per channel (mA/s), or null; with ``max_slew_per_s`` the tighter one holds."""
    max_charge_per_phase_uc: float = positive(30.0)
    """Per-channel charge-per-phase ceiling (uC = mA x us / 1000): ``fesrl.stim.current.MAX_CHARGE_PER_PHASE_UC``."""
    allow_high_charge: bool = strict_bool(False)
    """Explicit override: allow ``max_charge_per_phase_uc`` above the default 30 uC."""
    emulator: EmulatorConfig = field(default_factory=EmulatorConfig)


@dataclass
class TaskConfig:
    """``task``: what the evaluation tracks."""

    trajectory: str | None = None
    """Evaluation trajectory: null for the scenario's test trajectories, or a ``time_s,target`` CSV file."""


SCHEMAS: dict[tuple[str | None, str], type] = {
    (None, "base_config"): ExperimentConfig,
    ("schema/scenario", "base"): ScenarioConfig,
    ("schema/scenario", "cycling"): CyclingScenarioConfig,
    ("schema/scenario", "real"): RealScenarioConfig,
    ("schema/controller", "pid"): PidControllerConfig,
    ("schema/controller", "sac"): SacControllerConfig,
    ("schema/stimulator", "sim"): SimStimulatorConfig,
    ("schema/stimulator", "rehastim"): RehaStimConfig,
    ("schema/task", "base"): TaskConfig,
}
"""Where each schema is stored: ``(group, name)``. A group's files start from theirs with
``defaults: [/schema/<group>@_here_: <name>, _self_]``; the ``schema/*`` groups are not choices."""


def register() -> None:
    """Store every schema in Hydra's ConfigStore (idempotent)."""
    store = ConfigStore.instance()
    for (group, name), node in SCHEMAS.items():
        store.store(group=group, name=name, node=node)
