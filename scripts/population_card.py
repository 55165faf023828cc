"""The held-out simulated persons (``person=population person.seed=1000..1009``): each one's drawn values and what
they make of the vertical arm, measured in MuJoCo like the nominal person's card (``scripts/physiology_card.py``).

    python scripts/population_card.py --out docs/figures      # prints a table, writes population_card.json

Columns: strength (arm reachable fraction), recruitment threshold and saturation, Riener fatigue and recovery time
constants (s), forearm mass (kg), activation time constant (s); measured: the relaxed rest angle (deg), the
intensity that holds 20 deg and the one that reaches 100 deg (inf: never), and the time a constant 0.8 takes to
halve the biceps group's force (s).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from fesrl.eval.physiology_card import fatigue_course, intensity_to_hold, rest_angle_deg
from fesrl.plants.person import person_from_mapping, preset_values
from fesrl.plants.population import HELD_OUT_SEEDS


def person_row(seed: int | None) -> dict[str, Any]:
    """The drawn values of one person (``None``: the nominal person) and its measured vertical arm."""
    values = preset_values("nominal") if seed is None else {**preset_values("population"), "seed": seed}
    person = person_from_mapping(values)
    kwargs = {"person": person}
    return {
        "person": person.name,
        "strength": person.arm.reachable_fraction,
        "threshold": person.arm.recruitment.threshold,
        "saturation": person.arm.recruitment.saturation,
        "t_fat_s": person.fatigue.riener.t_fat_s,
        "t_rec_s": person.fatigue.riener.t_rec_s,
        "forearm_kg": person.arm.forearm_mass_kg,
        "t_act_s": person.activation_time_constant_s,
        "rest_deg": rest_angle_deg("vertical", 60.0, **kwargs),
        "hold_20_deg": intensity_to_hold("vertical", 20.0, **kwargs),
        "reach_100_deg": intensity_to_hold("vertical", 100.0, **kwargs),
        "halving_s": fatigue_course("vertical", stimulated_s=200.0, rest_s=0.0, **kwargs).halving_time_s(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("outputs/population_card"))
    args = parser.parse_args()
    started = time.perf_counter()
    rows = [person_row(None)] + [person_row(seed) for seed in HELD_OUT_SEEDS]
    columns = list(rows[0])
    print(" ".join(f"{c:>14}" for c in columns))
    for row in rows:
        print(" ".join(f"{v:>14}" if isinstance(v, str) else f"{v:>14.3g}" for v in row.values()))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "population_card.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(f"{len(rows)} persons in {time.perf_counter() - started:.0f} s -> {args.out / 'population_card.json'}")


if __name__ == "__main__":
    main()
