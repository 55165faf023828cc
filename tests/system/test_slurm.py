"""Sweeps through a real SLURM: ``hydra/launcher=submitit_slurm`` against a running cluster with partition ``debug``.

The tests never install or start anything: they run when ``scripts/slurm_cluster.sh status`` finds the partition
answering, and skip with one line otherwise. ``scripts/slurm_cluster.sh start`` brings a one-node cluster up (as root
with apt; docs/reference/slurm.md); ``.ci/run`` starts it before the test command, so CI runs these (about a minute).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .test_cli import FESRL, fesrl
from .test_report_multirun import TINY

pytestmark = pytest.mark.slow  # SLURM sweeps: a minute or more

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "slurm_cluster.sh"
# The few launcher fields a user sets (README): partition, wall time, memory, CPUs. One CPU per job, so that both
# jobs of the sweep run at once on a 2-core node.
SLURM = ["hydra/launcher=submitit_slurm", "hydra.launcher.partition=debug", "hydra.launcher.timeout_min=10",
         "hydra.launcher.mem_gb=2", "hydra.launcher.cpus_per_task=1"]  # fmt: skip
# A training run long enough to be cancelled mid-way: a checkpoint after every episode, 60 episodes of 4 s (0.1-0.3 s
# each here). scancel sends SIGTERM, which submitit's handler in the job ignores ("Bypassing signal SIGTERM"), then
# SIGKILL after KillWait (2 s on the test cluster): 16-21 episodes passed in between here.
LONG_TRAIN = ["progress=false", "controller=sac_gru", "controller.train.episodes=60",
              "controller.train.checkpoint_every=1", "scenario.env.episode_s=4",
              "controller.agent.updates_per_episode=10", "controller.agent.batch_size=16",
              "controller.agent.hidden_sizes=[16,16]"]  # fmt: skip


def cluster(command: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["bash", str(SCRIPT), command], capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def slurm() -> None:
    """A SLURM cluster that answers with partition ``debug``; the tests skip with one line where none does."""
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher", reason="the sweep extra is not installed")
    if not sys.platform.startswith("linux") or shutil.which("bash") is None:
        pytest.skip("SLURM test cluster: needs Linux and bash")
    if cluster("status").returncode != 0:
        pytest.skip("no SLURM cluster answers (partition debug); start one with: scripts/slurm_cluster.sh start")


def slurm_jobs(sweep: Path) -> list[str]:
    """SLURM ids of a sweep's jobs (``<array>_<task>``, or ``<id>`` for one job), from submitit's job folders."""
    return sorted(p.parent.name for p in (sweep / ".submitit").glob("*/*_submitted.pkl"))


def job_state(job: str) -> str:
    """The job's state as slurmctld reports it (kept for MinJobAge, 300 s, after it ends)."""
    out = subprocess.run(["scontrol", "-o", "show", "job", job], capture_output=True, text=True).stdout
    return next((f.split("=", 1)[1] for f in out.split() if f.startswith("JobState=")), "?")


def in_queue(job: str) -> bool:
    out = subprocess.run(["squeue", "-h", "-j", job, "-o", "%T"], capture_output=True, text=True).stdout
    return bool(out.strip())


def wait_for(condition: object, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():  # type: ignore[operator]
        assert time.monotonic() < deadline, f"timed out after {timeout_s:.0f} s waiting for {what}"
        time.sleep(0.2)


def test_sweep_of_sac_and_pid_through_slurm_then_report(slurm: None, tmp_path: Path) -> None:
    csv = tmp_path / "short.csv"
    csv.write_text("time_s,target\n0,40\n2,60\n4,60\n")
    sweep = tmp_path / "sweep"
    result = fesrl("run", "-m", "controller=sac_gru,pid", f"task.trajectory={csv}", *TINY, *SLURM,
                   f"hydra.sweep.dir={sweep}", cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    jobs = slurm_jobs(sweep)
    for job in jobs:  # submitit returns once the result is written; the job step ends a moment later
        wait_for(lambda job=job: not in_queue(job), 30, f"job {job} to end")
    assert len(jobs) == 2 and all(job_state(job) == "COMPLETED" for job in jobs), [(j, job_state(j)) for j in jobs]
    submission = next((sweep / ".submitit").glob("*/*_submission.sh")).read_text()
    assert "#SBATCH --partition=debug" in submission and "#SBATCH --cpus-per-task=1" in submission
    metrics = {p.parent.name: json.loads(p.read_text()) for p in sweep.glob("*/metrics.json")}
    assert sorted(metrics) == ["0_vertical_sac_gru_seed0", "1_vertical_pid_seed0"]
    assert [row["episode"] for row in metrics["0_vertical_sac_gru_seed0"]["train"]["history"]] == [0, 1]

    out = tmp_path / "report"
    result = fesrl("report", str(sweep), "--out", str(out), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    text = (out / "report.md").read_text()
    assert "| sac_gru (n=1) | pid (shipped) (n=1) | pid (tuned) (n=1) |" in text
    assert "hydra/launcher=submitit_slurm hydra.launcher.partition=debug" in text and "2 jobs" in text
    assert "## Skipped runs\n\nNone." in text  # submitit's .submitit folder is not taken for a run


def default_sigint() -> None:
    """In the launcher's process: SIGINT at its default, so Python turns it into KeyboardInterrupt even when the
    tests run in a background job (which starts with SIGINT ignored, and Python then leaves it ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_cancelled_training_job_resumes_from_its_checkpoint_through_slurm(slurm: None, tmp_path: Path) -> None:
    sweep = tmp_path / "sweep"
    run_dir = sweep / "0_vertical_sac_gru_seed0"
    launcher = subprocess.Popen(
        [FESRL, "train", "-m", *LONG_TRAIN, *SLURM, f"hydra.sweep.dir={sweep}"], cwd=tmp_path,
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint,
    )  # fmt: skip
    try:
        wait_for(lambda: (run_dir / "checkpoints" / "latest.pt").is_file() or launcher.poll() is not None, 120,
                 "the training job's first checkpoint")  # fmt: skip
        assert launcher.poll() is None, launcher.stderr.read()[-3000:] if launcher.stderr else ""
        (job,) = slurm_jobs(sweep)
        assert job_state(job) == "RUNNING"
        subprocess.run(["scancel", job], check=True)
        wait_for(lambda: not in_queue(job), 60, f"job {job} to leave the queue after scancel")
        assert job_state(job) == "CANCELLED"
    finally:  # without accounting (sacct) submitit cannot tell a cancelled job from a lost one and waits: stop it
        if launcher.poll() is None:
            os.kill(launcher.pid, signal.SIGINT)
        launcher.communicate(timeout=60)
    before = json.loads((run_dir / "metrics.json").read_text())["train"]["history"]
    done = [row["episode"] for row in before]
    assert done == list(range(len(done))) and 1 <= len(done) < 60, f"cancelled after episodes {done}"

    result = fesrl("train", "-m", *LONG_TRAIN, *SLURM, f"resume={run_dir}", f"hydra.sweep.dir={tmp_path / 'resumed'}",
                   cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    (resumed_job,) = slurm_jobs(tmp_path / "resumed")
    wait_for(lambda: not in_queue(resumed_job), 30, f"job {resumed_job} to end")
    assert job_state(resumed_job) == "COMPLETED"
    history = json.loads((run_dir / "metrics.json").read_text())["train"]["history"]
    assert [row["episode"] for row in history] == list(range(60))
    assert history[: len(before)] == before  # the episodes trained before the cancel are kept, not redone
    assert (run_dir / "episodes" / "train_0059.mcap").is_file() and (run_dir / "config_history" / "0.yaml").is_file()
