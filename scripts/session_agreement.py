"""Do the emulator and the simulated session agree? One person's sessions through ``fesrl emulate`` and as simulated
sessions (``stimulator=sim``, the same device model and gate), side by side.

    python scripts/session_agreement.py --emulator 1000=RUN_DIR ... --simulated 1000=RUN_DIR ... [--out F.json]

Each ``RUN_DIR`` is a ``fesrl run scenario=real`` session directory (its ``metrics.json``). Per person: the
identified strength and threshold, the fit's replay RMSE, the fine-tuning episodes' mean error, and the test RMSEs of
each path; then the emulator's RMSE over the simulated sessions' mean (the agreement ratio), whether it is within
``--tolerance`` (15 %) of it, and whether it lies within the simulated seeds' range (min-max) where there are several.
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections import defaultdict
from pathlib import Path

TESTS = ("ramp", "square_70_20")


def session_row(run_dir: Path) -> dict:
    """The numbers of one session directory."""
    record = json.loads((run_dir / "metrics.json").read_text())
    train = record.get("train") or {}
    history = train.get("history") or []
    finetune = int((train.get("phases") or {}).get("finetune", 0))
    identification = record.get("identification") or {}
    return {
        "run_dir": str(run_dir),
        "seed": int(record.get("seed", 0)),
        "strength": identification.get("recruitable_fraction"),
        "threshold": identification.get("recruitment_threshold"),
        "replay_rmse_deg": identification.get("rmse_deg"),
        "finetune_mean_error_deg": [h.get("mean_abs_error") for h in history[len(history) - finetune:]]
        if finetune else [],
        "rmse_deg": {t: (record.get("eval") or {}).get(t, {}).get("rmse") for t in TESTS},
    }


def agreement(emulator: dict, simulated: list[dict], tolerance: float) -> dict:
    """Per test: the emulator's RMSE, the simulated sessions' mean and range, the ratio and the verdicts."""
    out = {}
    for test in TESTS:
        values = [s["rmse_deg"][test] for s in simulated if s["rmse_deg"][test] is not None]
        emulated = emulator["rmse_deg"][test]
        if emulated is None or not values:
            out[test] = None
            continue
        mean = statistics.fmean(values)
        out[test] = {
            "emulator": emulated, "simulated_mean": mean, "simulated_min": min(values), "simulated_max": max(values),
            "ratio": emulated / mean, "within_tolerance": abs(emulated / mean - 1.0) <= tolerance,
            "within_seed_range": len(values) > 1 and min(values) <= emulated <= max(values),
        }  # fmt: skip
    return out


def parse_pairs(items: list[str], flag: str) -> dict[str, list[Path]]:
    """``K=DIR`` arguments grouped by person ``K``."""
    grouped: dict[str, list[Path]] = defaultdict(list)
    for item in items:
        person, sep, path = item.partition("=")
        if not sep or not Path(path, "metrics.json").is_file():
            raise SystemExit(f"session_agreement.py: {flag} {item!r} is not PERSON=RUN_DIR with a metrics.json")
        grouped[person].append(Path(path))
    return grouped


def fmt(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--emulator", nargs="+", required=True, help="PERSON=RUN_DIR of each emulator session")
    parser.add_argument("--simulated", nargs="+", required=True, help="PERSON=RUN_DIR of each simulated session")
    parser.add_argument("--tolerance", type=float, default=0.15)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    emulated, simulated = parse_pairs(args.emulator, "--emulator"), parse_pairs(args.simulated, "--simulated")
    print("| person | path | seed | strength / threshold | replay RMSE | fine-tuning mean error (deg) | `ramp` | "
          "`square_70_20` |\n|---|---|---|---|---|---|---|---|")  # fmt: skip
    results = {}
    for person in sorted(emulated):
        rows = {"emulator": [session_row(d) for d in emulated[person]],
                "simulated": [session_row(d) for d in simulated.get(person, [])]}  # fmt: skip
        for path, sessions in rows.items():
            for s in sessions:
                errors = ", ".join(fmt(e, 1) for e in s["finetune_mean_error_deg"])
                print(f"| population-{person} | {path} | {s['seed']} | {fmt(s['strength'], 3)} / "
                      f"{fmt(s['threshold'], 3)} | {fmt(s['replay_rmse_deg'])} | {errors} | "
                      f"{fmt(s['rmse_deg']['ramp'])} | {fmt(s['rmse_deg']['square_70_20'])} |")  # fmt: skip
        verdict = agreement(rows["emulator"][0], rows["simulated"], args.tolerance) if rows["simulated"] else {}
        results[person] = rows | {"agreement": verdict}
    print(f"\n| person | test | emulator | simulated mean (min-max) | ratio | within {args.tolerance:.0%} | "
          "within the seeds' range |\n|---|---|---|---|---|---|---|")  # fmt: skip
    for person, result in results.items():
        for test, a in result["agreement"].items():
            if a is None:
                continue
            print(f"| population-{person} | `{test}` | {a['emulator']:.2f} | {a['simulated_mean']:.2f} "
                  f"({a['simulated_min']:.2f}-{a['simulated_max']:.2f}) | {a['ratio']:.2f} | "
                  f"{'yes' if a['within_tolerance'] else 'no'} | {'yes' if a['within_seed_range'] else 'no'} |")
    if args.out:
        args.out.write_text(json.dumps(results, indent=2) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
