"""Benchmark the simulated scenarios: real-time factor of ``env.step`` and its cost against bare ``mj_step``.

For each scenario, in one run and interleaved (so machine noise hits both alike): ``env.step`` with random actions
for ``--sim-seconds`` of simulated time, then ``mujoco.mj_step`` on the same model for the same number of physics
steps. Each is repeated ``--repeats`` times and the median kept. Pinned to one core.

    python scripts/bench_sim.py [--sim-seconds 60] [--repeats 3] [--out bench_sim.json]

Writes ``{"<scenario>": {"realtime_factor": x, "overhead_vs_mujoco": y, ...}}``.
Targets (issue 2, one core): arm >= 500x real time, cycling >= 50x, overhead <= 1.3.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import statistics
import time
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

import fesrl  # noqa: F401
from fesrl.envs import ENV_IDS

TARGET_REALTIME = {"vertical": 500.0, "horizontal": 500.0, "cycling": 50.0}
TARGET_OVERHEAD = 1.3


def time_env(env: gym.Env, n_steps: int, rng: np.random.Generator) -> float:
    """Wall seconds for ``n_steps`` env steps with random actions (resets excluded)."""
    env.reset(seed=0)
    actions = rng.uniform(0.0, 1.0, size=(n_steps, *env.action_space.shape)).astype(np.float32)
    elapsed = 0.0
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            elapsed += time.perf_counter() - start
            env.reset()
            start = time.perf_counter()
    return elapsed + time.perf_counter() - start


def time_mujoco(env: gym.Env, n_physics_steps: int, steps_per_call: int) -> float:
    """Wall seconds for the same physics steps with bare ``mj_step`` (same call granularity as the env), from the
    env's own reset state (a closed-chain model started off its constraints would cost more) and a constant drive."""
    env.reset(seed=0)
    plant = env.unwrapped.plant
    model, data = plant.model, copy.copy(plant.data)
    data.ctrl[:] = 0.05
    start = time.perf_counter()
    for _ in range(n_physics_steps // steps_per_call):
        mujoco.mj_step(model, data, nstep=steps_per_call)
    return time.perf_counter() - start


def bench(scenario: str, sim_seconds: float, repeats: int) -> dict[str, float]:
    env = gym.make(ENV_IDS[scenario], episode_s=90.0)
    dt = env.unwrapped.dt
    model = env.unwrapped.plant.model
    n_steps = round(sim_seconds / dt)
    physics_per_step = round(dt / model.opt.timestep)
    rng = np.random.default_rng(0)
    env_times, mj_times = [], []
    time_env(env, min(n_steps, 50), rng)  # warm up
    for _ in range(repeats):
        env_times.append(time_env(env, n_steps, rng))
        mj_times.append(time_mujoco(env, n_steps * physics_per_step, physics_per_step))
    env_s, mj_s = statistics.median(env_times), statistics.median(mj_times)
    return {
        "realtime_factor": sim_seconds / env_s,
        "overhead_vs_mujoco": env_s / mj_s,
        "mujoco_realtime_factor": sim_seconds / mj_s,
        "timestep_s": model.opt.timestep,
        "control_period_s": dt,
        "target_realtime_factor": TARGET_REALTIME[scenario],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-seconds", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scenarios", nargs="+", default=list(ENV_IDS))
    parser.add_argument("--out", type=Path, default=Path("bench_sim.json"))
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    results = {scenario: bench(scenario, args.sim_seconds, args.repeats) for scenario in args.scenarios}
    print(f"{'scenario':<12}{'realtime x':>12}{'target':>8}{'overhead':>10}{'target':>8}{'bare mj x':>11}")
    for scenario, r in results.items():
        print(
            f"{scenario:<12}{r['realtime_factor']:>12.0f}{r['target_realtime_factor']:>8.0f}"
            f"{r['overhead_vs_mujoco']:>10.2f}{TARGET_OVERHEAD:>8.1f}{r['mujoco_realtime_factor']:>11.0f}"
        )
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
