"""``fesrl.runner.evaluation.evaluate``: the hook that ends each test episode runs as soon as the episode ends, before
its log is read back and its figure drawn (on hardware: stimulation off between the tests), and on a failure too."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_module

from fesrl.runner.build import build_env, build_pid
from fesrl.runner.evaluation import evaluate


def config(trajectory: Path):
    with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
        return compose("config", ["controller=pid", "command=eval", f"task.trajectory={trajectory}"])


def test_each_test_episode_ends_with_the_hook_before_its_log_is_read(tmp_path: Path, monkeypatch) -> None:
    csv = tmp_path / "short.csv"
    csv.write_text("time_s,target\n0,40\n3,60\n")
    cfg = config(csv)
    env = build_env(cfg)
    order: list[str] = []
    import fesrl.runner.evaluation as evaluation

    reading = evaluation.channel_fitness_percent
    monkeypatch.setattr(evaluation, "channel_fitness_percent",
                        lambda *args: order.append("read back") or reading(*args))  # fmt: skip
    results = evaluate(cfg, build_pid(cfg), tmp_path / "run", env, after_episode=lambda: order.append("ended"))
    assert order == ["ended", "read back"] and results["short"]["duration_s"] == pytest.approx(3.0, abs=0.11)


def test_the_hook_runs_when_the_episode_fails(tmp_path: Path) -> None:
    csv = tmp_path / "short.csv"
    csv.write_text("time_s,target\n0,40\n3,60\n")
    cfg = config(csv)
    env = build_env(cfg)
    ended = []

    class Failing:
        def reset(self, observation) -> None:
            pass

        def act(self, observation, explore: bool = False):
            raise RuntimeError("controller failed")

    with pytest.raises(RuntimeError, match="controller failed"):
        evaluate(cfg, Failing(), tmp_path / "run", env, after_episode=lambda: ended.append(True))  # type: ignore[arg-type]
    assert ended == [True]
