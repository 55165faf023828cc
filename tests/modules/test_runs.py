"""``fesrl.runs.load`` on real run directories made by the CLI: a tiny sweep of both controllers, a train-only run."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

import fesrl.runs
from fesrl.eval.report import fmt_mean_std, write_report
from fesrl.runs import PID_SHIPPED, PID_TUNED
from tests.system.test_cli import fesrl as cli
from tests.system.test_report_multirun import TINY

HAS_PANDAS = importlib.util.find_spec("pandas") is not None


@pytest.fixture(scope="module")
def made(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """``fesrl run -m controller=sac_gru,pid seed=0,1`` (4 tiny jobs) and one ``fesrl train`` of 3 episodes."""
    root = tmp_path_factory.mktemp("runs")
    csv = root / "short.csv"
    csv.write_text("time_s,target\n0,40\n2,60\n4,60\n")
    sweep, train = root / "sweep", root / "train"
    result = cli("run", "-m", "controller=sac_gru,pid", "seed=0,1", f"task.trajectory={csv}", *TINY,
                   "++controller.tune.workers=1", f"hydra.sweep.dir={sweep}", cwd=root)  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    result = cli("train", "controller=sac_gru", *TINY, "++controller.train.episodes=3", f"hydra.run.dir={train}",
                   cwd=root)  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    return {"sweep": sweep, "train": train}


def metrics_json(sweep: Path, controller: str, seed: int) -> dict:
    return json.loads((sweep / f"{2 * (controller == 'pid') + seed}_vertical_{controller}_seed{seed}" /
                       "metrics.json").read_text())  # fmt: skip


@pytest.mark.slow
def test_load_a_sweep_gives_every_controller_and_seed_with_its_metrics(made: dict[str, Path]) -> None:
    results = fesrl.runs.load(made["sweep"])
    assert results.skipped == [] and len(results.sweeps) == 1 and len(results.sweeps[0].jobs or ()) == 4
    assert {(e.controller, e.seed) for e in results.evaluations} == {
        (c, s) for c in ("sac_gru", PID_SHIPPED, PID_TUNED) for s in (0, 1)
    }
    rmse = results.metric("rmse", scenario="vertical", trajectory="short")
    sac = [metrics_json(made["sweep"], "sac_gru", s) for s in (0, 1)]
    assert rmse["sac_gru"].tolist() == [m["eval"]["short"]["rmse"] for m in sac]
    assert rmse[PID_SHIPPED].tolist() == [m["baseline_pid"]["short"]["rmse"] for m in sac]
    assert rmse[PID_TUNED].tolist() == [metrics_json(made["sweep"], "pid", s)["eval"]["short"]["rmse"] for s in (0, 1)]
    force = results.metric("final_force_percent.biceps", controller="sac_gru")["sac_gru"]
    assert force.tolist() == [m["eval"]["short"]["final_force_percent"]["biceps"] for m in sac]
    assert np.isnan(results.metric("no_such_metric")["sac_gru"]).all()
    (one,) = results.select(controller=PID_TUNED, seed=1)
    assert one.run_dir == made["sweep"] / "3_vertical_pid_seed1" and one.mcap.is_file()


@pytest.mark.slow  # the module's sweep fixture runs real fesrl sweeps (~40 s)
def test_curves_are_the_training_history_as_arrays(made: dict[str, Path]) -> None:
    results = fesrl.runs.load(made["sweep"])
    seeds, errors = results.curve_matrix("vertical", "sac_gru")
    assert seeds.tolist() == [0, 1] and errors.shape == (2, 2)
    for row, seed in zip(errors, (0, 1), strict=True):
        history = metrics_json(made["sweep"], "sac_gru", seed)["train"]["history"]
        assert row.tolist() == [h["mean_abs_error"] for h in history]
    _, returns = results.curve_matrix("vertical", "sac_gru", key="return")
    assert returns[0].tolist() == [h["return"] for h in metrics_json(made["sweep"], "sac_gru", 0)["train"]["history"]]
    assert results.curve_matrix("vertical", "pid")[1].shape == (0, 0)  # the PID does not train by episodes


@pytest.mark.slow  # the module's sweep fixture runs real fesrl sweeps (~40 s)
def test_rows_are_flat_and_name_the_job(made: dict[str, Path]) -> None:
    rows = fesrl.runs.load(made["sweep"]).rows()
    assert len(rows) == 6
    sac0 = next(r for r in rows if r["controller"] == "sac_gru" and r["seed"] == 0)
    entry = metrics_json(made["sweep"], "sac_gru", 0)["eval"]["short"]
    assert sac0["rmse"] == entry["rmse"] and sac0["unit"] == "deg" and sac0["trajectory"] == "short"
    assert sac0["final_force_percent.biceps"] == entry["final_force_percent"]["biceps"]
    assert "controller=sac_gru" in sac0["overrides"] and "seed=0" in sac0["overrides"]
    assert "command=" not in sac0["overrides"] and Path(sac0["mcap"]).is_file()
    assert all(isinstance(v, str | int | float) or v is None for r in rows for v in r.values())


@pytest.mark.slow  # the module's sweep fixture runs real fesrl sweeps (~40 s)
def test_a_train_only_run_gives_its_curve_but_no_evaluation(made: dict[str, Path]) -> None:
    results = fesrl.runs.load(made["train"])
    assert results.evaluations == [] and results.rows() == []
    assert "no evaluation results (command=train" in results.skipped[0][1]
    (curve,) = results.training()
    assert curve.history["episode"].tolist() == [0, 1, 2] and curve.run_dir == made["train"]
    assert results.training(evaluated_only=True) == []
    training_rows = results.training_rows()
    assert [r["episode"] for r in training_rows] == [0, 1, 2] and training_rows[0]["seed"] == 0
    both = fesrl.runs.load(made["sweep"], made["train"])  # several paths: the sweep's two and the train-only run
    assert len(both.training(scenario="vertical", controller="sac_gru")) == 3


@pytest.mark.slow  # the module's sweep fixture runs real fesrl sweeps (~40 s)
def test_the_report_reads_what_the_loader_reads(made: dict[str, Path], tmp_path: Path) -> None:
    rmse = fesrl.runs.load(made["sweep"]).metric("rmse", trajectory="short")
    text = write_report([made["sweep"]], tmp_path / "report").read_text()
    row = next(line for line in text.splitlines() if line.startswith("| RMSE (deg) |"))
    cells = [fmt_mean_std(rmse[c].tolist(), with_n=False) for c in ("sac_gru", PID_SHIPPED, PID_TUNED)]
    assert row == "| RMSE (deg) | " + " | ".join(cells) + " |"


def test_nothing_to_load_is_a_skip_not_an_exception(tmp_path: Path) -> None:
    results = fesrl.runs.load(tmp_path / "nosuch")
    assert results.evaluations == [] and results.skipped == [(tmp_path / "nosuch", "no such file or directory")]
    with pytest.raises(TypeError, match="at least one"):
        fesrl.runs.load()


@pytest.mark.slow  # the module's sweep fixture runs real fesrl sweeps (~40 s)
@pytest.mark.skipif(not HAS_PANDAS, reason="pandas is optional and not installed")
def test_to_pandas(made: dict[str, Path]) -> None:
    results = fesrl.runs.load(made["sweep"])
    frame = results.to_pandas()
    assert len(frame) == 6 and {"scenario", "trajectory", "controller", "seed", "rmse"} <= set(frame.columns)
    means = frame.groupby("controller")["rmse"].mean()
    assert means["sac_gru"] == pytest.approx(results.metric("rmse")["sac_gru"].mean())
    curves = results.training_to_pandas()
    assert len(curves) == 4 and curves.groupby("seed")["episode"].max().tolist() == [1, 1]


@pytest.mark.slow  # the module's sweep fixture runs real fesrl sweeps (~40 s)
@pytest.mark.skipif(HAS_PANDAS, reason="pandas is installed")
def test_to_pandas_without_pandas_says_so_in_one_line(made: dict[str, Path]) -> None:
    with pytest.raises(ImportError, match=r"needs pandas \(pip install pandas\); rows\(\) gives plain dicts"):
        fesrl.runs.load(made["sweep"]).to_pandas()
