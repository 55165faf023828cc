"""The live view over a real WebSocket client (``websockets``, the SDK server's subprotocol): channels advertised
with the MCAP's schemas, messages equal to the MCAP's, view-only, loopback only, a stuck viewer never blocks."""

from __future__ import annotations

import asyncio
import contextlib
import json
import socket
import struct
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

websockets = pytest.importorskip("websockets")

from fesrl.live.server import LIVE_TOPIC, SESSION_TOPIC, SUBPROTOCOL, LiveView  # noqa: E402
from fesrl.logging.mcap_log import STEP_TOPICS, EpisodeWriter  # noqa: E402
from fesrl.logging.mcap_read import read_episode  # noqa: E402

BINARY_MESSAGE_DATA = 0x01


def write_steps(writer: EpisodeWriter, steps: range) -> None:
    for i in steps:
        writer.write_step(
            0.1 * i, measured={"elbow_angle_deg": 0.5 * i}, target=float(i), requested=[0.1], applied=[0.1],
            channel_names=["biceps"], current_ma=[2.0 * i], activation=[0.2], fitness=[1.0], force_n=[3.0],
            muscle_names=["BIClong"], reward_total=-float(i), reward_terms={"tracking": -float(i)},
        )  # fmt: skip


async def connect(port: int, host: str = "127.0.0.1") -> Any:
    return await websockets.connect(f"ws://{host}:{port}", subprotocols=[SUBPROTOCOL], open_timeout=5)


async def handshake(ws: Any, topics: set[str], timeout_s: float = 5.0) -> tuple[dict[str, Any], dict[str, dict]]:
    """serverInfo and the advertised channels (by topic), once ``topics`` are all advertised."""
    info, channels = None, {}
    deadline = time.monotonic() + timeout_s
    while info is None or not topics <= set(channels):
        message = json.loads(await asyncio.wait_for(ws.recv(), max(0.01, deadline - time.monotonic())))
        if message["op"] == "serverInfo":
            info = message
        elif message["op"] == "advertise":
            channels.update({c["topic"]: c for c in message["channels"]})
    return info, channels


async def subscribe(ws: Any, channels: dict[str, dict]) -> dict[int, str]:
    subscriptions = {i: topic for i, topic in enumerate(sorted(channels))}
    request = [{"id": i, "channelId": channels[t]["id"]} for i, t in subscriptions.items()]
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": request}))
    await asyncio.sleep(0.3)  # the server applies the subscription
    return subscriptions


async def receive(ws: Any, subscriptions: dict[int, str], until: int, timeout_s: float = 10.0) -> dict[str, list]:
    """``(log_time_ns, payload)`` per topic, until ``until`` messages of each per-step topic arrived."""
    got: dict[str, list] = {t: [] for t in subscriptions.values()}
    deadline = time.monotonic() + timeout_s
    while min(len(got.get(t, [])) for t in STEP_TOPICS) < until:
        frame = await asyncio.wait_for(ws.recv(), max(0.01, deadline - time.monotonic()))
        if isinstance(frame, bytes) and frame[0] == BINARY_MESSAGE_DATA:
            sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
            got[subscriptions[sub_id]].append((log_time, frame[13:]))
    return got


def test_a_client_sees_the_mcap_channels_and_receives_the_mcap_messages(tmp_path: Path) -> None:
    view = LiveView.start(port=0)
    path = tmp_path / "episode.mcap"

    async def scenario() -> tuple[dict, dict, dict]:
        async with await connect(view.port) as ws:
            with EpisodeWriter(path, {"scenario": "test"}, tee=view) as writer:
                write_steps(writer, range(1))  # the first step registers the channels
                writer.write_sensor(0.0, {"imu_pitch_deg": 1.5})
                info, channels = await handshake(ws, {*STEP_TOPICS, "/fes/sensor", SESSION_TOPIC})
                subscriptions = await subscribe(ws, channels)
                write_steps(writer, range(1, 30))
                got = await receive(ws, subscriptions, until=29)
        return info, channels, got

    try:
        info, channels, got = asyncio.run(scenario())
    finally:
        view.close()
    assert info["capabilities"] == []  # view-only: no clientPublish, services, parameters
    with open(path, "rb") as f:
        from mcap.reader import make_reader

        reader = make_reader(f)
        schemas = {c.topic: reader.get_summary().schemas[c.schema_id] for c in reader.get_summary().channels.values()}
        logged = {t: [] for t in STEP_TOPICS}
        for _, channel, message in reader.iter_messages(topics=list(STEP_TOPICS)):
            logged[channel.topic].append((message.log_time, message.data))
    for topic in STEP_TOPICS:
        assert channels[topic]["schemaName"] == schemas[topic].name
        assert json.loads(channels[topic]["schema"]) == json.loads(schemas[topic].data)
        assert got[topic] == logged[topic][1:30]  # the same bytes and log times, steps 1..29
    episode = read_episode(path)
    states = [json.loads(data) for _, data in got["/fes/state"]]
    np.testing.assert_array_equal(
        [s["measured"]["elbow_angle_deg"] for s in states], episode.measured["elbow_angle_deg"][1:]
    )


def test_publishing_calling_a_service_or_setting_a_parameter_is_refused() -> None:
    view = LiveView.start(port=0)

    async def scenario() -> list[dict]:
        async with await connect(view.port) as ws:
            await handshake(ws, {SESSION_TOPIC})
            await ws.send(json.dumps({"op": "advertise", "channels": [
                {"id": 1, "topic": "/fes/stimulation", "encoding": "json", "schemaName": "x"}]}))  # fmt: skip
            await ws.send(bytes([0x01]) + struct.pack("<I", 1) + b'{"applied": [1.0]}')
            await ws.send(json.dumps({"op": "setParameters", "parameters": [{"name": "max_intensity", "value": 1}]}))
            await ws.send(json.dumps({"op": "getParameters", "parameterNames": [], "id": "a"}))
            await ws.send(bytes([0x02]) + struct.pack("<III", 1, 1, 4) + b"json{}")
            replies = []
            with contextlib.suppress(TimeoutError, websockets.ConnectionClosed):
                while len(replies) < 5:
                    frame = await asyncio.wait_for(ws.recv(), 3)
                    if isinstance(frame, str) and json.loads(frame)["op"] in ("status", "serviceCallFailure"):
                        replies.append(json.loads(frame))
            return replies

    try:
        replies = asyncio.run(scenario())
    finally:
        view.close()
    text = " ".join(r["message"] for r in replies)
    assert "does not support clientPublish" in text
    assert "does not support parameters" in text
    assert "does not support services" in text


@pytest.mark.slow
def test_a_client_that_never_reads_does_not_block_the_writer(tmp_path: Path) -> None:
    view = LiveView.start(port=0, queue_size=64)
    stuck = socket.create_connection(("127.0.0.1", view.port))  # a raw TCP client: never completes, never reads
    try:

        async def subscribe_and_stop_reading() -> Any:
            ws = await connect(view.port)
            with EpisodeWriter(tmp_path / "a.mcap", tee=view) as writer:
                write_steps(writer, range(1))
                _, channels = await handshake(ws, set(STEP_TOPICS))
                await subscribe(ws, channels)
            return ws  # open, subscribed, never read again

        ws = asyncio.run(subscribe_and_stop_reading())
        step_s = []
        with EpisodeWriter(tmp_path / "b.mcap", tee=view) as writer:
            for i in range(3000):
                started = time.perf_counter()
                write_steps(writer, range(i, i + 1))
                step_s.append(time.perf_counter() - started)
        # Bounds far above a step's ~0.1 ms, robust to this shared machine's own pauses (up to ~0.2 s, once per 2
        # min: docs/realtime.md): a writer that waited on the stuck clients would block for good. The bench measures.
        assert np.percentile(step_s, 99) < 0.05 and max(step_s) < 2.0, (np.percentile(step_s, 99), max(step_s))
        assert len(read_episode(tmp_path / "b.mcap").time_s) == 3000
        del ws
    finally:
        stuck.close()
        view.close()


def non_loopback_address() -> str | None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))  # TEST-NET-1: no packet is sent, the kernel picks the outgoing interface
            address = s.getsockname()[0]
        except OSError:
            return None
    return None if address.startswith("127.") else address


def test_the_server_is_not_reachable_on_a_non_loopback_address_by_default() -> None:
    address = non_loopback_address()
    if address is None:
        pytest.skip("this machine has no non-loopback IPv4 address")
    view = LiveView.start(port=0)
    try:
        with pytest.raises(OSError):
            socket.create_connection((address, view.port), timeout=2).close()
        socket.create_connection(("127.0.0.1", view.port), timeout=2).close()
    finally:
        view.close()


def test_a_port_in_use_falls_back_to_a_free_one_with_a_note(capsys: pytest.CaptureFixture[str]) -> None:
    first = LiveView.start(port=0)
    try:
        second = LiveView.start(port=first.port)
        try:
            assert second.port not in (first.port, 0)
            assert f"port {first.port} is in use" in capsys.readouterr().err
        finally:
            second.close()
    finally:
        first.close()


def test_the_shipped_layout_reads_only_topics_the_live_view_serves() -> None:
    layout = json.loads((Path(__file__).parents[2] / "docs" / "foxglove" / "fesrl_layout.json").read_text())
    paths = [p["value"] for config in layout["configById"].values() for p in config.get("paths", [])]
    topics = {p.split(".", 1)[0] for p in paths}
    assert topics and topics <= {*STEP_TOPICS, "/fes/sensor", LIVE_TOPIC, SESSION_TOPIC}, topics


@pytest.mark.slow
def test_a_client_watches_an_emulated_session_and_gets_the_steps_of_its_mcap(tmp_path: Path) -> None:
    import re
    import subprocess

    from tests.system.test_real_session import FESRL, TOLERANT, Emulator, trajectory_csv

    emulator = Emulator("rehastim2")
    run_dir = tmp_path / "run"
    try:
        args = [*FESRL, "eval", "scenario=real", "stimulator=rehastim2", *emulator.overrides, "controller=pid",
                f"hydra.run.dir={run_dir}", f"task.trajectory={trajectory_csv(tmp_path, 6.0)}", "live.port=0",
                "session.go_ahead=auto",  # no operator at the keyboard (the operator session's scripted opt-out)
                *TOLERANT]  # fmt: skip
        proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert proc.stdout is not None
        first_lines = [proc.stdout.readline() for _ in range(1)]
        match = re.match(r"live view: ws://127\.0\.0\.1:(\d+) ", first_lines[0])
        assert match, first_lines  # the address is the first line

        async def watch() -> dict[str, list]:
            async with await connect(int(match.group(1))) as ws:
                _, channels = await handshake(ws, {*STEP_TOPICS, LIVE_TOPIC}, timeout_s=60)
                subscriptions = await subscribe(ws, channels)
                got: dict[str, list] = {t: [] for t in subscriptions.values()}
                with contextlib.suppress(websockets.ConnectionClosed):
                    while proc.poll() is None:
                        with contextlib.suppress(TimeoutError):
                            frame = await asyncio.wait_for(ws.recv(), 0.5)
                            if isinstance(frame, bytes) and frame[0] == BINARY_MESSAGE_DATA:
                                sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
                                got[subscriptions[sub_id]].append((log_time, frame[13:]))
                return got

        got = asyncio.run(watch())
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
    finally:
        emulator.close()
    from mcap.reader import make_reader

    with open(run_dir / "episodes" / "eval_trajectory.mcap", "rb") as f:
        logged = [(m.log_time, m.data) for _, _, m in make_reader(f).iter_messages(topics=["/fes/state"])]
    received = got["/fes/state"]
    assert len(received) >= len(logged) // 2 > 0  # subscribed within the first half of the 6 s episode
    assert received == logged[len(logged) - len(received) :]  # the same messages, in order, to the last step
    statuses = [json.loads(data) for _, data in got[LIVE_TOPIC]]
    assert statuses and all(s["current_ma"][0] is not None and s["angle_age_ms"] is not None for s in statuses)
