"""The simulated scenarios: one factory builds any of them from keyword arguments (those of ``gymnasium.make``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from fesrl.envs.fes_env import FesEnv
from fesrl.envs.stimulation import SimulatedStimulator
from fesrl.envs.tasks import TaskSpec, arm_task, cycling_task, preview_steps_of, with_target_preview
from fesrl.envs.trajectories import RandomTrajectoryConfig
from fesrl.packaged_config import scenario_control_period_s
from fesrl.physiology.fatigue import FATIGUE_MODELS, RienerParams
from fesrl.physiology.recruitment import Recruitment
from fesrl.plants.person import LimbSettings, Person, resolve_person
from fesrl.stim.current import CurrentRange
from fesrl.stim.limits import OFF_BELOW, StimulationLimits

KEEP = object()
"""Marks a ``with_overrides`` argument left out (``fatigue=None`` means no fatigue)."""


@dataclass(frozen=True)
class ScenarioDefaults:
    """What differs between scenarios (the person's physiology lives in ``fesrl.plants.person``).

    Attributes:
        control_period_s: default time between actions, the CLI's (``configs/scenario/<scenario>.yaml``). Arm:
            0.1 s (10 Hz): the FES activation time constant is 0.26 s, so the muscle's bandwidth is well under 1 Hz,
            and a 90 s episode is 900 steps for the GRU.
            Cycling: 0.05 s (20 Hz): at 50 RPM the crank turns 15 deg per step against 70-100 deg wide
            stimulation windows (de Sousa's PID used 50 Hz; 20 Hz keeps the learner's episodes at 1800 steps).
        training_targets: range of random training targets (deg or RPM), within what the plant can reach.
        observation_bounds: observation space bounds (physical units).
    """

    control_period_s: float
    training_targets: RandomTrajectoryConfig
    observation_bounds: tuple[tuple[float, ...], tuple[float, ...]]


ARM_OBSERVATION_BOUNDS = ((-20.0, -3000.0, 0.0), (150.0, 3000.0, 130.0))


def scenario_defaults(scenario: str) -> ScenarioDefaults:
    """Defaults of ``scenario`` (``vertical``, ``horizontal`` or ``cycling``)."""
    if scenario not in ("vertical", "horizontal", "cycling"):
        raise ValueError(f"unknown scenario {scenario!r}; choose one of 'vertical', 'horizontal', 'cycling'")
    period = scenario_control_period_s(scenario)  # the CLI's, from configs/scenario/<scenario>.yaml
    if scenario == "vertical":  # the relaxed arm hangs at ~6 deg; the rested arm reaches ~110 deg at full intensity
        return ScenarioDefaults(period, RandomTrajectoryConfig(low=15.0, high=100.0), ARM_OBSERVATION_BOUNDS)
    if scenario == "horizontal":  # triceps reach the 0 deg limit, biceps ~114 deg
        return ScenarioDefaults(period, RandomTrajectoryConfig(low=15.0, high=110.0), ARM_OBSERVATION_BOUNDS)
    return ScenarioDefaults(
        control_period_s=period,
        training_targets=RandomTrajectoryConfig(low=25.0, high=50.0, hold_s=(5.0, 15.0), ramp_s=(1.0, 6.0)),
        observation_bounds=((0.0, -300.0, -20.0), (360.0, 300.0, 100.0)),
    )


def physics_timestep_s(scenario: str) -> float:
    """The MuJoCo physics step of ``scenario``'s plant in s (its model's ``opt.timestep``), read without building
    the plant; a control period must be a whole multiple of it (``FesEnv``)."""
    if scenario == "cycling":
        from fesrl.plants.cycling_model import DEFAULT_TIMESTEP_S

        return DEFAULT_TIMESTEP_S  # what load_cycling_model compiles the model with
    if scenario in ("vertical", "horizontal"):
        import mujoco

        from fesrl.plants.arm import myoelbow_path

        return float(mujoco.MjSpec.from_file(myoelbow_path()).option.timestep)  # load_arm_model keeps it
    raise ValueError(f"unknown scenario {scenario!r}; choose one of 'vertical', 'horizontal', 'cycling'")


def with_overrides(
    person: Person,
    *,
    fatigue: str | object | None = KEEP,
    activation_time_constant_s: float | None = None,
    recruitment_threshold: float | None = None,
    recruitment_saturation: float | None = None,
    recruitment_shape: str | None = None,
    recruitable_fraction: float | None = None,
    riener_mu_min: float | None = None,
    riener_t_fat_s: float | None = None,
    riener_t_rec_s: float | None = None,
    fatigue_drive: str | None = None,
) -> Person:
    """``person`` with single values replaced (``None`` keeps the person's); the recruitment ones act on both limbs.

    ``fatigue`` takes ``"riener"``, ``"3cc"``, ``"none"`` or ``None`` (no fatigue); leave it out to keep the person's.
    """
    fatigue_settings = person.fatigue
    if fatigue is not KEEP:
        if fatigue not in FATIGUE_MODELS and fatigue != "none":
            raise ValueError(f"unknown fatigue model {fatigue!r}; choose one of 'riener', '3cc', None")
        fatigue_settings = replace(fatigue_settings, model="none" if fatigue is None else str(fatigue))
    riener = fatigue_settings.riener
    riener = RienerParams(
        mu_min=riener.mu_min if riener_mu_min is None else riener_mu_min,
        t_fat_s=riener.t_fat_s if riener_t_fat_s is None else riener_t_fat_s,
        t_rec_s=riener.t_rec_s if riener_t_rec_s is None else riener_t_rec_s,
    )
    fatigue_settings = replace(
        fatigue_settings, riener=riener, drive=fatigue_settings.drive if fatigue_drive is None else fatigue_drive
    )

    def limb(settings: LimbSettings) -> LimbSettings:
        curve = settings.recruitment
        curve = Recruitment(
            threshold=curve.threshold if recruitment_threshold is None else recruitment_threshold,
            saturation=curve.saturation if recruitment_saturation is None else recruitment_saturation,
            shape=curve.shape if recruitment_shape is None else recruitment_shape,
        )
        fraction = settings.reachable_fraction if recruitable_fraction is None else recruitable_fraction
        return replace(settings, recruitment=curve, reachable_fraction=fraction)

    tau = person.activation_time_constant_s if activation_time_constant_s is None else activation_time_constant_s
    return replace(
        person,
        activation_time_constant_s=tau,
        fatigue=fatigue_settings,
        arm=limb(person.arm),
        legs=limb(person.legs),
    )


def make_env(
    scenario: str,
    *,
    person: Person | str | Mapping[str, Any] | None = None,
    control_period_s: float | None = None,
    episode_s: float = 90.0,
    random_initial_fitness: float = 0.6,
    crank_load_nm_s_rad: float | None = None,
    max_intensity: float | tuple[float, ...] = 1.0,
    max_slew_per_s: float | None = None,
    off_below: float = OFF_BELOW,
    error_scale: float = 2.0,
    stimulation_change_weight: float = 2.0,
    target_preview_s: Sequence[float] = (),
    device: str = "ideal",
    modulation: str = "charge",
    current_range: Sequence[float] | None = None,
    **person_overrides: Any,
) -> FesEnv:
    """Build the simulated ``scenario`` env.

    Args:
        scenario: ``vertical``, ``horizontal`` or ``cycling``.
        person: the simulated person: a preset name (``"nominal"``, the default), a mapping of ``Person`` values
            (as in ``configs/person/*.yaml``) or a ``Person``.
        control_period_s: time between actions in s; ``None`` for the scenario's default.
        episode_s: random training episode length in s.
        random_initial_fitness: lowest fitness of a random training episode's initial state (1 = rested).
        crank_load_nm_s_rad: cycling only: viscous trainer load on the crank in N m s/rad (``None``: the plant's
            ``CRANK_LOAD_NM_S_RAD``).
        max_intensity: safety-gate ceiling, normalised, per channel or for all.
        max_slew_per_s: safety-gate slew limit in intensity per s, or ``None``.
        off_below: an intensity under this is off (``fesrl.stim.limits.OFF_BELOW``), as on a device.
        error_scale: tracking error (deg or RPM) that costs one reward unit.
        stimulation_change_weight: weight of the reward cost on ``mean|a[t] - a[t-1]|``; 2.0 is ``fesrl run``'s
            default (``scenario.env.stimulation_change_weight``; a test keeps the two equal), 0 the paper's.
        target_preview_s: the target this far ahead (s, whole control periods) appended to the observation (none,
            the paper's, by default; ``fesrl.envs.tasks.with_target_preview``).
        device: the device model between the gate and the person: ``ideal`` (any current and pulse width),
            ``rehastim1`` or ``rehastim2`` (their current and pulse-width steps; ``fesrl.envs.stimulation``).
        modulation: what the intensity modulates: ``current``, ``pulse_width`` or ``charge`` (the default, as on
            hardware; on the ideal device it is the same as ``current``).
        current_range: ``(current_min_ma, current_max_ma, pulse_width_us)`` of every channel; ``None`` (or a
            ``None`` entry): the person's reference channel's (``person.stimulus``).
        person_overrides: single person values on top of ``person`` (``with_overrides``: ``fatigue``,
            ``recruitable_fraction``, ``recruitment_threshold``, ``riener_t_fat_s``, ...).
    """
    defaults = scenario_defaults(scenario)
    body = with_overrides(resolve_person(person), **person_overrides)
    task: TaskSpec
    if scenario == "cycling":
        from fesrl.plants.cycling import CRANK_LOAD_NM_S_RAD, CyclingPlant

        load = CRANK_LOAD_NM_S_RAD if crank_load_nm_s_rad is None else crank_load_nm_s_rad
        plant = CyclingPlant(body, crank_load_nm_s_rad=load, random_initial_fitness=random_initial_fitness)
        task = cycling_task(error_scale, stimulation_change_weight)
    else:
        from fesrl.plants.arm import ArmPlant

        plant = ArmPlant(scenario, body, random_initial_fitness=random_initial_fitness)  # type: ignore[arg-type]
        task = arm_task(scenario, error_scale, stimulation_change_weight)
    period = defaults.control_period_s if control_period_s is None else control_period_s
    task = with_target_preview(task, preview_steps_of(target_preview_s, period))
    limits = StimulationLimits(
        max_intensity=tuple(max_intensity) if isinstance(max_intensity, list | tuple) else max_intensity,
        max_slew_per_s=max_slew_per_s,
        off_below=off_below,
    )
    reference = body.stimulus
    lo, hi, width = current_range or (None, None, None)
    own = CurrentRange(
        float(reference.current_min_ma if lo is None else lo),
        float(reference.current_max_ma if hi is None else hi),
        int(reference.pulse_width_us if width is None else width),
    )
    ranges = [own] * len(plant.channel_names)
    return FesEnv(
        plant,
        task,
        defaults.training_targets,
        stimulator=SimulatedStimulator(device, modulation, ranges, reference, off_below),
        control_period_s=period,
        episode_s=episode_s,
        limits=limits,
        observation_bounds=defaults.observation_bounds,
        sensing=None if scenario == "cycling" else body.sensing,  # the arm's IMU; the crank encoder is exact
    )
