"""Plant parameters of the valve-controlled symmetric cylinder, as plain frozen data.

Everything that does not evolve in time lives here, in SI units: the physical constants of Table 1 of the
reference article, the supply/return pressures it leaves out, and the realistic options it leaves out (spool
dynamics, valve saturation and dead zone, friction, sensor noise and quantisation, computation delay). The
evolving state lives in the kernel's arrays. Randomising the plant means sampling a new `PlantParams`
(see `ehss_gym.scenario`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Nominal supply pressure [Pa]. Table 1 gives none (docs/model.md, "Modelling choices"): all four true
#: alpha = (1/theta1, theta2/theta1, theta3/theta1, theta4/theta1) lie inside the article's bounds only for Ps
#: in about 7.4-9.8 MPa, and the article's PI gain kP = 410 V/m limit-cycles from about 8.0 MPa at 1 kHz;
#: 7.43 MPa makes alpha2 equal to its initial estimate 0.04 (to 2e-4 relative) and keeps every alpha inside
#: its bounds.
P_S_NOMINAL = 7.43e6

VALVE_SIGNS = ("sign", "atan")

# the real-valued fields of PlantParams and their sign conditions
_POSITIVE = frozenset(("m_p", "A_p", "V_01", "V_02", "beta_e", "k_t", "x_stroke", "valve_tau", "valve_omega",
                       "valve_zeta", "valve_K", "u_sat", "v_s", "v_eps"))
_NON_NEGATIVE = frozenset(("k", "f_v", "C_t", "u_dead", "F_c", "F_s", "noise_x", "quant_x", "noise_P", "quant_P"))
_REAL_SET = _POSITIVE | _NON_NEGATIVE | {"P_s", "P_r", "q_1", "q_2", "P_min"}

#: Largest RK4 step, as h * omega_max [rad], that `PlantParams.substeps` allows. Measured against DOP853
#: over 3 s (tests/test_kernel.py, docs/environment.md): a 0.08 V square-wave command (valve reversals as steps, the
#: worst case for the hydraulic mode) gives 5.4e-9 m at h*omega = 0.22 and 3.3e-10 m at 0.11 (beta_e = 2e8), 1.3e-8 m
#: at 0.26 and 8.1e-10 m at 0.13 (beta_e = 1.5e9); a smooth command gives 20-80x less. 0.15 keeps the worst
#: case under 1 nm, a thousandth of the best controllers' error.
RK4_H_OMEGA = 0.15

#: Longest computation delay the kernel's delay line holds [control samples].
MAX_DELAY = 8

#: Most RK4 substeps per control period, set (`n_substeps`) or derived (`PlantParams.substeps`).
MAX_SUBSTEPS = 1000


@dataclass(frozen=True)
class PlantParams:
    """Parameters of the EHSS plant (servo valve + symmetric double-rod cylinder + spring/damper load).

    Physical parameters (Table 1 of the article unless noted):

    ============  ==================  ==========================================================================
    name          default             meaning [unit]
    ============  ==================  ==========================================================================
    m_p           0.76167             load mass [kg]
    A_p           2.5e-4              ram area [m^2]
    k             10900               load spring stiffness [N/m]
    f_v           100                 viscous damping coefficient [N s/m]
    V_01, V_02    1e-3                chamber volumes at x = 0 [m^3]; V1 = V_01 + A_p x, V2 = V_02 - A_p x
    beta_e        2e8                 effective bulk modulus [Pa] (2e8: entrained air; clean oil 1.4-1.8e9)
    C_t           1e-13               internal leakage coefficient [m^3/(s Pa)]
    k_t           5.656e-8            total valve flow gain [m^3/(s V Pa^0.5)]
    P_s           7.43e6              supply pressure [Pa] (not in Table 1; see `P_S_NOMINAL`)
    P_r           0                   return pressure [Pa] (gauge: tank pressure)
    q_1, q_2      1e-12               unmodelled leakage flows into chamber 1 / out of chamber 2 [m^3/s]
    x_stroke      0.05                half stroke [m]: the episode terminates when abs(x) >= x_stroke
    P_min         0                   cavitation floor [Pa]: chamber pressures are held at or above it
    ============  ==================  ==========================================================================

    Options the article leaves out (all off by default, i.e. the article's plant):

    ============  ==================  ==========================================================================
    valve_order   0                   servo-valve spool dynamics: 0 none, 1 first order, 2 second order
    valve_tau     2e-3                first-order spool time constant [s]
    valve_omega   2*pi*120            second-order spool natural frequency [rad/s]
    valve_zeta    0.7                 second-order spool damping ratio [-]
    valve_sign    "sign"              valve-flow switching s(u): "sign" (the plant, eq 6) or "atan"
                                      (2/pi atan(K u), the article's design-model smoothing, eq 7)
    valve_K       1000                smoothing gain K of "atan" [1/V]
    u_sat         inf                 valve input saturation [V] (on top of the action scale u_max)
    u_dead        0                   valve dead zone half-width [V]
    F_c, F_s      0, 0                Coulomb and static (Stribeck) friction force [N]
    v_s           0.01                Stribeck velocity [m/s]
    v_eps         1e-4                friction sign smoothing velocity [m/s]: sign(v) ~ tanh(v/v_eps), so that
                                      RK4 keeps its order (a hard switch inside a step drops it to first order)
    noise_x       0                   position sensor noise, standard deviation [m]
    quant_x       0                   position sensor quantisation step [m] (0: none)
    noise_P       0                   pressure sensor noise, standard deviation [Pa]
    quant_P       0                   pressure sensor quantisation step [Pa] (0: none)
    delay_steps   0                   computation delay in whole control samples (0 .. MAX_DELAY)
    n_substeps    None                RK4 substeps per control period; None picks the fewest that keep
                                      h * omega_max <= RK4_H_OMEGA (omega_max: the fastest mode present)
    ============  ==================  ==========================================================================
    """

    m_p: float = 0.76167
    A_p: float = 2.5e-4
    k: float = 10900.0
    f_v: float = 100.0
    V_01: float = 1e-3
    V_02: float = 1e-3
    beta_e: float = 2e8
    C_t: float = 1e-13
    k_t: float = 5.656e-8
    P_s: float = P_S_NOMINAL
    P_r: float = 0.0
    q_1: float = 1e-12
    q_2: float = 1e-12
    x_stroke: float = 0.05
    P_min: float = 0.0
    valve_order: int = 0
    valve_tau: float = 2e-3
    valve_omega: float = 2 * math.pi * 120.0
    valve_zeta: float = 0.7
    valve_sign: str = "sign"
    valve_K: float = 1000.0
    u_sat: float = math.inf
    u_dead: float = 0.0
    F_c: float = 0.0
    F_s: float = 0.0
    v_s: float = 0.01
    v_eps: float = 1e-4
    noise_x: float = 0.0
    quant_x: float = 0.0
    noise_P: float = 0.0
    quant_P: float = 0.0
    delay_steps: int = 0
    n_substeps: int | None = field(default=None)

    def __post_init__(self) -> None:
        for name in _REAL_FIELDS:
            object.__setattr__(self, name, _real_field(name, getattr(self, name)))
        self._check_joint()

    def _check_joint(self) -> None:
        """The checks that involve more than one real field, or a field that is not real."""
        if not self.P_s > self.P_r:
            raise ValueError(f"PlantParams.P_s must exceed P_r, got P_s={self.P_s!r}, P_r={self.P_r!r}")
        if not self.P_min <= self.P_r:
            raise ValueError(f"PlantParams.P_min must be <= P_r, got P_min={self.P_min!r}, P_r={self.P_r!r}")
        if self.A_p * self.x_stroke >= min(self.V_01, self.V_02):
            raise ValueError(f"PlantParams.x_stroke={self.x_stroke!r} m would empty a chamber "
                             f"(A_p * x_stroke must be < min(V_01, V_02))")
        if self.valve_order not in (0, 1, 2) or isinstance(self.valve_order, bool):
            raise ValueError(f"PlantParams.valve_order must be 0, 1 or 2, got {self.valve_order!r}")
        if self.valve_sign not in VALVE_SIGNS:
            raise ValueError(f"PlantParams.valve_sign must be one of {VALVE_SIGNS}, got {self.valve_sign!r}")
        if self.F_s and self.F_s < self.F_c:
            raise ValueError(f"PlantParams.F_s={self.F_s!r} must be >= F_c={self.F_c!r} (static >= Coulomb)")
        if not isinstance(self.delay_steps, (int, np.integer)) or not 0 <= self.delay_steps <= MAX_DELAY:
            raise ValueError(f"PlantParams.delay_steps must be an integer in [0, {MAX_DELAY}], "
                             f"got {self.delay_steps!r}")
        object.__setattr__(self, "delay_steps", int(self.delay_steps))
        if self.n_substeps is not None:
            if isinstance(self.n_substeps, bool) or not isinstance(self.n_substeps, (int, np.integer)) \
                    or not 1 <= self.n_substeps <= MAX_SUBSTEPS:
                raise ValueError(f"PlantParams.n_substeps must be None or an integer in [1, {MAX_SUBSTEPS}], "
                                 f"got {self.n_substeps!r}")
            object.__setattr__(self, "n_substeps", int(self.n_substeps))

    def replace(self, **changes: Any) -> PlantParams:
        """A copy with some fields changed (validated again); unknown names raise `TypeError`."""
        unknown = set(changes) - set(_FIELD_NAMES)
        if unknown:
            raise TypeError(f"PlantParams has no field(s) {sorted(unknown)}")
        if not changes.keys() <= _REAL_SET:
            return dataclasses.replace(self, **changes)
        # real fields only (a scenario draw, at every reset): check just those and the joint conditions, rather
        # than every field again through __init__ (a third of the cost of drawing a scenario)
        new = object.__new__(PlantParams)
        fields = new.__dict__
        fields.update(self.__dict__)
        for name, value in changes.items():
            fields[name] = _real_field(name, value)
        new._check_joint()
        return new

    def with_checked_reals(self, changes: dict[str, float]) -> PlantParams:
        """`replace(**changes)` for real fields whose new values are floats that pass their field's checks (a
        scenario draw between checked bounds, `real_bounds_checked`): only the joint conditions are checked."""
        new = object.__new__(PlantParams)
        fields = new.__dict__
        fields.update(self.__dict__)
        fields.update(changes)
        new._check_joint()
        return new

    def to_dict(self) -> dict[str, Any]:
        """All fields as a plain dict (JSON-serialisable, with u_sat = inf as the float inf)."""
        # not dataclasses.asdict: its deep copy of every field costs ~0.5 ms, a third of a reset
        return {name: getattr(self, name) for name in _FIELD_NAMES}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PlantParams:
        """Inverse of `to_dict`; unknown keys raise `ValueError` naming them."""
        if not isinstance(d, dict):
            raise TypeError(f"plant parameters must be a dict, got {type(d).__name__}")
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown plant parameter(s) {sorted(unknown)}; valid: "
                             f"{[f.name for f in dataclasses.fields(cls)]}")
        return cls(**d)

    def physical(self) -> dict[str, float]:
        """The true physical parameters as reported in `info["params"]` (SI units)."""
        keys = ("m_p", "A_p", "k", "f_v", "V_01", "V_02", "beta_e", "C_t", "k_t", "P_s", "P_r", "q_1", "q_2")
        return {name: getattr(self, name) for name in keys}

    def hydraulic_omega(self) -> float:
        """Undamped hydraulic natural frequency at x = 0 [rad/s]: sqrt((beta_e A^2 (1/V_01 + 1/V_02) + k)/m)."""
        stiff = self.beta_e * self.A_p**2 * (1.0 / self.V_01 + 1.0 / self.V_02) + self.k
        return math.sqrt(stiff / self.m_p)

    def substeps(self, dt: float, rk4_h_omega: float = RK4_H_OMEGA) -> int:
        """RK4 substeps per control period `dt` [s]: `n_substeps` if set, else the fewest with
        h * omega_max <= rk4_h_omega, omega_max the fastest of the hydraulic mode and the spool mode (see
        `RK4_H_OMEGA` for the measured accuracy). At 1 kHz: 2 substeps for the article's plant, 4 at 1.5e9 Pa.
        More than `MAX_SUBSTEPS` raises `ValueError` (the kernel would otherwise get a count it cannot hold).
        """
        if self.n_substeps is not None:
            return self.n_substeps
        omega = self.hydraulic_omega()
        if self.valve_order == 1:
            omega = max(omega, 1.0 / self.valve_tau)
        elif self.valve_order == 2:
            omega = max(omega, self.valve_omega)
        n = max(1, math.ceil(dt * omega / rk4_h_omega - 1e-9))
        if n > MAX_SUBSTEPS:
            raise ValueError(f"the fastest mode ({omega:.4g} rad/s) needs {n} RK4 substeps per control period of "
                             f"{dt!r} s, more than {MAX_SUBSTEPS}: lower beta_e or the spool's speed, raise the "
                             f"control rate, or set n_substeps")
        return n


_FIELD_NAMES = tuple(f.name for f in dataclasses.fields(PlantParams))
_REAL_FIELDS = tuple(name for name in _FIELD_NAMES if name in _REAL_SET)


def _real_field(name: str, value: Any) -> float:
    """`value` of the real-valued field `name` as a float, or the error saying what it must be."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TypeError(f"PlantParams.{name} must be a real number, got {value!r}")
    if math.isnan(value) or (math.isinf(value) and name != "u_sat"):
        raise ValueError(f"PlantParams.{name} must be finite, got {value!r}")
    value = float(value)
    if name in _POSITIVE and not value > 0:
        raise ValueError(f"PlantParams.{name} must be > 0, got {value!r}")
    if name in _NON_NEGATIVE and value < 0:
        raise ValueError(f"PlantParams.{name} must be >= 0, got {value!r}")
    return value


def real_bounds_checked(name: str, low: float, high: float) -> bool:
    """Whether every float in [low, high] passes the checks of the real field `name`: a field's conditions are
    finiteness and a sign, so the bounds passing them (and a finite width) is enough."""
    try:
        _real_field(name, low), _real_field(name, high)
    except (TypeError, ValueError):
        return False
    return math.isfinite(high - low)


def theta(p: PlantParams, x: float = 0.0, P1: float | None = None, P2: float | None = None,
          u_sign: float = 1.0) -> np.ndarray:
    """The article's theta = (theta1, theta2, theta3, theta4) of eq 13, evaluated at an operating point.

    theta1 = A beta_e k_t (g1/V1 + g2/V2)/m_p depends on the state through g1, g2 (with the typo g1/V2 of the
    article corrected to g2/V2); the others depend on x only through V1, V2. The default operating point is
    x = 0, P1 = P2 = (P_s + P_r)/2, where g1 = g2 = sqrt((P_s - P_r)/2) for either valve direction.
    Units: theta1 [m/(s^3 V)], theta2 [1/s^3], theta3 [1/s^2], theta4 [1/s].
    """
    P_mid = 0.5 * (p.P_s + p.P_r)
    P1 = P_mid if P1 is None else P1
    P2 = P_mid if P2 is None else P2
    V1 = p.V_01 + p.A_p * x
    V2 = p.V_02 - p.A_p * x
    s = math.copysign(1.0, u_sign)
    g1 = math.sqrt(max(0.0, (p.P_s - p.P_r + (p.P_s - 2 * P1 + p.P_r) * s) / 2))
    g2 = math.sqrt(max(0.0, (p.P_s - p.P_r - (p.P_s - 2 * P2 + p.P_r) * s) / 2))
    inv_v = 1.0 / V1 + 1.0 / V2
    theta1 = p.A_p * p.beta_e * p.k_t * (g1 / V1 + g2 / V2) / p.m_p
    theta2 = p.beta_e * p.C_t * inv_v * p.k / p.m_p
    theta3 = (p.A_p**2 * p.beta_e * inv_v + p.f_v * p.beta_e * p.C_t * inv_v + p.k) / p.m_p
    theta4 = (p.m_p * p.beta_e * p.C_t * inv_v + p.f_v) / p.m_p
    return np.array([theta1, theta2, theta3, theta4])


def alpha(p: PlantParams, **operating_point: float) -> np.ndarray:
    """The article's alpha = (1/theta1, theta2/theta1, theta3/theta1, theta4/theta1) (eq 30) at the operating
    point of `theta`: the multipliers of the regressor (jerk, position, velocity, acceleration of x_d) in the
    feedforward, in [V s^3/m], [V/m], [V s/m] and [V s^2/m]."""
    th = theta(p, **operating_point)
    return np.array([1.0 / th[0], th[1] / th[0], th[2] / th[0], th[3] / th[0]])
