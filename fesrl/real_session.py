"""``scenario=real``: a person's biceps through a RehaStim, the elbow angle from two BNO055 IMUs, in real time.

``fesrl train scenario=real`` runs the paper's sim-to-real recipe:

1. IMU alignment: the arm held still at a known angle (``scenario.sensor.reference_angle_deg``, a goniometer
   reading), ``ElbowAlignment`` written to ``imu_alignment.json``.
2. Staircase: an open-loop staircase of intensities (``scenario.staircase``) logged to
   ``episodes/staircase.mcap``.
3. Identification: the vertical arm model's strength and recruitment threshold fitted to it by CMA-ES
   (``identification.json``).
4. The controller prepared on the fitted model: SAC-GRU pre-trained for ``controller.train.episodes`` episodes
   (``checkpoints/pretrained.pt``), or the PID tuned by CMA-ES (``pid_gains.yaml``).
5. SAC-GRU only: fine-tuned for ``scenario.finetune.episodes`` episodes on the person (``checkpoints/latest.pt``).

``stimulator=sim`` runs the same recipe, stage for stage, against a simulated volunteer (``person``, e.g.
``person=population person.seed=3``) at full simulation speed, with no devices; its model is ``person=nominal``.

Each finished stage is recorded in ``session.json`` (``fesrl.session_progress``); after a stop, ``fesrl run
scenario=real resume=<run dir>`` (with the same device overrides) continues at the first unfinished one.

``fesrl eval scenario=real controller=pid|sac_gru`` runs the vertical test trajectories on the person. Every step
goes to MCAP with the current in mA; the raw quaternions go to ``/fes/sensor``. Ctrl-C, SIGTERM, a ``q`` or Enter
on the terminal, or any error stops the stimulator; hardware failures end the command with one line on stderr.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from fesrl.config import SELF, drives_device
from fesrl.control.base import Controller
from fesrl.control.finetuning import start_finetuning
from fesrl.envs.fes_env import FesEnv
from fesrl.envs.identification import ArmFit, identify_arm
from fesrl.envs.scenarios import make_env, scenario_defaults
from fesrl.envs.tasks import arm_task, with_target_preview
from fesrl.logging.run_record import RunRecord, TrainingLog, read_record, write_json_atomic, write_record
from fesrl.runner.build import env_kwargs, envs_across_persons, load_sac, model_scenario, new_sac, preview_steps
from fesrl.runner.controllers import controller_kind
from fesrl.runner.episodes import logged_episode, run_metadata
from fesrl.runner.evaluation import evaluate, results_table
from fesrl.runner.hardware_config import staircase_schedule, stimulation_limits
from fesrl.runner.training import train_loop
from fesrl.runner.tune_run import tune
from fesrl.session.subject import active_record
from fesrl.session_devices import MODEL_PERSON, SimulatedPerson, session_plant, timing_of
from fesrl.session_progress import SessionProgress, read_progress, record_progress


def real_env(cfg: DictConfig, plant: Any, episode_s: float | None = None) -> FesEnv:
    """The vertical task on the person, with the config's safety-gate limits (and, for a simulated person, its
    sensing imperfections: ``person.sensing``)."""
    env_cfg = cfg.scenario.env
    model = model_scenario(cfg)
    defaults = scenario_defaults(model)
    simulated = isinstance(plant, SimulatedPerson)
    sensing = plant.person.sensing if simulated else None
    return FesEnv(
        plant,
        with_target_preview(arm_task(model, float(env_cfg.error_scale), float(env_cfg.stimulation_change_weight)),
                            preview_steps(cfg)),
        defaults.training_targets,
        control_period_s=float(env_cfg.control_period_s),
        episode_s=float(env_cfg.episode_s if episode_s is None else episode_s),
        limits=gate_limits(cfg, plant),  # the driver's own limits: enforced once, on what the device is sent
        observation_bounds=defaults.observation_bounds,
        sensing=sensing,
        stimulator=plant.device_model if simulated else None,  # on hardware the driver runs the same device model
        drift_clock=plant.drift_clock if simulated else None,  # one session: the electrodes drift across episodes
    )


def session_device(plant: Any) -> dict[str, Any]:
    """``make_env`` keyword arguments of the session's device model: the device, the modulation and the channel's
    range, the one the driver was opened on (the measured thresholds), or a simulated volunteer's; the model of
    the person (pre-training, PID tuning, identification) stimulates through the same."""
    from fesrl.stim.current import device_name

    driver = getattr(plant, "stimulator", None)
    if driver is None:
        model = plant.device_model
        device, modulation, ranges = model.name, model.modulation, model.current_ranges
    else:
        device = device_name(driver.device)
        modulation, ranges = driver.modulation, driver.current_ranges
    first = ranges[0]  # the real scenario has one channel
    return {"device": device, "modulation": modulation,
            "current_range": (first.current_min_ma, first.current_max_ma, first.pulse_width_us)}  # fmt: skip


def model_stimulator(cfg: DictConfig, plant: Any) -> Any:
    """The session's device model in front of the model of the person (``MODEL_PERSON``'s reference channel): what
    identification replays the staircase through."""
    from fesrl.envs.stimulation import SimulatedStimulator
    from fesrl.plants.person import resolve_person
    from fesrl.stim.current import CurrentRange

    device = session_device(plant)
    lo, hi, width = device["current_range"]
    reference = resolve_person(MODEL_PERSON).stimulus
    return SimulatedStimulator(device["device"], device["modulation"], [CurrentRange(lo, hi, width)], reference,
                               float(cfg.stimulator.off_below))  # fmt: skip


def gate_limits(cfg: DictConfig, plant: Any) -> Any:
    """The env gate's limits: those of the session's driver (computed on the ranges it drives: the measured ones,
    ``with_thresholds``), else, for a simulated person, the config's (``stimulation_limits``)."""
    limits = getattr(getattr(plant, "stimulator", None), "limits", None)
    return stimulation_limits(cfg) if limits is None else limits


def model_env_kwargs(cfg: DictConfig, fit: ArmFit | None = None, plant: Any = None) -> dict[str, Any]:
    """``make_env`` keyword arguments of the simulated model of the person (``MODEL_PERSON``; the fitted one when
    given), stimulated through the session's device model (``session_device``) when ``plant`` is given."""
    device = session_device(plant) if plant is not None else {}
    return {**env_kwargs(model_config(cfg)), **(fit.env_overrides() if fit is not None else {}), **device}


# --- the stages' go-ahead ---------------------------------------------------------------------------------------
def stage_current_ma(plant: Any, intensity: float) -> tuple[float, ...]:
    """The current per channel (mA) the session's driver delivers at ``intensity`` (at most the gate's ceiling)."""
    from fesrl.stim.pulses import stimulus_pulses

    stimulator = plant.stimulator
    ranges = stimulator.current_ranges
    pulses = stimulus_pulses(np.full(len(ranges), intensity), ranges, stimulator.device, stimulator.modulation)
    return tuple(float(c) for c in pulses.current_ma)


def plan_stages(cfg: DictConfig, plant: Any, stages: list[tuple[str, float, float]]) -> None:
    """The next resets of a session's plant are these ``(name, highest intensity, duration s)`` stages, each asked
    the go-ahead naming its highest current (``fesrl.session.stages``); nothing for a simulated person."""
    if not hasattr(plant, "plan"):
        return
    from fesrl.session.console import Stage

    ceiling = float(cfg.stimulator.max_intensity)
    plant.plan([Stage(name, stage_current_ma(plant, min(level, ceiling)), duration)
                for name, level, duration in stages])  # fmt: skip


def evaluation_stages(cfg: DictConfig) -> list[tuple[str, float, float]]:
    """One stage per test trajectory: ``test <name>``, up to the ceiling, for its duration."""
    from fesrl.envs.trajectories import duration_s, test_trajectory
    from fesrl.runner.evaluation import evaluation_trajectories

    stages = []
    for name, trajectory in evaluation_trajectories(cfg).items():
        points = test_trajectory(model_scenario(cfg), trajectory) if isinstance(trajectory, str) else trajectory
        stages.append((f"test {name}", 1.0, float(duration_s(points))))
    return stages


# --- the session -------------------------------------------------------------------------------------------------
def record_staircase_and_identify(
    cfg: DictConfig, env: FesEnv, run_dir: Path, progress: SessionProgress | None = None
) -> ArmFit:
    """Record the open-loop staircase on the person, then fit the model to it (``identification.json``); a resumed
    session that had finished identification reads the fit back."""
    from fesrl.control.open_loop import ScheduleController
    from fesrl.logging.mcap_read import read_episode

    if progress is not None and progress.identification:
        saved = json.loads((run_dir / "identification.json").read_text())
        fields = {k: v for k, v in saved.items() if k != "wall_s"}
        print(f"identification: reused from {run_dir / 'identification.json'}")
        return ArmFit(**{**fields, "evaluations": int(fields["evaluations"])})

    schedule = staircase_schedule(cfg).intensities(env.dt)
    duration = len(schedule) * env.dt
    hold_target = float(cfg.scenario.sensor.reference_angle_deg)
    trajectory = np.array([[0.0, hold_target], [duration, hold_target]])
    path = run_dir / "episodes" / "staircase.mcap"
    plan_stages(cfg, env.plant, [("staircase", float(np.max(schedule)), duration)])
    print(f"staircase: open-loop of {duration:.0f} s on the person")
    logged_episode(env, ScheduleController(schedule), path, run_metadata(cfg, "open_loop", phase="staircase"),
                   seed=int(cfg.seed), options={"trajectory": trajectory})  # fmt: skip
    env.plant.stop()
    recorded = read_episode(path)
    started = time.perf_counter()
    fit = identify_arm(
        recorded.applied, recorded.measured["elbow_angle_deg"], env.dt, seed=int(cfg.seed),
        max_evaluations=int(cfg.scenario.identification.max_evaluations),
        stimulator=model_stimulator(cfg, env.plant),
    )  # fmt: skip
    write_json_atomic(run_dir / "identification.json", {**fit.as_dict(), "wall_s": time.perf_counter() - started})
    record_progress(run_dir, identification=True)
    print(f"identified: recruitable fraction {fit.recruitable_fraction:.3f}, threshold "
          f"{fit.recruitment_threshold:.3f}; replay RMSE {fit.rmse_deg:.2f} deg (default model "
          f"{fit.initial_rmse_deg:.2f} deg)")  # fmt: skip
    return fit


def model_config(cfg: DictConfig) -> DictConfig:
    """``cfg`` as the simulated model of the person (``scenario.model``: PID gains, tuning, pre-training), whose
    ``person`` is the prior model: on hardware the config's ``person``, in a simulated session ``MODEL_PERSON`` (its
    ``person`` is the volunteer)."""
    from fesrl.plants.person import preset_values

    model = cfg.copy()
    if not drives_device(cfg):  # `person` is the simulated volunteer; on hardware it is the model itself
        OmegaConf.update(model, "person", preset_values(MODEL_PERSON), merge=False)
    return model


def prepare_pid(cfg: DictConfig, fit: ArmFit, run_dir: Path, progress: SessionProgress, plant: Any) -> RunRecord:
    """Tune the PID by CMA-ES on the fitted model (``pid_gains.yaml``); a resumed session that had tuned it keeps
    those gains."""
    if progress.prepared:
        print(f"PID gains: reused from {run_dir / 'pid_gains.yaml'}")
        return read_record(run_dir)
    record = tune(model_config(cfg), run_dir, env_overrides={**fit.env_overrides(), **session_device(plant)})
    record_progress(run_dir, prepared=True)
    return record


def pretraining_env(cfg: DictConfig, fit: ArmFit, plant: Any) -> FesEnv:
    """Where SAC-GRU pre-trains: the fitted model of the person through the session's device model; with
    ``controller.train.person=self`` (a simulated session only), the simulated person itself through the same device
    model: the oracle that knows the person, against which the sim-to-real gap is measured."""
    if cfg.controller.train.get("person") != SELF or drives_device(cfg):  # hardware: refused by check_real
        return make_env(model_scenario(cfg), **model_env_kwargs(cfg, fit, plant))
    oracle = make_env(model_scenario(cfg), **{**env_kwargs(cfg), **session_device(plant)})
    print(f"pre-training on the simulated person {oracle.plant.person.name} itself (controller.train.person=self)")
    return oracle


def pretrain_and_finetune(cfg: DictConfig, fit: ArmFit, env: FesEnv, run_dir: Path) -> RunRecord:
    """SAC-GRU pre-trained on the fitted model, then fine-tuned on the person. A resumed session goes on from its
    ``checkpoints/latest.pt`` (pre-training or fine-tuning, wherever it stopped) with its training log."""
    import torch

    torch.set_num_threads(1)
    model = pretraining_env(cfg, fit, env.plant)
    across = envs_across_persons(cfg, model_env_kwargs(cfg, fit, env.plant), model_scenario(cfg))  # drawn persons
    pretrain_episodes = int(cfg.controller.train.episodes)
    history: dict[str, list[dict[str, float]]] = {"pretrain": [], "finetune": []}
    checkpoint = run_dir / "checkpoints" / "latest.pt"
    if cfg.resume is not None and checkpoint.is_file():
        agent = load_sac(checkpoint, model)
        previous = read_record(run_dir).train if (run_dir / "metrics.json").is_file() else None
        rows = [] if previous is None else previous.history[: agent.episodes_done]
        history = {"pretrain": rows[:pretrain_episodes], "finetune": rows[pretrain_episodes:]}
        print(f"training: continues from {checkpoint} ({agent.episodes_done} episode(s) done)")
    else:
        agent = new_sac(cfg, model)

    def record() -> RunRecord:
        phases = {phase: len(rows) for phase, rows in history.items()}
        log = TrainingLog([row for rows in history.values() for row in rows], phases)
        return RunRecord("train", "real", cfg.controller.name, int(cfg.seed), train=log)

    def log() -> None:
        write_record(run_dir, record())

    def log_finetune() -> None:  # inside the checkpoint's deferred block: the log, the weights and the stage agree
        log()
        record_progress(run_dir, finetune_episodes=len(history["finetune"]))

    if agent.episodes_done < pretrain_episodes:
        train_loop(cfg, model, agent, run_dir, pretrain_episodes, history["pretrain"], phase="pretrain",
                   on_checkpoint=log, env_for_episode=across)  # fmt: skip
        agent.save(run_dir / "checkpoints" / "pretrained.pt")
        record_progress(run_dir, prepared=True)
    finetune_episodes = int(cfg.scenario.finetune.episodes)
    settings = cfg.scenario.finetune
    start_finetuning(agent, updates_per_episode=settings.updates_per_episode,
                     pretraining_episodes_kept=settings.pretraining_episodes_kept,
                     first_finetuning_episode=agent.episodes_done == pretrain_episodes)  # fmt: skip
    left = pretrain_episodes + finetune_episodes - agent.episodes_done
    print(f"fine-tuning on the person: {left} of {finetune_episodes} episodes of {env.episode_s:.0f} s")
    first = finetune_episodes - left + 1
    plan_stages(cfg, env.plant, [(f"fine-tuning episode {k} of {finetune_episodes}", 1.0, env.episode_s)
                                 for k in range(first, finetune_episodes + 1)])  # fmt: skip
    # The person rests (stimulation off) while the agent learns between episodes; a checkpoint after each one, so
    # that a stop loses at most the episode under way.
    train_loop(cfg, env, agent, run_dir, pretrain_episodes + finetune_episodes, history["finetune"],
               phase="finetune", on_checkpoint=log_finetune, after_episode=env.plant.stop,
               checkpoint_every=1)  # fmt: skip
    log()
    return record()


def train_on(cfg: DictConfig, plant: Any, run_dir: Path, progress: SessionProgress) -> RunRecord:
    """Calibrate, identify, prepare the controller on the fitted model, fine-tune SAC-GRU on the person; the
    stages ``progress`` has finished are not run again."""
    env = real_env(cfg, plant, episode_s=float(cfg.scenario.finetune.episode_s))
    fit = record_staircase_and_identify(cfg, env, run_dir, progress)
    plant.stop()
    if controller_kind(cfg).learns:
        metrics = pretrain_and_finetune(cfg, fit, env, run_dir)
    else:
        metrics = prepare_pid(cfg, fit, run_dir, progress, plant)
    plant.stop()
    return replace(metrics, scenario="real", identification=fit.as_dict(), timing=timing_of(plant),
                   session=active_record())  # fmt: skip


def command_train_real(cfg: DictConfig, run_dir: Path) -> RunRecord:
    """Calibrate, identify, prepare the controller and (SAC) fine-tune it on the person."""
    progress = session_progress(cfg, run_dir)
    with session_plant(cfg, run_dir, progress) as plant:
        record = train_on(cfg, plant, run_dir, progress)
    write_record(run_dir, record)
    return record


def real_controller(cfg: DictConfig, env: FesEnv, run_dir: Path | None = None) -> Controller:
    """The controller to evaluate: the run's own (``run_dir`` after training) or the config's."""
    kind = controller_kind(cfg)
    return kind.build(model_config(cfg), env) if run_dir is None else kind.trained(run_dir, env, model_scenario(cfg))


def eval_on(cfg: DictConfig, plant: Any, run_dir: Path, trained_in: Path | None = None) -> RunRecord:
    """The test trajectories on the person; ``trained_in``: a run directory whose controller to use."""
    env = real_env(cfg, plant)
    plan_stages(cfg, plant, evaluation_stages(cfg))
    rest_before_tests = cfg.session.get("rest_before_tests_s")
    if rest_before_tests is not None:
        plant.rest_next(float(rest_before_tests))
    results = evaluate(cfg, real_controller(cfg, env, trained_in), run_dir, env, after_episode=plant.stop)
    print(results_table(results, cfg.controller.name, "real"))
    return RunRecord("eval", "real", cfg.controller.name, int(cfg.seed), eval=results, timing=timing_of(plant),
                     session=active_record())  # fmt: skip


def command_eval_real(cfg: DictConfig, run_dir: Path) -> RunRecord:
    """The test trajectories on the person with the config's controller."""
    with session_plant(cfg, run_dir, SessionProgress()) as plant:
        record = eval_on(cfg, plant, run_dir)
    write_record(run_dir, record)
    return record


def command_run_real(cfg: DictConfig, run_dir: Path) -> RunRecord:
    """One session with the person: train (align the IMUs, record the staircase, identify, prepare, fine-tune),
    then evaluate."""
    started = time.perf_counter()
    progress = session_progress(cfg, run_dir)
    with session_plant(cfg, run_dir, progress) as plant:
        trained = train_on(cfg, plant, run_dir, progress)
        write_record(run_dir, trained)
        evaluated = eval_on(cfg, plant, run_dir, trained_in=run_dir)
    record = replace(trained, command="run", eval=evaluated.eval, eval_timing=evaluated.timing,
                     wall_s=time.perf_counter() - started)  # fmt: skip
    write_record(run_dir, record)
    record_progress(run_dir, evaluated=True)
    return record


def session_progress(cfg: DictConfig, run_dir: Path) -> SessionProgress:
    """What this session had finished before: a resumed one's ``session.json`` (said on stdout), else nothing."""
    progress = read_progress(run_dir) if cfg.resume is not None else None
    if progress is None:
        return SessionProgress()
    print(f"resuming the session in {run_dir}: finished before: {progress.describe()}")
    return progress


def command_threshold_real(cfg: DictConfig, run_dir: Path) -> RunRecord:
    """``fesrl threshold scenario=real``: the threshold procedure alone (``fesrl.session.thresholds``), its result in
    ``thresholds.json`` for ``session.threshold.from_file``; no IMU is needed (the operator watches the muscle)."""
    from fesrl.runner.hardware_config import stimulator_settings
    from fesrl.session.console import OperatorConsole
    from fesrl.session.subject import recording
    from fesrl.session.threshold_stage import device_record, measure_on_device, subject_id
    from fesrl.session.thresholds import write_thresholds
    from fesrl.session_progress import record_session

    settings = stimulator_settings(cfg)
    budget = f"stimulation budget: max_session_s={settings['max_session_s']} s"
    with OperatorConsole(str(cfg.session.go_ahead)) as console:
        console.watching = True
        thresholds, used_s = measure_on_device(cfg, settings, console, lambda stage: console.go_ahead(stage, budget))
    path = write_thresholds(run_dir, thresholds, device_record(cfg), subject_id(cfg))
    subject = OmegaConf.to_container(cfg.session.subject, resolve=True)
    with recording(subject=subject, device=device_record(cfg), thresholds=[vars(t) for t in thresholds]):
        record = RunRecord("threshold", "real", str(cfg.controller.name), int(cfg.seed), session=active_record())
    record_session(run_dir, **record.session)  # type: ignore[arg-type]
    for t in thresholds:
        print(f"channel {t.channel}: range {t.current_min_ma:g}-{t.current_max_ma:g} mA at {t.pulse_width_us} us "
              f"(motor threshold {t.motor_threshold_ma:g} mA, tolerated {t.tolerated_ma:g} mA; {used_s:.0f} s of "
              "stimulation)")  # fmt: skip
    print(f"thresholds in {path}; use them with session.threshold.from_file={path}")
    write_record(run_dir, record)
    return record


REAL_COMMANDS = {"train": command_train_real, "eval": command_eval_real, "run": command_run_real,
                 "threshold": command_threshold_real}  # fmt: skip
