"""Benchmark the hardware loop: period jitter and overruns at 50 Hz against ``fesrl emulate``, per protocol.

For each protocol the emulator runs in its own process (as a device would be), and this process runs the exact
production path of ``scenario=real``: the RehaStim driver over a pty, two BNO055 drivers with the background
reader, the hardware plant's fixed-rate loop, the env, and the shipped PID tracking a slow sine for
``--duration-s`` s. Jitter is how late each tick woke after its deadline (overruns included).

    python scripts/bench_realtime.py [--duration-s 60] [--protocols rehastim1 rehastim2] [--out bench_realtime.json]

Target (issue 6): p99 jitter <= 2 ms at 50 Hz on this machine. ``--collector held default`` runs the loop as the
plant does (no automatic garbage collection during an episode) and with Python's default collector, observed, and
reports the collections that ran and the longest one (``fesrl.plants.collector``). Also reported: the duration of
one control step's work (act, stimulator update with its ack, sensor check, logging), p50/p99, against the 20 ms
period, and the load average after the run (this machine is shared: other jobs delay the emulator's and the IMU
reader's threads, and with more runnable jobs than cores an angle can age past the 0.1 s limit, which ends the run as
it should).

``--live off on`` runs each case without and with the live view (``fesrl.live``), a viewer connected over the
WebSocket and subscribed to every topic (reading in its own thread, as the Foxglove app would), and prints the ratio
on/off of p99 jitter and of the oldest angle (issue 25: the view must not delay the loop).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_module

from fesrl.plants.collector import CollectorHold

TARGET_P99_JITTER_MS = 2.0


def start_emulator(protocol: str) -> tuple[subprocess.Popen, list[str]]:
    """``fesrl emulate`` in a subprocess and the overrides it prints."""
    process = subprocess.Popen([sys.executable, "-m", "fesrl.cli", "emulate", f"stimulator={protocol}"],
                               stdout=subprocess.PIPE, text=True)  # fmt: skip
    assert process.stdout is not None
    for line in process.stdout:
        if line.startswith("overrides: "):
            # keep reading what it says next (its events, its held-up notes), so that a full pipe never blocks it
            threading.Thread(target=lambda: [print(f"  {text}", end="") for text in process.stdout if
                                             "held up" in text], daemon=True).start()  # fmt: skip
            return process, line.split(" ", 1)[1].split()
    raise RuntimeError(f"fesrl emulate stimulator={protocol} did not start")


def sine_trajectory(duration_s: float) -> np.ndarray:
    """A 50-70 deg sine with a 10 s period, sampled every 0.1 s, as ``(time_s, target)`` rows."""
    t = np.arange(0.0, duration_s + 0.05, 0.1)
    return np.column_stack([t, 60.0 + 10.0 * np.sin(2 * np.pi * t / 10.0)])


class ObservedCollector(CollectorHold):
    """Python's default collector, only observed: what the hardware plant ran with before it held the collector."""

    def hold(self) -> float:
        self.pauses.install()
        return 0.0

    def release(self) -> None:
        self.pauses.remove()


class Viewer(threading.Thread):
    """A WebSocket client on the live view that subscribes to every advertised channel and reads all it gets."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        self.port, self.frames, self.stop = port, 0, threading.Event()

    def run(self) -> None:
        asyncio.run(self._read())

    async def _read(self) -> None:
        import websockets

        from fesrl.live.server import SUBPROTOCOL

        async with websockets.connect(f"ws://127.0.0.1:{self.port}", subprotocols=[SUBPROTOCOL]) as ws:
            subscribed: set[int] = set()
            while not self.stop.is_set():
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.5)
                except TimeoutError:
                    continue
                if isinstance(frame, bytes):
                    self.frames += 1
                    continue
                message = json.loads(frame)
                if message.get("op") == "advertise":
                    new = [c["id"] for c in message["channels"] if c["id"] not in subscribed]
                    subscribed.update(new)
                    await ws.send(json.dumps({"op": "subscribe",
                                              "subscriptions": [{"id": i, "channelId": i} for i in new]}))


@contextlib.contextmanager
def live_view(on: bool):  # type: ignore[no-untyped-def]
    """The live view installed with a connected viewer (``on``), else nothing; yields the viewer or None."""
    if not on:
        yield None
        return
    from fesrl import live
    from fesrl.live.server import LiveView

    view = LiveView.start(port=0)
    live.install(view)
    viewer = Viewer(view.port)
    viewer.start()
    try:
        yield viewer
    finally:
        live.install(None)
        viewer.stop.set()
        viewer.join(timeout=5)
        view.close()


def bench(
    protocol: str, duration_s: float, max_sample_age_s: float, overrides: list[str], collector: str = "held",
    live_on: bool = False,
) -> dict[str, float]:
    from fesrl.control.pid import PidController
    from fesrl.plants.hardware import HardwareError
    from fesrl.real_session import real_env
    from fesrl.runner.episodes import logged_episode
    from fesrl.session_devices import hardware_plant

    emulator, device_overrides = start_emulator(protocol)
    try:
        with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
            cfg = compose("config", [*device_overrides, "scenario=real", f"stimulator={protocol}", "controller=pid",
                                     "command=eval", "progress=false", "session.go_ahead=auto",  # no one to ask
                                     f"scenario.sensor.max_sample_age_s={max_sample_age_s}", *overrides])  # fmt: skip
        with tempfile.TemporaryDirectory() as run_dir, hardware_plant(cfg, Path(run_dir)) as plant:
            if collector == "default":
                plant.collector = ObservedCollector()
            env = real_env(cfg, plant)
            controller = PidController("vertical", dt_s=env.dt)
            stopped, rmse = "", float("nan")
            frames = 0
            try:  # logged to MCAP as a session's episode is
                with live_view(live_on) as viewer:
                    episode = logged_episode(env, controller, Path(run_dir) / "bench.mcap", {"bench": protocol},
                                             options={"trajectory": sine_trajectory(duration_s)})  # fmt: skip
                    frames = 0 if viewer is None else viewer.frames
                rmse = float(episode.rmse)
            except HardwareError as error:  # a stale angle ends the run as it would end a session
                stopped = f"{plant.clock.elapsed_s():.1f} s in: {error}"
            stats = plant.timing()
            sensing = plant.sensing_stats()
        return {
            **stats.as_dict(),
            **sensing,
            "collector": collector,
            "live_view": "on" if live_on else "off",
            "viewer_frames": frames,
            "stopped": stopped,
            "tracking_rmse_deg": rmse,
            "duration_s": duration_s,
            "max_sample_age_s": max_sample_age_s,
            "load_average_1min_after": os.getloadavg()[0],
        }
    finally:
        emulator.terminate()
        emulator.wait(timeout=10)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=60.0)
    parser.add_argument("--protocols", nargs="+", default=["rehastim1", "rehastim2"])
    parser.add_argument("--max-sample-age-s", type=float, default=0.1,
                        help="staleness limit of the angle (raise it on a machine busy with other jobs)")
    parser.add_argument("--collector", nargs="+", choices=["held", "default"], default=["held"],
                        help="held: the plant's (no automatic collection during an episode); default: Python's, "
                        "observed (the comparison that shows what a full collection costs the loop)")
    parser.add_argument("--live", nargs="+", choices=["off", "on"], default=["off"],
                        help="run without and/or with the live view and a connected viewer (ratio on/off printed)")
    parser.add_argument("--out", type=Path, default=Path("bench_realtime.json"))
    parser.add_argument("overrides", nargs="*", help="config overrides, e.g. scenario.sensor.timeout_s=0.05")
    args = parser.parse_args()
    results = {f"{p}/{c}" + ("/live" if v == "on" else ""):
               bench(p, args.duration_s, args.max_sample_age_s, args.overrides, c, v == "on")
               for p in args.protocols for c in args.collector for v in args.live}  # fmt: skip
    print(f"{'protocol/collector':<20}{'ticks':>7}{'overruns':>10}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}"
          f"{'work p50':>10}{'work p99':>10}{'age max':>9}{'timeouts':>10}{'gc runs':>9}{'gc max':>8}"
          f"  target p99 <= {TARGET_P99_JITTER_MS} ms")  # fmt: skip
    for name, r in results.items():
        verdict = "met" if r["jitter_p99_ms"] <= TARGET_P99_JITTER_MS else "NOT met"
        print(f"{name:<20}{r['ticks']:>7}{r['overruns']:>10}{r['jitter_p50_ms']:>9.3f}{r['jitter_p99_ms']:>9.3f}"
              f"{r['jitter_max_ms']:>9.2f}{r['busy_p50_ms']:>10.2f}{r['busy_p99_ms']:>10.2f}"
              f"{r['angle_age_max_ms']:>9.1f}{r['angle_timeouts']:>10}{r['gc_collections']:>9}"
              f"{r['gc_pause_max_ms']:>8.1f}  {verdict}")
        if r["stopped"]:
            print(f"  {name} stopped {r['stopped']}")
    for name, r in list(results.items()):
        on = results.get(f"{name}/live")
        if on is not None:
            ratio = {k: on[k] / r[k] if r[k] else float("nan") for k in ("jitter_p99_ms", "angle_age_max_ms")}
            results[f"{name}/live_ratio"] = ratio
            print(f"{name}: live view on/off, p99 jitter x{ratio['jitter_p99_ms']:.2f}, oldest angle "
                  f"x{ratio['angle_age_max_ms']:.2f} ({on['viewer_frames']} frames to the viewer)")
    args.out.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
