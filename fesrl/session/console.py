"""The operator's keys and the go-ahead before every stimulating stage (``session.go_ahead``).

``ask``: the controlling terminal in cbreak mode, one key at a time (``y`` gives the go-ahead, any other key stops).
``stdin``: the same keys read from standard input whatever it is (a pipe from a scripted operator; blanks and
newlines are ignored so that ``y\\n`` is one answer; end of input declines every later go-ahead). ``auto``: every
go-ahead is given without asking, said on stdout: the explicit opt-out of a non-interactive run (on a terminal the
stop keys still work).

While a stage stimulates, ``q`` (and, on a terminal, Enter) sets the plant's ``stop_event``: stimulation stops at
the next loop tick. Ctrl-C is SIGINT (cbreak mode keeps it), which ``fesrl.stim.rehastim.stop_on_signals`` handles.
"""

from __future__ import annotations

import os
import queue
import select
import sys
import termios
import threading
import tty
from dataclasses import dataclass
from typing import TextIO

from fesrl.plants.hardware import OperatorStop

GO_AHEAD_MODES = ("ask", "stdin", "auto")
GO_KEY = "y"
STOP_KEYS = ("q", "Q")
TERMINAL_STOP_KEYS = ("\n", "\r")
"""Enter stops stimulation on a terminal too (a scripted operator's newlines separate its answers)."""
EOF_KEY = ""
"""What ``OperatorConsole.key`` returns once standard input has ended."""
POLL_S = 0.05
"""How often the reader thread looks for a key, and a waiting prompt for the session's stop (s)."""


class Declined(OperatorStop):
    """The operator did not give the go-ahead (another key, or the scripted operator's input ended)."""


@dataclass(frozen=True)
class Stage:
    """A stage that stimulates, as the go-ahead names it.

    Attributes:
        name: e.g. ``staircase``, ``fine-tuning episode 3 of 5``, ``test ramp``.
        max_current_ma: the highest current it may deliver per channel (mA), the configured ceiling.
        duration_s: how long it stimulates at most (s).
    """

    name: str
    max_current_ma: tuple[float, ...]
    duration_s: float

    def describe(self) -> str:
        currents = ", ".join(f"{c:g}" for c in self.max_current_ma)
        return f"{self.name}: up to {currents} mA for at most {self.duration_s:.0f} s"


def stdin_is_terminal() -> bool:
    try:
        return sys.stdin is not None and sys.stdin.isatty()
    except (AttributeError, OSError, ValueError):  # no stdin, or a test runner's stand-in
        return False


def check_go_ahead_mode(mode: str, is_terminal: bool) -> str | None:
    """Why ``mode`` cannot run with this standard input (one line), or None (pure)."""
    if mode == "ask" and not is_terminal:
        return ("standard input is not a terminal, so no operator can give the go-ahead before stimulation: run it "
                "from a terminal, or set session.go_ahead=stdin (answers piped in) or session.go_ahead=auto")
    return None


class OperatorConsole:
    """The operator's keys for one session (a context manager: the terminal is restored after).

    Args:
        mode: ``ask``, ``stdin`` or ``auto`` (module docstring).
        stop_event: set by a stop key while ``watching`` (a stage stimulates).
        stream: where the keys come from (default ``sys.stdin``).
        out: where prompts go (default ``sys.stdout``).
    """

    def __init__(self, mode: str, stop_event: threading.Event | None = None, stream: TextIO | None = None,
                 out: TextIO | None = None) -> None:  # fmt: skip
        if mode not in GO_AHEAD_MODES:
            raise ValueError(f"session.go_ahead={mode!r} is not one of {', '.join(GO_AHEAD_MODES)}")
        self.mode = mode
        self.stop_event = stop_event or threading.Event()
        self.stream = stream or sys.stdin
        self.out = out or sys.stdout
        self.watching = False
        """While true, a stop key sets ``stop_event``."""
        self._keys: queue.Queue[str] = queue.Queue()
        self._done = threading.Event()
        self._ended = False
        self.terminal = False
        self._thread: threading.Thread | None = None
        self._saved: list | None = None
        self._fd: int | None = None

    @property
    def reads_keys(self) -> bool:
        return self.mode != "auto"

    def __enter__(self) -> OperatorConsole:
        self.terminal = False
        if not self.reads_keys and not (self.stream is sys.stdin and stdin_is_terminal()):
            return self  # auto without a terminal: nothing to read (stdin may be anything)
        self._fd = self.stream.fileno()
        self.terminal = os.isatty(self._fd)
        if self.terminal:
            self._saved = termios.tcgetattr(self._fd)
            tty.setcbreak(self._fd)
        self._thread = threading.Thread(target=self._read, name="operator keys", daemon=True)
        self._thread.start()
        print("fesrl: press q to stop stimulation at any moment (Ctrl-C too)", file=sys.stderr)
        return self

    def __exit__(self, *exc: object) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join(timeout=0.5)
        if self._saved is not None and self._fd is not None:
            termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)
            self._saved = None

    def _read(self) -> None:
        assert self._fd is not None
        while not self._done.is_set():
            ready, _, _ = select.select([self._fd], [], [], POLL_S)
            if not ready:
                continue
            data = os.read(self._fd, 64)
            if not data:
                self._keys.put(EOF_KEY)
                return
            for key in data.decode(errors="replace"):
                self._dispatch(key)

    def _dispatch(self, key: str) -> None:
        stops = STOP_KEYS + (TERMINAL_STOP_KEYS if self.terminal else ())
        if self.watching and key in stops:
            self.stop_event.set()
        if not self.terminal and key.isspace():
            return  # a scripted operator's separators
        self._keys.put(key)

    def drain(self) -> None:
        """Forget the keys pressed so far (during a stage, before a prompt)."""
        while True:
            try:
                key = self._keys.get_nowait()
            except queue.Empty:
                return
            if key == EOF_KEY:
                self._ended = True

    def key(self, timeout_s: float) -> str | None:
        """The next key within ``timeout_s`` s (None if none); ``EOF_KEY`` once the input has ended."""
        if self._ended or not self.reads_keys:
            return EOF_KEY if self._ended else None
        try:
            key = self._keys.get(timeout=timeout_s)
        except queue.Empty:
            return None
        if key == EOF_KEY:
            self._ended = True
        return key

    def say(self, line: str) -> None:
        print(line, file=self.out, flush=True)

    def go_ahead(self, stage: Stage, budget: str) -> None:
        """Ask for the go-ahead of ``stage`` (``budget``: the stimulation budget left, in words); raises ``Declined``
        unless the operator presses ``y`` (``auto``: given)."""
        question = f"go-ahead? {stage.describe()}; {budget}"
        if not self.reads_keys:
            self.say(f"{question} -- given (session.go_ahead=auto)")
            return
        self.drain()
        self.say(f"{question} -- press {GO_KEY} to start, any other key stops the session")
        while True:
            key = self.key(POLL_S)
            if key is None:
                if self.stop_event.is_set():
                    raise Declined(f"stopped while waiting for the go-ahead of {stage.name}")
                continue
            if key == GO_KEY:
                self.say(f"go-ahead given: {stage.name}")
                return
            what = "the operator's input ended" if key == EOF_KEY else f"key {key!r}"
            raise Declined(f"no go-ahead for {stage.name} ({what}); stimulation is off")
