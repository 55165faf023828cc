"""SIGTERM ends every command like Ctrl-C (exit 143, one line, finished logs, a resumable checkpoint), and a run
directory in use is refused to a second process; all with the real ``fesrl`` command, real signals, real files."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import pytest
import torch
from mcap.reader import make_reader

from fesrl.logging.mcap_read import read_episode

from .test_cli import FESRL, fesrl
from .test_cli_sac import TINY

LONG_CSV = "time_s,target\n0,40\n1800,80\n3600,40\n"  # an hour: the longest trajectory accepted
"""An hour of targets: an evaluation that runs for minutes of wall time, so a signal lands mid-episode."""


def start(*args: str, cwd: Path) -> subprocess.Popen[str]:
    return subprocess.Popen([FESRL, *args], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for(condition, proc: subprocess.Popen[str], what: str, timeout_s: float = 240.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if proc.poll() is not None:
            pytest.fail(f"fesrl exited ({proc.returncode}) before {what}: {proc.stderr.read()[-2000:]}")
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.1)


def stop(proc: subprocess.Popen[str], signum: int) -> tuple[int, list[str]]:
    """Send ``signum``; the exit code and the non-empty lines of stderr."""
    proc.send_signal(signum)
    try:
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    return proc.returncode, [line for line in err.splitlines() if line.strip()]


def opens_in_make_reader(path: Path) -> int:
    with open(path, "rb") as f:
        return sum(1 for _ in make_reader(f).iter_messages())


STARTUP_FILES = (".hydra", "config.yaml", "eval.log", "train.log", ".fesrl.lock", "config_history")
"""What a command writes into its run directory before its first episode (Hydra's files, the config, the lock)."""


def snapshot(run_dir: Path) -> dict[str, tuple[int, bytes]]:
    """Modification time and content of every file a second process could overwrite on starting."""
    files = [p for p in run_dir.rglob("*") if p.is_file() and p.relative_to(run_dir).parts[0] in STARTUP_FILES]
    return {str(p.relative_to(run_dir)): (p.stat().st_mtime_ns, p.read_bytes()) for p in files}


@pytest.fixture
def long_csv(tmp_path: Path) -> Path:
    path = tmp_path / "long.csv"
    path.write_text(LONG_CSV)
    return path


@pytest.mark.slow
def test_sigterm_during_eval_is_one_line_exit_143_and_a_finished_log(tmp_path: Path, long_csv: Path) -> None:
    run_dir = tmp_path / "run"
    episode = run_dir / "episodes" / "eval_long.mcap"
    proc = start("eval", "controller=pid", f"task.trajectory={long_csv}", f"hydra.run.dir={run_dir}", cwd=tmp_path)
    wait_for(lambda: episode.exists() and episode.stat().st_size > 50_000, proc, "the episode's log grows")
    code, lines = stop(proc, signal.SIGTERM)
    assert code == 143, lines
    assert len(lines) == 1 and lines[0].startswith("fesrl: terminated (SIGTERM)"), lines
    assert opens_in_make_reader(episode) > 1000  # finished: summary and footer written
    assert read_episode(episode).complete and not (run_dir / "metrics.json").exists()


@pytest.mark.slow
def test_sigterm_during_tune_is_one_line_exit_143(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    proc = start("tune", "controller=pid", "controller.tune.evaluations=10000", "controller.tune.workers=2",
                 "controller.tune.episode_s=5", "progress=false", f"hydra.run.dir={run_dir}", cwd=tmp_path)  # fmt: skip
    wait_for(lambda: (run_dir / "config.yaml").exists(), proc, "the run starts")
    time.sleep(3.0)  # CMA-ES under way, episodes in the worker processes
    code, lines = stop(proc, signal.SIGTERM)
    assert code == 143 and len(lines) == 1 and "terminated (SIGTERM)" in lines[0], lines
    assert not (run_dir / "pid_gains.yaml").exists()


@pytest.mark.slow
def test_a_preempted_train_exits_143_and_resumes_to_completion(tmp_path: Path) -> None:
    """What SLURM does to a job at its time limit or on preemption: SIGTERM, then ``resume=<dir>``."""
    run_dir = tmp_path / "run"
    proc = start("train", "controller=sac_gru", "controller.train.episodes=200", *TINY, f"hydra.run.dir={run_dir}",
                 cwd=tmp_path)  # fmt: skip
    wait_for(lambda: (run_dir / "checkpoints" / "latest.pt").exists(), proc, "the first checkpoint")

    # While it runs, a resume of its directory is refused and touches nothing (the run-directory lock).
    before = snapshot(run_dir)
    second = fesrl("train", "controller=sac_gru", "controller.train.episodes=3", *TINY, f"resume={run_dir}",
                   f"hydra.run.dir={tmp_path / 'second'}", cwd=tmp_path)  # fmt: skip
    assert second.returncode == 2 and second.stderr.count("\n") == 1 and "in use" in second.stderr, second.stderr
    assert not (run_dir / "config_history").exists() and not (tmp_path / "second" / ".hydra").exists()
    assert snapshot(run_dir) == before

    code, lines = stop(proc, signal.SIGTERM)
    assert code == 143, lines
    assert len(lines) == 1 and f"continue with: fesrl train resume={run_dir}" in lines[0], lines
    episodes = sorted((run_dir / "episodes").glob("*.mcap"))
    # Every log finished (summary and footer): a seeking reader opens each one. The episode the signal interrupted
    # may hold no message yet, when SIGTERM lands between opening its log and its first step.
    messages = [opens_in_make_reader(p) for p in episodes]
    assert episodes and all(read_episode(p).complete for p in episodes)
    assert all(count > 0 for count in messages[:-1]), messages
    done = torch.load(run_dir / "checkpoints" / "latest.pt", weights_only=False)["counters"]["episodes_done"]
    history = json.loads((run_dir / "metrics.json").read_text())["train"]["history"]
    assert [row["episode"] for row in history] == list(range(done))  # checkpoint and training log agree

    result = fesrl("train", "controller=sac_gru", f"controller.train.episodes={done + 2}", *TINY, f"resume={run_dir}",
                   cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    history = json.loads((run_dir / "metrics.json").read_text())["train"]["history"]
    assert [row["episode"] for row in history] == list(range(done + 2))
    assert opens_in_make_reader(run_dir / "episodes" / f"train_{done + 1:04d}.mcap") > 0


@pytest.mark.slow
def test_a_second_eval_in_a_directory_in_use_is_refused_and_touches_nothing(tmp_path: Path, long_csv: Path) -> None:
    run_dir = tmp_path / "run"
    episode = run_dir / "episodes" / "eval_long.mcap"
    args = ["eval", "controller=pid", f"task.trajectory={long_csv}", f"hydra.run.dir={run_dir}"]
    first = start(*args, cwd=tmp_path)
    wait_for(lambda: episode.exists() and episode.stat().st_size > 10_000, first, "the first eval's log")
    before = snapshot(run_dir)
    assert {".hydra/config.yaml", ".hydra/overrides.yaml", "config.yaml", "eval.log", ".fesrl.lock"} <= set(before)
    second = fesrl("eval", "controller=pid", f"task.trajectory={long_csv}", "seed=7", f"hydra.run.dir={run_dir}",
                   cwd=tmp_path)  # fmt: skip
    assert second.returncode == 2, second.stderr
    assert second.stderr.count("\n") == 1 and f"run directory {run_dir} is in use" in second.stderr, second.stderr
    assert f"pid {first.pid}" in second.stderr
    assert snapshot(run_dir) == before  # .hydra/, config.yaml, the Hydra log, the lock file: untouched
    recover = subprocess.run([FESRL, "recover", str(run_dir)], capture_output=True, text=True, timeout=120)
    assert recover.returncode == 2 and "in use" in recover.stderr, recover.stderr  # a live writer's file stays
    assert not episode.with_name(episode.name + ".partial").exists()
    assert first.poll() is None  # the first goes on

    code, _ = stop(first, signal.SIGKILL)  # the kernel drops the lock with the process: nothing stale remains
    assert code == -signal.SIGKILL
    short = tmp_path / "short.csv"
    short.write_text("time_s,target\n0,40\n2,60\n")
    third = fesrl("eval", "controller=pid", f"task.trajectory={short}", f"hydra.run.dir={run_dir}", cwd=tmp_path)
    assert third.returncode == 0, third.stderr
    assert json.loads((run_dir / "metrics.json").read_text())["eval"]["short"]["rmse"] > 0


@pytest.mark.parametrize("protocol", ["rehastim2"])
@pytest.mark.slow
def test_sigterm_in_a_real_session_stops_stimulation_first_then_ends_like_the_rest(protocol, tmp_path) -> None:
    """``scenario=real`` against the emulated RehaStim: the stimulator's stop path runs, then the same one line."""
    from .test_real_session import Emulator, stimulating_eval, stop_while_stimulating

    emulator = Emulator(protocol)
    try:
        proc, run_dir = stimulating_eval(protocol, emulator, tmp_path)
        sent = stop_while_stimulating(emulator, lambda: proc.send_signal(signal.SIGTERM))
        stopped = emulator.wait_for("off", sent, timeout_s=5)
        _, err = proc.communicate(timeout=60)
    finally:
        emulator.close()
    lines = [line for line in err.splitlines() if line.strip() and "press q or Enter" not in line]
    assert stopped - sent < 0.5
    assert proc.returncode == 143 and len(lines) == 1 and "terminated (SIGTERM)" in lines[0], err[-2000:]
    assert opens_in_make_reader(run_dir / "episodes" / "eval_trajectory.mcap") > 0
