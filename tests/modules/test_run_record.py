"""The run record (``metrics.json``): one shape written, old shapes read, bad files named."""

from __future__ import annotations

import json

import pytest

from fesrl.logging.run_record import SCHEMA_VERSION, RecordError, RunRecord, TrainingLog, read_record, write_record

ROWS = [{"episode": 0, "mean_abs_error": 3.5, "return": -10.0, "wall_s": 1.0}]


def test_a_record_round_trips_and_carries_its_schema_version(tmp_path):
    record = RunRecord("run", "vertical", "sac_gru", 3, eval={"ramp": {"rmse": 1.25, "unit": "deg"}},
                       baseline_pid={"ramp": {"rmse": 2.5, "unit": "deg"}}, train=TrainingLog(ROWS, wall_s=4.0),
                       wall_s=9.0)  # fmt: skip
    write_record(tmp_path, record)
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert data["schema_version"] == SCHEMA_VERSION
    assert data["train"] == {"history": ROWS, "wall_s": 4.0} and "tune" not in data  # None fields are left out
    assert read_record(tmp_path) == record


def test_a_version_0_real_session_train_becomes_one_history_with_phases(tmp_path):
    old = {"command": "train", "scenario": "real", "controller": "sac_gru", "seed": 0,
           "train": {"pretrain": ROWS, "finetune": [{**ROWS[0], "episode": 1}]}}  # fmt: skip
    (tmp_path / "metrics.json").write_text(json.dumps(old))
    train = read_record(tmp_path).train
    assert train is not None and train.phases == {"pretrain": 1, "finetune": 1}
    assert [row["episode"] for row in train.history] == [0, 1]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{not json", "unreadable metrics.json"),
        ("[1, 2]", "not a JSON object"),
        ('{"scenario": "vertical", "seed": 0}', "lacks scenario/controller/seed"),
        ('{"schema_version": 99, "scenario": "vertical", "controller": "pid", "seed": 0}', "schema_version 99"),
    ],
)
def test_a_bad_file_is_a_record_error_that_says_why(tmp_path, text, message):
    (tmp_path / "metrics.json").write_text(text)
    with pytest.raises(RecordError, match=message):
        read_record(tmp_path)
