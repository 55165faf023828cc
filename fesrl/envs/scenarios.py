"""The simulated scenarios: one factory builds any of them from keyword arguments (those of ``gymnasium.make``)."""

from __future__ import annotations

from dataclasses import dataclass

from fesrl.envs.fes_env import FesEnv
from fesrl.envs.tasks import TaskSpec, arm_task, cycling_task
from fesrl.envs.trajectories import RandomTrajectoryConfig
from fesrl.physiology.fatigue import FATIGUE_MODELS, RienerParams
from fesrl.physiology.recruitment import Recruitment
from fesrl.plants.fes_mujoco import PhysiologyConfig
from fesrl.stim.limits import StimulationLimits


@dataclass(frozen=True)
class ScenarioDefaults:
    """What differs between scenarios.

    Attributes:
        control_period_s: default time between actions. Arm: 0.1 s (10 Hz): the FES activation time constant is
            0.26 s, so the muscle's bandwidth is well under 1 Hz, and a 90 s episode is 900 steps for the GRU.
            Cycling: 0.05 s (20 Hz): at 50 RPM the crank turns 15 deg per step against 70-100 deg wide
            stimulation windows (de Sousa's PID used 50 Hz; 20 Hz keeps the learner's episodes at 1800 steps).
        training_targets: range of random training targets (deg or RPM), within what the plant can reach.
        recruitment: default recruitment curve of every channel.
        recruitable_fraction: default fraction of each stimulated muscle that FES reaches.
        observation_bounds: observation space bounds (physical units).
    """

    control_period_s: float
    training_targets: RandomTrajectoryConfig
    recruitment: Recruitment
    recruitable_fraction: float
    observation_bounds: tuple[tuple[float, ...], tuple[float, ...]]


def _arm_defaults(low_deg: float, high_deg: float) -> ScenarioDefaults:
    from fesrl.plants.arm import ARM_RECRUITABLE_FRACTION, ARM_RECRUITMENT

    return ScenarioDefaults(
        control_period_s=0.1,
        training_targets=RandomTrajectoryConfig(low=low_deg, high=high_deg),
        recruitment=ARM_RECRUITMENT,
        recruitable_fraction=ARM_RECRUITABLE_FRACTION,
        observation_bounds=((-20.0, -3000.0, 0.0), (150.0, 3000.0, 130.0)),
    )


def scenario_defaults(scenario: str) -> ScenarioDefaults:
    """Defaults of ``scenario`` (``vertical``, ``horizontal`` or ``cycling``)."""
    if scenario == "vertical":
        return _arm_defaults(25.0, 100.0)  # unstimulated rest ~31 deg; ~107 deg at full intensity, rested
    if scenario == "horizontal":
        return _arm_defaults(15.0, 110.0)  # triceps reach the 0 deg limit, biceps ~114 deg
    if scenario == "cycling":
        from fesrl.plants.cycling import CYCLING_RECRUITABLE_FRACTION, CYCLING_RECRUITMENT

        return ScenarioDefaults(
            control_period_s=0.05,
            training_targets=RandomTrajectoryConfig(low=25.0, high=50.0, hold_s=(5.0, 15.0), ramp_s=(1.0, 6.0)),
            recruitment=CYCLING_RECRUITMENT,
            recruitable_fraction=CYCLING_RECRUITABLE_FRACTION,
            observation_bounds=((0.0, -300.0, -20.0), (360.0, 300.0, 100.0)),
        )
    raise ValueError(f"unknown scenario {scenario!r}; choose one of 'vertical', 'horizontal', 'cycling'")


def make_env(
    scenario: str,
    *,
    fatigue: str | None = "riener",
    control_period_s: float | None = None,
    episode_s: float = 90.0,
    activation_time_constant_s: float = 0.26,
    recruitment_threshold: float | None = None,
    recruitment_saturation: float | None = None,
    recruitment_shape: str | None = None,
    recruitable_fraction: float | None = None,
    riener_mu_min: float = RienerParams.mu_min,
    riener_t_fat_s: float = RienerParams.t_fat_s,
    riener_t_rec_s: float = RienerParams.t_rec_s,
    random_initial_fitness: float = 0.6,
    fatigue_drive: str = "muscle",
    max_intensity: float | tuple[float, ...] = 1.0,
    max_slew_per_s: float | None = None,
    error_scale: float = 2.0,
    stimulation_change_weight: float = 0.0,
) -> FesEnv:
    """Build the simulated ``scenario`` env.

    Args:
        scenario: ``vertical``, ``horizontal`` or ``cycling``.
        fatigue: ``"riener"``, ``"3cc"`` or ``None``.
        control_period_s: time between actions in s; ``None`` for the scenario's default.
        episode_s: random training episode length in s.
        activation_time_constant_s: FES activation time constant in s.
        recruitment_threshold: normalised intensity below which nothing is recruited (``None``: default).
        recruitment_saturation: normalised intensity of full recruitment (``None``: default).
        recruitment_shape: ``"linear"`` or ``"smoothstep"`` (``None``: default).
        recruitable_fraction: fraction of each stimulated muscle FES reaches (``None``: default).
        riener_mu_min: Riener model's minimal fitness.
        riener_t_fat_s: Riener fatigue time constant in s.
        riener_t_rec_s: Riener recovery time constant in s.
        random_initial_fitness: lowest fitness of a random training episode's initial state (1 = rested).
        fatigue_drive: ``"muscle"`` (whole-muscle activation drives fatigue, as in the paper) or ``"pool"``
            (the recruited pool's activation: much faster fatigue).
        max_intensity: safety-gate ceiling, normalised, per channel or for all.
        max_slew_per_s: safety-gate slew limit in intensity per s, or ``None``.
        error_scale: tracking error (deg or RPM) that costs one reward unit.
        stimulation_change_weight: weight of the optional reward cost on ``mean|a[t] - a[t-1]|`` (0: the paper's).
    """
    if fatigue not in FATIGUE_MODELS and fatigue != "none":
        raise ValueError(f"unknown fatigue model {fatigue!r}; choose one of 'riener', '3cc', None")
    defaults = scenario_defaults(scenario)
    curve = defaults.recruitment
    recruitment = Recruitment(
        threshold=curve.threshold if recruitment_threshold is None else recruitment_threshold,
        saturation=curve.saturation if recruitment_saturation is None else recruitment_saturation,
        shape=curve.shape if recruitment_shape is None else recruitment_shape,
    )
    physiology = PhysiologyConfig(
        fatigue=None if fatigue == "none" else fatigue,
        activation_time_constant_s=activation_time_constant_s,
        riener=RienerParams(mu_min=riener_mu_min, t_fat_s=riener_t_fat_s, t_rec_s=riener_t_rec_s),
        three_compartment=None,
        recruitment=recruitment,
        recruitable_fraction=defaults.recruitable_fraction if recruitable_fraction is None else recruitable_fraction,
        random_initial_fitness=random_initial_fitness,
        fatigue_drive=fatigue_drive,
    )
    task: TaskSpec
    if scenario == "cycling":
        from fesrl.plants.cycling import CyclingPlant

        plant = CyclingPlant(physiology)
        task = cycling_task(error_scale, stimulation_change_weight)
    else:
        from fesrl.plants.arm import ArmPlant

        plant = ArmPlant(scenario, physiology)  # type: ignore[arg-type]
        task = arm_task(scenario, error_scale, stimulation_change_weight)
    limits = StimulationLimits(
        max_intensity=tuple(max_intensity) if isinstance(max_intensity, list | tuple) else max_intensity,
        max_slew_per_s=max_slew_per_s,
    )
    return FesEnv(
        plant,
        task,
        defaults.training_targets,
        control_period_s=defaults.control_period_s if control_period_s is None else control_period_s,
        episode_s=episode_s,
        limits=limits,
        observation_bounds=defaults.observation_bounds,
    )
