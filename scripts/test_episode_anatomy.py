"""Where a test's error lies, and how rested the muscles were when it started: one row per run and test episode.

For each run directory (or a sweep or population directory holding them) and each ``episodes/eval_<test>.mcap``:
the RMSE (deg); the share of the squared error within ``--window-s`` s after a target step (its transient, from
the end of the hold before it; the first ``--window-s`` s of the episode included) and the share of time that is;
the RMSE outside those windows; the lowest muscle fitness at the episode's first and last step (1 = rested; the
stimulated muscles are the tired ones). Then, per role (the run directory's name, e.g. a population evaluation's
``sac_gru_across``), the medians.

    python scripts/test_episode_anatomy.py outputs/population_device32 [--tests square_70_20] [--out anatomy.json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import sys
from pathlib import Path

import numpy as np

from fesrl.eval.metrics import hold_segments, target_steps
from fesrl.logging.mcap_read import read_episode


def step_windows(time_s: np.ndarray, target: np.ndarray, window_s: float) -> np.ndarray:
    """True from the last sample of the hold before each target step (``fesrl.eval.metrics.target_steps``) until
    ``window_s`` s after the step reaches its level, and in the first ``window_s`` s."""
    holds = hold_segments(target)
    hold_before = {start: previous_stop - 1 for (_, previous_stop), (start, _) in itertools.pairwise(holds)}
    inside = time_s - time_s[0] < window_s
    for step in target_steps(target):
        begin = time_s[hold_before.get(step.start, step.start)]
        inside |= (time_s >= begin) & (time_s - time_s[step.start] < window_s)
    return inside


def anatomy(time_s: np.ndarray, target: np.ndarray, angle: np.ndarray, window_s: float) -> dict[str, float]:
    """RMSE (deg), the share of squared error and of time within ``window_s`` of a step, the RMSE elsewhere (NaN
    when every step is near one)."""
    squared = (np.asarray(angle, float) - np.asarray(target, float)) ** 2
    near = step_windows(np.asarray(time_s, float), np.asarray(target, float), window_s)
    total = float(squared.sum())
    return {
        "rmse": float(np.sqrt(squared.mean())),
        "error_share_near_steps": float(squared[near].sum() / total) if total > 0 else 0.0,
        "time_share_near_steps": float(near.mean()),
        "rmse_elsewhere": float(np.sqrt(squared[~near].mean())) if (~near).any() else float("nan"),
    }


def run_dirs(paths: list[Path]) -> list[Path]:
    """Every run directory (one with ``metrics.json`` and ``episodes/``) under ``paths``, sorted."""
    found = set()
    for path in paths:
        if not path.exists():
            sys.exit(f"test_episode_anatomy: {path} does not exist")
        found |= {m.parent for m in path.rglob("metrics.json") if (m.parent / "episodes").is_dir()}
    return sorted(found)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("paths", nargs="+", type=Path)
    parser.add_argument("--tests", nargs="*", default=None, help="test trajectory names (default: every eval_*)")
    parser.add_argument("--window-s", type=float, default=3.0)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    rows = []
    for run in run_dirs(args.paths):
        for path in sorted((run / "episodes").glob("eval_*.mcap")):
            test = path.stem.removeprefix("eval_")
            if args.tests and test not in args.tests:
                continue
            episode = read_episode(path)
            angle = next(iter(episode.measured.values()))
            row = {"run": str(run), "role": run.name, "test": test,
                   **anatomy(episode.time_s, episode.target, angle, args.window_s),
                   "fitness_start": float(episode.fitness[0].min()), "fitness_end": float(episode.fitness[-1].min())}
            rows.append(row)
    if not rows:
        sys.exit("test_episode_anatomy: no episodes/eval_*.mcap under " + ", ".join(map(str, args.paths)))
    columns = ("rmse", "error_share_near_steps", "time_share_near_steps", "rmse_elsewhere", "fitness_start",
               "fitness_end")  # fmt: skip
    header = f"{'run':<48} {'test':<14}" + "".join(f" {c[:14]:>14}" for c in columns)
    print(header)
    for row in rows:
        name = "/".join(Path(row["run"]).parts[-2:])
        print(f"{name:<48} {row['test']:<14}" + "".join(f" {row[c]:>14.3f}" for c in columns))
    medians = {}
    for role, test in sorted({(r["role"], r["test"]) for r in rows}):
        group = [r for r in rows if r["role"] == role and r["test"] == test]
        medians[f"{role}/{test}"] = {c: statistics.median(r[c] for r in group) for c in columns} | {"n": len(group)}
    print(f"\nmedians per role (window {args.window_s:g} s)")
    for key, m in medians.items():
        print(f"{key:<48} n={m['n']:<3}" + "".join(f" {m[c]:>14.3f}" for c in columns))
    if args.out is not None:
        args.out.write_text(json.dumps({"window_s": args.window_s, "rows": rows, "medians": medians}, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
