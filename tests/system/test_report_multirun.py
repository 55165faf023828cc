"""Tiny sweeps through the launcher plugins, then ``fesrl report`` on them: the whole comparison path, in seconds."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fesrl.eval.report import fmt_mean_std

from .test_cli import fesrl

# Overrides that fit both controllers (`++` adds a key the other controller's config lacks): SAC trains 2 episodes of
# 4 s with 5 updates each; the PID tunes with 3 CMA-ES evaluations of one 4 s episode; both evaluate on a 4 s CSV.
TINY = [
    "progress=false", "++controller.train.episodes=2", "++scenario.env.episode_s=4",
    "++controller.agent.updates_per_episode=5", "++controller.agent.batch_size=16",
    "++controller.agent.hidden_sizes=[16,16]", "++controller.agent.warmup_episodes=1",
    "++controller.tune.evaluations=3", "++controller.tune.episodes_per_evaluation=1", "++controller.tune.episode_s=4",
    "++controller.tune.workers=2",  # the default: inside a joblib worker tuning must fall back to in-process
]  # fmt: skip


@pytest.fixture
def short_csv(tmp_path: Path) -> Path:
    path = tmp_path / "short.csv"
    path.write_text("time_s,target\n0,40\n2,60\n4,60\n")
    return path


def rmse_values(sweep: Path, controller: str, key: str = "eval") -> list[float]:
    runs = sorted(sweep.glob(f"*_vertical_{controller}_seed*/metrics.json"))
    return [json.loads(p.read_text())[key]["short"]["rmse"] for p in runs]


@pytest.mark.slow
def test_joblib_sweep_of_two_controllers_and_two_seeds_then_report(tmp_path: Path, short_csv: Path) -> None:
    sweep = tmp_path / "sweep"
    result = fesrl(
        "run", "-m", "controller=sac_gru,pid", "seed=0,1", "hydra/launcher=joblib", f"task.trajectory={short_csv}",
        *TINY, f"hydra.sweep.dir={sweep}", cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    assert "Joblib.Parallel(n_jobs=2" in result.stdout + result.stderr  # our launcher config, not the plugin's -1
    assert "deprecated" not in result.stderr
    jobs = sorted(p.name for p in sweep.iterdir() if p.is_dir())
    assert jobs == ["0_vertical_sac_gru_seed0", "1_vertical_sac_gru_seed1", "2_vertical_pid_seed0",
                    "3_vertical_pid_seed1"]  # fmt: skip
    assert (sweep / "0_vertical_sac_gru_seed0" / "figures" / "compare_short.svg").is_file()  # RL vs PID, one run

    out = tmp_path / "report"
    result = fesrl("report", str(sweep), "--out", str(out), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    text = (out / "report.md").read_text()
    sac, shipped, tuned = rmse_values(sweep, "sac_gru"), rmse_values(sweep, "sac_gru", "baseline_pid"), rmse_values(
        sweep, "pid")  # fmt: skip
    assert len(sac) == len(shipped) == len(tuned) == 2
    assert "| sac_gru (n=2) | pid (shipped) (n=2) | pid (tuned) (n=2) |" in text
    row = next(line for line in text.splitlines() if line.startswith("| RMSE (deg) |"))
    assert row == "| RMSE (deg) | " + " | ".join(fmt_mean_std(v, with_n=False) for v in (sac, shipped, tuned)) + " |"
    for pid in ("pid (shipped)", "pid (tuned)"):
        line = next(line for line in text.splitlines() if line.startswith(f"| sac_gru - {pid} | 2 |"))
        assert "n/a" not in line.split("|")[5]  # a paired t p over the 2 seeds
    assert "fesrl run -m controller=sac_gru,pid seed=0,1" in text and "4 jobs" in text
    for name in ("training_vertical", "tracking_vertical_short"):
        assert (out / "figures" / f"{name}.png").stat().st_size > 10_000
        assert (out / "figures" / f"{name}.svg").is_file()

    # A failed job and a mistyped directory are named in the report, not fatal.
    (sweep / "3_vertical_pid_seed1" / "metrics.json").unlink()
    result = fesrl("report", str(sweep), str(tmp_path / "typo"), "--out", str(tmp_path / "again"), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    text = (tmp_path / "again" / "report.md").read_text()
    assert f"- `{sweep / '3_vertical_pid_seed1'}`: no metrics.json" in text
    assert f"- `{tmp_path / 'typo'}`: no such file or directory" in text
    assert "| pid (tuned) (n=1) |" in text and "| sac_gru - pid (tuned) | 1 |" in text


@pytest.mark.slow
def test_submitit_local_sweep_then_report(tmp_path: Path, short_csv: Path) -> None:
    sweep = tmp_path / "sweep"
    result = fesrl(
        "eval", "-m", "controller=pid", "seed=0,1", "hydra/launcher=submitit_local", f"task.trajectory={short_csv}",
        f"hydra.sweep.dir={sweep}", cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    assert (sweep / ".submitit").is_dir()  # the jobs went through submitit's pickled-job path
    metrics = [json.loads(p.read_text()) for p in sorted(sweep.glob("*/metrics.json"))]
    assert [m["seed"] for m in metrics] == [0, 1]
    result = fesrl("report", str(sweep), "--out", str(tmp_path / "report"), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    text = (tmp_path / "report" / "report.md").read_text()
    assert "| pid (shipped) (n=2) |" in text and "## Skipped runs\n\nNone." in text  # .submitit is not a run
    rmse = [m["eval"]["short"]["rmse"] for m in metrics]
    assert f"| RMSE (deg) | {fmt_mean_std(rmse, with_n=False)} |" in text
    assert np.isfinite(rmse).all()
