"""The benchmark scripts run end to end on tiny settings (smoke only: targets are measured by hand, not in CI)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def run_script(name: str, *args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPTS / name), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)  # fmt: skip


def test_bench_sim_smoke(tmp_path: Path) -> None:
    out = tmp_path / "bench_sim.json"
    result = run_script("bench_sim.py", "--sim-seconds", "0.5", "--repeats", "1", "--scenarios", "vertical", "cycling",
                        "--out", str(out), cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert set(data) == {"vertical/ideal", "vertical/rehastim1", "cycling/ideal", "cycling/rehastim1"}
    for row in data.values():  # the rows describe the scenario that ran (no timing bound: a smoke test)
        assert 0 < row["realtime_factor"] < row["mujoco_realtime_factor"] * 10, row  # bare MuJoCo is not 10x slower
        assert row["control_period_s"] / row["timestep_s"] == pytest.approx(round(row["control_period_s"] /
                                                                                row["timestep_s"]))  # whole steps
    assert "realtime x" in result.stdout


@pytest.mark.slow
def test_bench_learning_smoke(tmp_path: Path) -> None:
    out = tmp_path / "bench_learning.json"
    result = run_script("bench_learning.py", "--smoke", "--runs-dir", str(tmp_path / "runs"), "--out", str(out),
                        cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    row = data["results"]["vertical"]["0"]
    assert row["episodes"] == 3 and row["final_error"] > 0 and 0 < row["learning_share"] < 1
    assert row["sac_updates_per_s"] > 0 and row["act_latency_us"] > 0
    assert data["paper_agent_act_us"] > 0 and "paper-sized agent act" in result.stdout  # no timing bound here
    again = tmp_path / "from_runs.json"
    result = run_script("bench_learning.py", "--from-runs", str(tmp_path / "runs"), "--out", str(again), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    summary = json.loads(again.read_text())["results"]["vertical"]["0"]
    assert summary["episodes"] == 3 and summary["final_error"] == row["final_error"]


@pytest.mark.slow
def test_bench_realtime_smoke(tmp_path: Path) -> None:
    out = tmp_path / "bench_realtime.json"
    result = run_script("bench_realtime.py", "--duration-s", "1", "--protocols", "rehastim1", "--out", str(out),
                        cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    row = json.loads(out.read_text())["rehastim1/held"]
    assert row["ticks"] == 50 and row["jitter_p50_ms"] <= row["jitter_p99_ms"] <= row["jitter_max_ms"]
    assert 0 < row["busy_p50_ms"] <= row["busy_p99_ms"]
    assert row["collector"] == "held" and row["gc_collections"] == 0 and not row["stopped"]
    assert row["angle_gap_max_ms"] > 0  # the reader's diagnostics reach the result
    assert "target p99" in result.stdout


@pytest.mark.slow
def test_bench_run_against_its_own_commit(tmp_path: Path) -> None:
    """Against HEAD the two jobs run the same sources: they agree to the last digit and both times are real."""
    out = tmp_path / "bench_run.json"
    result = run_script("bench_run.py", "--against", "HEAD", "--out", str(out), "controller.train.episodes=1",
                        "scenario.env.episode_s=4", "controller.agent.updates_per_episode=10",
                        "controller.agent.batch_size=32", "progress=false", cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert len(data["reference_commit"]) == 40 and len(data["runs"]) == 2
    walls = [row["wall_s"] for row in data["runs"].values()]
    assert all(w > 0 for w in walls) and data["ratio"] == pytest.approx(walls[0] / walls[1])
    for row in data["runs"].values():  # each job timed to its own exit: its run's own wall time plus start-up
        assert row["run_wall_s"] <= row["wall_s"] <= row["run_wall_s"] + 20
    metrics = next(iter(data["runs"].values()))["metrics"]
    assert data["metrics_identical"] and {"sac_gru/ramp", "baseline_pid/square_70_20"} <= set(metrics)
    assert metrics["sac_gru/ramp"]["rmse"] > 0 and "stimulation_total_variation" in metrics["baseline_pid/ramp"]
    assert "ratio" in result.stdout


def test_bench_run_names_a_bad_revision(tmp_path: Path) -> None:
    result = run_script("bench_run.py", "--against", "no-such-revision", cwd=tmp_path)
    assert result.returncode != 0 and "'no-such-revision' is not a commit" in result.stderr
    assert "Traceback" not in result.stderr and not (tmp_path / "bench_run.json").exists()
