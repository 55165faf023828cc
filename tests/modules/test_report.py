"""``fesrl report`` on hand-made run directories: collection, pairing, tables, tests, figures, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from fesrl.cli import main
from fesrl.eval.report import fmt_mean_std, fmt_p, write_report
from fesrl.eval.run_collection import PID_SHIPPED, PID_TUNED, collect
from fesrl.eval.stats import paired_test
from fesrl.logging.mcap_log import EpisodeWriter

SAC_RMSE = {0: 0.40, 1: 0.50, 2: 0.45}
SHIPPED_RMSE = {0: 0.52, 1: 0.61, 2: 0.50}
TUNED_RMSE = {0: 0.30}


def write_log(path: Path, offset_deg: float) -> None:
    """A 20-step vertical-arm evaluation log, measured = target + offset."""
    path.parent.mkdir(parents=True, exist_ok=True)
    muscles = ("TRIlong", "BIClong", "BICshort")
    metadata = {"scenario": "vertical", "tracked": "elbow_angle_deg",
                "channel_muscles": json.dumps({"biceps": ["BIClong", "BICshort"]})}  # fmt: skip
    with EpisodeWriter(path, metadata) as writer:
        for t in range(20):
            target = 40.0 if t < 10 else 60.0
            writer.write_step(
                0.1 * (t + 1), measured={"elbow_angle_deg": target + offset_deg, "elbow_velocity_deg_s": 0.0},
                target=target, requested=[0.3], applied=[0.3], channel_names=["biceps"],
                activation=[0.0, 0.3, 0.3], fitness=[1.0, 1.0 - 0.01 * t, 1.0 - 0.02 * t], force_n=[0.0, 1.0, 1.0],
                muscle_names=muscles, reward_total=-1.0, reward_terms={"error": -1.0},
            )  # fmt: skip


def entry(rmse: float) -> dict[str, object]:
    return {"rmse": rmse, "mae": rmse / 2, "max_overshoot": 1.0, "overshoot_count": 0, "unit": "deg",
            "stimulation_total_variation": 10 * rmse, "settling_time_mean_s": None,
            "final_force_percent": {"biceps": 100 - rmse}}  # fmt: skip


def write_run(path: Path, controller: str, seed: int, rmse: float, *, command: str = "run",
              baseline: float | None = None, gains: str | None = None) -> Path:  # fmt: skip
    metrics: dict[str, object] = {"command": command, "scenario": "vertical", "controller": controller,
                                  "seed": seed, "eval": {"ramp": entry(rmse)}, "wall_s": 100.0}  # fmt: skip
    write_log(path / "episodes" / "eval_ramp.mcap", rmse)
    if baseline is not None:
        metrics["baseline_pid"] = {"ramp": entry(baseline)}
        write_log(path / "baseline_pid" / "episodes" / "eval_ramp.mcap", baseline)
    if controller != "pid":
        metrics["train"] = {"history": [{"episode": e, "mean_abs_error": 10.0 / (e + 1) + seed} for e in range(4)]}
    (path / "metrics.json").write_text(json.dumps(metrics))
    (path / "config.yaml").write_text(yaml.safe_dump({"controller": {"name": controller, "gains": gains}}))
    return path


@pytest.fixture
def runs(tmp_path: Path) -> Path:
    root = tmp_path / "sweep"
    for seed in SAC_RMSE:
        write_run(root / f"{seed}_vertical_sac_gru_seed{seed}", "sac_gru", seed, SAC_RMSE[seed],
                  baseline=SHIPPED_RMSE[seed])  # fmt: skip
    write_run(root / "3_vertical_pid_seed0", "pid", 0, TUNED_RMSE[0])
    return root


def test_collect_labels_pid_sources_and_names_what_it_skips(runs: Path, tmp_path: Path) -> None:
    (runs / "4_broken").mkdir()
    (runs / "4_broken" / "metrics.json").write_text("{not json")
    (runs / "5_failed").mkdir()
    (runs / "5_failed" / "config.yaml").write_text("seed: 5\n")
    write_run(runs / "6_train_only", "sac_gru", 6, 1.0)
    metrics = json.loads((runs / "6_train_only" / "metrics.json").read_text())
    (runs / "6_train_only" / "metrics.json").write_text(json.dumps({**metrics, "command": "train", "eval": None}))
    eval_shipped = write_run(tmp_path / "eval_pid", "pid", 7, 0.9, command="eval")
    eval_file = write_run(tmp_path / "eval_file", "pid", 8, 0.8, command="eval", gains="tuned/pid_gains.yaml")
    collection = collect([runs, eval_shipped, eval_file, tmp_path / "nosuch"])
    labels = {(e.controller, e.seed) for e in collection.evaluations}
    assert labels == {("sac_gru", 0), ("sac_gru", 1), ("sac_gru", 2), (PID_SHIPPED, 0), (PID_SHIPPED, 1),
                      (PID_SHIPPED, 2), (PID_TUNED, 0), (PID_SHIPPED, 7), (PID_TUNED, 8)}  # fmt: skip
    baseline = next(e for e in collection.evaluations if e.controller == PID_SHIPPED and e.seed == 1)
    assert baseline.mcap == runs / "1_vertical_sac_gru_seed1" / "baseline_pid" / "episodes" / "eval_ramp.mcap"
    skipped = {p.name: why for p, why in collection.skipped}
    assert "unreadable metrics.json" in skipped["4_broken"]
    assert "no metrics.json" in skipped["5_failed"]
    assert "no evaluation results (command=train" in skipped["6_train_only"]
    assert skipped["nosuch"] == "no such file or directory"
    assert [c.seed for c in collection.curves] == [0, 1, 2]  # a skipped run adds no training curve


@pytest.mark.slow
def test_report_tables_paired_tests_and_figures(runs: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    text = write_report([runs], out, "fesrl report sweep").read_text()
    seeds = sorted(SAC_RMSE)
    sac, shipped = [SAC_RMSE[s] for s in seeds], [SHIPPED_RMSE[s] for s in seeds]
    row = next(line for line in text.splitlines() if line.startswith("| RMSE (deg) |"))
    assert row == f"| RMSE (deg) | {fmt_mean_std(sac, with_n=False)} | {fmt_mean_std(shipped, with_n=False)} | 0.3 |"
    assert "| sac_gru (n=3) | pid (shipped) (n=3) | pid (tuned) (n=1) |" in text
    assert "| final % max force, biceps (%) |" in text
    assert "settling time, mean" not in text  # null in every run: no row
    test = paired_test(sac, shipped)
    assert "| sac_gru - pid (shipped) | 3 | " in text and f"| {fmt_p(test.p_t)} | " in text
    assert f"| {fmt_p(test.p_wilcoxon)} |" in text
    assert test.p_wilcoxon == pytest.approx(0.25)  # every difference negative: 2 of the 8 sign patterns as extreme
    single = [line for line in text.splitlines() if line.startswith("| sac_gru - pid (tuned) | 1 | ")]
    assert len(single) == 1 and single[0].endswith("| n/a | n/a | n/a | n/a |")  # n < 2: no test
    summary = next(line for line in text.splitlines() if line.startswith("| vertical `ramp` | sac_gru |"))
    assert summary.startswith(f"| vertical `ramp` | sac_gru | {fmt_mean_std(sac, 'deg')} |")
    assert summary.endswith(f"| {fmt_p(test.p_t)} / {fmt_p(test.p_wilcoxon)} | n/a |")
    assert "| vertical `ramp` | pid (tuned) | 0.3 deg (n=1) |" in text
    assert "## Paper claims" in text and "| RL RMSE within the PID's | vertical `ramp` |" in text
    assert text.count("**not measured**") == 3  # one tuned-PID seed: nothing to pair ...
    assert "**does not hold** | no SAC-GRU point reaches the tuned PID's RMSE 0.3 |" in text  # ... but SAC's RMSE
    for name in ("training_vertical", "tracking_vertical_ramp"):
        assert f"figures/{name}.png" in text
        assert (out / "figures" / f"{name}.png").stat().st_size > 10_000
        assert (out / "figures" / f"{name}.svg").read_text().lstrip().startswith("<?xml")
    assert "Tracking, seed 0" in text and "## Skipped runs\n\nNone." in text


@pytest.mark.slow
def test_unreadable_log_and_duplicate_runs_are_noted_not_fatal(runs: Path, tmp_path: Path) -> None:
    (runs / "0_vertical_sac_gru_seed0" / "episodes" / "eval_ramp.mcap").write_bytes(b"garbage")
    write_run(tmp_path / "again", "pid", 0, 0.35)
    text = write_report([runs, tmp_path / "again"], tmp_path / "out").read_text()
    assert "sac_gru left out of the figure (EpisodeLogError" in text
    assert "Tracking, seed 0" in text  # the other controllers' panels are still drawn
    assert f"vertical/ramp/{PID_TUNED}/0: {tmp_path / 'again'} replaces {runs / '3_vertical_pid_seed0'}" in text
    assert "| pid (tuned) (n=1) |" in text and "| 0.35 |" in text
    assert "pid (tuned) 100 s (1 runs)" in text  # the replaced run's wall time is not counted twice


def test_multirun_jobs_without_a_directory_are_named(runs: Path) -> None:
    overrides = {"hydra": ["hydra/launcher=joblib"], "task": ["seed=0,1,2,3,4,5", "command=run"]}
    multirun = {"hydra": {"job": {"name": "run"}, "overrides": overrides}}
    (runs / "multirun.yaml").write_text(yaml.safe_dump(multirun))
    collection = collect([runs])
    assert [s.command for s in collection.sweeps] == ["fesrl run -m seed=0,1,2,3,4,5 hydra/launcher=joblib"]
    missing = [why for p, why in collection.skipped if p.name.endswith("_*")]
    assert missing == ["job 4 (seed=4) has no directory (never started?)", "job 5 (seed=5) has no directory "
                       "(never started?)"]  # fmt: skip


def run_cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exit_info:
        main(args)
        raise SystemExit(0)
    out, err = capsys.readouterr()
    return int(exit_info.value.code or 0), out, err


def test_cli_report(runs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli_report"
    code, stdout, _ = run_cli(["report", str(runs), "--out", str(out)], capsys)
    assert code == 0 and stdout.strip() == f"report written to {out / 'report.md'}"
    assert f"by `fesrl report {runs} --out {out}`" in (out / "report.md").read_text()
    code, stdout, _ = run_cli(["report", "--help"], capsys)
    assert code == 0 and "--out" in stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([], "report: the following arguments are required: paths"),
        (["--bogus", "x"], "report: unrecognized arguments: --bogus"),
        (["nosuch_dir"], "no evaluated runs in nosuch_dir (nosuch_dir: no such file or directory)"),
    ],
)
def test_cli_report_bad_input_is_one_line_exit_2(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(["report", *args], capsys)
    assert code == 2 and err.strip().splitlines() == [f"fesrl: error: {message}"]
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_fmt_mean_std() -> None:
    assert fmt_mean_std([1.0, 2.0, 3.0], "deg") == "2 +- 1 deg (n=3)"
    assert fmt_mean_std([0.4321], with_n=False) == "0.432"
    assert fmt_mean_std([]) == "n/a"
    assert np.isclose(float(fmt_mean_std([3812.4, 3812.4], with_n=False).split()[0]), 3812)
