"""The live status line and ``/fes/live`` message, pure, with an injected clock."""

from __future__ import annotations

import io
import math

import pytest

from fesrl import live
from fesrl.live.status import StatusLine, status_message, status_text


def info(time_s: float = 2.0) -> dict:
    return {"time_s": time_s, "target": 40.0, "measured": [37.94, 1.0], "current_ma": [14.25, 0.0],
            "pulse_width_us": [300.0, 250.0], "stimulation_applied": [0.5, 0.0]}  # fmt: skip


def test_the_message_carries_what_the_operator_watches() -> None:
    message = status_message(info(), ("biceps", "triceps"), end_s=10.0, stage="eval 1/2", age_s=0.012)
    assert message["time_left_s"] == 8.0
    assert message["measured"] == 37.94 and message["target"] == 40.0
    assert message["current_ma"] == [14.25, 0.0] and message["pulse_width_us"] == [300.0, 250.0]
    assert message["angle_age_ms"] == 12.0 and message["stage"] == "eval 1/2"
    text = status_text(message)
    assert text == ("eval 1/2 | 8.0 s left | target 40.0 | elbow_angle_deg 37.9 | biceps 14.2 mA 300 us | "
                    "triceps 0.0 mA 250 us | angle age 12 ms")  # fmt: skip


def test_absent_or_non_finite_values_become_null_not_nan() -> None:
    step = {"time_s": 1.0, "target": 20.0, "measured": [math.nan], "stimulation_applied": [0.1]}
    message = status_message(step, ("biceps",), end_s=0.5, stage="", age_s=None)
    assert message["measured"] is None and message["current_ma"] == [None] and message["angle_age_ms"] is None
    assert message["time_left_s"] == 0.0
    assert status_text(message) == "episode | 0.0 s left | target 20.0"


def test_the_status_line_is_rewritten_in_place_at_most_at_its_rate() -> None:
    now = [0.0]
    stream = io.StringIO()
    line = StatusLine(stream, max_rate_hz=4.0, clock=lambda: now[0])
    assert line.show("first long text")
    now[0] = 0.1
    assert not line.show("too soon")
    now[0] = 0.26
    assert line.show("short")
    line.end()
    assert stream.getvalue() == "\rfirst long text\rshort          \n"


def test_stage_and_events_without_a_live_view_do_nothing_and_keep_the_stage() -> None:
    assert live.current() is None
    live.set_stage("staircase")
    live.event("operator stop", "q")
    assert live.stage() == "staircase"
    live.set_stage("")


@pytest.mark.parametrize("enabled", [True, False])
def test_the_status_line_switch(enabled: bool) -> None:
    live.show_status_line(enabled)
    try:
        assert (live.status_line() is not None) is enabled
    finally:
        live.show_status_line(False)
