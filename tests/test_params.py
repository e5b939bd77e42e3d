"""PlantParams: the article's numbers, the derived theta/alpha, validation."""

from __future__ import annotations

import math

import pytest

from ehss_gym import PlantParams, alpha, theta
from ehss_gym.params import P_S_NOMINAL
from ehss_gym.scenario import DEFAULT_RANGES, Scenario, ScenarioSampler

# the article's adaptation bounds (section 6); the true alpha of the nominal plant must lie inside them
ALPHA_MIN = (5e-5, 0.03, 2.5, 8e-3)
ALPHA_MAX = (7e-5, 0.07, 3.5, 20.2e-3)


def test_theta_at_the_operating_point_matches_notes():
    p = PlantParams()
    th = theta(p)
    assert th[0] == pytest.approx(7.4258 * math.sqrt((p.P_s - p.P_r) / 2), rel=1e-4)
    assert th[1] == pytest.approx(572.4, rel=1e-4)
    assert th[2] == pytest.approx(47138.5, rel=1e-5)
    assert th[3] == pytest.approx(131.33, rel=1e-4)


def test_nominal_supply_pressure_puts_every_alpha_inside_the_article_bounds():
    a = alpha(PlantParams())
    assert P_S_NOMINAL == 7.43e6
    assert a[1] == pytest.approx(0.04, rel=2e-3)  # equals the article's initial estimate
    for value, low, high in zip(a, ALPHA_MIN, ALPHA_MAX, strict=True):
        assert low <= value <= high
    assert not ALPHA_MIN[0] <= alpha(PlantParams(P_s=6.5e6))[0] <= ALPHA_MAX[0]


def test_substeps_follow_the_fastest_mode():
    assert PlantParams().substeps(1e-3) == 2
    assert PlantParams(beta_e=1.5e9).substeps(1e-3) == 4
    assert PlantParams(valve_order=2, valve_omega=2000.0).substeps(1e-3) == 14
    assert PlantParams(n_substeps=3).substeps(1e-3) == 3
    # a mode too fast for MAX_SUBSTEPS is refused rather than handed to the kernel (1e300 Pa once gave 8.5e145
    # substeps, which the kernel's int conversion turned into a step that silently did nothing)
    with pytest.raises(ValueError, match=r"needs \d+ RK4 substeps per control period of 0.001 s, more than 1000"):
        PlantParams(beta_e=1e300).substeps(1e-3)
    assert PlantParams(valve_order=1, valve_tau=1e-3 / 150).substeps(1e-3) == 1000


@pytest.mark.parametrize(("changes", "match"), [
    ({"m_p": -1.0}, "m_p"),
    ({"beta_e": float("nan")}, "beta_e"),
    ({"C_t": -1e-13}, "C_t"),
    ({"P_s": 0.0}, "P_s"),
    ({"x_stroke": 5.0}, "x_stroke"),
    ({"valve_order": 3}, "valve_order"),
    ({"valve_sign": "tanh"}, "valve_sign"),
    ({"delay_steps": 9}, "delay_steps"),
    ({"n_substeps": 0}, "n_substeps"),
    ({"F_c": 10.0, "F_s": 5.0}, "F_s"),
    ({"k": "stiff"}, "k"),
])
def test_bad_parameters_name_themselves(changes, match):
    with pytest.raises((ValueError, TypeError), match=match):
        PlantParams(**changes)


def test_dict_round_trip_and_unknown_keys():
    p = PlantParams(beta_e=1e9, valve_order=1, delay_steps=2)
    assert PlantParams.from_dict(p.to_dict()) == p
    with pytest.raises(ValueError, match="Beta"):
        PlantParams.from_dict({"Beta": 1.0})
    with pytest.raises(TypeError, match="colour"):
        p.replace(colour="red")


def test_sampler_draws_inside_ranges_and_is_reproducible():
    import numpy as np

    sampler = ScenarioSampler(PlantParams(), "mixed", "mixed", True, DEFAULT_RANGES)
    a = [sampler.sample(np.random.default_rng(5)) for _ in range(2)]
    assert a[0] == a[1]
    rng = np.random.default_rng(0)
    for _ in range(50):
        sc = sampler.sample(rng)
        for name, (low, high, _) in DEFAULT_RANGES.items():
            assert low <= getattr(sc.params, name) <= high
        assert Scenario.from_dict(sc.to_dict()) == sc
