"""One row per full-length session under outputs/realtime_sessions/session_*: result, wall time, test RMSEs, the
recorded episodes' loop timing, the emulator's late wake-ups and the live viewer's message count.

    python outputs/realtime_sessions/summarize.py outputs/realtime_sessions/session_s9_*
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path


def timing(record: dict | None) -> str:
    if not record:
        return "-"
    keys = ("ticks", "overruns", "jitter_max_ms", "angle_age_max_ms", "angle_grace_uses")
    values = [record.get(k) for k in keys]
    return ", ".join("?" if v is None else (f"{v:.1f}" if isinstance(v, float) else str(v)) for v in values)


def row(folder: Path) -> str:
    result = (folder / "result.txt").read_text().strip() if (folder / "result.txt").is_file() else "running"
    metrics_path = folder / "run" / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.is_file() else {}
    evaluation = metrics.get("eval") or {}
    rmse = " / ".join(f"{evaluation[t]['rmse']:.2f}" for t in ("ramp", "square_70_20") if t in evaluation) or "-"
    log = (folder / "run" / "emulator.log")
    late = [float(m) for m in re.findall(r"woke (\d+) ms late", log.read_text())] if log.is_file() else []
    watch = folder / "live_watch.json"
    messages = json.loads(watch.read_text()).get("total") if watch.is_file() else None
    stop = ""
    session_log = folder / "session.log"
    if session_log.is_file():
        errors = [line for line in session_log.read_text().splitlines() if line.startswith("fesrl: error")]
        stop = errors[-1][:160] if errors else ""
    return (f"| {folder.name} | {result} | {rmse} | {timing(metrics.get('timing'))} | "
            f"{timing(metrics.get('eval_timing'))} | {len(late)}, {max(late, default=0):.0f} ms | {messages} | {stop} |")


if __name__ == "__main__":
    print("| session | result | `ramp` / `square_70_20` RMSE (deg) | last fine-tuning episode: ticks, overruns, jitter max "
          "ms, oldest angle ms, grace uses | last test episode: same | emulator late (times, longest) | viewer "
          "messages | stop |")
    print("|---|---|---|---|---|---|---|---|")
    for path in sys.argv[1:]:
        print(row(Path(path)))
