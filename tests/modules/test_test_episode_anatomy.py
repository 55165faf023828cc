"""scripts/test_episode_anatomy.py: the error near a test's steps and the muscles' fitness at its start, from the
episode's MCAP file."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fesrl.logging.mcap_log import EpisodeWriter
from tests.scripts import SCRIPTS, load_script

SCRIPT = SCRIPTS / "test_episode_anatomy.py"


@pytest.fixture(scope="module")
def anatomy_script():
    return load_script("test_episode_anatomy")


def square(time_s: np.ndarray) -> np.ndarray:
    """70 deg for 10 s, 20 deg for 10 s, 70 deg for 10 s: two steps (at 10 s and 20 s)."""
    return np.where((time_s >= 10) & (time_s < 20), 20.0, 70.0)


def test_error_only_after_the_steps_is_all_near_them(anatomy_script):
    time_s = np.arange(0, 30, 0.1)
    target = square(time_s)
    angle = target.copy()
    angle[(time_s >= 10) & (time_s < 12)] = 60.0  # 2 s late after the first step
    result = anatomy_script.anatomy(time_s, target, angle, window_s=3.0)
    assert result["error_share_near_steps"] == pytest.approx(1.0)
    assert result["rmse_elsewhere"] == 0.0
    assert result["time_share_near_steps"] == pytest.approx(9.1 / 30, abs=0.01)  # 3 s at the start, 3.1 s per step
    assert result["rmse"] == pytest.approx(np.sqrt(20 * 40.0**2 / 300))


def test_an_offset_everywhere_is_mostly_away_from_the_steps(anatomy_script):
    time_s = np.arange(0, 30, 0.1)
    target = square(time_s)
    result = anatomy_script.anatomy(time_s, target, target + 2.0, window_s=3.0)
    assert result["rmse"] == pytest.approx(2.0) and result["rmse_elsewhere"] == pytest.approx(2.0)
    assert result["error_share_near_steps"] == pytest.approx(result["time_share_near_steps"])


def write_eval(run: Path, fitness_start: float) -> None:
    (run / "episodes").mkdir(parents=True)
    (run / "metrics.json").write_text("{}")
    time_s = np.arange(0, 30, 0.1)
    with EpisodeWriter(run / "episodes" / "eval_square.mcap") as writer:
        for t, target in zip(time_s, square(time_s), strict=True):
            fitness = fitness_start - 0.01 * t
            writer.write_step(float(t), measured={"elbow_angle_deg": float(target) + 1.0}, target=float(target),
                              requested=[0.5], applied=[0.5], channel_names=["biceps"], activation=[0.5, 0.0],
                              fitness=[fitness, 1.0], force_n=[1.0, 0.0], muscle_names=["BIC", "TRI"],
                              reward_total=0.0, reward_terms={})  # fmt: skip


def test_the_cli_reads_each_runs_test_episodes_and_gives_medians_per_role(tmp_path):
    for person, start in (("p1", 0.9), ("p2", 0.7)):
        write_eval(tmp_path / person / "sac", start)
    out = tmp_path / "anatomy.json"
    result = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path), "--out", str(out)], capture_output=True,
                            text=True)  # fmt: skip
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert [row["fitness_start"] for row in data["rows"]] == pytest.approx([0.9, 0.7])
    assert data["rows"][0]["fitness_end"] == pytest.approx(0.9 - 0.01 * 29.9)
    median = data["medians"]["sac/square"]
    assert median["n"] == 2 and median["fitness_start"] == pytest.approx(0.8) and median["rmse"] == pytest.approx(1.0)
    missing = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path / "nope")], capture_output=True, text=True)
    assert missing.returncode != 0 and "does not exist" in missing.stderr and "Traceback" not in missing.stderr
