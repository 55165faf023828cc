"""Benchmark the simulated scenarios: real-time factor of ``env.step`` and its cost against bare ``mj_step``.

For each scenario, in one run and finely interleaved (this machine is shared and its speed drifts by 2x within
seconds): ``--repeats`` pairs of (``env.step`` with random actions for ``--sim-seconds`` of simulated time, then
``mujoco.mj_step`` on the same model for the same physics steps). The real-time factor is the median over pairs;
the overhead is the median of the per-pair ratios, so a slow spell hits both halves of a pair alike. Pinned to one
core.

    python scripts/bench_sim.py [--sim-seconds 5] [--repeats 15] [--devices ideal rehastim1] [--out bench_sim.json]

Each scenario runs with each device model of ``--devices`` (``stimulator.device``; ``ideal``, the simulated
scenarios' default, is the identity, the others add the device model's pulses and strength-duration mapping), all
with the plant's 20 ms activation spans. Writes ``{"<scenario>/<device>": {"realtime_factor": x,
"overhead_vs_mujoco": y, ...}}``. Targets (one core): arm >= 500x real time, cycling >= 50x, overhead <= 1.25.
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
TARGET_OVERHEAD = 1.25


def random_actions(env: gym.Env, n_steps: int, rng: np.random.Generator) -> np.ndarray:
    """``n_steps`` uniform random actions, float32."""
    return rng.uniform(0.0, 1.0, size=(n_steps, *env.action_space.shape)).astype(np.float32)


def record_controls(env: gym.Env, actions: np.ndarray) -> np.ndarray:
    """The muscle controls the env sends to MuJoCo for ``actions`` from ``reset(seed=0)`` (untimed pass)."""
    env.reset(seed=0)
    controls = []
    for action in actions:
        env.step(action)
        controls.append(env.unwrapped.plant.data.ctrl.copy())
    return np.asarray(controls)


def time_env(env: gym.Env, actions: np.ndarray) -> float:
    """Wall seconds for one env step per action from ``reset(seed=0)`` (the reset is not timed)."""
    env.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        env.step(action)
    return time.perf_counter() - start


def time_mujoco(env: gym.Env, controls: np.ndarray, steps_per_call: int) -> float:
    """Wall seconds for the same physics with bare ``mj_step``: same reset state, same controls, same call
    granularity, so both do the same MuJoCo work (joint limits and constraints active at the same moments)."""
    env.reset(seed=0)
    plant = env.unwrapped.plant
    model, data = plant.model, copy.copy(plant.data)
    start = time.perf_counter()
    for ctrl in controls:
        data.ctrl[:] = ctrl
        mujoco.mj_step(model, data, nstep=steps_per_call)
    return time.perf_counter() - start


def bench(scenario: str, sim_seconds: float, repeats: int, device: str = "ideal") -> dict[str, float]:
    env = gym.make(ENV_IDS[scenario], episode_s=max(90.0, sim_seconds + 1.0), device=device)
    dt = env.unwrapped.dt
    model = env.unwrapped.plant.model
    n_steps = round(sim_seconds / dt)
    physics_per_step = round(dt / model.opt.timestep)
    actions = random_actions(env, n_steps, np.random.default_rng(0))
    controls = record_controls(env, actions)  # also warms up
    env_times, mj_times = [], []
    for _ in range(repeats):
        env_times.append(time_env(env, actions))
        mj_times.append(time_mujoco(env, controls, physics_per_step))
    env_s, mj_s = statistics.median(env_times), statistics.median(mj_times)
    return {
        "realtime_factor": sim_seconds / env_s,
        "overhead_vs_mujoco": statistics.median(e / m for e, m in zip(env_times, mj_times, strict=True)),
        "mujoco_realtime_factor": sim_seconds / mj_s,
        "timestep_s": model.opt.timestep,
        "control_period_s": dt,
        "target_realtime_factor": TARGET_REALTIME[scenario],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-seconds", type=float, default=5.0)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--scenarios", nargs="+", default=list(ENV_IDS))
    parser.add_argument("--devices", nargs="+", default=["ideal", "rehastim1"])
    parser.add_argument("--out", type=Path, default=Path("bench_sim.json"))
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    results = {f"{scenario}/{device}": bench(scenario, args.sim_seconds, args.repeats, device)
               for scenario in args.scenarios for device in args.devices}  # fmt: skip
    print(f"{'scenario/device':<22}{'realtime x':>12}{'target':>8}{'overhead':>10}{'target':>8}{'bare mj x':>11}")
    for scenario, r in results.items():
        print(
            f"{scenario:<22}{r['realtime_factor']:>12.0f}{r['target_realtime_factor']:>8.0f}"
            f"{r['overhead_vs_mujoco']:>10.2f}{TARGET_OVERHEAD:>8.2f}{r['mujoco_realtime_factor']:>11.0f}"
        )
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
