"""What in a simulated person's sensing costs a trained controller its accuracy: the same weights evaluated on the
same person with parts of the sensing switched off.

Takes a finished simulated session (``fesrl run scenario=real stimulator=sim person=population person.seed=K``),
draws its person again (``fesrl.plants.population.draw_person_values``, the run's own ``person`` config), writes one
person preset per variant into a temporary config directory (the person's values with the variant's sensing values
set to 0), and evaluates the session's fine-tuned weights (``checkpoints/latest.pt``) on each with ``fesrl eval``
and the session's own stimulator settings (its ``.hydra/overrides.yaml``). Prints RMSE (deg) / stimulation TV per
test and writes them as JSON::

    python scripts/sensing_ablation.py outputs/robust/default_p1000_s0 --out outputs/robust/ablation_default.json

Variants: ``as drawn``; ``no delay`` (``sensing.delay_s``); ``no angle noise`` (``angle_noise_deg`` and
``bias_drift_deg_per_sqrt_s``); ``none`` (those and ``gain_drift_per_min``).
"""

from __future__ import annotations

import argparse
import copy
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

from fesrl.plants.population import draw_person_values

VARIANTS: dict[str, dict[str, float]] = {
    "as drawn": {},
    "no delay": {"delay_s": 0.0},
    "no angle noise": {"angle_noise_deg": 0.0, "bias_drift_deg_per_sqrt_s": 0.0},
    "none": {"delay_s": 0.0, "angle_noise_deg": 0.0, "bias_drift_deg_per_sqrt_s": 0.0, "gain_drift_per_min": 0.0},
}
"""Sensing values (``person.sensing.*``) set to 0 in each variant."""
KEPT_OVERRIDES = ("stimulator.", "scenario.", "seed=")
"""The session's command-line overrides the evaluation repeats (its stimulator gate and device model, its seed)."""


def session_overrides(run_dir: Path) -> list[str]:
    """The session's own overrides that shape the evaluation (``KEPT_OVERRIDES``), without its person."""
    overrides = yaml.safe_load((run_dir / ".hydra" / "overrides.yaml").read_text())
    return [o for o in overrides if o.startswith(KEPT_OVERRIDES)]


def person_presets(run_dir: Path, config_dir: Path) -> dict[str, str]:
    """Write one person preset per variant under ``config_dir/person``; their names by variant."""
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    drawn = draw_person_values(config["person"], int(config["person"]["seed"]))
    (config_dir / "person").mkdir(parents=True, exist_ok=True)
    names = {}
    for index, (variant, zeroed) in enumerate(VARIANTS.items()):
        person = copy.deepcopy(drawn)
        person["sensing"].update(zeroed)
        person["name"] = f"{drawn['name']}-{index}"
        names[variant] = f"ablation_{index}"
        (config_dir / "person" / f"{names[variant]}.yaml").write_text(yaml.safe_dump(person))
    return names


def evaluate(run_dir: Path, preset: str, config_dir: Path, out_dir: Path) -> dict[str, dict[str, float]]:
    """``fesrl eval`` of the session's fine-tuned weights on ``preset``; RMSE and TV per test."""
    args = [sys.executable, "-m", "fesrl.cli", "eval", "controller=sac_gru", "scenario=real", "stimulator=sim",
            *session_overrides(run_dir), f"controller.checkpoint={run_dir / 'checkpoints' / 'latest.pt'}",
            f"person={preset}", f"hydra.searchpath=[file://{config_dir}]", f"hydra.run.dir={out_dir}",
            "live.enabled=false", "progress=false"]  # fmt: skip
    proc = subprocess.run(args, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    if proc.returncode != 0:
        raise SystemExit(f"sensing_ablation: fesrl eval failed on {preset}: {proc.stderr.strip()[-500:]}")
    results = json.loads((out_dir / "metrics.json").read_text())["eval"]
    return {test: {"rmse": m["rmse"], "tv": m["stimulation_total_variation"]} for test, m in results.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path, help="a finished simulated session (fesrl run scenario=real ...)")
    parser.add_argument("--out", type=Path, required=True, help="JSON file to write")
    args = parser.parse_args(argv)
    run_dir = args.run_dir.resolve()
    for needed in ("config.yaml", ".hydra/overrides.yaml", "checkpoints/latest.pt"):
        if not (run_dir / needed).is_file():
            parser.error(f"{run_dir} has no {needed}: not a finished SAC-GRU session")
    results: dict[str, dict[str, dict[str, float]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        config_dir, evals = Path(tmp) / "configs", Path(tmp) / "evals"
        for variant, preset in person_presets(run_dir, config_dir).items():
            results[variant] = evaluate(run_dir, preset, config_dir, evals / preset)
    tests = sorted(next(iter(results.values())))
    print(f"{run_dir.name}: RMSE (deg) / stimulation TV with parts of the person's sensing switched off")
    print("| sensing off | " + " | ".join(f"`{t}`" for t in tests) + " |")
    print("|---|" + "---|" * len(tests))
    for variant, by_test in results.items():
        cells = " | ".join(f"{by_test[t]['rmse']:.2f} / {by_test[t]['tv']:.0f}" for t in tests)
        print(f"| {variant} | {cells} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"run": str(args.run_dir), "variants": VARIANTS, "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
