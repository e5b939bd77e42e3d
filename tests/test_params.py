"""PlantParams: the article's numbers, the derived theta/alpha, validation."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from baselines.eso_arise import ALPHA_MAX, ALPHA_MIN
from ehss_gym import PlantParams, alpha, theta
from ehss_gym.params import P_S_NOMINAL
from ehss_gym.scenario import DEFAULT_RANGES, Scenario, ScenarioSampler


def test_theta_at_the_operating_point_matches_the_derivation():
    """The values of docs/model.md ("Modelling choices") at x = 0, P1 = P2 = (P_s + P_r)/2."""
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


@pytest.mark.parametrize(("changes", "error", "message"), [
    ({"m_p": -1.0}, ValueError, "PlantParams.m_p must be > 0, got -1.0"),
    ({"beta_e": float("nan")}, ValueError, "PlantParams.beta_e must be finite, got nan"),
    ({"C_t": -1e-13}, ValueError, "PlantParams.C_t must be >= 0, got -1e-13"),
    ({"P_s": 0.0}, ValueError, "PlantParams.P_s must exceed P_r, got P_s=0.0, P_r=0.0"),
    ({"P_min": 1.0}, ValueError, "PlantParams.P_min must be <= P_r, got P_min=1.0, P_r=0.0"),
    ({"x_stroke": 5.0}, ValueError, "PlantParams.x_stroke=5.0 m would empty a chamber"),
    ({"valve_order": 3}, ValueError, "PlantParams.valve_order must be 0, 1 or 2, got 3"),
    ({"valve_sign": "tanh"}, ValueError, "PlantParams.valve_sign must be one of ('sign', 'atan'), got 'tanh'"),
    ({"delay_steps": 9}, ValueError, "PlantParams.delay_steps must be an integer in [0, 8], got 9"),
    ({"n_substeps": 0}, ValueError, "PlantParams.n_substeps must be None or an integer in [1, 1000], got 0"),
    ({"F_c": 10.0, "F_s": 5.0}, ValueError, "PlantParams.F_s=5.0 must be >= F_c=10.0 (static >= Coulomb)"),
    ({"k": "stiff"}, TypeError, "PlantParams.k must be a real number, got 'stiff'"),
])
def test_bad_parameters_name_themselves(changes, error, message):
    with pytest.raises(error, match=re.escape(message)):
        PlantParams(**changes)
    with pytest.raises(error, match=re.escape(message)):  # replace checks only what changes, as strictly
        PlantParams().replace(**changes)


def test_replace_is_construction_with_the_changes():
    p = PlantParams(valve_order=2, delay_steps=1)
    changed = p.replace(m_p=0.7, k=10000, beta_e=np.float64(1e9))
    assert changed == PlantParams(valve_order=2, delay_steps=1, m_p=0.7, k=10000, beta_e=1e9)
    assert type(changed.k) is float and type(changed.beta_e) is float
    assert p.m_p == PlantParams().m_p  # the original is left alone


def test_dict_round_trip_and_unknown_keys():
    p = PlantParams(beta_e=1e9, valve_order=1, delay_steps=2)
    assert PlantParams.from_dict(p.to_dict()) == p
    with pytest.raises(ValueError, match=re.escape("unknown plant parameter(s) ['Beta']; valid: ['m_p',")):
        PlantParams.from_dict({"Beta": 1.0})
    with pytest.raises(TypeError, match=re.escape("PlantParams has no field(s) ['colour']")):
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


@pytest.mark.parametrize("u_sign", [1.0, -1.0])
def test_theta_away_from_the_operating_point(u_sign):
    """theta of docs/model.md ("Design model") written out at x = 10 mm, P1 = 5 MPa, P2 = 2 MPa with unequal
    chamber volumes: for u > 0 chamber 1 is fed from supply (g1 = sqrt(P_s - P1)) and chamber 2 drains
    (g2 = sqrt(P2 - P_r)); for u < 0 the other way round."""
    p = PlantParams(V_02=1.2e-3, P_r=1e5)
    x, P1, P2 = 0.01, 5e6, 2e6
    V1, V2 = p.V_01 + p.A_p * x, p.V_02 - p.A_p * x
    g1, g2 = (math.sqrt(p.P_s - P1), math.sqrt(P2 - p.P_r)) if u_sign > 0 else (math.sqrt(P1 - p.P_r),
                                                                                   math.sqrt(p.P_s - P2))
    inv = 1 / V1 + 1 / V2
    expected = [p.A_p * p.beta_e * p.k_t * (g1 / V1 + g2 / V2) / p.m_p,
                p.beta_e * p.C_t * inv * p.k / p.m_p,
                (p.A_p**2 * p.beta_e * inv + p.f_v * p.beta_e * p.C_t * inv + p.k) / p.m_p,
                (p.m_p * p.beta_e * p.C_t * inv + p.f_v) / p.m_p]
    assert theta(p, x=x, P1=P1, P2=P2, u_sign=u_sign) == pytest.approx(expected, rel=1e-12)
    th = expected
    assert alpha(p, x=x, P1=P1, P2=P2, u_sign=u_sign) == pytest.approx(
        [1 / th[0], th[1] / th[0], th[2] / th[0], th[3] / th[0]], rel=1e-12)
