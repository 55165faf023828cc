"""The device-model table: each controller's RMSE and stimulation TV per device model and modulation.

Reads every run under the given paths (its ``config.yaml`` and ``metrics.json``: a sweep's jobs differ only in
``stimulator.device`` and ``stimulator.modulation``, which ``fesrl report`` would not tell apart), groups their
evaluations by (controller, device, modulation, trajectory) and prints a markdown table of the mean
and the spread over seeds (min-max), and writes it as JSON. Made for::

    fesrl eval -m controller=pid stimulator.device=ideal,rehastim1,rehastim2 \
        stimulator.modulation=current,pulse_width,charge hydra.sweep.dir=outputs/device_table/pid_eval
    fesrl run -m seed=0,1,2 stimulator.device=... stimulator.modulation=... hydra.sweep.dir=outputs/device_table/sac

    python scripts/device_table.py outputs/device_table/pid_eval outputs/device_table/sac --out device_table.json
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections import defaultdict
from pathlib import Path

import yaml

DEVICES = ("ideal", "rehastim1", "rehastim2")
MODULATIONS = ("current", "pulse_width", "charge")


def device_of(config: dict) -> tuple[str, str]:
    """``(device, modulation)`` of a run's resolved config (null device: ideal, a simulated scenario's)."""
    stimulator = config.get("stimulator") or {}
    return str(stimulator.get("device") or "ideal"), str(stimulator.get("modulation") or "current")


def run_dirs(path: Path) -> list[Path]:
    """Every run directory (one with ``metrics.json`` and ``config.yaml``) at or under ``path``."""
    return sorted(p.parent for p in path.rglob("metrics.json") if (p.parent / "config.yaml").is_file())


def evaluations(run_dir: Path) -> list[tuple[str, str, str, str, int, dict]]:
    """``(controller, device, modulation, trajectory, seed, metrics)`` of a run's evaluations: its controller's,
    and the shipped PID's that a learning run evaluates beside it (``baseline_pid``), on the same device."""
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    record = json.loads((run_dir / "metrics.json").read_text())
    device, modulation = device_of(config)
    kind = (config.get("controller") or {}).get("kind")
    name = str(record["controller"])
    if kind == "pid":
        name = "pid (tuned)" if record.get("command") == "run" or config["controller"].get("gains") else "pid (shipped)"
    rows = [(name, device, modulation, t, int(record["seed"]), m) for t, m in (record.get("eval") or {}).items()]
    rows += [("pid (shipped)", device, modulation, t, int(record["seed"]), m)
             for t, m in (record.get("baseline_pid") or {}).items()]  # fmt: skip
    return rows


def table(paths: list[str]) -> list[dict]:
    """One row per (controller, device, modulation, trajectory): mean and range over seeds of RMSE and TV; the
    shipped PID is deterministic, so its copies from several seeds' runs count once per seed."""
    groups: dict[tuple[str, str, str, str], dict[int, dict]] = defaultdict(dict)
    for path in paths:
        for run_dir in run_dirs(Path(path)):
            for controller, device, modulation, trajectory, seed, metrics in evaluations(run_dir):
                groups[(controller, device, modulation, trajectory)][seed] = metrics
    rows = []
    for (controller, device, modulation, trajectory), by_seed in sorted(groups.items()):
        rmse = [float(m["rmse"]) for m in by_seed.values()]
        tv = [float(m["stimulation_total_variation"]) for m in by_seed.values()]
        rows.append({"controller": controller, "device": device, "modulation": modulation, "trajectory": trajectory,
                     "seeds": sorted(by_seed), "rmse_mean": statistics.fmean(rmse), "rmse_min": min(rmse),
                     "rmse_max": max(rmse), "tv_mean": statistics.fmean(tv), "tv_min": min(tv),
                     "tv_max": max(tv)})  # fmt: skip
    return rows


def markdown(rows: list[dict]) -> str:
    lines = ["| controller | device | modulation | test | seeds | RMSE (deg) | stimulation TV |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        spread = len(r["seeds"]) > 1
        rmse = f"{r['rmse_mean']:.2f}" + (f" ({r['rmse_min']:.2f}-{r['rmse_max']:.2f})" if spread else "")
        tv = f"{r['tv_mean']:.1f}" + (f" ({r['tv_min']:.1f}-{r['tv_max']:.1f})" if spread else "")
        lines.append(f"| {r['controller']} | {r['device']} | {r['modulation']} | `{r['trajectory']}` | "
                     f"{len(r['seeds'])} | {rmse} | {tv} |")  # fmt: skip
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
