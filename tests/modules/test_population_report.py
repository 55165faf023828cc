"""The population evaluation's bookkeeping: each run's role and person, the per-person tables, the issue-15 targets,
identification error and the report section (fake runs; tests/system/test_population_eval.py runs real ones)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fesrl.eval.population import (
    ACROSS_FINETUNED,
    FINETUNED,
    ORACLE,
    PID_FIT,
    PID_SHIPPED,
    PRETRAINED,
    person_id,
    person_order,
    population_tables,
    role,
)
from fesrl.eval.population_report import identification_errors, population_section
from fesrl.eval.run_collection import Evaluation, sac_label
from fesrl.plants.person import person_from_mapping, preset_values
from fesrl.session_devices import SIMULATED_PERSON_FILE, simulated_person_truth


def config(person: str, command: str, kind: str, **controller: object) -> dict:
    values = preset_values("nominal") if person == "nominal" else {**preset_values("population"), "seed": int(person)}
    return {"scenario": {"name": "real"}, "stimulator": {"name": "sim"}, "command": command, "person": values,
            "controller": {"kind": kind, "train": {"person": None}, **controller}}  # fmt: skip


def evaluation(cfg: dict, rmse: float, trajectory: str = "ramp", run_dir: Path = Path("."), tv: float = 1.0):
    metrics = {"rmse": rmse, "unit": "deg", "stimulation_total_variation": tv}
    return Evaluation("real", trajectory, "x", 0, metrics, Path("/nonexistent.mcap"), run_dir, cfg)


ROLE_CONFIGS = {
    PRETRAINED: ("eval", "sac", {"checkpoint": "/runs/a/checkpoints/pretrained.pt"}),
    FINETUNED: ("run", "sac", {}),
    ACROSS_FINETUNED: ("run", "sac", {"train": {"person": "population"}}),
    ORACLE: ("run", "sac", {"train": {"person": "self"}}),
    PID_FIT: ("run", "pid", {}),
    PID_SHIPPED: ("eval", "pid", {"gains": None}),
}


@pytest.mark.parametrize("expected", list(ROLE_CONFIGS))
def test_each_run_has_its_role_from_its_config(expected: str) -> None:
    command, kind, controller = ROLE_CONFIGS[expected]
    assert role(evaluation(config("1003", command, kind, **controller), 1.0)) == expected


def test_runs_outside_a_simulated_session_have_no_role() -> None:
    hardware = config("1003", "run", "sac")
    hardware["stimulator"]["name"] = "rehastim1"
    hardware["stimulator"]["port"] = "/dev/ttyUSB0"  # a device driver: a port to open
    vertical = config("1003", "run", "sac")
    vertical["scenario"]["name"] = "vertical"
    other_checkpoint = config("1003", "eval", "sac", checkpoint="/runs/a/checkpoints/latest.pt")
    assert [role(evaluation(c, 1.0)) for c in (hardware, vertical, other_checkpoint)] == [None, None, None]


def test_the_fine_tuning_variants_and_the_oracles_pre_trained_weights_have_no_role() -> None:
    oracle_pretrained = config("1003", "eval", "sac", train={"person": "self"},
                               checkpoint="/runs/o/checkpoints/pretrained.pt")  # fmt: skip
    kept = {**config("1003", "run", "sac"), "scenario": {"name": "real", "finetune": {"pretraining_episodes_kept": 0}}}
    recipe = {**config("1003", "run", "sac"), "scenario": {"name": "real", "finetune": {"updates_per_episode": None}}}
    oracle_kept = {**config("1003", "run", "sac", train={"person": "self"}), "scenario": kept["scenario"]}
    assert [role(evaluation(c, 1.0)) for c in (oracle_pretrained, kept, recipe, oracle_kept)] == [
        None, None, FINETUNED, None]  # fmt: skip


def test_the_gap_targets_count_persons_within_the_oracle_and_compare_medians_with_the_pid(tmp_path: Path) -> None:
    # per person: (fine-tuned, oracle, PID fit) RMSE; TV: fine-tuned 10, PID 20 everywhere
    rows = {"1000": (1.2, 1.0, 3.0), "1001": (1.3, 1.0, 3.0), "1002": (2.0, 1.0, 3.0), "1003": (1.0, 2.0, 1.0)}
    evaluations = []
    for person, (finetuned, oracle, pid) in rows.items():
        evaluations += [evaluation(config(person, "run", "sac"), finetuned, tv=10.0),
                        evaluation(config(person, *ROLE_CONFIGS[ORACLE][:2], **ROLE_CONFIGS[ORACLE][2]), oracle),
                        evaluation(config(person, "run", "pid"), pid, tv=20.0)]  # fmt: skip
    table = population_tables(evaluations)["ramp"]
    assert table.within(FINETUNED, ORACLE, 1.25) == (2, 4)  # 1.2 and 1.0; not 1.3 nor 2.0
    assert table.within(FINETUNED, "no such role", 1.25) is None
    text = "\n".join(population_section(evaluations, tmp_path))
    assert "within 1.25x the oracle's RMSE on the same person: **2 of 4** persons" in text
    # median fine-tuned 1.25, median PID 3.0: 0.42x, met; TV 10 <= 20, met
    assert "**0.417x** the PID tuned on the fit's 3 (target <= 0.7x: met)" in text
    assert "median stimulation TV 10 vs the PID tuned on the fit's 20 (target <= it: met)" in text


def test_persons_are_named_and_ordered_nominal_first_then_by_seed() -> None:
    assert person_id(evaluation(config("1003", "run", "sac"), 1.0)) == "population-1003"
    assert person_id(evaluation(config("nominal", "run", "sac"), 1.0)) == "nominal"
    assert person_order(["population-1010", "nominal", "population-1002"]) == [
        "nominal", "population-1002", "population-1010"]  # fmt: skip


def test_tables_medians_the_nominal_target_and_paired_tests() -> None:
    rows = [("nominal", 1.0, 2.0)] + [(str(1000 + k), 1.0 + 0.1 * k, 2.0 + 0.1 * k) for k in range(10)]
    evaluations = []
    for person, finetuned, pid in rows:
        evaluations.append(evaluation(config(person, "run", "sac"), finetuned))
        evaluations.append(evaluation(config(person, "run", "pid"), pid))
    table = population_tables(evaluations)["ramp"]
    assert table.persons[0] == "nominal" and len(table.drawn) == 10
    assert table.over_persons(FINETUNED) == pytest.approx([1.0 + 0.1 * k for k in range(10)])  # nominal left out
    assert table.within_nominal(FINETUNED) == (3, 10)  # 1.0, 1.1, 1.2 <= 1.25 x 1.0
    test = table.paired(FINETUNED, PID_FIT)
    assert test is not None and test.n == 10 and test.mean_difference == pytest.approx(-1.0)
    assert table.paired(FINETUNED, PRETRAINED) is None  # no pre-trained runs


def test_identification_error_is_fitted_minus_the_drawn_persons_truth(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    fit = {"recruitable_fraction": 0.5, "recruitment_threshold": 0.1, "rmse_deg": 2.0, "initial_rmse_deg": 9.0}
    (run_dir / "identification.json").write_text(json.dumps(fit))
    cfg = config("1003", "run", "sac")
    assert identification_errors([evaluation(cfg, 1.0, run_dir=run_dir)]) == []  # no truth recorded: not compared
    truth = person_from_mapping(cfg["person"])
    (run_dir / SIMULATED_PERSON_FILE).write_text(json.dumps(simulated_person_truth(truth)))
    [error] = identification_errors([evaluation(cfg, 1.0, run_dir=run_dir)])
    assert error.person == "population-1003"
    assert error.fraction_error == pytest.approx(0.5 - truth.arm.reachable_fraction)
    assert error.threshold_error == pytest.approx(0.1 - truth.arm.recruitment.threshold)


def test_the_section_has_a_table_per_trajectory_and_its_figure(tmp_path: Path) -> None:
    evaluations = [evaluation(config(p, c, k, **kw), r, trajectory=t)
                   for p in ("nominal", "1000", "1001") for t in ("ramp", "square_70_20")
                   for (c, k, kw), r in ((ROLE_CONFIGS[FINETUNED], 2.0), (ROLE_CONFIGS[PID_SHIPPED], 3.0))]  # fmt: skip
    lines = population_section(evaluations, tmp_path)
    text = "\n".join(lines)
    assert "### `ramp`: RMSE (deg) per person" in text and "### `square_70_20`" in text
    assert "| population-1001 | 2 | 3 |" in text and "**2 of 2** persons" in text
    assert (tmp_path / "figures" / "population_rmse.png").stat().st_size > 10_000
    assert population_section([evaluation({"scenario": {"name": "vertical"}}, 1.0)], tmp_path) == []


def test_an_eval_of_pre_trained_weights_has_its_own_label() -> None:
    assert sac_label("sac_gru", "eval", {"controller": {"checkpoint": "a/checkpoints/pretrained.pt"}}) == (
        "sac_gru (pre-trained)")  # fmt: skip
    assert sac_label("sac_gru", "eval", {"controller": {"checkpoint": "a/checkpoints/latest.pt"}}) == "sac_gru"
    assert sac_label("sac_gru", "run", {"controller": {"checkpoint": "a/checkpoints/pretrained.pt"}}) == "sac_gru"
