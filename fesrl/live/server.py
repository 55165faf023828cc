"""The live view: the episode log's topics served over the Foxglove SDK's WebSocket server while a run goes on.

``LiveView`` takes the same schemas and the same JSON bytes as the MCAP file (``EpisodeWriter`` tees them here) and
publishes them from its own thread: the control loop only puts a reference in a bounded queue (``put_nowait``; a
full queue drops the message and counts it), so a slow, stuck or absent viewer never delays a tick. The server
(per client, the SDK's own bounded backlog, oldest dropped) is view-only: no capability is advertised, so the SDK
refuses a client's publish, service call or parameter request with a status message.

Topics: the MCAP's (``/fes/state``, ``/fes/stimulation``, ``/fes/muscle``, ``/fes/reward``, ``/fes/sensor``, same
schemas and payloads), ``/fes/live`` (per step: delivered mA and us per channel, the angle's age in ms, time left,
the stage; ``fesrl.live.status``) and ``/fes/session`` (the stage and operator events, ``set_stage``/``event``;
the current stage is published again every ``STAGE_REPEAT_S`` so that a viewer that connects late sees it).
"""

from __future__ import annotations

import json
import logging
import queue
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TextIO

SESSION_TOPIC = "/fes/session"
LIVE_TOPIC = "/fes/live"
SUBPROTOCOL = "foxglove.sdk.v1"
"""What the SDK's server (0.30) accepts in ``Sec-WebSocket-Protocol``; the Foxglove app sends it."""
DEFAULT_PORT = 8765
"""The Foxglove app's default WebSocket port."""
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
DEFAULT_QUEUE_SIZE = 1024
"""Messages waiting for the publishing thread: at 10 Hz x 6 topics, over 15 s of a stalled publisher."""
STAGE_REPEAT_S = 1.0
ADVERTISE_WITHIN_S = 0.1
"""A registered topic is advertised at most this long (s) after ``register``, messages or not."""
_STOP = object()

SESSION_SCHEMA = json.dumps({
    "type": "object",
    "properties": {"time_s": {"type": "number"}, "stage": {"type": "string"}, "event": {"type": "string"},
                   "detail": {"type": "string"}},
    "required": ["time_s", "stage", "event", "detail"],
}).encode()  # fmt: skip
"""``/fes/session``: seconds since the view started, the stage, the event (``stage`` for a stage change or its
repetition) and a free-text detail."""


@dataclass
class _Topic:
    schema_name: str
    schema: bytes
    channel: Any = None  # foxglove.Channel, made on the publishing thread


class LiveView:
    """A running Foxglove WebSocket server fed from a bounded queue; see the module docstring.

    Use ``LiveView.start``; call ``close()`` at the end (idempotent).
    """

    def __init__(self, server: Any, context: Any, host: str, queue_size: int,
                 clock: Callable[[], float] = time.monotonic) -> None:  # fmt: skip
        import foxglove

        self._foxglove = foxglove
        self.server = server
        self.context = context
        self.host = host
        self.port = int(server.port)
        self.dropped = 0
        """Messages dropped because the queue was full."""
        self.stage = ""
        self._clock = clock
        self._started_s = clock()
        self._topics: dict[str, _Topic] = {}
        self._lock = threading.Lock()
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=queue_size)
        self._closed = False
        self._channels: dict[str, Any] = {}
        self._pending: set[str] = set()
        """foxglove.Channel by topic; used by the publishing thread only."""
        self.register(SESSION_TOPIC, "fesrl.session", SESSION_SCHEMA)
        self._thread = threading.Thread(target=self._publish_loop, name="fesrl-live-view", daemon=True)
        self._thread.start()

    @classmethod
    def start(cls, host: str = "127.0.0.1", port: int = DEFAULT_PORT, queue_size: int = DEFAULT_QUEUE_SIZE,
              name: str = "fesrl", note: TextIO | None = None) -> LiveView:  # fmt: skip
        """Start the server on ``host:port`` (``0``: a free port); a port in use falls back to a free one, with a
        line on ``note`` (default stderr)."""
        import foxglove

        note = sys.stderr if note is None else note
        logging.getLogger("foxglove").setLevel(logging.WARNING)  # its start/stop INFO lines repeat our address line
        context = foxglove.Context()
        try:
            server = foxglove.start_server(name=name, host=host, port=port, capabilities=[], context=context)
        except RuntimeError as error:
            if port == 0 or "in use" not in str(error):
                raise
            server = foxglove.start_server(name=name, host=host, port=0, capabilities=[], context=context)
            print(f"live view: port {port} is in use (another session?); using {server.port} instead", file=note)
        return cls(server, context, host, queue_size)

    @property
    def url(self) -> str:
        """The ``ws://`` address a Foxglove client opens."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def elapsed_s(self) -> float:
        """Seconds since the view started (the ``time_s`` of ``/fes/session``)."""
        return self._clock() - self._started_s

    # --- called by the control loop's thread: never blocks ------------------------------------------------
    def register(self, topic: str, schema_name: str, schema: bytes) -> None:
        """Declare ``topic`` with its JSON schema (a changed schema re-advertises the topic)."""
        with self._lock:
            known = self._topics.get(topic)
            if known is None or (known.schema_name, known.schema) != (schema_name, bytes(schema)):
                self._topics[topic] = _Topic(schema_name, bytes(schema))
                self._pending.add(topic)  # advertised by the publishing thread at its next wake-up

    def publish(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """Queue one JSON message of a registered ``topic``; dropped (and counted) when the queue is full."""
        try:
            self._queue.put_nowait((topic, int(log_time_ns), data))
        except queue.Full:
            self.dropped += 1

    def publish_json(self, topic: str, log_time_ns: int, message: dict[str, Any]) -> None:
        """``publish`` of a dict (encoded here)."""
        self.publish(topic, log_time_ns, json.dumps(message).encode())

    def set_stage(self, name: str, detail: str = "") -> None:
        """The session's stage from now on (e.g. ``staircase``, ``finetune 3/10``), published on ``/fes/session``."""
        self.stage = str(name)
        self.event("stage", detail)

    def event(self, kind: str, detail: str = "") -> None:
        """An operator or session event (e.g. ``operator stop``, ``resumed``) on ``/fes/session``."""
        elapsed = self.elapsed_s()
        message = {"time_s": elapsed, "stage": self.stage, "event": str(kind), "detail": str(detail)}
        self.publish_json(SESSION_TOPIC, round(elapsed * 1e9), message)

    # --- the publishing thread -----------------------------------------------------------------------------
    def _channel(self, topic: str) -> Any:
        with self._lock:
            entry = self._topics.get(topic)
        if entry is None:
            return None
        if entry.channel is None:
            entry.channel = self._foxglove.Channel(
                topic, schema=self._foxglove.Schema(name=entry.schema_name, encoding="jsonschema", data=entry.schema),
                message_encoding="json", context=self.context,
            )  # fmt: skip
            old = self._channels.get(topic)
            if old is not None:  # the topic's previous schema: unadvertised
                old.close()
            self._channels[topic] = entry.channel
        return entry.channel

    def _publish_loop(self) -> None:
        next_repeat_s = self._clock() + STAGE_REPEAT_S
        while True:
            try:
                item = self._queue.get(timeout=ADVERTISE_WITHIN_S)
            except queue.Empty:
                item = None
            if item is _STOP:
                return
            with self._lock:
                pending, self._pending = self._pending, set()
            for topic in pending:
                self._channel(topic)
            if item is not None:
                topic, log_time_ns, data = item
                channel = self._channel(topic)
                if channel is not None:
                    channel.log(data, log_time=log_time_ns)
            if self.stage and self._clock() >= next_repeat_s:
                next_repeat_s = self._clock() + STAGE_REPEAT_S
                self.event("stage")

    def close(self) -> None:
        """Stop publishing and the server (safe to call twice)."""
        if self._closed:
            return
        self._closed = True
        while True:  # make room for the stop marker: what is still queued is not needed any more
            try:
                self._queue.put_nowait(_STOP)
                break
            except queue.Full:
                try:
                    self._queue.get_nowait()
                except queue.Empty:
                    pass
        self._thread.join(timeout=2.0)
        for channel in list(self._channels.values()):
            channel.close()
        self.server.stop()
