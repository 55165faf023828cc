"""Watch a live view as a Foxglove client would, for a whole session, and say what it saw.

Connects to ``ws://HOST:PORT`` with the Foxglove SDK server's subprotocol (retrying until the server is up),
subscribes to every channel as it is advertised, and counts the messages of each topic and the longest gap between
two messages, until the server closes the connection (the session ended) or SIGTERM/SIGINT. Prints a table and
writes JSON (``--out``).

    python scripts/live_watch.py --port 8765 --out outputs/live_watch.json
"""

from __future__ import annotations

import argparse
import asyncio
import json
import signal
import struct
import time
from pathlib import Path
from typing import Any

import websockets

from fesrl.live.server import SUBPROTOCOL

BINARY_MESSAGE_DATA = 0x01
CONNECT_RETRY_S = 0.5


async def watch(host: str, port: int, connect_timeout_s: float, stop: asyncio.Event) -> dict[str, Any]:
    deadline = time.monotonic() + connect_timeout_s
    while True:
        try:
            ws = await websockets.connect(f"ws://{host}:{port}", subprotocols=[SUBPROTOCOL], open_timeout=5,
                                          max_size=None)  # fmt: skip
            break
        except (OSError, websockets.exceptions.InvalidHandshake):
            if time.monotonic() > deadline:
                where = f"ws://{host}:{port}"
                raise SystemExit(f"live_watch: no live view at {where} within {connect_timeout_s:g} s") from None
            await asyncio.sleep(CONNECT_RETRY_S)
    counts: dict[str, int] = {}
    subscriptions: dict[int, str] = {}
    subscribed: set[int] = set()
    last_s: float | None = None
    longest_gap_s = 0.0
    started = time.monotonic()
    async with ws:
        while not stop.is_set():
            try:
                frame = await asyncio.wait_for(ws.recv(), 0.5)
            except TimeoutError:
                continue
            except websockets.exceptions.ConnectionClosed:
                break
            now = time.monotonic()
            if isinstance(frame, str):
                message = json.loads(frame)
                if message.get("op") == "advertise":  # a topic whose schema changed comes back as a new channel
                    new = [c for c in message["channels"] if c["id"] not in subscribed]
                    request = []
                    for channel in new:
                        sub_id = len(subscriptions)
                        subscriptions[sub_id] = channel["topic"]
                        subscribed.add(channel["id"])
                        request.append({"id": sub_id, "channelId": channel["id"]})
                    if request:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": request}))
                continue
            if frame[0] == BINARY_MESSAGE_DATA:
                sub_id = struct.unpack_from("<I", frame, 1)[0]
                topic = subscriptions.get(sub_id, f"subscription {sub_id}")
                counts[topic] = counts.get(topic, 0) + 1
                if last_s is not None:
                    longest_gap_s = max(longest_gap_s, now - last_s)
                last_s = now
    return {"watched_s": time.monotonic() - started, "messages": counts, "total": sum(counts.values()),
            "longest_gap_s": longest_gap_s, "topics": sorted(set(subscriptions.values()))}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8765)
    parser.add_argument("--connect-timeout-s", type=float, default=600.0)
    parser.add_argument("--out", type=Path, default=Path("live_watch.json"))
    args = parser.parse_args()
    loop = asyncio.new_event_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    result = loop.run_until_complete(watch(args.host, args.port, args.connect_timeout_s, stop))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print("| topic | messages |\n|---|---|")
    for topic, count in sorted(result["messages"].items()):
        print(f"| {topic} | {count} |")
    gap = result["longest_gap_s"]
    print(f"watched {result['watched_s']:.0f} s, {result['total']} messages, longest gap {gap:.3f} s")


if __name__ == "__main__":
    main()
