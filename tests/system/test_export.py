"""``fesrl export`` round trips: the exported values equal the MCAP's, in every format, for a simulated run, a sweep
and a killed run's unfinished log (read as ``fesrl recover`` makes it)."""

from __future__ import annotations

import csv
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fesrl.cli import main
from fesrl.export.command import MANIFEST
from fesrl.logging.mcap_log import EpisodeWriter
from fesrl.logging.mcap_read import Episode, read_episode
from fesrl.logging.recover import recover_file

FESRL = shutil.which("fesrl") or str(Path(sys.executable).with_name("fesrl"))
FORMATS = ("csv", "parquet", "mat")


def fesrl(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([FESRL, *args], cwd=cwd, capture_output=True, text=True, timeout=300)


def tiny_eval(tmp: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    csv_path = tmp / "short.csv"
    csv_path.write_text("time_s,target\n0,30\n1,50\n2,50\n")
    return fesrl("eval", "controller=pid", "scenario=vertical", f"task.trajectory={csv_path}", "progress=false",
                 *extra, cwd=tmp)  # fmt: skip


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("export_run")
    result = tiny_eval(tmp, f"hydra.run.dir={tmp / 'run'}")
    assert result.returncode == 0, result.stderr
    return tmp / "run"


def read_steps(out: Path, fmt: str, table: str = "steps") -> dict[str, np.ndarray]:
    """An exported table read back with the tool a user of that format would use."""
    if fmt == "csv":
        with open(out / f"{table}.csv", newline="") as f:
            rows = list(csv.reader(f))
        columns = {k: [r[i] for r in rows[1:]] for i, k in enumerate(rows[0])}
        return {k: np.array(v, dtype=object) if k == "episode" else np.array([float(x) if x else np.nan for x in v])
                for k, v in columns.items()}  # fmt: skip
    if fmt == "parquet":
        pq = pytest.importorskip("pyarrow.parquet")
        arrow = pq.read_table(out / f"{table}.parquet")
        return {k: np.array(arrow[k].to_pylist(), dtype=object if k == "episode" else np.float64)
                for k in arrow.column_names}  # fmt: skip
    from scipy.io import loadmat

    data = loadmat(out / "run.mat", simplify_cells=True)[table]
    return {k: np.atleast_1d(np.asarray(v, dtype=object if k == "episode" else np.float64)) for k, v in data.items()}


def assert_equals_mcap(steps: dict[str, np.ndarray], name: str, episode: Episode) -> None:
    rows = steps["episode"] == name
    assert rows.sum() == len(episode.time_s) > 0
    np.testing.assert_array_equal(steps["step"][rows], np.arange(len(episode.time_s)))
    np.testing.assert_array_equal(steps["time_s"][rows], episode.time_s)
    np.testing.assert_array_equal(steps["target"][rows], episode.target)
    for key, values in episode.measured.items():
        np.testing.assert_array_equal(steps[f"measured_{key}"][rows], values)
    for i, channel in enumerate(episode.channel_names):
        np.testing.assert_array_equal(steps[f"requested_{channel}"][rows], episode.requested[:, i])
        np.testing.assert_array_equal(steps[f"applied_{channel}"][rows], episode.applied[:, i])
        if episode.current_ma is not None:
            np.testing.assert_array_equal(steps[f"current_ma_{channel}"][rows], episode.current_ma[:, i])
    for i, muscle in enumerate(episode.muscle_names):
        np.testing.assert_array_equal(steps[f"fitness_{muscle}"][rows], episode.fitness[:, i])
        np.testing.assert_array_equal(steps[f"force_n_{muscle}"][rows], episode.force_n[:, i])
    np.testing.assert_array_equal(steps["reward_total"][rows], episode.reward_total)
    for key, values in episode.reward_terms.items():
        np.testing.assert_array_equal(steps[f"reward_{key}"][rows], values)


@pytest.mark.parametrize("fmt", FORMATS)
def test_a_simulated_run_exports_the_mcap_values_with_its_metrics_and_config(run_dir: Path, tmp_path: Path,
                                                                             fmt: str) -> None:  # fmt: skip
    if fmt == "parquet":
        pytest.importorskip("pyarrow", reason="parquet needs the optional extra: pip install 'fesrl[parquet]'")
    out = tmp_path / fmt
    main(["export", str(run_dir), "--format", fmt, "--out", str(out)])
    episode = read_episode(run_dir / "episodes" / "eval_short.mcap")
    assert_equals_mcap(read_steps(out, fmt), "eval_short", episode)
    metadata = json.loads((out / "metadata.json").read_text())
    assert metadata["metrics"] == json.loads((run_dir / "metrics.json").read_text())
    assert metadata["config"]["controller"]["name"] == "pid"
    assert metadata["subject"] == metadata["config"]["person"]
    assert metadata["episodes"] == [
        {
            "name": "eval_short",
            "file": "episodes/eval_short.mcap",
            "steps": len(episode.time_s),
            "complete": True,
            "metadata": {k: v for k, v in episode.metadata.items() if k != "config"},
        }
    ]
    assert (out / "config.yaml").read_text() == (run_dir / "config.yaml").read_text()
    if fmt == "mat":
        from scipy.io import loadmat

        loaded = loadmat(out / "run.mat", simplify_cells=True)
        assert loaded["metrics"]["eval"]["short"]["rmse"] == metadata["metrics"]["eval"]["short"]["rmse"]


@pytest.mark.slow
def test_a_sweep_exports_each_of_its_runs(tmp_path: Path) -> None:
    sweep = tmp_path / "sweep"
    result = tiny_eval(tmp_path, "-m", "seed=0,1", f"hydra.sweep.dir={sweep}")
    assert result.returncode == 0, result.stderr
    runs = sorted(p.parent for p in sweep.glob("*/metrics.json"))
    assert len(runs) == 2
    exported = fesrl("export", str(sweep), "--format", "csv", cwd=tmp_path)
    assert exported.returncode == 0, exported.stderr
    assert len(exported.stdout.splitlines()) == 2
    for run in runs:
        out = sweep / "export" / run.name
        assert_equals_mcap(read_steps(out, "csv"), "eval_short", read_episode(run / "episodes" / "eval_short.mcap"))
    assert json.loads((sweep / "export" / MANIFEST).read_text())["format"] == "csv"
    again = fesrl("export", str(sweep), "--format", "csv", cwd=tmp_path)  # the first export is not a run
    assert len(again.stdout.splitlines()) == 2, again.stdout


def killed_log(path: Path, steps: int) -> None:
    """What a SIGKILL leaves: the chunks flushed to the OS (every ``steps // 4`` steps), the last one cut short, and
    nothing of the chunk still in memory."""
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = EpisodeWriter(path.with_suffix(".writing"), {"scenario": "real"}, max_chunk_age_s=math.inf)
    for i in range(steps):
        if i and i % (steps // 4) == 0 and i < steps - 1:
            writer.flush()
        writer.write_step(
            0.1 * i, measured={"elbow_angle_deg": 0.5 * i}, target=float(i), requested=[0.1 * i], applied=[0.1],
            channel_names=["biceps"], current_ma=[2.0 * i], activation=[np.nan], fitness=[np.nan], force_n=[np.nan],
            muscle_names=["BIClong"], reward_total=-float(i), reward_terms={"tracking": -float(i)},
        )  # fmt: skip
        writer.write_sensor(0.1 * i, {"imu_pitch_deg": 0.25 * i})
    data = path.with_suffix(".writing").read_bytes()
    writer.close()
    path.with_suffix(".writing").unlink()
    path.write_bytes(data[:-7])


@pytest.mark.parametrize("fmt", FORMATS)
def test_a_killed_runs_unfinished_log_exports_as_recover_reads_it(tmp_path: Path, fmt: str) -> None:
    if fmt == "parquet":
        pytest.importorskip("pyarrow", reason="parquet needs the optional extra: pip install 'fesrl[parquet]'")
    run = tmp_path / "killed"
    killed_log(run / "episodes" / "eval_a.mcap", steps=40)
    (run / "config.yaml").write_text("person:\n  name: nominal\n")
    out = tmp_path / "out"
    main(["export", str(run), "--format", fmt, "--out", str(out)])
    metadata = json.loads((out / "metadata.json").read_text())
    assert metadata["episodes"][0]["complete"] is False
    assert metadata["metrics"] is None
    recover_file(run / "episodes" / "eval_a.mcap")
    recovered = read_episode(run / "episodes" / "eval_a.mcap")
    assert recovered.complete and 0 < len(recovered.time_s) < 40
    assert_equals_mcap(read_steps(out, fmt), "eval_a", recovered)
    sensor = read_steps(out, fmt, "sensor")
    np.testing.assert_array_equal(sensor["sensor_imu_pitch_deg"], recovered.sensor["imu_pitch_deg"])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["/no/such/run", "--format", "csv"], "/no/such/run: not a run or sweep directory"),
        (["{run}", "--format", "xlsx"], "unknown --format 'xlsx'; choose one of: csv, parquet, mat"),
        (["{run}", "--formt", "csv"], "unknown option '--formt'"),
        ([], "no run or sweep directory given"),
        (["{empty}"], "no run directory (config.yaml or episodes/*.mcap)"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str],
                                          message: str) -> None:  # fmt: skip
    (tmp_path / "empty").mkdir()
    (tmp_path / "run" / "episodes").mkdir(parents=True)
    args = [a.format(run=tmp_path / "run", empty=tmp_path / "empty") for a in args]
    with pytest.raises(SystemExit) as exit_info:
        main(["export", *args])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and message in err, err


def test_parquet_without_pyarrow_names_the_extra(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                 monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    killed_log(tmp_path / "run" / "episodes" / "a.mcap", steps=10)
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow raises ImportError
    with pytest.raises(SystemExit) as exit_info:
        main(["export", str(tmp_path / "run"), "--format", "parquet"])
    assert exit_info.value.code == 2
    assert "pip install 'fesrl[parquet]'" in capsys.readouterr().err
