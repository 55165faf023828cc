"""scripts/variant_table.py on run directories as ``fesrl run`` writes them (config.yaml and metrics.json)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import yaml

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "variant_table.py"


def run_dir(root: Path, name: str, seed: int, person_seed: int | None, rmse: dict[str, float]) -> Path:
    path = root / name
    path.mkdir()
    person = {"name": "nominal"} if person_seed is None else {"name": "population", "seed": person_seed}
    (path / "config.yaml").write_text(yaml.safe_dump({"seed": seed, "person": person}))
    evaluation = {t: {"rmse": r, "stimulation_total_variation": 10 * r} for t, r in rmse.items()}
    (path / "metrics.json").write_text(json.dumps({"eval": evaluation}))
    return path


def test_rows_per_run_and_a_mean_per_label(tmp_path: Path) -> None:
    a = run_dir(tmp_path, "a", 0, 1000, {"ramp": 2.0, "square_70_20": 4.0})
    b = run_dir(tmp_path, "b", 1, 1001, {"ramp": 4.0, "square_70_20": 6.0})
    c = run_dir(tmp_path, "c", 0, None, {"ramp": 1.0, "square_70_20": 3.0})
    d = run_dir(tmp_path, "d", 0, 1002, {"ramp": 9.0, "square_70_20": 8.0})
    out = tmp_path / "table.json"
    proc = subprocess.run([sys.executable, str(SCRIPT), "--out", str(out), f"recipe={a}", f"recipe={b}",
                           f"oracle={c}", f"recipe={d}"], capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "| recipe | population-1001 | 1 | 4.00 / 40 | 6.00 / 60 |" in proc.stdout
    assert "| recipe: mean of 3 | | | **5.00** / 50 | **6.00** / 60 |" in proc.stdout
    assert "| recipe: median of 3 | | | **4.00** / 40 | **6.00** / 60 |" in proc.stdout
    assert "| oracle: median of 1 | | | **1.00** / 10 | **3.00** / 30 |" in proc.stdout
    assert "| oracle | nominal | 0 | 1.00 / 10 | 3.00 / 30 |" in proc.stdout
    assert [row["person"] for row in json.loads(out.read_text())["recipe"]] == ["population-1000", "population-1001",
                                                                             "population-1002"]


def test_a_run_without_metrics_or_with_other_tests_is_one_line_and_exit_2(tmp_path: Path) -> None:
    a = run_dir(tmp_path, "a", 0, 1000, {"ramp": 2.0})
    b = run_dir(tmp_path, "b", 0, 1000, {"square_70_20": 2.0})
    for args in ([f"x={tmp_path}"], [f"x={a}", f"y={b}"], ["no-label"]):
        proc = subprocess.run([sys.executable, str(SCRIPT), "--out", str(tmp_path / "t.json"), *args],
                              capture_output=True, text=True)  # fmt: skip
        assert proc.returncode == 2 and "error:" in proc.stderr.splitlines()[-1], proc.stderr
