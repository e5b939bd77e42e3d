"""The registered training distributions of the benchmark suites, as env kwargs (plain data).

Each suite of `ehss_gym.benchmark.suite` is drawn from one of these (or, for `held-out`, from outside all of them), so a
policy trained on `ehss_gym/EHSS-Robust-v0` is evaluated on the `robust` suite, and so on. The ids are
registered by `ehss_gym/__init__.py`; `EHSS-v0` (the `wide` distribution) is the package's default task.

Ranges are name -> (low, high, "uniform" | "log") over `PlantParams` fields, in SI units.
"""

from __future__ import annotations

from typing import Any

from .scenario import DEFAULT_RANGES

#: Realistic sensors of the randomised tasks: a 0.1 um encoder with 0.2 um noise, pressure transducers with
#: 10 kPa noise (about 0.1 % of a 10 MPa range) and 1 kPa resolution.
DEFAULT_SENSOR_NOISE = {"noise_x": 2e-7, "quant_x": 1e-7, "noise_P": 1e4, "quant_P": 1e3}

#: The region the article's stability result covers: a box of physical parameters all of whose corners give
#: alpha = (1/theta1, theta2/theta1, theta3/theta1, theta4/theta1) (`ehss_gym.alpha`, at x = 0, P1 = P2 =
#: P_s/2) inside the article's projection bounds (`baselines.eso_arise.ALPHA_MIN`, `ALPHA_MAX`). Each alpha is
#: a sum of products of powers of the parameters with positive coefficients, hence monotone in each parameter,
#: so the box lies inside the bounds when its corners do (tests/test_suite.py checks all 2^7 corners).
#: Derivation: alpha1 = m_p V / (2 A_p beta_e k_t g) with g = sqrt(P_s/2) is 6.99e-5 at Table 1's plant, next
#: to its upper bound 7e-5, so beta_e k_t g / m_p may only grow (by at most 1/0.715 = 1.40x), and alpha4 ~
#: f_v / (m_p theta1) >= 8e-3 caps that growth at f_v / f_v,nominal / 0.872; alpha2 = C_t k / (A_p k_t g) in
#: [0.03, 0.07] bounds C_t k within 0.75-1.75 of nominal (over k_t g), alpha3 <= 3.5 bounds k from above.
#: The result is one-sided: lighter mass (-12 %), stiffer oil (+15 %), a higher valve gain (+3 %) and supply
#: pressure (7.43-7.9 MPa, below the PI limit cycle at 8.0 MPa), more damping (+8-30 %), spring -8..+15 %,
#: leakage -10..+50 %. Leakage flows q_1, q_2 enter only the disturbance Delta and keep EHSS-v0's range.
ROBUST_RANGES: dict[str, tuple[float, float, str]] = {
    "m_p": (0.67, 0.76167, "uniform"),
    "k": (10000.0, 12500.0, "uniform"),
    "f_v": (108.0, 130.0, "uniform"),
    "beta_e": (2e8, 2.3e8, "uniform"),
    "C_t": (9e-14, 1.5e-13, "uniform"),
    "k_t": (5.656e-8, 1.03 * 5.656e-8, "uniform"),
    "P_s": (7.43e6, 7.9e6, "uniform"),
    "q_1": (0.0, 5e-12, "uniform"),
    "q_2": (0.0, 5e-12, "uniform"),
}

#: EHSS-v0's plant ranges plus the non-idealities the article leaves out, with the values of standard
#: hydraulics references (sources in the `realistic` suite's description, `ehss_gym.benchmark.suite`):
#: second-order spool dynamics at 80-200 Hz with damping 0.5-0.9, Stribeck friction (Coulomb 5-20 N, static
#: 20-35 N, Stribeck velocity 5-20 mm/s), a valve dead zone of up to 1 % of the 10 V input, position noise
#: 0.1-1 um and pressure noise 0.1-0.5 % of a 10 MPa transducer.
REALISTIC_RANGES: dict[str, tuple[float, float, str]] = {
    **DEFAULT_RANGES,
    "valve_omega": (2 * 3.141592653589793 * 80.0, 2 * 3.141592653589793 * 200.0, "log"),
    "valve_zeta": (0.5, 0.9, "uniform"),
    "F_c": (5.0, 20.0, "uniform"),
    "F_s": (20.0, 35.0, "uniform"),
    "v_s": (0.005, 0.02, "log"),
    "u_dead": (0.0, 0.1, "uniform"),
    "noise_x": (1e-7, 1e-6, "log"),
    "noise_P": (1e4, 5e4, "log"),
}

#: Fixed options of the realistic plant: second-order spool, one-sample computation delay, EHSS-v0's
#: quantisation (0.1 um encoder, 1 kPa pressure resolution).
REALISTIC_BASE: dict[str, Any] = {"valve_order": 2, "delay_steps": 1, "quant_x": 1e-7, "quant_P": 1e3}

#: Registered id -> env kwargs. Every one randomises the trajectory and force classes ("mixed") and runs 5 s.
TRAINING_ENVS: dict[str, dict[str, Any]] = {
    "ehss_gym/EHSS-v0": {"params": dict(DEFAULT_SENSOR_NOISE)},
    "ehss_gym/EHSS-Nominal-v0": {"randomize": False},
    "ehss_gym/EHSS-Robust-v0": {"ranges": ROBUST_RANGES, "params": dict(DEFAULT_SENSOR_NOISE)},
    "ehss_gym/EHSS-Realistic-v0": {"ranges": REALISTIC_RANGES, "params": dict(REALISTIC_BASE)},
}

