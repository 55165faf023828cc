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
from fesrl.logging.run_record import RunRecord, write_record
from fesrl.runner.build import build_env
from fesrl.runner.checks import check
from fesrl.runner.controllers import controller_kind
from fesrl.runner.evaluation import compare_figures, evaluate, results_table
from fesrl.runner.tune_run import tune


def command_eval(cfg: DictConfig, run_dir: Path) -> RunRecord:
    """Evaluate the config's controller on the test trajectories."""
    env = build_env(cfg)
    controller = controller_kind(cfg).build(cfg, env)
    results = evaluate(cfg, controller, run_dir, env)
    record = RunRecord("eval", cfg.scenario.name, cfg.controller.name, int(cfg.seed), eval=results)
    write_record(run_dir, record)
    print(results_table(results, cfg.controller.name, cfg.scenario.name))
    return record


def command_tune(cfg: DictConfig, run_dir: Path) -> RunRecord:
    """CMA-ES over the PID gains; writes ``pid_gains.yaml`` and ``metrics.json``."""
    if controller_kind(cfg).learns:
        raise ConfigError(f"tune works on controller=pid, not controller={cfg.controller.name}")
    return tune(cfg, run_dir)


def command_train(cfg: DictConfig, run_dir: Path) -> RunRecord:
    """Prepare the controller: train SAC (``controller=sac_gru|sac_mlp``) or tune the PID (``controller=pid``)."""
    return controller_kind(cfg).prepare(cfg, run_dir)


def command_run(cfg: DictConfig, run_dir: Path) -> RunRecord:
    """The main job: prepare the controller (tune or train), evaluate it, print the results table."""
    started = time.perf_counter()
    kind = controller_kind(cfg)
    prepared = kind.prepare(cfg, run_dir)
    env = build_env(cfg)
    controller = kind.trained(run_dir, env, cfg.scenario.name)
    results = evaluate(cfg, controller, run_dir, env)
    record = replace(prepared, command="run", eval=results)
    if kind.learns:  # compare with the shipped PID on the same trajectories, same run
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
