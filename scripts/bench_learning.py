"""Benchmark SAC learning: episodes and wall seconds to reach the error targets, SAC updates per second, the
learning phase's share of wall time, and the trained agent's ``act`` latency, per scenario and seed.

    python scripts/bench_learning.py --scenarios vertical --seeds 0 [--episodes 100] [--out bench_learning.json]
    python scripts/bench_learning.py --smoke        # a few tiny episodes: checks the pipeline, not the targets
    python scripts/bench_learning.py --from-runs outputs/comparison   # the same table from finished SAC runs

Each run is ``fesrl train`` (the same code path, composed config) into ``--runs-dir``. "Reached" means the mean
episodic tracking error (mean |error| of a training episode, rolling mean over ``--window`` episodes) first at or
below the target: 5 deg for the arm, 10 RPM for cycling (issue 4).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_module
from omegaconf import DictConfig

from fesrl.experiment import execute
from fesrl.logging.run_record import read_record
from fesrl.runner.build import build_env

TARGET_ERROR = {"vertical": 5.0, "horizontal": 5.0, "cycling": 10.0}
TARGET_ACT_US = 1000.0
"""A paper-sized agent's ``act`` (GRU step + actor, with exploration) must take under 1 ms."""
SMOKE_OVERRIDES = [
    "controller.train.episodes=3", "scenario.env.episode_s=5", "controller.agent.updates_per_episode=20",
    "controller.agent.batch_size=32", "controller.agent.hidden_sizes=[32,32]",
]  # fmt: skip


def first_reached(errors: list[float], target: float, window: int) -> int | None:
    """Index of the first episode whose rolling-mean error (over ``window`` episodes) is <= ``target``."""
    for i in range(len(errors)):
        if np.mean(errors[max(0, i - window + 1) : i + 1]) <= target and i + 1 >= min(window, len(errors)):
            return i
    return None


def act_latency_us(run_dir: Path, cfg: DictConfig, calls: int = 2000) -> float:
    """Median wall time of one ``act`` (GRU step + actor, no exploration) of the trained agent, in us."""
    import torch

    from fesrl.control.sac_gru import SACGRUAgent

    torch.set_num_threads(1)
    env = build_env(cfg)  # the run's own env: its task must match the checkpoint's
    agent = SACGRUAgent.load(run_dir / "checkpoints" / "latest.pt", env.task, len(env.channel_names))
    obs, _ = env.reset(seed=0)
    agent.reset(obs)
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        agent.act(obs)
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e6)


def paper_agent_act_us(calls: int = 2000) -> float:
    """Median wall time of one exploring ``act`` of an untrained paper-sized agent (GRU(20), 256x256 actor) on the
    vertical arm, in us: the latency the real-time loop budgets for (``TARGET_ACT_US``)."""
    import torch

    from fesrl.control.sac_gru import SACGRUAgent
    from fesrl.control.sac_gru_config import SACGRUConfig
    from fesrl.envs.tasks import arm_task

    torch.set_num_threads(1)
    agent = SACGRUAgent(arm_task("vertical"), 1, SACGRUConfig())
    obs = np.array([40.0, 0.0, 70.0], dtype=np.float32)
    agent.reset(obs)
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        agent.act(obs, explore=True)
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e6)


def bench(scenario: str, seed: int, overrides: list[str], runs_dir: Path, window: int) -> dict[str, float | None]:
    run_dir = runs_dir / f"{scenario}_seed{seed}"
    with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
        cfg = compose("config", [f"scenario={scenario}", f"seed={seed}", "controller=sac_gru", "command=train",
                                 "progress=false", *overrides])  # fmt: skip
    started = time.perf_counter()
    record = execute(cfg, run_dir)
    assert record.train is not None
    return summarise(record.train.history, scenario, time.perf_counter() - started, window, run_dir, cfg)


def summarise(
    history: list[dict[str, float]], scenario: str, wall: float, window: int, run_dir: Path, cfg: DictConfig
) -> dict[str, float | None]:
    """The benchmark's numbers from one run's training history (``metrics.json``) and its checkpoint."""
    errors = [row["mean_abs_error"] for row in history]
    reached = first_reached(errors, TARGET_ERROR[scenario], window)
    elapsed = np.cumsum([row["wall_s"] for row in history])
    learn_s = sum(row.get("perf/learn_s", 0.0) for row in history)
    rates = [row["perf/sac_updates_per_s"] for row in history if "perf/sac_updates_per_s" in row]
    return {
        "episodes": len(history),
        "final_error": float(np.mean(errors[-window:])),
        "target_error": TARGET_ERROR[scenario],
        "episodes_to_target": None if reached is None else reached + 1,
        "wall_s_to_target": None if reached is None else float(elapsed[reached]),
        "wall_s": wall,
        "sac_updates_per_s": float(np.median(rates)) if rates else None,
        "learning_share": learn_s / wall,
        "act_latency_us": act_latency_us(run_dir, cfg),
    }


def from_runs(roots: list[Path], window: int) -> dict[str, dict[str, dict[str, float | None]]]:
    """The table from finished ``fesrl run``/``train`` directories (searched recursively) of SAC controllers."""
    from omegaconf import OmegaConf

    results: dict[str, dict[str, dict[str, float | None]]] = {}
    for path in sorted(p for root in roots for p in root.rglob("metrics.json")):
        record = read_record(path.parent)
        train = record.train
        if record.controller not in ("sac_gru", "sac_mlp") or train is None:
            continue
        cfg = OmegaConf.load(path.parent / "config.yaml")
        assert isinstance(cfg, DictConfig)
        wall = train.wall_s or sum(row["wall_s"] for row in train.history)
        row = summarise(train.history, record.scenario, wall, window, path.parent, cfg)
        results.setdefault(record.scenario, {})[str(record.seed)] = {**row, "run_dir": str(path.parent)}
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=["vertical"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--window", type=int, default=5)
    parser.add_argument("--smoke", action="store_true", help="tiny config: checks the pipeline only")
    parser.add_argument("--runs-dir", type=Path, default=Path("outputs/bench_learning"))
    parser.add_argument("--out", type=Path, default=Path("bench_learning.json"))
    parser.add_argument("--from-runs", nargs="+", type=Path, help="summarise finished run/multirun directories")
    parser.add_argument("overrides", nargs="*", help="extra Hydra overrides, e.g. controller.agent.lr=1e-3")
    args = parser.parse_args()
    overrides = SMOKE_OVERRIDES if args.smoke else [f"controller.train.episodes={args.episodes}"]
    overrides = [*overrides, *args.overrides]
    if args.from_runs:
        results = from_runs(args.from_runs, args.window)
        overrides = [f"from runs: {', '.join(map(str, args.from_runs))}"]
    else:
        results = {
            scenario: {str(seed): bench(scenario, seed, overrides, args.runs_dir, args.window) for seed in args.seeds}
            for scenario in args.scenarios
        }
    print(f"{'scenario':<11}{'seed':>5}{'episodes':>9}{'final err':>10}{'target':>7}{'ep to tgt':>10}"
          f"{'s to tgt':>9}{'upd/s':>7}{'learn %':>8}{'act us':>8}")  # fmt: skip
    for scenario, seeds in results.items():
        for seed, r in seeds.items():
            to_ep = "-" if r["episodes_to_target"] is None else str(r["episodes_to_target"])
            to_s = "-" if r["wall_s_to_target"] is None else f"{r['wall_s_to_target']:.0f}"
            rate = "-" if r["sac_updates_per_s"] is None else f"{r['sac_updates_per_s']:.0f}"
            share, act = 100 * r["learning_share"], r["act_latency_us"]
            print(f"{scenario:<11}{seed:>5}{r['episodes']:>9}{r['final_error']:>10.2f}{r['target_error']:>7.1f}"
                  f"{to_ep:>10}{to_s:>9}{rate:>7}{share:>7.0f}%{act:>8.0f}")  # fmt: skip
    paper_act = paper_agent_act_us()
    verdict = "met" if paper_act < TARGET_ACT_US else "NOT met"
    print(f"paper-sized agent act: {paper_act:.0f} us (target < {TARGET_ACT_US:.0f} us: {verdict})")
    payload = {"overrides": overrides, "results": results, "paper_agent_act_us": paper_act}
    args.out.write_text(json.dumps(payload, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
