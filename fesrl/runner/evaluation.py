"""Evaluation: a controller on the test trajectories, with metrics, MCAP logs, figures and the results table."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from fesrl.config import ConfigError, require_file, trajectory_from_csv
from fesrl.control.base import Controller
from fesrl.control.rollout import EpisodeResult
from fesrl.envs.fes_env import FesEnv
from fesrl.envs.trajectories import TrajectoryError
from fesrl.eval.metrics import episode_metrics
from fesrl.eval.plots import tracking_figure
from fesrl.runner.build import build_env, model_scenario
from fesrl.runner.episodes import channel_fitness_percent, logged_episode, run_metadata


def evaluation_trajectories(cfg: DictConfig) -> dict[str, Any]:
    """``{name: trajectory option}``: the scenario's test trajectories, or the user's CSV (``task.trajectory``),
    each checked as ``env.reset`` will check it (``ConfigError`` naming the file or name), without building the env."""
    from fesrl.envs.tasks import arm_task, cycling_task
    from fesrl.envs.trajectories import duration_s, test_trajectory, validate_trajectory

    scenario = model_scenario(cfg)
    task = cycling_task() if scenario == "cycling" else arm_task(scenario)
    period = float(cfg.scenario.env.control_period_s)
    path = require_file(cfg, "task.trajectory")
    if path is not None:
        low, high = task.obs_low[task.target_index], task.obs_high[task.target_index]
        try:
            points = validate_trajectory(trajectory_from_csv(path), low, high)
        except TrajectoryError as error:
            raise ConfigError(f"task.trajectory={path}: {error}") from None
        if duration_s(points) < period:
            raise ConfigError(f"task.trajectory={path}: lasts {duration_s(points)} s, less than one control period "
                              f"({period} s)")  # fmt: skip
        return {path.stem: points}
    names = cfg.scenario.test_trajectories
    if not isinstance(names, Sequence) or isinstance(names, str) or not names:
        raise ConfigError(f"scenario.test_trajectories={names} must be a non-empty list of names")
    for name in names:
        try:
            test_trajectory(scenario, str(name))
        except TrajectoryError as error:
            raise ConfigError(f"scenario.test_trajectories: {error}") from None
    return {str(name): str(name) for name in names}


def evaluate(
    cfg: DictConfig,
    controller: Controller,
    run_dir: Path,
    env: FesEnv | None = None,
    label: str | None = None,
    after_episode: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """Run the evaluation trajectories; returns ``{trajectory: metrics}`` and writes MCAPs and figures.

    ``label`` names the controller in logs and figures (default: the config's controller). The metrics are
    ``fesrl.eval.metrics.episode_metrics``'s, with ``duration_s``, ``wall_s`` and ``unit``. ``after_episode()`` runs
    as soon as each trajectory's episode ends, before its log is read back (hardware: stop stimulating).
    """
    env = env or build_env(cfg)
    label = label or str(cfg.controller.name)
    results: dict[str, Any] = {}
    for name, trajectory in evaluation_trajectories(cfg).items():
        results[name] = evaluate_trajectory(cfg, controller, run_dir, env, label, name, trajectory, after_episode)
    return results


def evaluate_trajectory(
    cfg: DictConfig,
    controller: Controller,
    run_dir: Path,
    env: FesEnv,
    label: str,
    name: str,
    trajectory: Any,
    after_episode: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """One test trajectory: its MCAP log, metrics, figure, and a line on stdout (``after_episode``: ``evaluate``)."""
    groups = json.dumps(dict(zip(env.channel_names, env.plant.channel_muscles, strict=True)))
    tracked = env.plant.measurement_names[env.task.tracked_index]
    path = run_dir / "episodes" / f"eval_{name}.mcap"
    started = time.perf_counter()
    metadata = run_metadata(cfg, label, phase="eval", trajectory=name, tracked=tracked, channel_muscles=groups)
    try:
        options = {"trajectory": trajectory}
        episode = logged_episode(env, controller, path, metadata, seed=int(cfg.seed), options=options)
    except TrajectoryError as error:  # the trajectory's own check (a user trajectory outside the scenario's range)
        raise ConfigError(f"task.trajectory: {error}") from None
    finally:
        if after_episode is not None:
            after_episode()
    force_percent = channel_fitness_percent(env, path)
    metrics = episode_metrics(
        episode.measured, episode.target, episode.stimulation, time_s=episode.time_s, dt_s=env.dt,
        force_percent=force_percent, channel_names=env.channel_names,
    )  # fmt: skip
    metrics["duration_s"] = float(episode.time_s[-1])
    metrics["wall_s"] = time.perf_counter() - started
    metrics["unit"] = env.task.unit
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
    if "crank_angle_deg" in env.task.obs_names:
        pattern_figure(run_dir / "figures" / f"muscle_pattern_{name}.png", episode, env,
                       title=f"{label} on cycling/{name}: mean intensity against crank angle")  # fmt: skip
    rmse, overshoot, tv = metrics["rmse"], metrics["max_overshoot"], metrics["stimulation_total_variation"]
    print(f"eval {label} {name}: RMSE {rmse:.2f} {env.task.unit}, overshoot {overshoot:.2f}, stim TV {tv:.2f}")
    return metrics


def pattern_figure(path: Path, episode: EpisodeResult, env: FesEnv, *, title: str) -> Path:
    """The cycling muscle pattern of one evaluation episode (``fesrl.eval.claim_figures.muscle_pattern_figure``):
    its applied intensity against the crank angle of its observations."""
    from fesrl.eval.claim_figures import muscle_pattern_figure
    from fesrl.eval.muscle_pattern import crank_angle_profile

    angle = episode.observations[1:, env.task.obs_names.index("crank_angle_deg")]  # after each step
    centres, profile = crank_angle_profile(angle, episode.stimulation)
    return muscle_pattern_figure(path, centres, {"this run": profile[None]}, title=title)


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


def compare_figures(cfg: DictConfig, run_dir: Path, unit: str) -> None:
    """``figures/compare_<trajectory>.png`` (and SVG): the run's controller and the shipped PID on shared axes."""
    from fesrl.eval.report import comparison_from_logs

    for name in evaluation_trajectories(cfg):
        logs = [(str(cfg.controller.name), run_dir / "episodes" / f"eval_{name}.mcap", ""),
                ("pid (shipped)", run_dir / "baseline_pid" / "episodes" / f"eval_{name}.mcap", "")]  # fmt: skip
        comparison_from_logs(run_dir / "figures" / f"compare_{name}.png", logs, title=f"{cfg.scenario.name} / {name}",
                             unit=unit, scenario=str(cfg.scenario.name))  # fmt: skip
