"""Stop-path latency on both RehaStims, against the project's emulators over real ptys: how long after the loop's
last word the emulator's channel output reads 0 mA.

Paths (each trial: start, stimulate at 50 Hz for ``--warmup-s``, then the event):

- ``deadman``: the loop stops updating (the driver alone); from the device's receipt of the last update to 0 mA.
- ``exception``: ``act`` raises inside ``run_episode`` on a ``HardwarePlant``; from the raise to 0 mA.
- ``operator``: the operator's stop event is set mid-hold; from setting it to 0 mA.
- ``stale``: the angle sensor freezes; from its last fresh sample to 0 mA (bounded by ``max_sample_age_s``).

Usage::

    python scripts/bench_deadman.py --trials 20 --out outputs/bench_deadman.json

Prints a table (p50 and max in ms per device and path) and writes the trials as JSON.
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from pathlib import Path

import numpy as np

from fesrl.control.rollout import run_episode
from fesrl.emulator.stimulator import PtyDeviceServer, ScienceMode1Device, ScienceMode2Device
from fesrl.envs.fes_env import FesEnv
from fesrl.envs.scenarios import scenario_defaults
from fesrl.envs.tasks import arm_task
from fesrl.plants.hardware import AngleSample, HardwareError, HardwarePlant
from fesrl.stim.current import CurrentRange
from fesrl.stim.limits import StimulationLimits
from fesrl.stim.rehastim import Stimulator, make_stimulator
from fesrl.stim.stimulator import DEADMAN_S

DEVICES = {"rehastim1": ScienceMode1Device, "rehastim2": ScienceMode2Device}
LOOP_S = 0.02
MAX_SAMPLE_AGE_S = 0.1
RANGE = CurrentRange(10, 40, 300)
UPDATES = ("ChannelListUpdate", "StartChannelListMode")


class OffTime:
    """The emulator's output callback: when channel 1 last went to 0 mA (monotonic s)."""

    def __init__(self) -> None:
        self.off_at: float | None = None

    def __call__(self, now_s: float, outputs: tuple) -> None:
        if outputs[0].current_ma == 0:
            self.off_at = now_s

    def wait(self, timeout_s: float = 3.0) -> float:
        deadline = time.monotonic() + timeout_s
        while self.off_at is None and time.monotonic() < deadline:
            time.sleep(0.001)
        if self.off_at is None:
            raise RuntimeError("the output never went to 0 mA")
        return self.off_at


class Angle:
    """A fresh angle at every read, until ``freeze()``."""

    timeouts = 0

    def __init__(self) -> None:
        self.frozen: AngleSample | None = None

    def freeze(self) -> float:
        self.frozen = AngleSample(20.0, time.monotonic())
        return self.frozen.time_s

    def latest(self) -> AngleSample:
        return self.frozen or AngleSample(20.0, time.monotonic())

    def reader_stats(self) -> dict[str, float]:
        return {}

    def reset_stats(self) -> None:
        pass

    def close(self) -> None:
        pass


class Policy:
    """0.5 every step; at step ``fail_at`` it raises (and records when)."""

    def __init__(self, fail_at: int | None = None) -> None:
        self.fail_at, self.steps, self.raised_at = fail_at, 0, 0.0

    def reset(self, obs: np.ndarray) -> None:
        self.steps = 0

    def act(self, obs: np.ndarray, explore: bool = False) -> np.ndarray:
        self.steps += 1
        if self.steps == self.fail_at:
            self.raised_at = time.monotonic()
            raise RuntimeError("policy failed")
        return np.array([0.5])

    def observe(self, transition: object) -> None:
        pass


def driver(kind: str, server: PtyDeviceServer) -> Stimulator:
    return make_stimulator(kind, port=server.device_path, channels=(1,), current_ranges=[RANGE], timeout_s=0.1,
                           limits=StimulationLimits(), deadman_s=DEADMAN_S)  # fmt: skip


def env_on(stim: Stimulator, angle: Angle, stop_event: threading.Event) -> FesEnv:
    plant = HardwarePlant(stim, angle, LOOP_S, max_sample_age_s=MAX_SAMPLE_AGE_S, stop_event=stop_event)
    defaults = scenario_defaults("vertical")
    return FesEnv(plant, arm_task("vertical"), defaults.training_targets, control_period_s=0.1, episode_s=5.0,
                  observation_bounds=defaults.observation_bounds)  # fmt: skip


def trial(kind: str, path: str, warmup_s: float) -> float:
    """One trial's latency in s."""
    off = OffTime()
    with PtyDeviceServer(DEVICES[kind](), on_output=off) as server, driver(kind, server) as stim:
        if path == "deadman":
            stim.start()
            for _ in range(round(warmup_s / LOOP_S)):
                stim.set_intensity(np.array([0.5]))
                time.sleep(LOOP_S)
            off.off_at = None
            last_update = max(t for t, m in server.device.history if type(m).__name__ in UPDATES)
            return off.wait() - last_update
        angle, stop_event = Angle(), threading.Event()
        env = env_on(stim, angle, stop_event)
        steps = round(warmup_s / 0.1)
        policy = Policy(fail_at=steps + 1 if path == "exception" else None)
        started = {}

        def event() -> None:
            time.sleep(warmup_s)
            off.off_at = None
            if path == "operator":
                started["at"] = time.monotonic()
                stop_event.set()
            elif path == "stale":
                started["at"] = angle.freeze()

        if path != "exception":
            threading.Thread(target=event, daemon=True).start()
        else:
            off.off_at = None  # the output goes on at the first step; the raise comes after warmup
        try:
            run_episode(env, policy)
        except (RuntimeError, HardwareError):
            pass
        start = policy.raised_at if path == "exception" else started["at"]
        return off.wait() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--warmup-s", type=float, default=0.4)
    parser.add_argument("--paths", default="deadman,exception,operator,stale")
    parser.add_argument("--out", type=Path, default=Path("outputs/bench_deadman.json"))
    args = parser.parse_args()
    results: dict[str, dict[str, list[float]]] = {}
    for kind in DEVICES:
        for path in args.paths.split(","):
            latencies = [trial(kind, path, args.warmup_s) for _ in range(args.trials)]
            results.setdefault(kind, {})[path] = [1e3 * s for s in latencies]
    print(f"stop latency to 0 mA on the emulator's output, ms ({args.trials} trials; deadman_s={DEADMAN_S} s, "
          f"max_sample_age_s={MAX_SAMPLE_AGE_S} s)")
    print(f"| {'device':<10} | {'path':<10} | {'p50 ms':>7} | {'max ms':>7} |")
    print(f"|{'-' * 12}|{'-' * 12}|{'-' * 9}|{'-' * 9}|")
    for kind, paths in results.items():
        for path, ms in paths.items():
            print(f"| {kind:<10} | {path:<10} | {np.median(ms):7.1f} | {max(ms):7.1f} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    summary = {kind: {path: {"p50_ms": float(np.median(ms)), "max_ms": float(max(ms)), "trials_ms": ms}
                      for path, ms in paths.items()} for kind, paths in results.items()}  # fmt: skip
    args.out.write_text(json.dumps({"deadman_s": DEADMAN_S, "max_sample_age_s": MAX_SAMPLE_AGE_S,
                                    "trials": args.trials, "results": summary}, indent=2) + "\n")  # fmt: skip
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
