"""SIGKILL a real-time episode writer mid-episode and check that the reader recovers every old step."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader

from fesrl.logging.mcap_read import read_episode

RATE_HZ = 100.0
RUN_BEFORE_KILL_S = 2.25
"""Not a multiple of the 0.5 s chunk age, so that the kill falls inside an open chunk."""
RECOVERY_HORIZON_S = 1.0
"""Steps written at least this long (wall clock) before the kill must be recovered."""
STARTUP_TIMEOUT_S = 5.0

# The child writes one step per period and, after write_step returns, appends "index wall_time_s" to a
# side file it flushes at once, so the reports survive the SIGKILL as well.
CHILD = """
import sys, time
from fesrl.logging.mcap_log import EpisodeWriter
path, report, rate_hz = sys.argv[1], sys.argv[2], float(sys.argv[3])
with EpisodeWriter(path, {"scenario": "crash_test"}) as writer, open(report, "w") as out:
    start = time.monotonic()
    for i in range(100_000):
        writer.write_step(
            i / rate_hz, measured={"elbow_angle_deg": 0.5 * i}, target=float(i), requested=[0.1, 0.2],
            applied=[0.1, 0.2], channel_names=["biceps", "triceps"], current_ma=[1.0 * i, 2.0 * i],
            activation=[0.3], fitness=[1.0], force_n=[10.0], muscle_names=["BIClong"],
            reward_total=-float(i), reward_terms={"tracking": -float(i)},
        )
        writer.write_sensor(i / rate_hz, {"imu_pitch_deg": 0.5 * i})
        out.write(f"{i} {time.monotonic()}\\n")
        out.flush()
        time.sleep(max(0.0, start + (i + 1) / rate_hz - time.monotonic()))
"""


def read_reports(report: Path) -> list[tuple[int, float]]:
    if not report.exists():
        return []
    lines = report.read_text().splitlines()
    return [(int(i), float(t)) for i, t in (line.split() for line in lines if line.count(" ") == 1)]


@pytest.mark.slow
def test_sigkill_mid_episode_keeps_steps_older_than_one_second(tmp_path: Path) -> None:
    path, report = tmp_path / "episode.mcap", tmp_path / "steps.txt"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parents[2]), *sys.path])}
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path), str(report), str(RATE_HZ)], env=env)
    try:
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while not read_reports(report):
            assert child.poll() is None, "writer process exited early"
            assert time.monotonic() < deadline, "writer process did not start writing"
            time.sleep(0.05)
        time.sleep(RUN_BEFORE_KILL_S)
        kill_time_s = time.monotonic()
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait()
    assert child.returncode == -signal.SIGKILL

    reports = read_reports(report)
    must_have = [i for i, wall_s in reports if wall_s < kill_time_s - RECOVERY_HORIZON_S]
    assert len(must_have) > RATE_HZ  # the kill really was mid-episode, after > 1 s of steps
    episode = read_episode(path)
    assert not episode.complete
    assert episode.metadata == {"scenario": "crash_test"}
    n = len(episode.time_s)
    assert n >= len(must_have), f"recovered {n} steps, {len(must_have)} were written > 1 s before the kill"
    assert n <= len(reports) + 1  # at most the step in flight when killed goes unreported
    np.testing.assert_array_equal(episode.target, np.arange(n, dtype=float))
    np.testing.assert_array_equal(episode.current_ma, np.arange(n)[:, None] * [1.0, 2.0])
    assert len(episode.sensor_time_s) >= len(must_have)


# --- fesrl recover: a killed run's logs made complete for ordinary MCAP readers ---------------------------------
FESRL = shutil.which("fesrl") or str(Path(sys.executable).with_name("fesrl"))


def streamed_messages(path: Path) -> list[tuple[str, int, int, bytes]]:
    """Every message of the finished chunks, read the only way an unfinished file allows (streaming)."""
    messages = []
    with open(path, "rb") as f:
        try:
            for _, channel, m in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False):
                messages.append((channel.topic, m.sequence, m.log_time, m.data))
        except (McapError, EOFError, ValueError):
            pass
    return messages


def indexed_messages(path: Path) -> list[tuple[str, int, int, bytes]]:
    with open(path, "rb") as f:
        reader = make_reader(f)
        return [(c.topic, m.sequence, m.log_time, m.data) for _, c, m in reader.iter_messages(log_time_order=False)]


def kill_writer_mid_episode(tmp_path: Path, run_s: float) -> Path:
    """Run the CHILD writer in ``tmp_path/run/episodes`` for ``run_s`` s of steps, then SIGKILL it."""
    path, report = tmp_path / "run" / "episodes" / "episode.mcap", tmp_path / "steps.txt"
    path.parent.mkdir(parents=True)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parents[2]), *sys.path])}
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path), str(report), str(RATE_HZ)], env=env)
    try:
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while not read_reports(report):
            assert child.poll() is None and time.monotonic() < deadline, "writer process did not start writing"
            time.sleep(0.05)
        time.sleep(run_s)
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait()
    assert child.returncode == -signal.SIGKILL
    return path


def test_fesrl_recover_makes_a_killed_log_readable_by_make_reader_and_keeps_the_original(tmp_path: Path) -> None:
    path = kill_writer_mid_episode(tmp_path, RUN_BEFORE_KILL_S)
    original = path.read_bytes()
    with open(path, "rb") as f, pytest.raises(McapError):  # the symptom: ordinary readers refuse the file
        list(make_reader(f).iter_messages())
    expected = streamed_messages(path)
    assert len(expected) > 4 * RATE_HZ  # > 1 s of steps, 4 topics and the sensor per step
    before = read_episode(path)  # read on the fly, as before

    result = subprocess.run([FESRL, "recover", str(tmp_path / "run")], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert f"recovered {len(expected)} messages" in result.stdout

    assert indexed_messages(path) == expected  # every message of the finished chunks, in order, any reader
    partial = path.with_name(path.name + ".partial")
    assert partial.read_bytes() == original  # the original bytes, kept
    after = read_episode(path)
    assert after.complete and after.metadata == {"scenario": "crash_test"}
    np.testing.assert_array_equal(after.target, before.target)
    np.testing.assert_array_equal(after.sensor["imu_pitch_deg"], before.sensor["imu_pitch_deg"])

    again = subprocess.run([FESRL, "recover", str(path)], capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and "complete" in again.stdout and "left as it was" in again.stdout
    assert indexed_messages(path) == expected and not path.with_name(path.name + ".partial.1").exists()


def test_fesrl_recover_refuses_what_is_not_mcap_with_one_line(tmp_path: Path) -> None:
    bogus = tmp_path / "bogus.mcap"
    bogus.write_bytes(b"not an mcap file at all")
    result = subprocess.run([FESRL, "recover", str(bogus)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "not an MCAP file" in result.stderr
    assert bogus.read_bytes() == b"not an mcap file at all"
    missing = subprocess.run([FESRL, "recover", str(tmp_path / "nope")], capture_output=True, text=True, timeout=120)
    assert missing.returncode == 2 and "no such file" in missing.stderr


@pytest.mark.slow
def test_a_killed_fesrl_eval_is_recovered_by_fesrl_recover_on_its_run_directory(tmp_path: Path) -> None:
    """The real command, killed while it writes an evaluation episode (a 1 h trajectory: over a minute of wall time)."""
    csv = tmp_path / "long.csv"
    csv.write_text("time_s,target\n0,40\n1800,80\n3600,40\n")  # an hour: the longest trajectory accepted
    run_dir = tmp_path / "run"
    episode = run_dir / "episodes" / "eval_long.mcap"
    proc = subprocess.Popen([FESRL, "eval", "controller=pid", f"task.trajectory={csv}", f"hydra.run.dir={run_dir}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while not (episode.exists() and episode.stat().st_size > 50_000):
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            assert time.monotonic() < deadline, "fesrl eval did not start its episode"
            time.sleep(0.1)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    expected = streamed_messages(episode)
    assert len(expected) > 1000 and not (run_dir / "metrics.json").exists()  # killed mid-episode
    result = subprocess.run([FESRL, "recover", str(run_dir)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert indexed_messages(episode) == expected
    recovered = read_episode(episode)
    assert recovered.complete and recovered.metadata["controller"] == "pid" and len(recovered.time_s) > 250
