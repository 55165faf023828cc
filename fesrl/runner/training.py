"""The SAC training loop: episodes logged to MCAP, learning phases, checkpoints and the training log."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig
from tqdm import tqdm

from fesrl.envs.fes_env import FesEnv
from fesrl.logging.run_record import RunRecord, TrainingLog, read_record, write_record
from fesrl.runner.build import build_env, env_kwargs, envs_across_persons, load_sac, new_sac
from fesrl.runner.episodes import logged_episode, run_metadata
from fesrl.termination import deferred


def train_sac(cfg: DictConfig, run_dir: Path) -> RunRecord:
    """Train SAC in ``run_dir``: every episode logged to MCAP, ``checkpoints/latest.pt`` written atomically.

    With ``resume=<run dir>`` (then ``run_dir`` is that directory) training continues from its last checkpoint.
    """
    import torch

    torch.set_num_threads(1)
    env = build_env(cfg)
    history: list[dict[str, float]] = []
    if cfg.resume is not None:
        agent = load_sac(run_dir / "checkpoints" / "latest.pt", env)
        previous = read_record(run_dir).train
        history = [] if previous is None else previous.history[: agent.episodes_done]
        if agent.episodes_done >= int(cfg.controller.train.episodes):  # fesrl run: evaluates again
            done, wanted = agent.episodes_done, cfg.controller.train.episodes
            message = f"training already complete ({done} episode(s), controller.train.episodes={wanted})"
            print(f"fesrl: resume={run_dir}: {message}; evaluating only", file=sys.stderr)
    else:
        agent = new_sac(cfg, env)
    started = time.perf_counter()
    across = envs_across_persons(cfg, env_kwargs(cfg), str(cfg.scenario.name))
    train_loop(cfg, env, agent, run_dir, int(cfg.controller.train.episodes), history, env_for_episode=across)
    record = write_training_log(run_dir, cfg, history)
    assert record.train is not None
    record.train.wall_s = time.perf_counter() - started
    write_record(run_dir, record)
    return record


def train_episode_seed(seed: int, episode: int) -> int:
    """Seed of training episode ``episode``: a resumed run draws the same trajectories as an uninterrupted one."""
    return seed * 1_000_003 + episode


def train_loop(
    cfg: DictConfig,
    env: FesEnv,
    agent: Any,
    run_dir: Path,
    episodes: int,
    history: list[dict[str, float]],
    *,
    phase: str = "train",
    on_checkpoint: Callable[[], None] | None = None,
    after_episode: Callable[[], None] | None = None,
    checkpoint_every: int | None = None,
    env_for_episode: Callable[[int], FesEnv] | None = None,
) -> None:
    """Train ``agent`` on ``env`` until it has done ``episodes`` episodes, appending rows to ``history``.

    Each episode is logged to ``episodes/<phase>_<n>.mcap``; ``after_episode()`` runs before its learning phase
    (hardware: stop stimulating while the agent learns). Every ``controller.train.checkpoint_every`` episodes (and at
    the end; ``checkpoint_every`` overrides it) ``checkpoints/latest.pt`` and the training log are written, or
    ``on_checkpoint()`` is called instead. ``env_for_episode(n)``, if given, is episode ``n``'s env instead of ``env``
    (training across persons: ``fesrl.runner.build.envs_across_persons``).
    """
    every = int(cfg.controller.train.checkpoint_every if checkpoint_every is None else checkpoint_every)
    # disable=None: tqdm turns itself off when stderr is not a terminal (a pipe, a log file, a batch job)
    bar = tqdm(range(agent.episodes_done, episodes), desc=phase, disable=None if cfg.progress else True, leave=False)
    for episode in bar:
        episode_start = time.perf_counter()
        episode_env = env if env_for_episode is None else env_for_episode(episode)
        result = logged_episode(
            episode_env, agent, run_dir / "episodes" / f"{phase}_{episode:04d}.mcap",
            run_metadata(cfg, phase=phase, episode=str(episode)),
            seed=train_episode_seed(int(cfg.seed), episode), explore=True,
        )  # fmt: skip
        if after_episode is not None:
            after_episode()
        if episode_env is not env:
            episode_env.close()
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


def write_training_log(run_dir: Path, cfg: DictConfig, history: list[dict[str, float]]) -> RunRecord:
    """Training curves to ``metrics.json``, ``training.csv`` and ``figures/training.png``."""
    from fesrl.eval.plots import training_figure

    record = RunRecord("train", cfg.scenario.name, cfg.controller.name, int(cfg.seed), train=TrainingLog(history))
    write_record(run_dir, record)
    if history:
        keys = sorted({k for row in history for k in row})
        lines = [",".join(keys)] + [",".join(str(row.get(k, "")) for k in keys) for row in history]
        (run_dir / "training.csv").write_text("\n".join(lines) + "\n")
        training_figure(
            run_dir / "figures" / "training.png", history, unit="deg" if cfg.scenario.name != "cycling" else "RPM"
        )
    return record
