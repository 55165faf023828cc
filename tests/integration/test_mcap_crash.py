"""SIGKILL a real-time episode writer mid-episode and check that the reader recovers every old step."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from fesrl.logging.mcap_log import read_episode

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
