"""Physiology maths against hand-computed values and closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fesrl.physiology.activation import advance_activation, mean_activation, step_activation
from fesrl.physiology.fatigue import (
    RienerFatigue,
    RienerParams,
    ThreeCompartmentFatigue,
    ThreeCompartmentParams,
    make_fatigue,
    riener_step,
    three_compartment_derivatives,
)
from fesrl.physiology.recruitment import Recruitment, recruit


def test_recruitment_threshold_saturation_and_shape() -> None:
    linear = Recruitment(threshold=0.2, saturation=0.8, shape="linear")
    assert recruit(np.array([0.0, 0.2, 0.5, 0.8, 1.0]), linear).tolist() == pytest.approx([0, 0, 0.5, 1, 1])
    smooth = Recruitment(threshold=0.2, saturation=0.8, shape="smoothstep")
    # smoothstep(x) = 3x^2 - 2x^3: 0.25 -> 0.15625, 0.5 -> 0.5
    assert recruit(np.array([0.35, 0.5]), smooth).tolist() == pytest.approx([0.15625, 0.5])
    assert recruit(0.19, smooth) == 0.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"threshold": -0.1}, "threshold"),
        ({"threshold": 0.5, "saturation": 0.4}, "saturation"),
        ({"shape": "cubic"}, "shape"),
    ],
)
def test_recruitment_rejects_bad_values(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Recruitment(**kwargs)


def test_activation_exact_step_and_mean() -> None:
    # From rest towards 1 over one time constant: 1 - e^-1.
    assert step_activation(np.array([0.0]), np.array([1.0]), 0.26, 0.26)[0] == pytest.approx(1 - math.exp(-1))
    # Two half steps equal one full step (exact solution).
    half = step_activation(step_activation(np.array([0.2]), np.array([0.9]), 0.05), np.array([0.9]), 0.05)
    assert half[0] == pytest.approx(step_activation(np.array([0.2]), np.array([0.9]), 0.1)[0])
    # The mean over the interval matches the numerical average of the exact trajectory.
    t = np.linspace(0.0, 0.1, 10001)
    trajectory = 0.9 + (0.2 - 0.9) * np.exp(-t / 0.26)
    assert mean_activation(np.array([0.2]), np.array([0.9]), 0.1)[0] == pytest.approx(np.mean(trajectory), rel=1e-4)
    mean, end = advance_activation(np.array([0.2]), np.array([0.9]), 0.1, 0.26)
    assert mean[0] == pytest.approx(mean_activation(np.array([0.2]), np.array([0.9]), 0.1)[0])
    assert end[0] == pytest.approx(step_activation(np.array([0.2]), np.array([0.9]), 0.1)[0])


def test_riener_closed_form_under_full_activation_and_at_rest() -> None:
    p = RienerParams()
    # A = 1: mu(t) = mu_min + (1 - mu_min) exp(-t / T_fat); at t = 30 s: 0.2 + 0.8 e^-1 = 0.49430.
    assert riener_step(np.array([1.0]), np.array([1.0]), 30.0, p)[0] == pytest.approx(0.2 + 0.8 * math.exp(-1))
    # A = 0: mu(t) = 1 - (1 - mu0) exp(-t / T_rec); from 0.5 over 50 s: 1 - 0.5 e^-1 = 0.81606.
    assert riener_step(np.array([0.5]), np.array([0.0]), 50.0, p)[0] == pytest.approx(1 - 0.5 * math.exp(-1))


def test_riener_matches_numerical_integration_of_the_ode() -> None:
    p = RienerParams()
    activation = 0.4
    solution = solve_ivp(
        lambda _, mu: (p.mu_min - mu) * activation / p.t_fat_s + (1 - mu) * (1 - activation) / p.t_rec_s,
        (0.0, 60.0),
        [1.0],
        rtol=1e-10,
        atol=1e-12,
    )
    model = RienerFatigue(1, p)
    for _ in range(600):
        model.step(np.array([activation]), 0.1)
    assert model.fitness[0] == pytest.approx(solution.y[0, -1], abs=1e-8)


def test_three_compartment_conserves_declines_and_recovers() -> None:
    model = ThreeCompartmentFatigue(2, ThreeCompartmentParams())
    for _ in range(1200):  # 60 s at 50% load on muscle 0, rest on muscle 1
        model.step(np.array([0.5, 0.0]), 0.05)
    total = model.active + model.resting + model.fatigued
    assert total == pytest.approx([1.0, 1.0])
    assert model.active[0] == pytest.approx(0.5, abs=0.01)  # rested pool still meets the load
    tired = model.fitness[0]
    assert tired < 0.9
    assert model.fitness[1] == 1.0
    for _ in range(1200):
        model.step(np.array([0.0, 0.0]), 0.05)
    assert model.fitness[0] > tired


def test_three_compartment_derivatives_by_hand() -> None:
    p = ThreeCompartmentParams(fatigue_rate=0.01, recovery_rate=0.002, rest_recovery_factor=10.0)
    # Rising, enough rest: C = L_D (TL - MA) = 10 * 0.3 = 3.
    d_a, d_r, d_f = three_compartment_derivatives(
        np.array([0.2]), np.array([0.7]), np.array([0.1]), np.array([0.5]), p
    )
    assert (d_a[0], d_r[0], d_f[0]) == pytest.approx((3 - 0.002, -3 + 0.0002, 0.002 - 0.0002))
    # Relaxing (MA >= TL): C = L_R (TL - MA) = -2, recovery r R = 0.02.
    d_a, d_r, d_f = three_compartment_derivatives(
        np.array([0.5]), np.array([0.4]), np.array([0.1]), np.array([0.3]), p
    )
    assert (d_a[0], d_r[0], d_f[0]) == pytest.approx((-2 - 0.005, 2 + 0.002, 0.005 - 0.002))


def test_fatigue_factory_and_reset_to_given_fitness() -> None:
    assert make_fatigue(None, 3).step(np.ones(3), 10.0).tolist() == [1.0, 1.0, 1.0]
    riener = make_fatigue("riener", 2)
    riener.reset(np.array([0.7, 0.9]))
    assert riener.fitness.tolist() == [0.7, 0.9]
    three = make_fatigue("3cc", 2)
    three.reset(np.array([0.7, 0.9]))
    assert three.fitness.tolist() == pytest.approx([0.7, 0.9])
    with pytest.raises(ValueError, match="unknown fatigue model 'xia'"):
        make_fatigue("xia", 2)
