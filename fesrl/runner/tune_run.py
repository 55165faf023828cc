"""CMA-ES over the PID gains (``fesrl.control.pid_tuning``), the tuned gains saved and their episodes logged."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from fesrl.control.pid import PidGains
from fesrl.envs.scenarios import make_env
from fesrl.logging.run_record import RunRecord, write_record
from fesrl.runner.build import build_pid, env_kwargs, model_scenario, pid_config
from fesrl.runner.episodes import logged_episode, run_metadata


def tune(cfg: DictConfig, run_dir: Path, env_overrides: dict[str, Any] | None = None) -> RunRecord:
    """CMA-ES over the PID gains; writes ``pid_gains.yaml`` and ``metrics.json``.

    ``env_overrides`` are ``make_env`` keyword arguments on top of the config's (an identified person's arm).
    """
    from fesrl.control.pid_tuning import training_episode_options, tune_pid

    tune = cfg.controller.tune
    start = tune.start_gains  # null: tuning.START_GAINS, independent of the shipped gains (reproducible)
    kwargs = {**env_kwargs(cfg), **(env_overrides or {})}
    kwargs.pop("episode_s", None)
    result = tune_pid(
        model_scenario(cfg),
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
        tv_weight=float(tune.tv_weight),
    )
    controller = build_pid(cfg, result.gains)
    controller.save(run_dir / "pid_gains.yaml")
    # Log the training episodes that define the tuned gains' fitness, replayed with those gains (the thousands of
    # candidate episodes in the worker processes are not logged).
    tune_env = make_env(model_scenario(cfg), **kwargs, episode_s=float(tune.episode_s))
    for i, (seed, rested) in enumerate(zip(result.episode_seeds, result.episode_rested, strict=True)):
        logged_episode(
            tune_env, controller, run_dir / "episodes" / f"tune_best_{i}.mcap",
            run_metadata(cfg, phase="tune", episode=str(i), rested=str(rested)),
            seed=seed, options=training_episode_options(tune_env, seed, rested),
        )  # fmt: skip
    outcome = {"gains": {"kp": result.gains.kp, "ki": result.gains.ki, "kd": result.gains.kd},
               "best_rmse": result.best_rmse, "initial_rmse": result.initial_rmse, "tv_weight": result.tv_weight,
               "wall_s": result.wall_s,
               "evaluations": result.evaluations, "history": result.history}  # fmt: skip
    record = RunRecord("tune", model_scenario(cfg), str(cfg.controller.name), int(cfg.seed), tune=outcome)
    write_record(run_dir, record)
    gains = result.gains
    fitness = "mean RMSE" if result.tv_weight == 0 else f"mean RMSE + TV penalty (tv_weight {result.tv_weight:g})"
    print(f"tuned gains kp={gains.kp:.4g} ki={gains.ki:.4g} kd={gains.kd:.4g}: {fitness} {result.best_rmse:.2f} "
          f"(from {result.initial_rmse:.2f}) in {result.wall_s:.0f} s -> {run_dir / 'pid_gains.yaml'}")  # fmt: skip
    return record
