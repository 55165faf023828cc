"""One table of labelled runs: each run's RMSE (deg) and stimulation TV per test, by person and seed, and each
label's mean and median over its runs; written as JSON too. For comparisons of recipe variants on the same persons,
e.g.::

    python scripts/variant_table.py --out outputs/robust/table.json \
        "recipe=outputs/robust/default_p1000_s0" "recipe=outputs/robust/default_p1001_s0" \
        "across persons=outputs/robust/across_p1000_s0" "across persons=outputs/robust/across_p1001_s0"

A run is a directory with ``metrics.json`` and ``config.yaml`` (``fesrl run``, ``fesrl eval``); its person is
``person.name`` (``population-K`` for a drawn one), its seed ``seed``. A bad argument is one line and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import yaml

from fesrl.eval.population import person_label


def read_run(path: Path) -> dict:
    """A run's person, seed and per-test RMSE and TV."""
    config = yaml.safe_load((path / "config.yaml").read_text())
    evaluation = json.loads((path / "metrics.json").read_text()).get("eval") or {}
    tests = {name: {"rmse": m["rmse"], "tv": m["stimulation_total_variation"]} for name, m in evaluation.items()}
    return {"run": str(path), "person": person_label(config), "seed": int(config.get("seed", 0)), "tests": tests}


def parse_labelled(argument: str) -> tuple[str, Path]:
    label, sep, path = argument.partition("=")
    if not sep or not label or not path:
        raise argparse.ArgumentTypeError(f"{argument!r}: expected LABEL=RUN_DIR")
    run = Path(path)
    for needed in ("metrics.json", "config.yaml"):
        if not (run / needed).is_file():
            raise argparse.ArgumentTypeError(f"{argument!r}: {run} has no {needed} (not a finished run)")
    return label, run


def table(runs: dict[str, list[dict]], tests: list[str]) -> list[str]:
    """Markdown lines: one row per run, then one mean row and one median row per label (over its runs: over the
    persons, for a population's)."""
    header = "| variant | person | seed | " + " | ".join(f"`{t}` RMSE / TV" for t in tests) + " |"
    lines = [header, "|---|---|---|" + "---|" * len(tests)]
    for label, rows in runs.items():
        for row in rows:
            cells = " | ".join(f"{row['tests'][t]['rmse']:.2f} / {row['tests'][t]['tv']:.0f}" for t in tests)
            lines.append(f"| {label} | {row['person']} | {row['seed']} | {cells} |")
    for label, rows in runs.items():
        means = [(statistics.fmean(r["tests"][t]["rmse"] for r in rows), statistics.fmean(r["tests"][t]["tv"]
                 for r in rows)) for t in tests]  # fmt: skip
        cells = " | ".join(f"**{rmse:.2f}** / {tv:.0f}" for rmse, tv in means)
        lines.append(f"| {label}: mean of {len(rows)} | | | {cells} |")
    for label, rows in runs.items():
        medians = [(statistics.median(r["tests"][t]["rmse"] for r in rows), statistics.median(r["tests"][t]["tv"]
                   for r in rows)) for t in tests]  # fmt: skip
        cells = " | ".join(f"**{rmse:.2f}** / {tv:.0f}" for rmse, tv in medians)
        lines.append(f"| {label}: median of {len(rows)} | | | {cells} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=parse_labelled, metavar="LABEL=RUN_DIR")
    parser.add_argument("--out", type=Path, required=True, help="JSON file to write")
    args = parser.parse_args(argv)
    runs: dict[str, list[dict]] = {}
    for label, path in args.runs:
        runs.setdefault(label, []).append(read_run(path))
    tests = sorted({t for rows in runs.values() for row in rows for t in row["tests"]})
    missing = [row["run"] for rows in runs.values() for row in rows if set(row["tests"]) != set(tests)]
    if missing:
        parser.error(f"{missing[0]} lacks some of the tests {tests}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(runs, indent=2) + "\n")  # before printing: a closed pipe loses nothing
    print("\n".join(table(runs, tests)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
