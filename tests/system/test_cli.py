"""The installed ``fesrl`` command, run for real on small configs; logs read back with the package's reader."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from fesrl.logging.mcap_read import read_episode

FESRL = shutil.which("fesrl") or str(Path(sys.executable).with_name("fesrl"))


def fesrl(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([FESRL, *args], cwd=cwd, capture_output=True, text=True, timeout=300)


@pytest.fixture
def short_csv(tmp_path: Path) -> Path:
    path = tmp_path / "short.csv"
    path.write_text("time_s,target\n0,40\n2,60\n4,60\n")
    return path


def test_eval_writes_config_metrics_mcap_and_figure(tmp_path: Path, short_csv: Path) -> None:
    run_dir = tmp_path / "run"
    result = fesrl("eval", "controller=pid", f"task.trajectory={short_csv}", f"hydra.run.dir={run_dir}", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "RMSE" in result.stdout
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert set(metrics["eval"]) == {"short"}
    assert metrics["eval"]["short"]["rmse"] > 0
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert config["scenario"]["name"] == "vertical" and config["command"] == "eval"
    episode = read_episode(run_dir / "episodes" / "eval_short.mcap")
    assert episode.complete and len(episode.time_s) == 40
    assert episode.metadata["scenario"] == "vertical" and episode.metadata["controller"] == "pid"
    rmse = float(np.sqrt(np.mean((episode.measured["elbow_angle_deg"] - episode.target) ** 2)))
    assert rmse == pytest.approx(metrics["eval"]["short"]["rmse"], rel=1e-5)
    assert np.all(episode.applied >= 0) and np.all(episode.applied <= 1)
    assert (run_dir / "figures" / "eval_short.png").stat().st_size > 10_000


@pytest.mark.slow
def test_paper_exact_cycling_pid_eval_has_de_sousas_gains_and_a_muscle_pattern_figure(tmp_path: Path) -> None:
    csv = tmp_path / "cadence.csv"
    csv.write_text("time_s,target\n0,35\n6,35\n")
    run_dir = tmp_path / "run"
    result = fesrl("eval", "controller=pid", "scenario=cycling", "profile=paper_exact", f"task.trajectory={csv}",
                   f"hydra.run.dir={run_dir}", "progress=false", cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert config["controller"]["shipped_gains"] == {"kp": 0.10472, "ki": 0.047124, "kd": 0.0}
    assert (run_dir / "figures" / "muscle_pattern_cadence.png").stat().st_size > 10_000
    assert (run_dir / "figures" / "muscle_pattern_cadence.svg").is_file()


@pytest.mark.slow
def test_tune_then_eval_with_the_tuned_gains_file(tmp_path: Path, short_csv: Path) -> None:
    tune_dir = tmp_path / "tune"
    result = fesrl(
        "tune", "controller=pid", "controller.tune.evaluations=4", "controller.tune.episodes_per_evaluation=1",
        "controller.tune.episode_s=5", "controller.tune.workers=1", "progress=false", f"hydra.run.dir={tune_dir}",
        cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    gains_file = tune_dir / "pid_gains.yaml"
    assert gains_file.is_file()
    assert json.loads((tune_dir / "metrics.json").read_text())["tune"]["evaluations"] >= 4
    assert not (tmp_path / "outcmaes").exists()
    # The logged replays of the tuning episodes reproduce the tuned fitness exactly (mean RMSE over them).
    replays = [read_episode(p) for p in sorted((tune_dir / "episodes").glob("tune_best_*.mcap"))]
    assert len(replays) == 1 and replays[0].metadata["phase"] == "tune"
    replay_rmse = [float(np.sqrt(np.mean((e.measured["elbow_angle_deg"] - e.target) ** 2))) for e in replays]
    best_rmse = json.loads((tune_dir / "metrics.json").read_text())["tune"]["best_rmse"]
    assert np.mean(replay_rmse) == pytest.approx(best_rmse, rel=1e-6)
    eval_dir = tmp_path / "eval"
    result = fesrl(
        "eval", "controller=pid", f"controller.gains={gains_file}", f"task.trajectory={short_csv}",
        f"hydra.run.dir={eval_dir}",
        cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert (eval_dir / "metrics.json").is_file()


@pytest.mark.slow
def test_a_pid_tuned_with_a_target_lead_keeps_it_in_its_gains_file(tmp_path: Path, short_csv: Path) -> None:
    preview, tune_dir = "scenario.env.target_preview_s=[0.3,0.8]", tmp_path / "tune"
    result = fesrl(
        "tune", "controller=pid", preview, "controller.target_lead_s=0.3", "controller.tune.evaluations=2",
        "controller.tune.episodes_per_evaluation=1", "controller.tune.episode_s=5", "controller.tune.workers=1",
        "progress=false", f"hydra.run.dir={tune_dir}", cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    gains = tune_dir / "pid_gains.yaml"
    assert json.loads(gains.read_text())["config"]["target_lead_steps"] == 3
    eval_dir = tmp_path / "eval"
    result = fesrl("eval", "controller=pid", f"controller.gains={gains}", preview, f"task.trajectory={short_csv}",
                   f"hydra.run.dir={eval_dir}", cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0 and (eval_dir / "metrics.json").is_file(), result.stderr
    result = fesrl("eval", "controller=pid", f"controller.gains={gains}", f"task.trajectory={short_csv}", cwd=tmp_path)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1, result.stderr
    assert "leads the target by 3 control period(s): set scenario.env.target_preview_s to include it" in lines[0]


@pytest.mark.slow
def test_multirun_sweeps_seeds(tmp_path: Path, short_csv: Path) -> None:
    sweep = tmp_path / "sweep"
    result = fesrl(
        "eval", "-m", "controller=pid", "seed=0,1", f"task.trajectory={short_csv}", f"hydra.sweep.dir={sweep}",
        cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    runs = sorted(p.parent for p in sweep.glob("*/metrics.json"))
    assert len(runs) == 2
    assert {json.loads((r / "metrics.json").read_text())["seed"] for r in runs} == {0, 1}


def test_cfg_job_prints_the_config(tmp_path: Path) -> None:
    result = fesrl("eval", "scenario=horizontal", "--cfg", "job", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "name: horizontal" in result.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["controller=nosuch"], "unknown controller option 'nosuch'; choose one of: pid, sac_gru, sac_mlp"),
        (["scenario=moon"], "unknown scenario option 'moon'; choose one of: cycling, horizontal, real, vertical"),
        (["seed=abc"], "Error merging override seed=abc: Value 'abc' of type 'str' could not be converted to Integer"),
        (["stimulator.max_intensity=1.5"], "stimulator.max_intensity=1.5 must be <= 1.0"),
        (["controller=pid", "controller.shipped_gains.kp=-0.1"], "controller.shipped_gains.kp=-0.1 must be >= 0"),
        (["controller=pid", "controller.tune.evaluations=0"], "controller.tune.evaluations=0 must be >= 1"),
        (["controller=pid", "controller.gains=missing.yaml"], "controller.gains=missing.yaml: no such file"),
        (["controller.train.episodes=0"], "controller.train.episodes=0 must be >= 1"),
        (["controller.agent.gamma=1.5"], "controller.agent"),
        (["controller.shipped_gains.kp=1"], "controller.shipped_gains"),  # a PID setting under controller=sac_gru
        (["controller=pid", "task.trajectory=nofile.csv"], "task.trajectory=nofile.csv: no such file"),
        (["controller=pid", "person.fatigue.model=sleepy"], "fatigue.model='sleepy' is not one of"),
        (["controller=pid", "scenario.env.control_period_s=0.003"],
         "scenario.env.control_period_s=0.003 must be a whole multiple of the physics step (0.002 s)"),
        (["controller=pid", "scenario.env.control_period_s=0.0001"],
         "scenario.env.control_period_s=0.0001 must be a whole multiple of the physics step"),
        (["controller=pid", "scenario=cycling", "scenario.env.control_period_s=0.051"],
         "scenario.env.control_period_s=0.051 must be a whole multiple"),
        (["progress=maybe"], "progress='maybe' must be true or false"),
        (["progress=1"], "progress=1 must be true or false"),
        (["controller=pid", "scenario.env.control_period_s=1.5"], "scenario.env.control_period_s=1.5 must be <= 1.0"),
        (["controller=pid", "scenario.env.target_preview_s=[0.25]"],
         "scenario.env.target_preview_s=[0.25]: 0.25 s is not a whole number of control periods (0.1 s)"),
        (["controller=pid", "controller.target_lead_s=0.3"],
         "controller.target_lead_s=0.3 must be one of scenario.env.target_preview_s=[]"),
        (["scenario=real", "stimulator=sim", "controller=pid", "scenario.env.target_preview_s=[]"],  # session's lead
         "controller.target_lead_s=0.3 must be one of scenario.env.target_preview_s=[]: the PID reads the target "
         "ahead from the observation (0: no lead)"),
        (["controller=pid", "controller.target_lead_s=0.25", "scenario.env.target_preview_s=[0.3]"],
         "controller.target_lead_s=0.25: 0.25 s is not a whole number of control periods (0.1 s)"),
    ],
)
@pytest.mark.slow
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path: Path, args: list[str], message: str) -> None:
    result = fesrl("eval", *args, cwd=tmp_path)
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert "Traceback" not in result.stderr
    assert list(tmp_path.iterdir()) == []  # nothing written, not even outputs/


@pytest.mark.parametrize(
    ("change", "args", "message"),
    [
        ({"dt_s": 0.05}, [], "was tuned at dt_s=0.05 s, this run's control period is 0.1 s"),
        ({}, ["scenario.env.control_period_s=0.05"], "was tuned at dt_s=0.1 s, this run's control period is 0.05 s"),
        ({"scenario": "horizontal"}, [], "is for scenario 'horizontal', expected 'vertical'"),
        ({"dt_s": -1}, [], "has broken contents: dt_s must be > 0, got -1.0"),
        ({"dt_s": "fast"}, [], "has broken contents"),
        ({"gains": {"kp": -1, "ki": 0, "kd": 0}}, [], "has broken contents: PID gain kp must be finite and >= 0"),
    ],
)
@pytest.mark.slow
def test_gains_file_for_another_period_or_scenario_is_refused_before_anything_is_written(
    tmp_path: Path, change: dict[str, object], args: list[str], message: str
) -> None:
    from fesrl.control.pid import PidController

    gains = tmp_path / "gains" / "pid_gains.yaml"
    PidController("vertical", dt_s=0.1).save(gains)
    gains.write_text(json.dumps({**json.loads(gains.read_text()), **change}))
    work = tmp_path / "work"
    work.mkdir()
    result = fesrl("eval", "controller=pid", f"controller.gains={gains}", *args, cwd=work)
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"controller.gains={gains}: " in lines[0] and message in lines[0], result.stderr
    assert list(work.iterdir()) == []


def test_unknown_command(tmp_path: Path) -> None:
    result = fesrl("fly", cwd=tmp_path)
    assert result.returncode == 2 and "unknown command 'fly'" in result.stderr
