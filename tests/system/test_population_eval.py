"""scripts/population_eval.py end to end on one drawn person with tiny budgets: every session and evaluation of
the recipe runs through the real ``fesrl`` command, and ``fesrl report`` puts them in its population section."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # a whole recipe per person: minutes

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "population_eval.py"
TINY = [
    "controller.train.episodes=2", "controller.agent.updates_per_episode=10", "controller.agent.warmup_episodes=1",
    "scenario.finetune.episodes=1", "scenario.finetune.episode_s=5", "scenario.identification.max_evaluations=8",
    "controller.tune.evaluations=4", "controller.tune.episodes_per_evaluation=1", "controller.tune.episode_s=10",
]  # fmt: skip


def test_one_person_every_role_then_the_report(tmp_path: Path) -> None:
    out = tmp_path / "population"
    args = [sys.executable, str(SCRIPT), "--out", str(out), "--persons", "1004", "--across", "--oracle", *TINY]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    summary = json.loads((out / "population_eval.json").read_text())
    assert [job["returncode"] for job in summary["jobs"]] == [0] * 7
    person = out / "population-1004"
    assert (person / "sac_gru" / "checkpoints" / "pretrained.pt").is_file()
    assert "controller.checkpoint=" in (person / "sac_gru_pretrained.log").read_text().splitlines()[0]
    report = (out / "report" / "report.md").read_text()
    section = report.split("## Sim-to-real over persons", 1)[1]
    for role in ("SAC-GRU on the fitted model, pre-trained", "SAC-GRU on the fitted model, fine-tuned",
                 "SAC-GRU across persons, fine-tuned",
                 "SAC-GRU oracle (trained on the person)", "PID tuned on the fit", "PID shipped"):  # fmt: skip
        assert role in section
    assert "the oracle's RMSE on the same person: **" in section  # the issue-24 targets
    assert "| population-1004 |" in section and "### Identification error" in section
    assert (out / "report" / "figures" / "population_rmse.png").is_file()

    again = subprocess.run([*args[:2], "--out", str(out), "--persons", "1004", "--across", "--oracle",
                            "--no-report", *TINY],
                           capture_output=True, text=True, timeout=120, cwd=tmp_path)  # fmt: skip
    assert again.returncode == 0 and "0 of 7 jobs to run (7 finished before)" in again.stdout, again.stdout
