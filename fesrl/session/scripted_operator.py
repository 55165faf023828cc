"""A scripted operator: runs a ``fesrl`` command with ``session.go_ahead=stdin`` and answers it over a pipe.

``python -m fesrl.session.scripted_operator [--motor-ma 16] [--tolerated-ma 34] [--decline STAGE] -- fesrl run
scenario=real ... session.go_ahead=stdin`` starts the command with its stdin and stdout on pipes, echoes every line
it prints, gives each go-ahead (``y``; ``n`` for a stage whose name contains ``--decline``) and, during the threshold
procedure, marks the motor threshold (``m``) once the current shown reaches ``--motor-ma`` and the tolerated level
(``t``) at ``--tolerated-ma`` (one value, or one per channel separated by commas). Exits with the command's exit code.
For tests and unattended emulator sessions: a person's session has a person at the keys.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys

LEVEL = re.compile(r"^threshold channel (\d+): ([0-9.]+) mA$")


def per_channel(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v.strip()]


def answer(line: str, state: dict[str, set[int]], motor: list[float], tolerated: list[float],
           decline: str | None, channel_order: list[int]) -> str | None:  # fmt: skip
    """The keys to send after ``line`` (None: nothing), updating ``state`` (pure but for ``state``)."""
    if line.startswith("go-ahead? ") and "press y" in line:
        return "n\n" if decline is not None and decline in line else "y\n"
    match = LEVEL.match(line)
    if match is None:
        return None
    channel, current = int(match.group(1)), float(match.group(2))
    if channel not in channel_order:
        channel_order.append(channel)
    i = channel_order.index(channel)
    motor_ma, tolerated_ma = motor[min(i, len(motor) - 1)], tolerated[min(i, len(tolerated) - 1)]
    if channel not in state["motor"] and current >= motor_ma:
        state["motor"].add(channel)
        return "m\n"
    if channel in state["motor"] and channel not in state["tolerated"] and current >= tolerated_ma:
        state["tolerated"].add(channel)
        return "t\n"
    return None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--motor-ma", default="16", help="current(s) at which to mark the motor threshold (mA)")
    parser.add_argument("--tolerated-ma", default="34", help="current(s) at which to mark the tolerated level (mA)")
    parser.add_argument("--decline", default=None, help="decline the go-ahead of a stage whose name contains this")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="-- the fesrl command and its overrides")
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("no command given")
    motor, tolerated = per_channel(args.motor_ma), per_channel(args.tolerated_ma)
    child = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1,
                             env={**os.environ, "PYTHONUNBUFFERED": "1"})  # fmt: skip
    assert child.stdin is not None and child.stdout is not None
    state: dict[str, set[int]] = {"motor": set(), "tolerated": set()}
    order: list[int] = []
    try:
        for line in child.stdout:
            sys.stdout.write(line)
            sys.stdout.flush()
            keys = answer(line.rstrip("\n"), state, motor, tolerated, args.decline, order)
            if keys is not None and child.poll() is None:
                try:
                    child.stdin.write(keys)
                    child.stdin.flush()
                except BrokenPipeError:
                    pass
    except KeyboardInterrupt:
        child.terminate()
    finally:
        try:
            child.stdin.close()
        except BrokenPipeError:
            pass
    return child.wait()


if __name__ == "__main__":
    raise SystemExit(main())
