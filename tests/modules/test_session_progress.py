"""``session.json``: a scenario=real session's finished stages, written atomically and read back strictly."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fesrl.session_progress import ProgressError, SessionProgress, read_progress, record_progress


def test_stages_are_recorded_one_by_one_and_read_back(tmp_path: Path) -> None:
    assert read_progress(tmp_path) is None
    record_progress(tmp_path, imu_alignment=True)
    record_progress(tmp_path, identification=True)
    progress = record_progress(tmp_path, finetune_episodes=2)
    assert progress == SessionProgress(imu_alignment=True, identification=True, finetune_episodes=2)
    assert read_progress(tmp_path) == progress
    assert progress.describe() == "imu_alignment, identification, 2 fine-tuning episode(s)"
    assert list(tmp_path.iterdir()) == [tmp_path / "session.json"]  # no temporary file left behind


@pytest.mark.parametrize(
    "text",
    ["{not json", "[1, 2]", json.dumps({"imu_alignment": "yes"}), json.dumps({"finetune_episodes": -1}),
     json.dumps({"finetune_episodes": True}), json.dumps({"colour": "blue"})],
)  # fmt: skip
def test_a_damaged_progress_file_is_refused_naming_it(tmp_path: Path, text: str) -> None:
    (tmp_path / "session.json").write_text(text)
    with pytest.raises(ProgressError, match=r"session\.json"):
        read_progress(tmp_path)
