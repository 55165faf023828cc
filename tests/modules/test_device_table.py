"""scripts/device_table.py: runs grouped by controller, device, modulation and test, over persons and seeds."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from tests.scripts import load_script


@pytest.fixture(scope="module")
def device_table():
    return load_script("device_table")


def write_run(root: Path, name: str, person: dict, seed: int, rmse: float, device: str = "rehastim1") -> None:
    run = root / name
    run.mkdir(parents=True)
    config = {"controller": {"kind": "pid", "gains": None}, "stimulator": {"device": device, "modulation": "charge"},
              "person": person}  # fmt: skip
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    metrics = {"controller": "pid", "command": "eval", "seed": seed,
               "eval": {"ramp": {"rmse": rmse, "stimulation_total_variation": 10 * rmse}}}  # fmt: skip
    (run / "metrics.json").write_text(json.dumps(metrics))


def test_persons_of_one_seed_are_separate_runs_with_a_median(device_table, tmp_path):
    for k, rmse in zip((1000, 1001, 1002), (1.0, 2.0, 6.0), strict=True):
        write_run(tmp_path, f"p{k}", {"name": "population", "seed": k}, seed=0, rmse=rmse)
    (row,) = device_table.table([str(tmp_path)])
    assert row["persons"] == ["population-1000", "population-1001", "population-1002"] and row["seeds"] == [0]
    assert row["runs"] == 3 and row["rmse_median"] == 2.0 and row["rmse_mean"] == 3.0 and row["tv_max"] == 60.0
    assert "| 3 x 1 | 2.00 / 3.00 (1.00-6.00) |" in device_table.markdown([row])


def test_seeds_of_the_nominal_person_keep_the_plain_table(device_table, tmp_path):
    for seed, rmse in ((0, 1.0), (1, 3.0)):
        write_run(tmp_path, f"s{seed}", {"name": "nominal"}, seed=seed, rmse=rmse)
    write_run(tmp_path, "other_device", {"name": "nominal"}, seed=0, rmse=9.0, device="ideal")
    rows = device_table.table([str(tmp_path)])
    assert [(r["device"], r["runs"]) for r in rows] == [("ideal", 1), ("rehastim1", 2)]
    text = device_table.markdown(rows)
    assert "| seeds |" in text and "| pid (shipped) | rehastim1 | charge | `ramp` | 2 | 2.00 (1.00-3.00) |" in text


def test_the_ideal_devices_current_and_charge_on_the_reference_channel_are_one_row(device_table, tmp_path):
    write_run(tmp_path, "charge", {"name": "nominal"}, seed=0, rmse=1.0, device="ideal")
    write_run(tmp_path, "current", {"name": "nominal"}, seed=1, rmse=2.0, device="ideal")
    config = tmp_path / "current" / "config.yaml"
    config.write_text(config.read_text().replace("modulation: charge", "modulation: current"))
    (row,) = device_table.table([str(tmp_path)])
    assert row["modulation"] == "current = charge" and row["seeds"] == [0, 1]
    assert device_table.device_of({"stimulator": {"device": "ideal", "modulation": "current", "current_min_ma": 12}})[
        1] == "current"  # another range than the reference: the device model is not the identity
