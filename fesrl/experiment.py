"""Experiments: wire a composed config to env, controller and logs, and run the tune / train / eval loops.

Every command writes into its run directory: ``config.yaml`` (resolved), ``metrics.json``, one MCAP file per
episode under ``episodes/``, controller files, and a tracking figure (PNG and SVG) per evaluation trajectory.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from fesrl.atomic_io import write_atomic
from fesrl.config import ConfigError, check_common, check_pid, check_sac, require_file, trajectory_from_csv
from fesrl.control.base import Controller
from fesrl.control.pid import PidConfig, PidController, PidFileError, PidGains
from fesrl.control.rollout import EpisodeResult, run_episode
from fesrl.envs.fes_env import FesEnv
from fesrl.envs.scenarios import make_env
from fesrl.eval.metrics import episode_metrics, group_force_percent
from fesrl.eval.plots import tracking_figure
from fesrl.logging.mcap_log import EpisodeWriter
from fesrl.termination import deferred


def env_kwargs(cfg: DictConfig) -> dict[str, Any]:
    """Keyword arguments of ``make_env`` from the scenario, person and stimulator groups."""
    env = OmegaConf.to_container(cfg.scenario.env, resolve=True)
    assert isinstance(env, dict)
    env["person"] = OmegaConf.to_container(cfg.person, resolve=True)
    env["max_intensity"] = float(cfg.stimulator.max_intensity)
    env["max_slew_per_s"] = cfg.stimulator.max_slew_per_s
    return env


def build_env(cfg: DictConfig) -> FesEnv:
    """The scenario's env; bad physiology values become a ``ConfigError``."""
    try:
        return make_env(cfg.scenario.name, **env_kwargs(cfg))
    except (ValueError, TypeError) as error:
        raise ConfigError(f"scenario {cfg.scenario.name}: {error}") from None


# --- controllers -------------------------------------------------------------------------------------------------
def pid_config(cfg: DictConfig) -> PidConfig:
    """Fixed PID settings: the scenario's defaults, with ``controller.derivative_filter_s`` if set."""
    filter_s = cfg.controller.derivative_filter_s
    if filter_s is None:
        return PidConfig.for_scenario(cfg.scenario.name)
    return PidConfig.for_scenario(cfg.scenario.name, derivative_filter_s=float(filter_s))


def build_pid(cfg: DictConfig, gains: PidGains | None = None) -> PidController:
    """The PID of ``cfg``: ``gains`` if given, else ``controller.gains`` (a file), else the shipped defaults."""
    scenario = cfg.scenario.name
    if gains is None:
        path = require_file(cfg, "controller.gains")
        if path is not None:
            try:
                return PidController.load(path, expected_scenario=scenario)
            except PidFileError as error:
                raise ConfigError(f"controller.gains={path}: {error}") from None
        shipped = cfg.controller.default_gains[scenario]
        gains = PidGains(float(shipped.kp), float(shipped.ki), float(shipped.kd))
    return PidController(scenario, gains, dt_s=float(cfg.scenario.env.control_period_s), config=pid_config(cfg))


SAC_CONTROLLERS = ("sac_gru", "sac_mlp")


def sac_config(cfg: DictConfig) -> Any:
    """``SACGRUConfig`` from ``controller.agent`` and the run's seed; bad values become a ``ConfigError``."""
    from fesrl.control.sac_gru import SACGRUConfig

    agent = OmegaConf.to_container(cfg.controller.agent, resolve=True)
    assert isinstance(agent, dict)
    agent["hidden_sizes"] = tuple(agent["hidden_sizes"])
    try:
        return SACGRUConfig(**agent, seed=int(cfg.seed))
    except (TypeError, ValueError) as error:
        raise ConfigError(f"controller.agent: {error}") from None


def load_sac(path: Path, env: FesEnv) -> Any:
    """A trained agent from a checkpoint, checked against the env's task and channel count."""
    from fesrl.control.sac_gru import CheckpointError, SACGRUAgent

    try:
        return SACGRUAgent.load(path, expected_task=env.task, expected_channels=len(env.channel_names))
    except CheckpointError as error:
        raise ConfigError(f"controller.checkpoint={path}: {str(error).splitlines()[0]}") from None


def build_controller(cfg: DictConfig, env: FesEnv) -> Controller:
    """The evaluation controller named by ``controller.name``."""
    if cfg.controller.name == "pid":
        return build_pid(cfg)
    if cfg.controller.name in SAC_CONTROLLERS:
        path = require_file(cfg, "controller.checkpoint", optional=False)
        assert path is not None
        return load_sac(path, env)
    raise ConfigError(f"controller={cfg.controller.name!r} is unknown; choose pid, sac_gru or sac_mlp")


# --- episodes and logs ---------------------------------------------------------------------------------------
def run_metadata(cfg: DictConfig, controller: str | None = None, **extra: str) -> dict[str, str]:
    """MCAP metadata record of a run's episode (``controller`` defaults to the config's)."""
    return {
        "scenario": str(cfg.scenario.name),
        "controller": str(controller or cfg.controller.name),
        "seed": str(cfg.seed),
        "config": OmegaConf.to_yaml(cfg, resolve=True),
        **extra,
    }


class StepLogger:
    """Writes every step of an episode to its MCAP file (``run_episode``'s ``on_step`` hook)."""

    def __init__(self, writer: EpisodeWriter, env: FesEnv) -> None:
        self.writer = writer
        self.plant = env.plant
        self.measurement_names = env.plant.measurement_names
        self.channel_names = env.channel_names
        self.muscle_names = env.muscle_names

    def __call__(self, reward: float, info: dict[str, Any]) -> None:
        requested = np.asarray(info["stimulation_requested"], dtype=np.float64)
        if requested.shape != (len(self.channel_names),):
            requested = np.full(len(self.channel_names), np.nan)
        self.writer.write_step(
            info["time_s"],
            measured=dict(zip(self.measurement_names, map(float, info["measured"]), strict=True)),
            target=float(info["target"]),
            requested=requested,
            applied=info["stimulation_applied"],
            channel_names=self.channel_names,
            activation=info["activation"],
            fitness=info["fitness"],
            force_n=info["muscle_force_n"],
            muscle_names=self.muscle_names,
            reward_total=float(reward),
            reward_terms=info["reward_terms"],
            current_ma=getattr(self.plant, "current_ma", None),  # hardware: the current each channel delivered
        )
        sample = getattr(self.plant, "sample", None)  # hardware: the raw sensor reading behind the measurement
        if sample is not None and sample.raw:
            self.writer.write_sensor(info["time_s"], sample.raw)


def logged_episode(
    env: FesEnv,
    controller: Controller,
    path: Path,
    metadata: dict[str, str],
    *,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    explore: bool = False,
) -> EpisodeResult:
    """Run one episode and log every step to ``path`` (MCAP); the file is finished even if the episode fails."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with EpisodeWriter(path, metadata) as writer:
        return run_episode(
            env, controller, seed=seed, options=options, explore=explore, on_step=StepLogger(writer, env)
        )


def channel_fitness_percent(env: FesEnv, path: Path) -> np.ndarray:
    """Mean % max force of each channel's muscles over the episode logged at ``path``, ``(T, C)``."""
    from fesrl.logging.mcap_log import read_episode

    episode = read_episode(path)
    return group_force_percent(episode.fitness, episode.muscle_names, env.plant.channel_muscles)


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON through a temporary file and ``os.replace``: a reader never sees half a file."""
    write_atomic(path, lambda f: f.write((json.dumps(data, indent=2, sort_keys=True) + "\n").encode()))


# --- evaluation ----------------------------------------------------------------------------------------------
def evaluation_trajectories(cfg: DictConfig) -> dict[str, Any]:
    """``{name: trajectory option}``: the scenario's test trajectories, or the user's CSV (``task.trajectory``)."""
    path = require_file(cfg, "task.trajectory")
    if path is not None:
        return {path.stem: trajectory_from_csv(path)}
    return {name: name for name in cfg.scenario.test_trajectories}


def evaluate(
    cfg: DictConfig, controller: Controller, run_dir: Path, env: FesEnv | None = None, label: str | None = None
) -> dict[str, Any]:
    """Run the evaluation trajectories; returns ``{trajectory: metrics}`` and writes MCAPs and figures.

    ``label`` names the controller in logs and figures (default: the config's controller). The metrics are
    ``fesrl.eval.metrics.episode_metrics``'s, with ``duration_s``, ``wall_s`` and ``unit``.
    """
    env = env or build_env(cfg)
    label = label or str(cfg.controller.name)
    groups = json.dumps(dict(zip(env.channel_names, env.plant.channel_muscles, strict=True)))
    tracked = env.plant.measurement_names[env.task.tracked_index]
    results: dict[str, Any] = {}
    for name, trajectory in evaluation_trajectories(cfg).items():
        path = run_dir / "episodes" / f"eval_{name}.mcap"
        started = time.perf_counter()
        metadata = run_metadata(cfg, label, phase="eval", trajectory=name, tracked=tracked, channel_muscles=groups)
        try:
            episode = logged_episode(
                env, controller, path, metadata, seed=int(cfg.seed), options={"trajectory": trajectory}
            )
        except ValueError as error:  # a user trajectory outside the scenario's range, for instance
            raise ConfigError(f"task.trajectory: {error}") from None
        force_percent = channel_fitness_percent(env, path)
        metrics = episode_metrics(
            episode.measured, episode.target, episode.stimulation, time_s=episode.time_s, dt_s=env.dt,
            force_percent=force_percent, channel_names=env.channel_names,
        )  # fmt: skip
        metrics["duration_s"] = float(episode.time_s[-1])
        metrics["wall_s"] = time.perf_counter() - started
        metrics["unit"] = env.task.unit
        results[name] = metrics
        tracking_figure(
            run_dir / "figures" / f"eval_{name}.png",
            title=f"{label} on {cfg.scenario.name}/{name}: RMSE {metrics['rmse']:.2f} {env.task.unit}",
            time_s=episode.time_s,
            measured=episode.measured,
            target=episode.target,
            unit=env.task.unit,
            stimulation=episode.stimulation,
            channel_names=env.channel_names,
            fitness_percent=force_percent,
        )
        rmse, overshoot, tv = metrics["rmse"], metrics["max_overshoot"], metrics["stimulation_total_variation"]
        print(f"eval {label} {name}: RMSE {rmse:.2f} {env.task.unit}, overshoot {overshoot:.2f}, stim TV {tv:.2f}")
    return results


def _cell(value: Any, width: int) -> str:
    """A right-aligned table cell: counts as integers, other numbers with 2 decimals, ``-`` for a missing one."""
    if isinstance(value, int):
        return f"{value:>{width}d}"
    return f"{value:>{width}.2f}" if isinstance(value, float) else f"{'-':>{width}}"


def results_table(
    results: dict[str, Any], controller: str, scenario: str, baseline: dict[str, Any] | None = None
) -> str:
    """A plain-text table of evaluation metrics (and of the shipped PID baseline's, when given).

    Columns: RMSE, MAE, maximum overshoot (all in the unit), overshoots above the count threshold, mean and max
    settling time (s), stimulation total variation, RMS, energy (intensity^2 s), lowest final % max force of a
    channel's muscle group; ``metrics.json`` holds every value, per channel.
    """
    columns = ("RMSE", "MAE", "overshoot", "n>thr", "settle s", "max s", "stim TV", "RMS", "energy", "%force")
    lines = [f"{'scenario':<12}{'controller':<15}{'trajectory':<16}{'unit':<5}" + "".join(f"{c:>10}" for c in columns)]
    rows = [(controller, results)] + ([("pid (shipped)", baseline)] if baseline else [])
    for name in results:
        for label, table in rows:
            m = table[name]
            force = min((m.get("final_force_percent") or {}).values(), default=None)
            values = (m["rmse"], m.get("mae"), m["max_overshoot"], m.get("overshoot_count"),
                      m.get("settling_time_mean_s"), m.get("settling_time_max_s"), m["stimulation_total_variation"],
                      m.get("stimulation_rms"), m.get("stimulation_energy"), force)  # fmt: skip
            lines.append(f"{scenario:<12}{label:<15}{name:<16}{m['unit']:<5}" + "".join(_cell(v, 10) for v in values))
    return "\n".join(lines)


# --- commands ------------------------------------------------------------------------------------------------
def check(cfg: DictConfig) -> None:
    """Every check that can run before anything is written."""
    from fesrl.real_session import check_real, check_simulated_stimulator

    check_common(cfg)
    if cfg.resume is not None:
        check_resume(cfg, Path(str(cfg.resume)))
    if cfg.scenario.name == "real":
        check_real(cfg)
    else:
        check_simulated_stimulator(cfg)
    if cfg.controller.name == "pid":
        check_pid(cfg)
    elif cfg.controller.name in SAC_CONTROLLERS:
        check_sac(cfg)
        sac_config(cfg)
        if cfg.command == "eval":
            require_file(cfg, "controller.checkpoint", optional=False)
    evaluation_trajectories(cfg)


RESUME_MUST_MATCH = ("seed", "scenario.name", "controller.name")
"""Settings a resumed run must share with the run it continues (the seed fixes the training trajectories)."""


def check_resume(cfg: DictConfig, resumed: Path) -> None:
    """``resume=<run dir>``: a SAC run with a checkpoint, continued by ``train`` or ``run`` with the same seed."""
    if cfg.command not in ("train", "run"):
        raise ConfigError(f"resume={resumed}: only `fesrl train` and `fesrl run` continue a run, not {cfg.command}")
    if not (resumed / "checkpoints" / "latest.pt").is_file():
        raise ConfigError(f"resume={resumed}: no checkpoints/latest.pt in that run directory")
    try:
        previous = OmegaConf.load(resumed / "config.yaml")
    except (OSError, ValueError, yaml.YAMLError):
        return  # no readable config: the checkpoint's own checks (task, channels) still apply
    for key in RESUME_MUST_MATCH:
        before, now = OmegaConf.select(previous, key), OmegaConf.select(cfg, key)
        if before is not None and before != now:
            raise ConfigError(f"resume={resumed} ran with {key}={before}, this command has {key}={now}")


def command_eval(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    env = build_env(cfg)
    controller = build_controller(cfg, env)
    results = evaluate(cfg, controller, run_dir, env)
    metrics = {"command": "eval", "scenario": cfg.scenario.name, "controller": cfg.controller.name,
               "seed": int(cfg.seed), "eval": results}  # fmt: skip
    write_json_atomic(run_dir / "metrics.json", metrics)
    print(results_table(results, cfg.controller.name, cfg.scenario.name))
    return metrics


def command_tune(cfg: DictConfig, run_dir: Path, env_overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """CMA-ES over the PID gains; writes ``pid_gains.yaml`` and ``metrics.json``.

    ``env_overrides`` are ``make_env`` keyword arguments on top of the config's (an identified person's arm).
    """
    from fesrl.control.tuning import training_episode_options, tune_pid

    if cfg.controller.name != "pid":
        raise ConfigError(f"tune works on controller=pid, not controller={cfg.controller.name}")
    tune = cfg.controller.tune
    start = tune.start_gains  # null: tuning.START_GAINS, independent of the shipped gains (reproducible)
    kwargs = {**env_kwargs(cfg), **(env_overrides or {})}
    kwargs.pop("episode_s", None)
    result = tune_pid(
        cfg.scenario.name,
        env_kwargs=kwargs,
        budget_evaluations=int(tune.evaluations),
        episodes_per_eval=int(tune.episodes_per_evaluation),
        episode_s=float(tune.episode_s),
        workers=int(tune.workers),
        seed=int(cfg.seed),
        progress=bool(cfg.progress),
        initial_gains=None if start is None else PidGains(float(start.kp), float(start.ki), float(start.kd)),
        sigma0=float(tune.sigma0),
        log10_bounds=((float(tune.log10_gain_bounds.low),) * 3, (float(tune.log10_gain_bounds.high),) * 3),
        config=pid_config(cfg),
        output_dir=str(run_dir),
    )
    controller = build_pid(cfg, result.gains)
    controller.save(run_dir / "pid_gains.yaml")
    # Log the training episodes that define the tuned gains' fitness, replayed with those gains (the thousands of
    # candidate episodes in the worker processes are not logged).
    tune_env = make_env(cfg.scenario.name, **kwargs, episode_s=float(tune.episode_s))
    for i, (seed, rested) in enumerate(zip(result.episode_seeds, result.episode_rested, strict=True)):
        logged_episode(
            tune_env, controller, run_dir / "episodes" / f"tune_best_{i}.mcap",
            run_metadata(cfg, phase="tune", episode=str(i), rested=str(rested)),
            seed=seed, options=training_episode_options(tune_env, seed, rested),
        )  # fmt: skip
    metrics = {
        "command": "tune", "scenario": cfg.scenario.name, "controller": "pid", "seed": int(cfg.seed),
        "tune": {"gains": {"kp": result.gains.kp, "ki": result.gains.ki, "kd": result.gains.kd},
                 "best_rmse": result.best_rmse, "initial_rmse": result.initial_rmse, "wall_s": result.wall_s,
                 "evaluations": result.evaluations, "history": result.history},
    }  # fmt: skip
    write_json_atomic(run_dir / "metrics.json", metrics)
    gains = result.gains
    print(f"tuned gains kp={gains.kp:.4g} ki={gains.ki:.4g} kd={gains.kd:.4g}: mean RMSE {result.best_rmse:.2f} "
          f"(from {result.initial_rmse:.2f}) in {result.wall_s:.0f} s -> {run_dir / 'pid_gains.yaml'}")  # fmt: skip
    return metrics


def train_episode_seed(seed: int, episode: int) -> int:
    """Seed of training episode ``episode``: a resumed run draws the same trajectories as an uninterrupted one."""
    return seed * 1_000_003 + episode


def command_train(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Train SAC (``controller=sac_gru|sac_mlp``) or tune the PID (``controller=pid``).

    SAC: every episode is logged to MCAP; checkpoints go to ``checkpoints/latest.pt`` atomically; with
    ``resume=<run dir>`` (``execute`` then passes that directory as ``run_dir``) training continues from its last
    checkpoint.
    """
    import torch

    from fesrl.control.sac_gru import SACGRUAgent

    if cfg.controller.name == "pid":
        return command_tune(cfg, run_dir)
    torch.set_num_threads(1)
    env = build_env(cfg)
    history: list[dict[str, float]] = []
    if cfg.resume is not None:
        agent = load_sac(run_dir / "checkpoints" / "latest.pt", env)
        history = json.loads((run_dir / "metrics.json").read_text()).get("train", {}).get("history", [])
        history = history[: agent.episodes_done]
    else:
        agent = SACGRUAgent(env.task, len(env.channel_names), sac_config(cfg))
    started = time.perf_counter()
    train_loop(cfg, env, agent, run_dir, int(cfg.controller.train.episodes), history)
    metrics = write_training_log(run_dir, cfg, history)
    metrics["train"]["wall_s"] = time.perf_counter() - started
    write_json_atomic(run_dir / "metrics.json", metrics)
    return metrics


def train_loop(
    cfg: DictConfig,
    env: FesEnv,
    agent: Any,
    run_dir: Path,
    episodes: int,
    history: list[dict[str, float]],
    *,
    phase: str = "train",
    on_checkpoint: Any = None,
    after_episode: Any = None,
) -> None:
    """Train ``agent`` on ``env`` until it has done ``episodes`` episodes, appending rows to ``history``.

    Each episode is logged to ``episodes/<phase>_<n>.mcap``; ``after_episode()`` runs before its learning phase
    (hardware: stop stimulating while the agent learns). Every ``controller.train.checkpoint_every`` episodes (and at
    the end) ``checkpoints/latest.pt`` and the training log are written, or ``on_checkpoint()`` is called instead.
    """
    every = int(cfg.controller.train.checkpoint_every)
    bar = tqdm(range(agent.episodes_done, episodes), desc=phase, disable=not cfg.progress, leave=False)
    for episode in bar:
        episode_start = time.perf_counter()
        result = logged_episode(
            env, agent, run_dir / "episodes" / f"{phase}_{episode:04d}.mcap",
            run_metadata(cfg, phase=phase, episode=str(episode)),
            seed=train_episode_seed(int(cfg.seed), episode), explore=True,
        )  # fmt: skip
        if after_episode is not None:
            after_episode()
        losses = agent.learn()
        row = {"episode": episode, "mean_abs_error": float(np.mean(np.abs(result.measured - result.target))),
               "return": result.episode_return, "wall_s": time.perf_counter() - episode_start, **losses}  # fmt: skip
        history.append(row)
        tqdm.write(f"{phase} episode {episode}: mean |error| {row['mean_abs_error']:.2f} {env.task.unit}, "
                   f"return {row['return']:.1f}, {row['wall_s']:.1f} s")  # fmt: skip
        if (episode + 1) % every == 0 or episode + 1 == episodes:
            with deferred():  # SIGINT/SIGTERM wait until the checkpoint and the training log agree
                agent.save(run_dir / "checkpoints" / "latest.pt")
                if on_checkpoint is None:
                    write_training_log(run_dir, cfg, history)
                else:
                    on_checkpoint()


def write_training_log(run_dir: Path, cfg: DictConfig, history: list[dict[str, float]]) -> dict[str, Any]:
    """Training curves to ``metrics.json``, ``training.csv`` and ``figures/training.png``."""
    from fesrl.eval.plots import training_figure

    metrics = {"command": "train", "scenario": cfg.scenario.name, "controller": cfg.controller.name,
               "seed": int(cfg.seed), "train": {"history": history}}  # fmt: skip
    write_json_atomic(run_dir / "metrics.json", metrics)
    if history:
        keys = sorted({k for row in history for k in row})
        lines = [",".join(keys)] + [",".join(str(row.get(k, "")) for k in keys) for row in history]
        (run_dir / "training.csv").write_text("\n".join(lines) + "\n")
        training_figure(
            run_dir / "figures" / "training.png", history, unit="deg" if cfg.scenario.name != "cycling" else "RPM"
        )
    return metrics


def command_run(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """The main job: prepare the controller (tune or train), evaluate it, print the results table."""
    started = time.perf_counter()
    prepared = command_train(cfg, run_dir)
    env = build_env(cfg)
    if cfg.controller.name == "pid":
        controller = PidController.load(run_dir / "pid_gains.yaml", expected_scenario=cfg.scenario.name)
    else:
        controller = load_sac(run_dir / "checkpoints" / "latest.pt", env)
    results = evaluate(cfg, controller, run_dir, env)
    metrics = {**prepared, "command": "run", "eval": results}
    if cfg.controller.name != "pid":  # compare with the shipped PID on the same trajectories, same run
        pid = PidController(cfg.scenario.name, dt_s=env.dt)
        metrics["baseline_pid"] = evaluate(cfg, pid, run_dir / "baseline_pid", env, label="pid")
        compare_figures(cfg, run_dir, env.task.unit)
    metrics["wall_s"] = time.perf_counter() - started
    write_json_atomic(run_dir / "metrics.json", metrics)
    print(results_table(results, cfg.controller.name, cfg.scenario.name, metrics.get("baseline_pid")))
    print(f"run finished in {metrics['wall_s']:.0f} s; outputs in {run_dir}")
    return metrics


def compare_figures(cfg: DictConfig, run_dir: Path, unit: str) -> None:
    """``figures/compare_<trajectory>.png`` (and SVG): the run's controller and the shipped PID on shared axes."""
    from fesrl.eval.report import comparison_from_logs

    for name in evaluation_trajectories(cfg):
        logs = [(str(cfg.controller.name), run_dir / "episodes" / f"eval_{name}.mcap", ""),
                ("pid (shipped)", run_dir / "baseline_pid" / "episodes" / f"eval_{name}.mcap", "")]  # fmt: skip
        comparison_from_logs(run_dir / "figures" / f"compare_{name}.png", logs, title=f"{cfg.scenario.name} / {name}",
                             unit=unit, scenario=str(cfg.scenario.name))  # fmt: skip


COMMANDS = {"run": command_run, "train": command_train, "eval": command_eval, "tune": command_tune}


def execute(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Run ``cfg.command`` in ``run_dir`` after writing the resolved config there.

    With ``resume=<run dir>`` the command works in that directory instead; its previous ``config.yaml`` is kept as
    ``config_history/<n>.yaml``.
    """
    check(cfg)
    if cfg.resume is not None:  # train on, evaluate and log in the run directory being continued
        run_dir = Path(str(cfg.resume))
        history = run_dir / "config_history"
        history.mkdir(exist_ok=True)
        if (run_dir / "config.yaml").is_file():
            shutil.copy2(run_dir / "config.yaml", history / f"{len(list(history.iterdir()))}.yaml")
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    if cfg.scenario.name == "real":
        from fesrl.real_session import REAL_COMMANDS

        return REAL_COMMANDS[cfg.command](cfg, run_dir)
    return COMMANDS[cfg.command](cfg, run_dir)

