"""scripts/sensing_ablation.py on a real (short) simulated session: its weights evaluated again on its own person
with parts of the sensing switched off, through the real ``fesrl eval``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from .test_real_session import FESRL, SHORT_SESSION

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "sensing_ablation.py"


@pytest.mark.slow
def test_the_sessions_weights_on_its_person_with_the_sensing_switched_off(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    session = [*FESRL, "run", "scenario=real", "stimulator=sim", "person=population", "person.seed=1004",
               *SHORT_SESSION, "stimulator.max_slew_per_s=2.0", "scenario.test_trajectories=[ramp]",
               f"hydra.run.dir={run_dir}"]  # fmt: skip
    proc = subprocess.run(session, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = tmp_path / "ablation.json"
    proc = subprocess.run([sys.executable, str(SCRIPT), str(run_dir), "--out", str(out)], capture_output=True,
                          text=True, timeout=900)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    results = json.loads(out.read_text())["results"]
    assert list(results) == ["as drawn", "no delay", "no angle noise", "none"]
    session_ramp = json.loads((run_dir / "metrics.json").read_text())["eval"]["ramp"]["rmse"]
    assert abs(results["as drawn"]["ramp"]["rmse"] - session_ramp) < 0.25 * session_ramp  # the same person again
    assert results["none"]["ramp"]["rmse"] != results["as drawn"]["ramp"]["rmse"]  # the noise and delay are gone
    assert "| no delay |" in proc.stdout

    missing = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path), "--out", str(out)], capture_output=True,
                             text=True)  # fmt: skip
    assert missing.returncode == 2 and "no config.yaml" in missing.stderr.splitlines()[-1]
