"""``person=population``: one simulated person per seed, reproducibly, within the documented ranges."""

from __future__ import annotations

import math

import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from fesrl.config import ConfigError, check_person
from fesrl.plants.person import person_from_mapping, preset_values
from fesrl.plants.population import HELD_OUT_SEEDS, ValueRange, draw_person_values, parse_ranges


def drawn(seed: int):
    return person_from_mapping({**preset_values("population"), "seed": seed})


def leaf(person, path: str) -> float:
    node = person
    for part in path.split("."):
        node = getattr(node, part)
    return float(node)


def test_a_seed_is_one_person_and_the_held_out_ones_all_differ() -> None:
    assert drawn(1003) == drawn(1003)
    persons = [drawn(seed) for seed in HELD_OUT_SEEDS]
    assert len(HELD_OUT_SEEDS) == 10 and len({p.arm.reachable_fraction for p in persons}) == 10
    assert [p.name for p in persons] == [f"population-{s}" for s in HELD_OUT_SEEDS]


def test_every_drawn_value_lies_in_its_range_and_the_rest_is_nominal() -> None:
    ranges = parse_ranges(preset_values("population")["population"])
    nominal = person_from_mapping(preset_values("nominal"))
    for seed in range(30):
        person = drawn(seed)
        for path, spread in ranges.items():
            assert spread.low <= leaf(person, path) <= spread.high, (seed, path)
        assert person.fatigue.model == nominal.fatigue.model and person.arm.recruitment.shape == "linear"
        assert person.fatigue.riener.mu_min == nominal.fatigue.riener.mu_min  # not in the ranges: nominal


def test_log_ranges_spread_evenly_in_log_space() -> None:
    import numpy as np

    spread = ValueRange(0.25, 4.0, log=True)
    rng = np.random.default_rng(0)
    draws = np.array([spread.draw(rng) for _ in range(4000)])
    assert np.mean(draws < 1.0) == pytest.approx(0.5, abs=0.03)  # the geometric middle splits them in half
    assert draws.min() >= 0.25 and draws.max() <= 4.0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"seed": -1}, "person.seed=-1 must be an integer >= 0"),
        ({"seed": 1.5}, "person.seed=1.5"),
        ({"population": {"arm.reachable_fraction": {"low": 0.6, "high": 0.1}}}, "person.population.arm.reachable"),
        ({"population": {"arm.nosuch": {"low": 0.1, "high": 0.2}}}, "person.population.arm.nosuch: not a number"),
        ({"population": {"arm.forearm_mass_kg": {"low": 0.0, "high": 2.0, "log": True}}}, "needs low > 0"),
        ({"population": {"arm.forearm_mass_kg": [1, 2]}}, "must be {low, high[, log]}"),
    ],
)
def test_a_bad_seed_or_range_is_one_clear_error(change: dict, message: str) -> None:
    with pytest.raises(ValueError) as error:
        draw_person_values({**preset_values("population"), **change}, change.get("seed", 3))
    assert message in str(error.value) and "\n" not in str(error.value)


def test_the_command_line_draws_the_person_and_checks_its_seed() -> None:
    with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
        good = compose("config", ["person=population", "person.seed=1004"])
        bad = compose("config", ["person=population", "person.seed=-2"])
    check_person(good)
    person = person_from_mapping(OmegaConf.to_container(good.person, resolve=True))
    assert person == drawn(1004) and not math.isclose(person.arm.reachable_fraction, 0.3)
    with pytest.raises(ConfigError, match=r"person\.seed=-2"):
        check_person(bad)


def test_the_env_is_built_on_the_drawn_person() -> None:
    from fesrl.envs.scenarios import make_env

    person = drawn(1001)
    env = make_env("vertical", person=person)
    forearm = env.unwrapped.plant.model.body_mass.max()  # the heaviest body of the elbow model: the forearm
    nominal = make_env("vertical").unwrapped.plant.model.body_mass.max()
    assert forearm != pytest.approx(nominal)


def test_training_across_persons_draws_a_new_person_each_episode_keeping_the_fitted_values() -> None:
    from fesrl.runner.build import envs_across_persons, training_person_seed

    with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
        cfg = compose("config", ["controller=sac_gru", "controller.train.person=population", "seed=3"])
        plain = compose("config", ["controller=sac_gru"])
    assert envs_across_persons(plain, {}, "vertical") is None
    fitted = {"recruitable_fraction": 0.41, "recruitment_threshold": 0.07}
    env_for = envs_across_persons(cfg, fitted, "vertical")
    assert env_for is not None
    persons = [env_for(episode).plant.person for episode in range(3)]
    assert len({p.arm.forearm_mass_kg for p in persons}) == 3  # three different persons
    assert all(p.arm.reachable_fraction == 0.41 and p.arm.recruitment.threshold == 0.07 for p in persons)
    assert env_for(1).plant.person == persons[1]  # reproducible
    assert not {training_person_seed(3, e) for e in range(10_000)} & set(HELD_OUT_SEEDS)
    assert persons[0].name == f"population-{training_person_seed(3, 0)}"
