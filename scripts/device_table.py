"""The device-model table: each controller's RMSE and stimulation TV per device model and modulation.

Reads every run under the given paths (its ``config.yaml`` and ``metrics.json``: a sweep's jobs differ only in
``stimulator.device`` and ``stimulator.modulation``, which ``fesrl report`` would not tell apart), groups their
evaluations by (controller, device, modulation, trajectory) and prints a markdown table of the mean, the median
and the spread (min-max) over runs (seeds, and persons where they differ: ``person=population person.seed=K``),
and writes it as JSON. Made for::

    fesrl eval -m controller=pid stimulator.device=ideal,rehastim1,rehastim2 \
        stimulator.modulation=current,pulse_width,charge hydra.sweep.dir=outputs/device_table/pid_eval
    fesrl run -m seed=0,1,2 stimulator.device=... stimulator.modulation=... hydra.sweep.dir=outputs/device_table/sac

    python scripts/device_table.py outputs/device_table/pid_eval outputs/device_table/sac --out device_table.json

and, for the modulation on the population (the held-out persons, docs/population.md)::

    fesrl eval -m controller=pid person=population person.seed=range(1000,1010) \
        stimulator.device=ideal,rehastim1,rehastim2 stimulator.modulation=current,pulse_width,charge \
        hydra.sweep.dir=outputs/device_table/pid_population
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections import defaultdict
from pathlib import Path

import yaml

from fesrl.eval.population import person_label

DEVICES = ("ideal", "rehastim1", "rehastim2")
MODULATIONS = ("current", "pulse_width", "charge")


IDENTITY = "current = charge"
"""The ideal device on the person's reference channel gives the person the gate's intensity under either
modulation (``fesrl.envs.stimulation.SimulatedStimulator.is_identity``): one physics, one row."""


def device_of(config: dict) -> tuple[str, str]:
    """``(device, modulation)`` of a run's resolved config (null device: ideal, a simulated scenario's; the ideal
    device's ``current`` and ``charge`` on the reference channel, no range set: ``IDENTITY``)."""
    stimulator = config.get("stimulator") or {}
    device, modulation = str(stimulator.get("device") or "ideal"), str(stimulator.get("modulation") or "current")
    on_reference = all(stimulator.get(key) is None for key in ("current_min_ma", "current_max_ma", "pulse_width_us"))
    if device == "ideal" and modulation in ("current", "charge") and on_reference:
        return device, IDENTITY
    return device, modulation


def run_dirs(path: Path) -> list[Path]:
    """Every run directory (one with ``metrics.json`` and ``config.yaml``) at or under ``path``."""
    return sorted(p.parent for p in path.rglob("metrics.json") if (p.parent / "config.yaml").is_file())


def evaluations(run_dir: Path) -> list[tuple[str, str, str, str, tuple[str, int], dict]]:
    """``(controller, device, modulation, trajectory, (person, seed), metrics)`` of a run's evaluations: its
    controller's, and the shipped PID's that a learning run evaluates beside it (``baseline_pid``), on the same
    device."""
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    record = json.loads((run_dir / "metrics.json").read_text())
    device, modulation = device_of(config)
    kind = (config.get("controller") or {}).get("kind")
    name = str(record["controller"])
    if kind == "pid":
        name = "pid (tuned)" if record.get("command") == "run" or config["controller"].get("gains") else "pid (shipped)"
    unit = (person_label(config), int(record["seed"]))
    rows = [(name, device, modulation, t, unit, m) for t, m in (record.get("eval") or {}).items()]
    rows += [("pid (shipped)", device, modulation, t, unit, m)
             for t, m in (record.get("baseline_pid") or {}).items()]  # fmt: skip
    return rows


def table(paths: list[str]) -> list[dict]:
    """One row per (controller, device, modulation, trajectory): mean, median and range over (person, seed) of
    RMSE and TV; the shipped PID is deterministic, so its copies from several seeds' runs count once per seed."""
    groups: dict[tuple[str, str, str, str], dict[tuple[str, int], dict]] = defaultdict(dict)
    for path in paths:
        for run_dir in run_dirs(Path(path)):
            for controller, device, modulation, trajectory, unit, metrics in evaluations(run_dir):
                groups[(controller, device, modulation, trajectory)][unit] = metrics
    rows = []
    for (controller, device, modulation, trajectory), by_unit in sorted(groups.items()):
        rmse = [float(m["rmse"]) for m in by_unit.values()]
        tv = [float(m["stimulation_total_variation"]) for m in by_unit.values()]
        rows.append({"controller": controller, "device": device, "modulation": modulation, "trajectory": trajectory,
                     "persons": sorted({person for person, _ in by_unit}),
                     "seeds": sorted({seed for _, seed in by_unit}), "runs": len(by_unit),
                     "rmse_mean": statistics.fmean(rmse), "rmse_median": statistics.median(rmse),
                     "rmse_min": min(rmse), "rmse_max": max(rmse), "tv_mean": statistics.fmean(tv),
                     "tv_median": statistics.median(tv), "tv_min": min(tv), "tv_max": max(tv)})  # fmt: skip
    return rows


def markdown(rows: list[dict]) -> str:
    """Mean (min-max) per row; over several persons the median too, as ``median / mean (min-max)``."""
    by_person = any(len(r["persons"]) > 1 for r in rows)
    runs = "persons x seeds" if by_person else "seeds"
    lines = [f"| controller | device | modulation | test | {runs} | RMSE (deg) | stimulation TV |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        spread = r["runs"] > 1
        rmse = f"{r['rmse_mean']:.2f}" + (f" ({r['rmse_min']:.2f}-{r['rmse_max']:.2f})" if spread else "")
        tv = f"{r['tv_mean']:.1f}" + (f" ({r['tv_min']:.1f}-{r['tv_max']:.1f})" if spread else "")
        if by_person:
            rmse, tv = f"{r['rmse_median']:.2f} / {rmse}", f"{r['tv_median']:.1f} / {tv}"
        count = f"{len(r['persons'])} x {len(r['seeds'])}" if by_person else str(len(r["seeds"]))
        lines.append(f"| {r['controller']} | {r['device']} | {r['modulation']} | `{r['trajectory']}` | "
                     f"{count} | {rmse} | {tv} |")  # fmt: skip
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="+", help="runs or sweeps")
    parser.add_argument("--out", type=Path, default=Path("device_table.json"))
    args = parser.parse_args()
    rows = table(args.paths)
    print(markdown(rows))
    args.out.write_text(json.dumps(rows, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
