"""The paper-claims measurements: verdicts, fronts, the fatigue ratio, muscle patterns and variant labels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from fesrl.eval.claims import (
    front,
    measure_claims,
    pattern_claim,
    smoothest_within,
    smoothness_claim,
    verdict,
)
from fesrl.eval.muscle_pattern import crank_angle_profile, uniform_window_share, window_share
from fesrl.eval.run_collection import PID_TUNED, Evaluation, run_label, variant
from fesrl.physiology.cycling_pattern import muscle_selection_pattern


def evaluation(label: str, seed: int, rmse: float, tv: float, *, weight: float | None = None,
               tv_weight: float | None = None, **extra: object) -> Evaluation:  # fmt: skip
    config: dict = {"scenario": {"env": {}}, "controller": {"tune": {}, "agent": {"action_pattern": None}}}
    if weight is not None:
        config["scenario"]["env"]["stimulation_change_weight"] = weight
    if tv_weight is not None:
        config["controller"]["tune"]["tv_weight"] = tv_weight
    metrics = {"rmse": rmse, "stimulation_total_variation": tv, "unit": "deg", **extra}
    return Evaluation("vertical", "ramp", label, seed, metrics, Path("/nonexistent.mcap"), Path("."), config)


def test_verdict_needs_two_seeds_and_significance_either_way() -> None:
    assert verdict([1.0], [2.0])[0] == "not measured"
    assert verdict([1.0, 1.1, 0.9, 1.05], [2.0, 2.2, 1.9, 2.1])[0] == "holds"
    assert verdict([2.0, 2.2, 1.9, 2.1], [1.0, 1.1, 0.9, 1.05])[0] == "does not hold"
    assert verdict([1.0, 2.0, 1.5], [1.6, 1.4, 1.5])[0] == "not significant"
    assert verdict([3.0, 3.1, 2.9], [1.0, 1.1, 0.9], lower_is_better=False)[0] == "holds"


def by_label() -> dict[str, list[Evaluation]]:
    seeds = (0, 1, 2)
    return {
        "sac_gru": [evaluation("sac_gru", s, 1.0 + 0.01 * s, 6.0 + s, weight=2.0) for s in seeds],
        "sac_gru [stimulation_change_weight=8.0]": [
            evaluation("sac_gru [stimulation_change_weight=8.0]", s, 1.3 + 0.01 * s, 3.0 + 0.1 * s, weight=8.0)
            for s in seeds],
        "sac_gru [her=false]": [evaluation("sac_gru [her=false]", s, 0.5, 0.1, weight=2.0) for s in seeds],
        PID_TUNED: [evaluation(PID_TUNED, s, 1.5 + 0.02 * s, 7.0 + 0.5 * s) for s in seeds],
        f"{PID_TUNED} [tv_weight=8.0, derivative_filter_s=0.1]": [
            evaluation(PID_TUNED, s, 2.5, 2.0 + 0.1 * s, tv_weight=8.0) for s in seeds],
    }  # fmt: skip


def test_fronts_take_only_the_swept_variants_and_pool_by_weight() -> None:
    weight_key = "scenario.env.stimulation_change_weight"
    sac = front(by_label(), "sac_gru", frozenset({"stimulation_change_weight"}), weight_key)
    assert [p.weight for p in sac] == [2.0, 8.0]  # the her=false variant is another controller, not a front point
    assert sac[0].seeds == (0, 1, 2) and sac[0].rmse == pytest.approx([1.0, 1.01, 1.02])
    pid = front(by_label(), PID_TUNED, frozenset({"tv_weight", "derivative_filter_s"}), "controller.tune.tv_weight")
    assert [p.weight for p in pid] == [0.0, 8.0]
    assert smoothest_within(sac, 1.5).weight == 8.0  # both reach RMSE 1.5; weight 8 is smoother
    assert smoothest_within(sac, 1.1).weight == 2.0
    assert smoothest_within(pid, 1.4) is None


def test_smoothness_is_read_at_the_tuned_pids_rmse() -> None:
    claim = smoothness_claim("vertical", "ramp", by_label())
    assert claim.rl == pytest.approx((3.0, 3.1, 3.2)) and claim.pid == pytest.approx((7.0, 7.5, 8.0))
    assert claim.verdict == "holds" and "SAC weight 8" in claim.detail and "tv_weight 0" in claim.detail
    worse = {k: v for k, v in by_label().items() if k == PID_TUNED or k.startswith("sac_gru [her")}
    worse["sac_gru"] = [evaluation("sac_gru", s, 3.0, 1.0, weight=2.0) for s in (0, 1, 2)]
    assert smoothness_claim("vertical", "ramp", worse).verdict == "does not hold"  # RL never reaches the PID's RMSE


def test_every_claim_is_measured_where_both_defaults_ran() -> None:
    groups = {("vertical", "ramp"): by_label(), ("vertical", "square_70_20"): {"sac_gru": by_label()["sac_gru"]}}
    claims = measure_claims(groups).claims
    assert {c.trajectory for c in claims} == {"ramp"}  # no tuned PID on the square wave: nothing to compare
    rmse = next(c for c in claims if c.claim == "RL RMSE within the PID's")
    assert rmse.verdict == "holds" and rmse.ratio == pytest.approx(1.01 / 1.52)
    fatigue = next(c for c in claims if c.claim == "tracking held under fatigue")
    assert fatigue.verdict == "not measured"  # no first/last-minute metrics and no readable log


def test_the_fatigue_claim_uses_the_first_and_last_minute_metrics() -> None:
    minutes = {"rmse_first_minute": 1.0}
    groups = {("vertical", "ramp"): {
        "sac_gru": [evaluation("sac_gru", s, 1.0, 5.0, **minutes, rmse_last_minute=1.1 + 0.01 * s) for s in range(3)],
        PID_TUNED: [evaluation(PID_TUNED, s, 1.5, 5.0, **minutes, rmse_last_minute=1.6 + 0.02 * s) for s in range(3)],
    }}  # fmt: skip
    fatigue = next(c for c in measure_claims(groups).claims if c.claim == "tracking held under fatigue")
    assert fatigue.rl == pytest.approx((1.1, 1.11, 1.12)) and fatigue.verdict == "holds"


def test_a_masked_cycling_policy_cannot_show_a_learned_pattern() -> None:
    rl = [evaluation("sac_gru", s, 4.0, 1.0) for s in range(3)]
    pid = [evaluation(PID_TUNED, s, 5.0 + 0.1 * s, 1.0) for s in range(3)]
    assert pattern_claim("cadence_steps", rl, pid, "RPM", None).verdict == "holds"
    for e in rl:
        e.config["controller"]["agent"]["action_pattern"] = "cycling_selection"
    assert pattern_claim("cadence_steps", rl, pid, "RPM", None).verdict == "not measured"


def crank(steps: int = 2000, rpm: float = 37.7) -> tuple[np.ndarray, np.ndarray]:
    angle = np.mod(np.arange(1, steps + 1) * rpm * 6.0 * 0.05, 360.0)  # 20 Hz at constant cadence
    return angle, np.full(steps, rpm)


def test_de_sousas_own_pattern_lies_inside_its_windows_and_blind_stimulation_does_not() -> None:
    angle, cadence = crank()
    start_angle = np.concatenate([[0.0], angle[:-1]])  # what step t is paired with
    own = muscle_selection_pattern(start_angle, cadence)
    assert window_share(angle, cadence, own) == pytest.approx(np.ones(6))
    blind = window_share(angle, cadence, np.full((len(angle), 6), 0.5))
    assert blind == pytest.approx(uniform_window_share(), abs=0.02)
    silent = window_share(angle, cadence, np.zeros((len(angle), 6)))
    assert np.isnan(silent).all()


def test_crank_angle_profile_bins_the_intensity_by_angle() -> None:
    angle, _ = crank()
    stimulation = np.zeros((len(angle), 6))
    start_angle = np.concatenate([[0.0], angle[:-1]])
    stimulation[:, 0] = (start_angle < 90.0).astype(float)  # channel 0 on in the first quarter turn only
    centres, mean = crank_angle_profile(angle, stimulation, bins=4)
    assert centres == pytest.approx([45.0, 135.0, 225.0, 315.0])
    assert mean[:, 0] == pytest.approx([1.0, 0.0, 0.0, 0.0]) and (mean[:, 1:] == 0).all()
    with pytest.raises(ValueError, match="bins"):
        crank_angle_profile(angle, stimulation, bins=0)


def test_variant_labels_come_from_the_compared_overrides_only(tmp_path: Path) -> None:
    (tmp_path / ".hydra").mkdir()
    overrides = ["controller=sac_gru", "scenario=vertical", "seed=2", "scenario.env.stimulation_change_weight=8.0",
                 "controller.train.episodes=5", "profile=paper_exact", "++controller.agent.her=false",
                 "person.fatigue.model=3cc", "command=run"]  # fmt: skip
    (tmp_path / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(overrides))
    assert variant(tmp_path) == "stimulation_change_weight=8.0, paper_exact, her=false, model=3cc"
    assert run_label("sac_gru", "run", {}, tmp_path).startswith("sac_gru [stimulation_change_weight=8.0, ")
    (tmp_path / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(["seed=1", "profile=quick"]))
    assert run_label("pid", "run", {}, tmp_path) == PID_TUNED
    (tmp_path / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(["scenario.env.target_preview_s=[0.3,0.8]"]))
    assert variant(tmp_path) == "target_preview_s=[0.3,0.8]"  # a preview run is not pooled with the default's
    assert variant(tmp_path / "nosuch") == ""
