"""Per-step status beside the MCAP logger: ``/fes/live`` on the live view and the terminal status line.

``status_message`` is pure: the step's ``info`` (and what the plant can tell of its newest angle sample) in, one
dict out. ``LiveStatus`` is a ``run_episode`` ``on_step`` callback that publishes it and, when enabled, rewrites one
terminal line (``\\r``) at most ``StatusLine.max_rate_hz`` times a second, e.g.::

    finetune 2/3 | 41.2 s left | target 40.0 | elbow_angle_deg 37.9 | biceps 14.2 mA 300 us | angle age 12 ms
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, TextIO

import numpy as np

from fesrl.live.server import LIVE_TOPIC, LiveView

LIVE_SCHEMA_NAME = "fesrl.live"
MAX_STATUS_RATE_HZ = 4.0
NS_PER_S = 1_000_000_000


def live_schema(n_channels: int) -> bytes:
    """The JSON schema of ``/fes/live`` for ``n_channels`` channels (NaN-free numbers; absent values are null)."""
    import json

    numbers = {"type": "array", "items": {"type": ["number", "null"]}, "minItems": n_channels,
               "maxItems": n_channels}  # fmt: skip
    properties = {
        "time_s": {"type": "number"}, "stage": {"type": "string"}, "time_left_s": {"type": "number"},
        "target": {"type": "number"}, "measured": {"type": ["number", "null"]}, "measured_name": {"type": "string"},
        "angle_age_ms": {"type": ["number", "null"]}, "channel_names": {"type": "array", "items": {"type": "string"}},
        "current_ma": numbers, "pulse_width_us": numbers, "intensity": numbers,
    }  # fmt: skip
    return json.dumps({"type": "object", "properties": properties, "required": list(properties)}).encode()


def _finite_or_none(value: Any) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _per_channel(values: Any, n: int) -> list[float | None]:
    if values is None:
        return [None] * n
    array = np.asarray(values, dtype=np.float64).reshape(-1)
    return [_finite_or_none(v) for v in array] if len(array) == n else [None] * n


def angle_age_s(plant: Any) -> float | None:
    """Age (s) of the plant's newest angle sample now (a hardware plant: ``sample.time_s`` on ``clock``), else None."""
    sample, clock = getattr(plant, "sample", None), getattr(plant, "clock", None)
    if sample is None or clock is None or not hasattr(sample, "time_s"):
        return None
    return float(clock.now() - sample.time_s)


def status_message(info: dict[str, Any], channel_names: Sequence[str], end_s: float, stage: str,
                   age_s: float | None, measured_name: str = "elbow_angle_deg") -> dict[str, Any]:  # fmt: skip
    """The ``/fes/live`` message of one step: what an operator watches (the tracked value ``measured_name``, its
    target, delivered current per channel in mA and pulse width in us where the plant reports them, the angle's age
    in ms, time left in s)."""
    n = len(channel_names)
    measured = np.asarray(info.get("measured", ()), dtype=np.float64).reshape(-1)
    time_s = float(info["time_s"])
    return {
        "time_s": time_s,
        "stage": stage,
        "time_left_s": max(0.0, float(end_s) - time_s),
        "target": float(info["target"]),
        "measured": _finite_or_none(measured[0]) if len(measured) else None,
        "measured_name": measured_name,
        "angle_age_ms": None if age_s is None else 1e3 * age_s,
        "channel_names": list(channel_names),
        "current_ma": _per_channel(info.get("current_ma"), n),
        "pulse_width_us": _per_channel(info.get("pulse_width_us"), n),
        "intensity": _per_channel(info.get("stimulation_applied"), n),
    }


def status_text(message: dict[str, Any]) -> str:
    """One terminal line of a ``/fes/live`` message."""
    parts = [message["stage"] or "episode", f"{message['time_left_s']:.1f} s left", f"target {message['target']:.1f}"]
    if message["measured"] is not None:
        parts.append(f"{message['measured_name']} {message['measured']:.1f}")
    for name, ma, us in zip(message["channel_names"], message["current_ma"], message["pulse_width_us"], strict=True):
        if ma is not None:
            parts.append(f"{name} {ma:.1f} mA" + ("" if us is None else f" {us:.0f} us"))
    if message["angle_age_ms"] is not None:
        parts.append(f"angle age {message['angle_age_ms']:.0f} ms")
    return " | ".join(parts)


class StatusLine:
    """One terminal line rewritten in place (``\\r``), at most ``max_rate_hz`` times a second (``clock`` in s)."""

    def __init__(self, stream: TextIO | None = None, max_rate_hz: float = MAX_STATUS_RATE_HZ,
                 clock: Callable[[], float] = time.monotonic) -> None:  # fmt: skip
        self.stream = sys.stdout if stream is None else stream
        self.min_interval_s = 1.0 / max_rate_hz
        self.clock = clock
        self._last_s = -math.inf
        self._width = 0

    def show(self, text: str) -> bool:
        """Rewrite the line with ``text`` unless the last write was too recent; whether it wrote."""
        now = self.clock()
        if now - self._last_s < self.min_interval_s:
            return False
        self._last_s = now
        self.stream.write("\r" + text.ljust(self._width))
        self.stream.flush()
        self._width = len(text)
        return True

    def end(self) -> None:
        """End the line (a newline after the last status), so the next output starts on its own line."""
        if self._width:
            self.stream.write("\n")
            self.stream.flush()
            self._width = 0


class LiveStatus:
    """``on_step`` callback: ``/fes/live`` on ``view`` and the status line ``line`` (either may be None); ``stage``
    gives the session's stage (``fesrl.live.stage``)."""

    def __init__(self, env: Any, view: LiveView | None, line: StatusLine | None,
                 stage: Callable[[], str] = lambda: "") -> None:  # fmt: skip
        self.env, self.view, self.line, self.stage = env, view, line, stage
        self.channel_names = tuple(env.channel_names)
        self.measured_name = str(env.plant.measurement_names[0])
        if view is not None:
            view.register(LIVE_TOPIC, LIVE_SCHEMA_NAME, live_schema(len(self.channel_names)))

    def __call__(self, reward: float, info: dict[str, Any]) -> None:
        trajectory = getattr(self.env, "trajectory", None)
        end_s = float(trajectory[-1][0]) if trajectory is not None else float(self.env.episode_s)
        message = status_message(
            info, self.channel_names, end_s, self.stage(), angle_age_s(self.env.plant), self.measured_name
        )
        if self.view is not None:
            self.view.publish_json(LIVE_TOPIC, round(message["time_s"] * NS_PER_S), message)
        if self.line is not None:
            self.line.show(status_text(message))

    def close(self) -> None:
        if self.line is not None:
            self.line.end()
