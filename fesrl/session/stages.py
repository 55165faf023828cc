"""The session's plant: before each stimulating stage, a rest, the stimulation budget and the go-ahead.

``SessionPlant`` wraps the ``HardwarePlant``: every episode starts with ``reset``, and a ``reset`` is a stage that
stimulates (the staircase, each fine-tuning episode, each test). Its name, highest current and duration come from the
plan the session sets (``plan``); the first stage of a kind has no rest before it only if nothing stimulated before.

The rest (``session.rest_s``, default 120 s: docs/safety.md) counts from the end of the previous stage, so the time
the agent spends learning between episodes is rest too; a countdown is shown on the terminal, and ``q`` ends the
session during it. A resumed session rests, before its first stimulating stage, what is left of ``rest_s`` since the
last stimulating stage of the earlier process ended (``resume_rest``: ``session.json``'s ``last_stimulation_end``,
wall clock); each stage's end and the seconds stimulated so far go back there (``on_stage_end``). A simulated
session (``stimulator=sim``) has no ``SessionPlant``: no rest, no go-ahead.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from typing import Any

from fesrl.plants.hardware import OperatorStop
from fesrl.session.console import EOF_KEY, OperatorConsole, Stage

COUNTDOWN_EVERY_S = 10
"""A rest's countdown line every this many s (and each of the last 5 s)."""


def budget_text(stimulator: Any, used_before_s: float = 0.0) -> str:
    """The stimulation budget left, in words (``session_budget_left_s`` of the driver, when it has one; the driver
    counts from the ``used_before_s`` s stimulated before it opened)."""
    left = getattr(stimulator, "session_budget_left_s", None)
    used = getattr(stimulator, "stimulated_s", None)
    used = None if used is None else used_before_s + float(used)
    if left is None:
        limit = getattr(stimulator, "max_session_s", None)
        return "stimulation budget: not reported by this driver" + ("" if limit is None else
                                                                      f" (max_session_s={limit:g} s)")  # fmt: skip
    spent = "" if used is None else f", {float(used):.0f} s stimulated so far"
    return f"stimulation budget left {float(left):.0f} s{spent}"


class SessionGuard:
    """The rests and go-aheads of one session on hardware.

    Args:
        console: the operator's keys.
        stimulator: the session's driver (for the budget).
        rest_s: rest before each stimulating stage after the first (s).
        ceilings_ma: the highest current per channel the driver can deliver (mA), for a stage without a plan.
        clock, sleep: injected for tests; ``wall_clock``: s since the epoch (``resume_rest``, ``on_stage_end``).
        used_before_s: seconds stimulated before this driver opened (the threshold ramp, earlier processes).
        on_stage_end: ``on_stage_end(stimulated_s, wall_time_s)`` after each stage that stimulated (persist them).
    """

    def __init__(self, console: OperatorConsole, stimulator: Any, rest_s: float, ceilings_ma: tuple[float, ...],
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep, *,
                 wall_clock: Callable[[], float] = time.time, used_before_s: float = 0.0,
                 on_stage_end: Callable[[float, float], None] | None = None) -> None:  # fmt: skip
        self.console, self.stimulator, self.rest_s = console, stimulator, float(rest_s)
        self.ceilings_ma = ceilings_ma
        """The highest current per channel the session's driver can deliver (mA)."""
        self.clock, self.sleep, self.wall_clock = clock, sleep, wall_clock
        self.used_before_s, self.on_stage_end = float(used_before_s), on_stage_end
        self.last_stage_end_s: float | None = None
        self.next_rest_s: float | None = None
        """The rest before the next stimulating stage only, instead of ``rest_s`` (``rest_next``)."""
        self._used_at_end_s: float | None = None
        self.stages: list[str] = []
        """The stages given the go-ahead, in order."""

    @property
    def used_s(self) -> float | None:
        """Seconds stimulated in the whole session so far; None when the driver does not count them."""
        used = getattr(self.stimulator, "stimulated_s", None)
        return None if used is None else self.used_before_s + float(used)

    def stage_ended(self) -> None:
        """A stage ended: the rest counts from now, unless the driver counted no stimulation since the last stage
        ended (a stop between stages). The end and the seconds used go to ``on_stage_end``."""
        used = self.used_s
        if used is not None and used <= (self._used_at_end_s or 0.0):
            return
        self.last_stage_end_s, self._used_at_end_s = self.clock(), used
        if self.on_stage_end is not None and used is not None:
            self.on_stage_end(used, self.wall_clock())

    def resume_rest(self, ended_at: float) -> None:
        """The last stimulating stage ended at ``ended_at`` (wall clock, an earlier process): rest what is left."""
        self.last_stage_end_s = self.clock() - max(0.0, self.wall_clock() - float(ended_at))
        self._used_at_end_s = self.used_s

    def rest_next(self, seconds: float) -> None:
        """The rest before the next stimulating stage lasts ``seconds`` instead of ``rest_s``; later ones do not."""
        self.next_rest_s = float(seconds)

    def before(self, stage: Stage) -> None:
        """Rest, show the budget, ask the go-ahead of ``stage``; raises ``OperatorStop`` to end the session."""
        self.rest()
        self.next_rest_s = None
        budget = budget_text(self.stimulator, self.used_before_s)
        left = getattr(self.stimulator, "session_budget_left_s", None)
        if left is not None and stage.duration_s > float(left):
            self.console.say(f"warning: {stage.name} may stimulate {stage.duration_s:.0f} s, more than the "
                             f"{float(left):.0f} s of budget left: the driver stops it at the limit")  # fmt: skip
        self.console.go_ahead(stage, budget)
        self.stages.append(stage.name)

    def rest(self) -> None:
        """Wait out what is left of ``rest_s`` (or ``next_rest_s``) since the last stage ended, with a countdown; ``q``
        ends the session."""
        rest_s, setting = ((self.rest_s, "session.rest_s") if self.next_rest_s is None else
                           (self.next_rest_s, "session.rest_before_tests_s"))  # fmt: skip
        if self.last_stage_end_s is None or rest_s <= 0:
            return
        end = self.last_stage_end_s + rest_s
        if end - self.clock() <= 0:
            return
        self.console.say(f"rest: {end - self.clock():.0f} s before the next stage ({setting}={rest_s:g}); "
                         "q ends the session")  # fmt: skip
        self.console.drain()
        shown = math.inf
        while (left := end - self.clock()) > 0:
            whole = math.ceil(left)
            if whole < shown and (whole % COUNTDOWN_EVERY_S == 0 or whole <= 5):
                self.console.say(f"rest: {whole} s")
            shown = min(shown, whole)
            if self.console.stop_event.is_set():
                raise OperatorStop("stopped by the operator during a rest; stimulation is off")
            key = self.console.key(min(0.25, left)) if self.console.reads_keys else None
            if key in ("q", "Q"):
                raise OperatorStop("stopped by the operator during a rest; stimulation is off")
            if (key is None and not self.console.reads_keys) or key == EOF_KEY:
                self.sleep(min(0.25, left))
        self.console.say("rest over")


class SessionPlant:
    """A ``HardwarePlant`` whose every ``reset`` (an episode, a stimulating stage) first passes ``guard.before``
    with the next stage of ``plan``; everything else is the plant's own."""

    def __init__(self, plant: Any, guard: SessionGuard) -> None:
        self._plant = plant
        self.guard = guard
        self._plan: Iterator[Stage] | None = None

    def plan(self, stages: Iterator[Stage]) -> None:
        """The stages the next resets run, in order."""
        self._plan = iter(stages)

    def reset(self, *args: Any, **kwargs: Any) -> Any:
        stage = next(self._plan, None) if self._plan is not None else None
        if stage is None:
            stage = Stage("episode", self.guard.ceilings_ma, math.nan)
        self._plant.stop()
        self.guard.before(stage)
        return self._plant.reset(*args, **kwargs)

    def rest_next(self, seconds: float) -> None:
        """The rest before the next stage lasts ``seconds`` instead of the session's (``SessionGuard.rest_next``)."""
        self.guard.rest_next(seconds)

    def stop(self) -> None:
        self._plant.stop()
        self.guard.stage_ended()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._plant, name)
