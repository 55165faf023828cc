"""Unit tests for fesrl.logging.mcap_log and mcap_read: round trips, hardware topics, errors, flushing, truncation."""

from __future__ import annotations

import math
import os
import re
import signal
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from fesrl.logging.mcap_log import STATE_TOPIC, EpisodeWriter
from fesrl.logging.mcap_read import EpisodeLogError, read_episode
from fesrl.termination import raise_on_sigterm

CHANNELS = ["biceps", "triceps"]
MUSCLES = ["BIClong", "BICshort", "TRIlong"]
METADATA = {"scenario": "elbow_vertical", "controller": "pid", "seed": "7", "config": "plant:\n  dt_s: 0.002\n"}


class FakeClock:
    """Wall clock under test control (s)."""

    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


def step_kwargs(i: int, rng: np.random.Generator, current: bool = False) -> dict:
    kwargs = {
        "measured": {"elbow_angle_deg": float(rng.uniform(30, 120)), "elbow_velocity_deg_s": float(rng.normal())},
        "target": 90.0 + i,
        "requested": rng.random(2),
        "applied": rng.random(2).tolist(),
        "channel_names": CHANNELS,
        "activation": rng.random(3),
        "fitness": 1.0 - 0.1 * rng.random(3),
        "force_n": 300.0 * rng.random(3),
        "muscle_names": MUSCLES,
        "reward_total": -float(rng.random()),
        "reward_terms": {"tracking": -float(rng.random()), "effort": -0.01 * i},
    }
    if current:
        kwargs["current_ma"] = 40.0 * rng.random(2)
    return kwargs


def write_episode(path: Path, n_steps: int, dt_s: float = 0.1, **writer_kwargs) -> list[dict]:
    rng = np.random.default_rng(0)
    steps = [step_kwargs(i, rng) for i in range(n_steps)]
    with EpisodeWriter(path, METADATA, **writer_kwargs) as writer:
        for i, kwargs in enumerate(steps):
            writer.write_step(i * dt_s, **kwargs)
    return steps


def assert_steps_equal(episode, steps: list[dict], dt_s: float = 0.1) -> None:
    n = len(steps)
    np.testing.assert_array_equal(episode.time_s, [i * dt_s for i in range(n)])
    if n == 0:
        return
    for name in ("elbow_angle_deg", "elbow_velocity_deg_s"):
        np.testing.assert_array_equal(episode.measured[name], [s["measured"][name] for s in steps])
    np.testing.assert_array_equal(episode.target, [s["target"] for s in steps])
    for field in ("requested", "applied", "activation", "fitness", "force_n"):
        np.testing.assert_array_equal(getattr(episode, field), np.array([s[field] for s in steps]).reshape(n, -1))
    np.testing.assert_array_equal(episode.reward_total, [s["reward_total"] for s in steps])
    for name in ("tracking", "effort"):
        np.testing.assert_array_equal(episode.reward_terms[name], [s["reward_terms"][name] for s in steps])


def test_round_trip_exact_values_and_metadata(tmp_path: Path) -> None:
    path = tmp_path / "episode.mcap"
    steps = write_episode(path, 50)
    episode = read_episode(path)
    assert episode.complete
    assert episode.metadata == METADATA
    assert episode.channel_names == tuple(CHANNELS) and episode.muscle_names == tuple(MUSCLES)
    assert episode.requested.shape == (50, 2) and episode.activation.shape == (50, 3)
    assert episode.current_ma is None
    assert episode.sensor_time_s.shape == (0,) and episode.sensor == {}
    assert_steps_equal(episode, steps)
    with pytest.raises(ValueError, match="read-only"):
        episode.target[0] = 0.0


def test_nanosecond_log_times_and_json_schemas(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    path = tmp_path / "episode.mcap"
    write_episode(path, 3, dt_s=0.02)
    with open(path, "rb") as f:
        messages = list(make_reader(f).iter_messages(topics=[STATE_TOPIC]))
    assert [m.log_time for _, _, m in messages] == [0, 20_000_000, 40_000_000]
    assert all(m.publish_time == m.log_time for _, _, m in messages)
    schema, channel, _ = messages[0]
    assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
    assert b'"elbow_angle_deg"' in schema.data


def test_hardware_episode_with_current_and_sensor(tmp_path: Path) -> None:
    path = tmp_path / "hardware.mcap"
    rng = np.random.default_rng(1)
    steps = [step_kwargs(i, rng, current=True) for i in range(10)]
    with EpisodeWriter(path, {"backend": "rehamove"}) as writer:
        for i, kwargs in enumerate(steps):
            writer.write_sensor(i * 0.1, {"imu_pitch_deg": 10.0 + i, "imu_rate_deg_s": -1.0 * i})
            writer.write_step(i * 0.1, **kwargs)
        writer.write_sensor(1.05, {"imu_pitch_deg": 99.0})
    episode = read_episode(path)
    assert episode.complete and episode.metadata == {"backend": "rehamove"}
    assert_steps_equal(episode, steps)
    np.testing.assert_array_equal(episode.current_ma, np.array([s["current_ma"] for s in steps]))
    np.testing.assert_array_equal(episode.sensor_time_s, [*(i * 0.1 for i in range(10)), 1.05])
    np.testing.assert_array_equal(episode.sensor["imu_pitch_deg"], [*(10.0 + i for i in range(10)), 99.0])
    assert math.isnan(episode.sensor["imu_rate_deg_s"][-1])


@pytest.mark.parametrize("content", [b"", b"not an mcap file at all, just text\n" * 10])
def test_unreadable_file_raises_with_path(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "bogus.mcap"
    path.write_bytes(content)
    with pytest.raises(EpisodeLogError, match=re.escape(str(path))):
        read_episode(path)


def test_writer_rejects_bad_input(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    with pytest.raises(ValueError, match="compression"):
        EpisodeWriter(tmp_path / "a.mcap", compression="gzip")
    with pytest.raises(TypeError, match="str"):
        EpisodeWriter(tmp_path / "b.mcap", {"seed": 7})  # type: ignore[dict-item]
    writer = EpisodeWriter(tmp_path / "c.mcap")
    writer.write_step(0.0, **step_kwargs(0, rng))
    with pytest.raises(ValueError, match="layout"):
        writer.write_step(0.1, **{**step_kwargs(1, rng), "muscle_names": ["a", "b", "c"]})
    with pytest.raises(ValueError, match="entries"):
        writer.write_step(0.1, **{**step_kwargs(1, rng), "applied": [0.0]})
    with pytest.raises(ValueError, match="time_s"):
        writer.write_step(-1.0, **step_kwargs(1, rng))
    writer.close()
    writer.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        writer.write_step(0.2, **step_kwargs(2, rng))
    assert read_episode(tmp_path / "c.mcap").time_s.shape == (1,)


def test_chunk_closed_and_flushed_once_older_than_max_age(tmp_path: Path) -> None:
    path = tmp_path / "live.mcap"
    clock = FakeClock()
    rng = np.random.default_rng(3)
    writer = EpisodeWriter(path, METADATA, max_chunk_age_s=0.5, clock=clock)
    header_size = os.path.getsize(path)
    episode = read_episode(path)  # header and metadata are on disk before any step
    assert not episode.complete and episode.metadata == METADATA and episode.time_s.shape == (0,)
    for i in range(4):  # 0.375 s of wall time: chunk still open, nothing new on disk
        writer.write_step(i * 0.1, **step_kwargs(i, rng))
        clock.now_s += 0.125
    assert os.path.getsize(path) == header_size
    writer.write_step(4 * 0.1, **step_kwargs(4, rng))  # chunk is now 0.5 s old: closed and flushed
    partial = read_episode(path)
    assert not partial.complete
    np.testing.assert_array_equal(partial.time_s, [i * 0.1 for i in range(5)])
    writer.write_step(5 * 0.1, **step_kwargs(5, rng))
    assert read_episode(path).time_s.shape == (5,)  # the new chunk is young
    writer.flush()
    assert read_episode(path).time_s.shape == (6,)
    writer.close()
    assert read_episode(path).complete


def test_every_truncation_recovers_a_prefix_of_whole_steps(tmp_path: Path) -> None:
    path = tmp_path / "full.mcap"
    # Tiny size-limited chunks so that chunk boundaries fall inside steps.
    steps = write_episode(path, 12, chunk_size_bytes=700, compression="none")
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    recovered = []
    for n in range(8, len(data), 97):
        cut.write_bytes(data[:n])
        episode = read_episode(cut)
        assert not episode.complete
        n_steps = len(episode.time_s)
        assert_steps_equal(episode, steps[:n_steps])
        recovered.append(n_steps)
    assert recovered == sorted(recovered) and 0 < max(recovered) <= 12
    assert len(set(recovered)) > 6


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_while_a_chunk_is_written_loses_no_step(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                         signum: int) -> None:  # fmt: skip
    """A real signal sent to this process while mcap compresses a chunk (after it emptied its chunk buffer): the
    exception comes after the chunk is on disk, and the finished file holds every step written (CI saw 0)."""
    import mcap.writer

    real_compress = mcap.writer.zstandard.compress
    sent: list[int] = []

    def compress_and_signal(data: bytes) -> bytes:
        if not sent:
            sent.append(signum)
            os.kill(os.getpid(), signum)  # the handler runs at the next bytecode, inside mcap's finalize
        return real_compress(data)

    monkeypatch.setattr(mcap.writer.zstandard, "compress", compress_and_signal)
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a foreground run: a background job ignores it
    raise_on_sigterm()
    rng = np.random.default_rng(5)
    steps = [step_kwargs(i, rng) for i in range(7)]
    path = tmp_path / "signalled.mcap"
    try:
        with pytest.raises(KeyboardInterrupt), EpisodeWriter(path, METADATA) as writer:
            for i, kwargs in enumerate(steps):
                writer.write_step(i * 0.1, **kwargs)
            writer.flush()  # the signal lands in here; nothing after it runs
            writer.write_step(0.7, **step_kwargs(7, rng))
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    assert sent == [signum]
    episode = read_episode(path)
    assert episode.complete
    assert_steps_equal(episode, steps)
    with open(path, "rb") as f:  # the seeking reader (the summary's chunk index), as the CI test reads it
        assert sum(1 for _ in make_reader(f).iter_messages()) == 4 * len(steps)
