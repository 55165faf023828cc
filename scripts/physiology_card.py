"""Physiology card: measure each simulated person against the calibration targets of docs/simulated_person.md.

For every person preset (``fesrl/configs/person/*.yaml``) and scenario: the rest angle of the relaxed vertical arm,
the steady angle against constant intensity, the time constant stimulation takes to halve the stimulated muscles'
force (Riener and 3CC-r) and how much rest gives back, whether each test's highest target stays reachable at the
fatigue the shipped PID ends it with, and cycling's sustained cadence. Prints a table, writes
``physiology_card.json`` and ``physiology_card.png``/``.svg`` into ``--out``. Exit code 1 only when a calibrated
preset (``CALIBRATED_PRESETS``) misses a target; a drawn person outside a target, or a test it cannot reach, is
reported as a fact about that person.

    python scripts/physiology_card.py [--out docs/figures] [--preset nominal ...]
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from fesrl.control.pid import PidController, shipped_gains
from fesrl.envs.scenarios import make_env
from fesrl.envs.trajectories import test_trajectory
from fesrl.eval.physiology_card import (
    channel_action,
    end_of_test_fitness,
    fatigue_course,
    intensity_to_hold,
    reachable_after_fatigue,
    rest_trace_deg,
    steady_curve,
)
from fesrl.eval.plots import save_figure

SCENARIOS = ("vertical", "horizontal", "cycling")
TESTS = (("vertical", "ramp"), ("vertical", "square_70_20"), ("horizontal", "horizontal_6min"),
         ("cycling", "cadence_steps"))  # fmt: skip
REST_STARTS_DEG = (0.0, 20.0, 60.0, 110.0)
INTENSITIES = np.linspace(0.0, 1.0, 11)
FATIGUE_MODELS = ("riener", "3cc")
CALIBRATED_PRESETS = ("nominal",)
"""Presets calibrated to the targets (docs/simulated_person.md): the card fails (exit 1) when one of them misses one.
The others are drawn persons (``population``): where they fall outside a target, or a test trajectory is out of
their reach, that is a fact about the person, reported, not a failure of the card."""


@dataclass
class Row:
    """One calibration target, measured."""

    preset: str
    scenario: str
    target: str
    bound: str
    value: float
    passed: bool
    feasibility: bool = False
    """A test trajectory's reachability: a fact about this person (reported), not a target the card requires."""


def preset_names() -> list[str]:
    folder = resources.files("fesrl") / "configs" / "person"
    return sorted(p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml"))


def shipped_pid(scenario: str, dt_s: float) -> PidController:
    return PidController(scenario, shipped_gains(scenario), dt_s=dt_s)


def measure(preset: str) -> tuple[list[Row], dict]:
    """Every target for one preset; returns the rows and the curves the figure draws."""
    rows: list[Row] = []
    curves: dict = {"rest": {}, "steady": {}, "force": {}}

    def add(scenario: str, target: str, bound: str, value: float, passed: bool, feasibility: bool = False) -> None:
        rows.append(Row(preset, scenario, target, bound, float(value), bool(passed), feasibility))

    for start in REST_STARTS_DEG:
        trace = rest_trace_deg("vertical", start, 5.0, person=preset)
        curves["rest"][start] = trace.tolist()
        add("vertical", f"rest angle 5 s after release at {start:.0f} deg", "<= 10 deg", trace[-1], trace[-1] <= 10.0)
    hold_20 = intensity_to_hold("vertical", 20.0, person=preset)
    add("vertical", "intensity holding 20 deg (rested)", "<= 0.3", hold_20, hold_20 <= 0.3)
    hold_100 = intensity_to_hold("vertical", 100.0, person=preset)
    add("vertical", "intensity reaching 100 deg (no fatigue)", "<= 0.7", hold_100, hold_100 <= 0.7)
    for scenario in ("vertical", "horizontal"):  # the target is the vertical arm's; horizontal is drawn only
        curves["steady"][scenario] = steady_curve(scenario, INTENSITIES, person=preset).tolist()
    steps = np.diff(curves["steady"]["vertical"])
    add("vertical", "largest steady-angle change per 0.1 intensity", "<= 25 deg, all > 0", steps.max(),
        steps.max() <= 25.0 and bool(np.all(steps > 0.0)))  # fmt: skip
    for scenario in SCENARIOS:
        for model in FATIGUE_MODELS:
            course = fatigue_course(scenario, stimulated_s=240.0, rest_s=180.0, person=preset, fatigue=model)
            curves["force"][f"{scenario}/{model}"] = {
                "time_s": course.time_s[::10].tolist(),
                "force": (course.force_n / course.force_n.max())[::10].tolist(),
                "fitness": course.fitness[::10].tolist(),
            }
            half = course.halving_time_s()
            add(scenario, f"{model}: force halves under constant 0.8 after (s)", "60-180 s", half, 60 <= half <= 180)
            back = course.recovered_fraction(180.0)
            add(scenario, f"{model}: lost force back after 3 min rest", ">= 0.5", back, back >= 0.5)
    for scenario, trajectory in TESTS:
        env = make_env(scenario, person=preset)
        tired = end_of_test_fitness(env, shipped_pid(scenario, env.dt), trajectory)
        reach = reachable_after_fatigue(scenario, tired, person=preset)
        highest = float(test_trajectory(scenario, trajectory)[:, 1].max())
        add(scenario, f"{trajectory}: reachable at its end-of-test fitness {tired.mean():.2f} (target max "
            f"{highest:.0f})", f">= {highest:.0f}", reach, reach >= highest, feasibility=True)  # fmt: skip
    env = make_env("cycling", person=preset, episode_s=70.0)
    observation, _ = env.reset(seed=0, options={"trajectory": [[0.0, 35.0], [70.0, 35.0]]})
    cadence = []
    for _ in range(round(60.0 / env.dt)):
        observation, *_ = env.step(channel_action(env, 1.0, observation))
        cadence.append(float(observation[1]))
    slowest = min(cadence[round(5.0 / env.dt) :])
    add("cycling", "slowest cadence, 5-60 s of the pattern at full intensity", ">= 30 RPM", slowest, slowest >= 30.0)
    return rows, curves


def figure(path: Path, preset: str, curves: dict) -> Path:
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for start, trace in curves["rest"].items():
        axes[0].plot(np.arange(1, len(trace) + 1) * 0.1, trace, label=f"from {start:.0f} deg")
    axes[0].axhline(10.0, color="k", ls=":", lw=1)
    axes[0].set(title="relaxed vertical arm", xlabel="time (s)", ylabel="elbow angle (deg)")
    axes[0].legend(fontsize=8)
    for scenario, angles in curves["steady"].items():
        axes[1].plot(INTENSITIES, angles, "o-", label=scenario + (" (biceps only)" if scenario == "horizontal" else ""))
    axes[1].set(title="steady angle, no fatigue", xlabel="constant intensity", ylabel="elbow angle (deg)")
    axes[1].legend(fontsize=8)
    for key, course in curves["force"].items():
        axes[2].plot(course["time_s"], 100.0 * np.asarray(course["fitness"]),
                     ls="-" if key.endswith("riener") else "--", label=key)  # fmt: skip
    axes[2].axvspan(0, 240, color="0.92")
    axes[2].axhline(50.0, color="k", ls=":", lw=1)
    axes[2].set(title="constant intensity 0.8 (shaded), then rest", xlabel="time (s)",
                ylabel="% max force of the stimulated muscles")  # fmt: skip
    axes[2].legend(fontsize=7)
    fig.suptitle(f"person={preset}: physiology card (python scripts/physiology_card.py)")
    fig.tight_layout()
    return save_figure(fig, path)


def verdict(rows: list[Row]) -> tuple[str, int]:
    """The card's summary line and exit code: 1 only when a calibrated preset misses a target."""
    targets = [row for row in rows if not row.feasibility]
    failed = [row for row in targets if not row.passed and row.preset in CALIBRATED_PRESETS]
    outside = [f"{row.preset}: {row.target}" for row in targets
               if not row.passed and row.preset not in CALIBRATED_PRESETS]  # fmt: skip
    infeasible = [f"{row.preset}: {row.target.split(':')[0]}" for row in rows if row.feasibility and not row.passed]
    met = sum(row.passed for row in targets)
    text = (f"{met} of {len(targets)} targets met ({len(failed)} missed by a calibrated preset); outside a target, a "
            f"fact about that drawn person: {'; '.join(outside) or 'none'}; test trajectories infeasible for their "
            f"person: {', '.join(infeasible) or 'none'}")  # fmt: skip
    return text, 1 if failed else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("outputs/physiology_card"), help="output directory")
    parser.add_argument("--preset", action="append", help="person preset (repeatable; default: every preset)")
    args = parser.parse_args(argv)
    presets = args.preset or preset_names()
    unknown = sorted(set(presets) - set(preset_names()))
    if unknown:
        print(f"physiology_card: error: unknown preset {unknown[0]!r}; choose from {', '.join(preset_names())}",
              file=sys.stderr)  # fmt: skip
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    rows: list[Row] = []
    for preset in presets:
        preset_rows, curves = measure(preset)
        rows += preset_rows
        figure(args.out / ("physiology_card" if len(presets) == 1 else f"physiology_card_{preset}"), preset, curves)
    print("| person | scenario | target | bound | measured | met |\n|---|---|---|---|---|---|")
    for row in rows:
        met = ("feasible" if row.passed else "**infeasible**") if row.feasibility else (
            "yes" if row.passed else "**NO**")  # fmt: skip
        print(f"| {row.preset} | {row.scenario} | {row.target} | {row.bound} | {row.value:.3g} | {met} |")
    (args.out / "physiology_card.json").write_text(json.dumps([row.__dict__ for row in rows], indent=1) + "\n")
    text, code = verdict(rows)
    print(f"{text}; written to {args.out}")
    return code


if __name__ == "__main__":
    raise SystemExit(main())
