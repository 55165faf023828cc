"""Tune the PID baselines with CMA-ES and score the tuned gains on each scenario's fixed test trajectories.

For each scenario: ``tune_pid`` on random training episodes (fatigue on), then one episode per test trajectory
(``env.reset(options={"trajectory": name})``). Writes ``<out>/<scenario>_pid.json`` (the controller, loadable with
``PidController.load``), ``<out>/<scenario>_tuning.json`` (gains, fitness, wall time, test RMSEs, the settings and
the full evaluation history) and prints a summary table.

Usage (the commands behind ``fesrl.control.pid.DEFAULT_GAINS``; 2 workers, about 1-2 min per scenario on 2 cores)::

    python scripts/tune_pid_defaults.py --scenarios vertical horizontal   # 150 evals x 4 episodes of 90 s, mixed
    python scripts/tune_pid_defaults.py --scenarios cycling --episode-s 60
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path

from fesrl.control.pid import PidController
from fesrl.control.rollout import run_episode
from fesrl.control.tuning import INITIAL_STATES, tune_pid
from fesrl.envs.scenarios import make_env
from fesrl.envs.trajectories import TEST_TRAJECTORIES


def tune_and_score(
    scenario: str,
    budget: int,
    episodes: int,
    episode_s: float,
    workers: int,
    seed: int,
    initial_state: str,
    out_dir: Path,
) -> dict[str, object]:
    """Tune ``scenario``'s PID, save it into ``out_dir`` and return the report (also saved there)."""
    result = tune_pid(
        scenario,
        env_kwargs={"fatigue": "riener"},
        budget_evaluations=budget,
        episodes_per_eval=episodes,
        episode_s=episode_s,
        workers=workers,
        seed=seed,
        progress=True,
        initial_state=initial_state,  # type: ignore[arg-type]
    )
    env = make_env(scenario, fatigue="riener")
    controller = PidController(scenario, result.gains, dt_s=env.unwrapped.dt)
    test_rmse = {
        name: run_episode(env, controller, options={"trajectory": name}).rmse for name in TEST_TRAJECTORIES[scenario]
    }
    env.close()
    controller.save(out_dir / f"{scenario}_pid.json")
    report: dict[str, object] = {
        "scenario": scenario,
        "unit": controller.task.unit,
        "gains": asdict(result.gains),
        "best_rmse": result.best_rmse,
        "initial_rmse": result.initial_rmse,
        "wall_s": result.wall_s,
        "evaluations": result.evaluations,
        "test_rmse": test_rmse,
        "settings": {
            "budget_evaluations": budget,
            "episodes_per_eval": episodes,
            "episode_s": episode_s,
            "workers": workers,
            "seed": seed,
            "initial_state": initial_state,
            "episode_seeds": list(result.episode_seeds),
            "episode_rested": list(result.episode_rested),
        },
        "history": result.history,
    }
    (out_dir / f"{scenario}_tuning.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenarios", nargs="+", default=["vertical", "horizontal"], choices=sorted(TEST_TRAJECTORIES))
    parser.add_argument("--budget", type=int, default=150, help="fitness evaluations per scenario")
    parser.add_argument("--episodes", type=int, default=4, help="random training episodes per evaluation")
    parser.add_argument("--episode-s", type=float, default=90.0, help="training episode length (s)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--initial-state", default="mixed", choices=INITIAL_STATES, help="how training episodes start")
    parser.add_argument("--out", type=Path, default=Path("outputs/pid_defaults"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    reports = [
        tune_and_score(
            s, args.budget, args.episodes, args.episode_s, args.workers, args.seed, args.initial_state, args.out
        )
        for s in args.scenarios
    ]
    print("\n| scenario | kp | ki | kd | fitness | wall (s) | test RMSE |")
    print("|---|---|---|---|---|---|---|")
    for r in reports:
        g, unit = r["gains"], r["unit"]
        tests = ", ".join(f"{k} {v:.2f} {unit}" for k, v in r["test_rmse"].items())  # type: ignore[union-attr]
        print(
            f"| {r['scenario']} | {g['kp']:.4g} | {g['ki']:.4g} | {g['kd']:.4g} | "  # type: ignore[index]
            f"{r['best_rmse']:.3f} {unit} | {r['wall_s']:.0f} | {tests} |"
        )


if __name__ == "__main__":
    main()
