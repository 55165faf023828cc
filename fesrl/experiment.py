"""The simulated commands (``fesrl run | train | eval | tune``) on the runner, and ``execute``, their entry point.

Every command writes into its run directory: ``config.yaml`` (resolved), ``metrics.json``, one MCAP file per
episode under ``episodes/``, controller files, and a tracking figure (PNG and SVG) per evaluation trajectory.
``scenario=real`` goes to ``fesrl.real_session``.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import replace
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from fesrl.config import ConfigError
from fesrl.control.pid import PidController
from fesrl.logging.run_record import RunRecord, read_record, write_record
from fesrl.runner.build import build_controller, build_env, load_sac, new_sac, trained_controller
from fesrl.runner.checks import check
from fesrl.runner.evaluation import compare_figures, evaluate, results_table
from fesrl.runner.training import train_loop, write_training_log
from fesrl.runner.tuning import tune


def command_eval(cfg: DictConfig, run_dir: Path) -> RunRecord:
    """Evaluate the config's controller on the test trajectories."""
    env = build_env(cfg)
    controller = build_controller(cfg, env)
    results = evaluate(cfg, controller, run_dir, env)
    record = RunRecord("eval", cfg.scenario.name, cfg.controller.name, int(cfg.seed), eval=results)
    write_record(run_dir, record)
    print(results_table(results, cfg.controller.name, cfg.scenario.name))
    return record


def command_tune(cfg: DictConfig, run_dir: Path) -> RunRecord:
    """CMA-ES over the PID gains; writes ``pid_gains.yaml`` and ``metrics.json``."""
    if cfg.controller.name != "pid":
        raise ConfigError(f"tune works on controller=pid, not controller={cfg.controller.name}")
    return tune(cfg, run_dir)


def command_train(cfg: DictConfig, run_dir: Path) -> RunRecord:
    """Train SAC (``controller=sac_gru|sac_mlp``) or tune the PID (``controller=pid``).

    SAC: every episode is logged to MCAP; checkpoints go to ``checkpoints/latest.pt`` atomically; with
    ``resume=<run dir>`` (``execute`` then passes that directory as ``run_dir``) training continues from its last
    checkpoint.
    """
    import torch

    if cfg.controller.name == "pid":
        return command_tune(cfg, run_dir)
    torch.set_num_threads(1)
    env = build_env(cfg)
    history: list[dict[str, float]] = []
    if cfg.resume is not None:
        agent = load_sac(run_dir / "checkpoints" / "latest.pt", env)
        previous = read_record(run_dir).train
        history = [] if previous is None else previous.history[: agent.episodes_done]
    else:
        agent = new_sac(cfg, env)
    started = time.perf_counter()
    train_loop(cfg, env, agent, run_dir, int(cfg.controller.train.episodes), history)
    record = write_training_log(run_dir, cfg, history)
    assert record.train is not None
    record.train.wall_s = time.perf_counter() - started
    write_record(run_dir, record)
    return record


def command_run(cfg: DictConfig, run_dir: Path) -> RunRecord:
    """The main job: prepare the controller (tune or train), evaluate it, print the results table."""
    started = time.perf_counter()
    prepared = command_train(cfg, run_dir)
    env = build_env(cfg)
    controller = trained_controller(cfg, env, run_dir)
    results = evaluate(cfg, controller, run_dir, env)
    record = replace(prepared, command="run", eval=results)
    if cfg.controller.name != "pid":  # compare with the shipped PID on the same trajectories, same run
        pid = PidController(cfg.scenario.name, dt_s=env.dt)
        record.baseline_pid = evaluate(cfg, pid, run_dir / "baseline_pid", env, label="pid")
        compare_figures(cfg, run_dir, env.task.unit)
    record.wall_s = time.perf_counter() - started
    write_record(run_dir, record)
    print(results_table(results, cfg.controller.name, cfg.scenario.name, record.baseline_pid))
    print(f"run finished in {record.wall_s:.0f} s; outputs in {run_dir}")
    return record


COMMANDS = {"run": command_run, "train": command_train, "eval": command_eval, "tune": command_tune}


def execute(cfg: DictConfig, run_dir: Path) -> RunRecord:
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
