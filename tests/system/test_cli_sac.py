"""``fesrl train``/``eval`` with the SAC controllers, for real on tiny configs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from fesrl.logging.mcap_read import read_episode

from .test_cli import fesrl

TINY = [
    "controller.train.checkpoint_every=1", "scenario.env.episode_s=4", "controller.agent.updates_per_episode=10",
    "controller.agent.batch_size=32", "controller.agent.hidden_sizes=[32,32]", "progress=false",
]  # fmt: skip


def weights(run_dir: Path) -> dict[str, torch.Tensor]:
    state = torch.load(run_dir / "checkpoints" / "latest.pt", weights_only=True)
    flat: dict[str, torch.Tensor] = {}

    def walk(prefix: str, node: object) -> None:
        if isinstance(node, torch.Tensor):
            flat[prefix] = node
        elif isinstance(node, dict):
            for key, value in node.items():
                walk(f"{prefix}.{key}", value)

    walk("nets", state["nets"])
    walk("state_rep", state["state_rep"])
    return flat


@pytest.mark.parametrize("controller", ["sac_gru", "sac_mlp"])
@pytest.mark.slow
def test_train_logs_every_episode_and_checkpoints(tmp_path: Path, controller: str) -> None:
    run = tmp_path / "run"
    result = fesrl("train", f"controller={controller}", "controller.train.episodes=3", *TINY, f"hydra.run.dir={run}",
                   cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    history = json.loads((run / "metrics.json").read_text())["train"]["history"]
    assert [row["episode"] for row in history] == [0, 1, 2]
    assert all(row["mean_abs_error"] > 0 for row in history)
    assert len(read_episode(run / "episodes" / "train_0002.mcap").time_s) == 40
    assert (run / "figures" / "training.png").is_file() and (run / "training.csv").is_file()


@pytest.mark.slow
def test_progress_bars_stay_out_of_pipes(tmp_path: Path) -> None:
    tiny = [o for o in TINY if o != "progress=false"]
    result = fesrl("train", "controller.train.episodes=2", *tiny, "progress=true", f"hydra.run.dir={tmp_path / 'run'}",
                   cwd=tmp_path)  # fmt: skip  # stdout and stderr are pipes here
    assert result.returncode == 0, result.stderr
    assert "\r" not in result.stderr and "it/s" not in result.stderr and "s/it" not in result.stderr


@pytest.mark.slow
def test_resume_reaches_the_same_weights_as_an_uninterrupted_run(tmp_path: Path) -> None:
    whole, split = tmp_path / "whole", tmp_path / "split"
    assert fesrl("train", "controller.train.episodes=3", "controller=sac_gru", *TINY, f"hydra.run.dir={whole}",
                 cwd=tmp_path).returncode == 0  # fmt: skip
    assert fesrl("train", "controller.train.episodes=2", "controller=sac_gru", *TINY, f"hydra.run.dir={split}",
                 cwd=tmp_path).returncode == 0  # fmt: skip
    result = fesrl("train", "controller.train.episodes=3", "controller=sac_gru", *TINY, f"resume={split}",
                   f"hydra.run.dir={tmp_path / 'resumed'}", cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    a, b = weights(whole), weights(split)
    assert a.keys() == b.keys() and len(a) > 10
    assert all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.slow
def test_run_resume_trains_on_and_evaluates_in_the_resumed_directory(tmp_path: Path) -> None:
    run = tmp_path / "run"
    short = ["scenario=horizontal", "task.trajectory=" + str(write_trajectory(tmp_path / "t.csv")), *TINY]
    assert fesrl("run", "controller.train.episodes=1", *short, f"hydra.run.dir={run}", cwd=tmp_path).returncode == 0
    result = fesrl("run", "controller.train.episodes=2", *short, "seed=1", f"resume={run}", cwd=tmp_path)
    assert result.returncode == 2 and "ran with seed=0, this command has seed=1" in result.stderr
    result = fesrl("eval", "controller=sac_gru", *short, f"resume={run}", cwd=tmp_path)
    assert result.returncode == 2 and "not eval" in result.stderr
    result = fesrl("run", "controller.train.episodes=2", *short, f"resume={run}",
                   f"hydra.run.dir={tmp_path / 'elsewhere'}", cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    metrics = json.loads((run / "metrics.json").read_text())
    assert [row["episode"] for row in metrics["train"]["history"]] == [0, 1]
    assert metrics["command"] == "run" and metrics["eval"]["t"]["rmse"] > 0
    assert (run / "episodes" / "train_0001.mcap").is_file() and (run / "config_history" / "0.yaml").is_file()
    assert "episodes: 1" in (run / "config_history" / "0.yaml").read_text()
    assert "episodes: 2" in (run / "config.yaml").read_text()


def write_trajectory(path: Path) -> Path:
    """A 3 s user trajectory, so that each evaluation is short."""
    path.write_text("time_s,target\n0,40\n1.5,60\n3,60\n")
    return path


@pytest.mark.slow
def test_mismatched_or_broken_checkpoint_is_one_line_exit_2(tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert fesrl("train", "controller=sac_gru", "controller.train.episodes=1", *TINY, f"hydra.run.dir={run}",
                 cwd=tmp_path).returncode == 0  # fmt: skip
    checkpoint = run / "checkpoints" / "latest.pt"
    result = fesrl("eval", "controller=sac_gru", f"controller.checkpoint={checkpoint}", "scenario=horizontal",
                   cwd=tmp_path)  # fmt: skip
    assert result.returncode == 2 and "expected 'horizontal'" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    broken = tmp_path / "broken.pt"
    broken.write_bytes(b"not a checkpoint")
    result = fesrl("eval", "controller=sac_gru", f"controller.checkpoint={broken}", cwd=tmp_path)
    assert result.returncode == 2 and "cannot read checkpoint" in result.stderr and "Traceback" not in result.stderr
    result = fesrl("eval", "controller=sac_gru", cwd=tmp_path)
    assert result.returncode == 2 and "needs a trained checkpoint" in result.stderr


@pytest.mark.slow
def test_a_policy_trained_with_a_target_preview_is_evaluated_with_it_and_refused_without(tmp_path: Path) -> None:
    run, preview = tmp_path / "run", "scenario.env.target_preview_s=[0.3,0.8]"
    assert fesrl("train", "controller.train.episodes=1", *TINY, preview, f"hydra.run.dir={run}",
                 cwd=tmp_path).returncode == 0  # fmt: skip
    trajectory = tmp_path / "steps.csv"
    trajectory.write_text("time_s,target\n0,30\n2,30\n2.1,60\n4,60\n")
    checkpoint = f"controller.checkpoint={run / 'checkpoints' / 'latest.pt'}"
    evaluated = tmp_path / "eval"
    result = fesrl("eval", checkpoint, preview, f"task.trajectory={trajectory}", f"hydra.run.dir={evaluated}",
                   "progress=false", cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert json.loads((evaluated / "metrics.json").read_text())["eval"]["steps"]["rmse"] > 0
    result = fesrl("eval", checkpoint, f"task.trajectory={trajectory}", cwd=tmp_path)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1, result.stderr
    assert "sees the target [3, 8] control periods ahead, the task []: set scenario.env.target_preview_s" in lines[0]


@pytest.mark.slow
def test_resume_says_when_nothing_is_left_and_refuses_settings_the_checkpoint_ignores(tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert fesrl("train", "controller.train.episodes=1", *TINY, f"hydra.run.dir={run}", cwd=tmp_path).returncode == 0
    def files() -> dict[Path, int]:  # the lock file records who holds the run directory: every resume takes it
        return {p: p.stat().st_mtime_ns for p in run.rglob("*") if p.name != ".fesrl.lock"}

    before = files()
    work = tmp_path / "work"
    work.mkdir()
    result = fesrl("train", "controller.train.episodes=1", *TINY, f"resume={run}", cwd=work)
    assert result.returncode == 0, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "nothing left to do: its checkpoint has 1 training episode(s)" in lines[0], lines
    for changed, message in [
        (["controller.agent.lr=0.001"], "with controller.agent.lr=0.0003, this command has controller.agent.lr=0.001"),
        (["scenario.env.episode_s=6"], "with scenario.env.episode_s=4.0, this command has scenario.env.episode_s=6.0"),
        (["controller.agent.hidden_sizes=[64,64]"], "controller.agent.hidden_sizes=(32, 32), this command has"),
        (["controller=sac_mlp"], "ran with controller.name=sac_gru, this command has controller.name=sac_mlp"),
        (["person.fatigue.model=3cc"], "ran with person.fatigue.model=riener, this command has person.fatigue."),
        (["person.arm.reachable_fraction=0.25"], "person.arm.reachable_fraction=0.3, this command has"),
        (["stimulator.max_intensity=0.8"], "ran with stimulator.max_intensity=1.0, this command has"),
    ]:
        result = fesrl("train", "controller.train.episodes=2", *TINY, *changed, f"resume={run}", cwd=work)
        assert result.returncode == 2, result.stderr
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0], lines
    assert list(work.iterdir()) == []
    assert files() == before  # the resumed run untouched


@pytest.mark.parametrize(("trained", "used"), [("sac_gru", "sac_mlp"), ("sac_mlp", "sac_gru")])
@pytest.mark.slow
def test_checkpoint_of_the_other_controller_is_refused_before_anything_is_written(
    tmp_path: Path, trained: str, used: str
) -> None:
    run = tmp_path / "run"
    assert fesrl("train", f"controller={trained}", "controller.train.episodes=1", *TINY, f"hydra.run.dir={run}",
                 cwd=tmp_path).returncode == 0  # fmt: skip
    checkpoint = run / "checkpoints" / "latest.pt"
    result = fesrl("eval", f"controller={used}", f"controller.checkpoint={checkpoint}", cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"is a {trained} checkpoint" in lines[0] and f"controller={used}" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no outputs/


@pytest.mark.parametrize(
    ("overrides", "expected"),
    [
        (["scenario=vertical"], (False, False, None, None, True)),
        (["scenario=cycling"], (True, True, 16, None, False)),
        (["scenario=cycling", "controller=sac_mlp"], (True, True, 16, None, False)),
        (["scenario=cycling", "controller.agent.error_input=false", "controller.agent.her=true"],
         (True, False, 16, None, True)),
        (["scenario=cycling", "controller.agent.action_pattern=cycling_selection"],
         (True, True, 16, "cycling_selection", False)),
        (["scenario=vertical", "controller.agent.her=false"], (False, False, None, None, False)),
        (["scenario=cycling", "controller.agent.her=true"], (True, True, 16, None, True)),
        (["scenario=cycling", "profile=paper_exact"], (False, False, 16, None, True)),
        (["scenario=horizontal", "profile=paper_exact"], (False, False, None, None, True)),
    ],
)  # fmt: skip
@pytest.mark.slow
def test_scenario_agent_block_sets_the_defaults_and_the_command_line_wins(
    overrides: list[str], expected: tuple[object, ...]
) -> None:
    from hydra import compose, initialize_config_module

    from fesrl.runner.build import sac_config

    with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
        config = sac_config(compose("config", overrides))
    c = config
    assert (c.observation_input, c.error_input, c.gru_episodes_per_epoch, c.action_pattern, c.her) == expected


def test_hindsight_copies_have_one_switch() -> None:
    from hydra import compose, initialize_config_module
    from hydra.errors import ConfigCompositionException

    with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
        assert "her" not in compose("config", ["controller=sac_gru"]).controller
        with pytest.raises(ConfigCompositionException, match=r"controller\.her"):
            compose("config", ["controller.her=false"])
