"""The plant kernel: accuracy against DOP853, finiteness under any input, and the optional plant features."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from ehss_gym import DEFAULT_RANGES, EHSSEnv, PlantParams, layout, physics
from ehss_gym.disturbances import paper_force


def _reference_rhs(p: PlantParams, u: float, force):
    """The plant of docs/model.md ("Plant"), written out independently of the kernel."""
    s = float(np.sign(u))

    def rhs(t, y):
        x, v, P1, P2 = y
        g1 = math.sqrt(max(0.0, (p.P_s - p.P_r + (p.P_s - 2 * P1 + p.P_r) * s) / 2))
        g2 = math.sqrt(max(0.0, (p.P_s - p.P_r - (p.P_s - 2 * P2 + p.P_r) * s) / 2))
        PL = P1 - P2
        V1, V2 = p.V_01 + p.A_p * x, p.V_02 - p.A_p * x
        dP1 = p.beta_e / V1 * (p.k_t * g1 * u - p.A_p * v - p.C_t * PL + p.q_1)
        dP2 = p.beta_e / V2 * (p.A_p * v + p.C_t * PL - p.k_t * g2 * u - p.q_2)
        dv = (p.A_p * PL - p.k * x - p.f_v * v + force(t)) / p.m_p
        return [v, dv, dP1, dP2]

    return rhs


def _square_input(t):
    """0.08 V square wave at 1 Hz plus a slow sine: valve reversals as steps, position within ~ +-5 mm."""
    return 0.08 * np.sign(np.sin(2 * np.pi * t + 0.1)) + 0.02 * np.sin(0.7 * t)


def _smooth_input(t):
    return 0.1 * np.sin(2 * np.pi * t) + 0.02 * np.sin(7 * t)


def _max_error_vs_dop853(params: PlantParams, command, duration: float) -> float:
    """max |x_rk4 - x_dop853| [m] under an open-loop command u(t) [V] and the article's force; DOP853 is
    restarted at every sample edge (the command is zero-order held) at rtol 1e-11."""
    force = paper_force()
    env = EHSSEnv(trajectory="normal", force=force.to_dict(), randomize=False, params=params, duration=duration)
    env.reset(seed=0)
    dt = env.config.dt
    u = command(np.arange(env.config.max_steps) * dt)
    y = np.array([0.0, 0.0, (params.P_s + params.P_r) / 2, (params.P_s + params.P_r) / 2])
    worst = 0.0
    for j in range(env.config.max_steps):
        _, _, _, _, info = env.step(np.array([u[j] / env.config.u_max]))
        sol = solve_ivp(_reference_rhs(params, info["u"], force.value), (j * dt, (j + 1) * dt), y,
                        method="DOP853", rtol=1e-11, atol=[1e-15, 1e-13, 1e-6, 1e-6])
        y = sol.y[:, -1]
        worst = max(worst, abs(info["x"] - y[0]))
    return worst


#: max |x_rk4 - x_dop853| [m] as the integrator table of docs/environment.md reports it: over 10 s with the default
#: substeps, by (command, beta_e), and over 3 s of the square wave with 1, 2, 4 substeps, by beta_e. The tests hold the
#: measurements within a factor TABLE_MARGIN of these, both ways, so that the table stays true.
DOCS_DEFAULT_SUBSTEPS = {("_square_input", 2e8): 3.3e-10, ("_smooth_input", 2e8): 1.4e-11,
                           ("_square_input", 1.5e9): 8.2e-10, ("_smooth_input", 1.5e9): 1.0e-11}
DOCS_CONVERGENCE = {2e8: (5.4e-9, 3.3e-10, 2.0e-11), 1.5e9: (2.1e-7, 1.3e-8, 8.1e-10)}
TABLE_MARGIN = 1.5


@pytest.mark.slow
@pytest.mark.parametrize("beta_e", [2e8, 1.5e9])
@pytest.mark.parametrize("command", [_square_input, _smooth_input])
def test_rk4_matches_dop853_as_the_readme_reports_over_10_s(beta_e, command):
    """Open-loop commands that reverse sign (so the valve's sqrt switches branches), default substeps: under a
    nanometre, and at the figure of docs/environment.md."""
    params = PlantParams(beta_e=beta_e)
    worst = _max_error_vs_dop853(params, command, 10.0)
    print(f"{command.__name__} beta_e={beta_e:.1e}: substeps={params.substeps(1e-3)}, "
          f"max |x_rk4 - x_dop853| over 10 s = {worst:.2e} m")
    assert worst < 1e-9
    reported = DOCS_DEFAULT_SUBSTEPS[(command.__name__, beta_e)]
    assert reported / TABLE_MARGIN < worst < reported * TABLE_MARGIN


@pytest.mark.slow
@pytest.mark.parametrize("beta_e", [2e8, 1.5e9])
def test_rk4_converges_at_fourth_order(beta_e):
    errors = [_max_error_vs_dop853(PlantParams(beta_e=beta_e, n_substeps=n), _square_input, 3.0) for n in (1, 2, 4)]
    print(f"square beta_e={beta_e:.1e}: max error over 3 s with 1, 2, 4 substeps: "
          + ", ".join(f"{e:.2e} m" for e in errors))
    # halving h divides a 4th-order global error by 16; allow for the sample-edge restarts and rounding
    assert errors[0] / errors[1] > 10 and errors[1] / errors[2] > 10
    for error, reported in zip(errors, DOCS_CONVERGENCE[beta_e], strict=True):
        assert reported / TABLE_MARGIN < error < reported * TABLE_MARGIN


def _random_params(draw):
    changes = {name: draw(st.floats(low, high)) for name, (low, high, _) in DEFAULT_RANGES.items()}
    changes["valve_order"] = draw(st.sampled_from([0, 1, 2]))
    changes["valve_sign"] = draw(st.sampled_from(["sign", "atan"]))
    changes["u_dead"] = draw(st.sampled_from([0.0, 0.2]))
    changes["F_c"] = draw(st.sampled_from([0.0, 20.0]))
    changes["F_s"] = changes["F_c"] * 1.5
    changes["delay_steps"] = draw(st.integers(0, 3))
    changes["noise_x"] = draw(st.sampled_from([0.0, 1e-6]))
    changes["quant_P"] = draw(st.sampled_from([0.0, 1e4]))
    return PlantParams(**changes)


@st.composite
def _cases(draw):
    params = _random_params(draw)
    actions = draw(st.lists(st.one_of(st.floats(-1.0, 1.0), st.sampled_from([-1e9, -1.0, 0.0, 1.0, 1e9, 1e-300])),
                            min_size=1, max_size=60))
    sensors = draw(st.sampled_from(["position", "pressure", "full"]))
    # 100 Hz needs up to 34 substeps (stiff oil): there a broken substep rule blows the integration up
    control_rate = draw(st.sampled_from([100.0, 1000.0]))
    return params, actions, sensors, control_rate


def _assert_physical(params: PlantParams, info: dict, dt: float, u_max: float) -> None:
    """States a correct integration of an in-range plant keeps: pressures in [P_min, 1.5 P_s] and speeds under
    2 v_max, v_max = k_t u_max sqrt(P_s - P_r) / A_p (the full-open valve with the whole pressure difference
    across one edge). Measured over 450 random cases of `_random_params` at 100 Hz and 1 kHz with +-1 and random
    commands: at most 0.994 P_s and 1.13 v_max (spool overshoot and the load's inertia exceed the steady-flow
    speed a little); a blown-up integration exceeds both many times over within two steps
    (`test_physical_bounds_catch_a_blown_up_integration`)."""
    v_max = params.k_t * u_max * math.sqrt(params.P_s - params.P_r) / params.A_p
    assert info["failure"] in ("", "stroke_end"), info["failure"]
    assert params.P_min <= info["P1"] <= 1.5 * params.P_s and params.P_min <= info["P2"] <= 1.5 * params.P_s
    assert abs(info["v"]) <= 2.0 * v_max
    # the stroke end is where the episode stops: never crossed by more than one step at the speed bound
    assert abs(info["x"]) < params.x_stroke + 2.0 * v_max * dt
    assert (info["failure"] == "stroke_end") == (abs(info["x"]) >= params.x_stroke)


@settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(_cases())
def test_integration_stays_physical_and_observations_in_space(case):
    """In-range plants at 100 Hz or 1 kHz with the default substep rule, any command: no non-finite state,
    physically bounded pressures, speed and travel, finite observations inside the space, reward in [-c_u, 1]."""
    params, actions, sensors, control_rate = case
    env = EHSSEnv(params=params, randomize=False, sensors=sensors, duration=0.5, trajectory="mixed",
                  force="mixed", control_rate=control_rate)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    for a in actions * 3:
        obs, reward, term, trunc, info = env.step(np.array([a], dtype=np.float32))
        assert np.isfinite(obs).all() and env.observation_space.contains(obs)
        assert -0.01 <= reward <= 1.0
        _assert_physical(params, info, env.config.dt, env.config.u_max)
        if term or trunc:
            break


def test_physical_bounds_catch_a_blown_up_integration():
    """One substep at 100 Hz on stiff oil (h omega = 5.1, beyond RK4's stability limit 2.8): the pressures and
    the speed leave the bounds of `_assert_physical` within two steps, so the property test above can fail."""
    params = PlantParams(beta_e=1.5e9, n_substeps=1)
    env = EHSSEnv(params=params, randomize=False, trajectory="normal", force="paper", control_rate=100.0)
    env.reset(seed=0)
    with pytest.raises(AssertionError):
        for _ in range(2):
            _, _, _, _, info = env.step(np.array([0.1], dtype=np.float32))
            _assert_physical(params, info, env.config.dt, env.config.u_max)


def test_a_non_finite_state_is_discarded_and_terminates():
    """A force of 1e308 N overflows the acceleration: the step is discarded (state as at reset), the episode
    terminates with failure "non_finite", and the observation stays finite and inside the space."""
    env = EHSSEnv(randomize=False, trajectory="normal", sensors="full",
                  force={"kind": "constant", "amplitude": 1e308, "offset": 0.0, "ramp_tau": 0.0})
    _, start = env.reset(seed=0)
    obs, reward, term, trunc, info = env.step(np.array([0.5], dtype=np.float32))
    assert term and not trunc and info["failure"] == "non_finite"
    assert (info["x"], info["v"], info["P1"], info["P2"]) == (start["x"], start["v"], start["P1"], start["P2"])
    assert info["t"] == env.config.dt
    assert np.isfinite(obs).all() and env.observation_space.contains(obs) and -0.01 <= reward <= 1.0


def _run(env, actions, seed=0):
    env.reset(seed=seed)
    rows = []
    for a in actions:
        obs, _, _, _, info = env.step(np.array([a], dtype=np.float32))
        rows.append((info["x"], info["u"], obs))
    return rows


def test_delay_shifts_the_applied_command_by_whole_samples():
    actions = np.random.default_rng(0).uniform(-0.2, 0.2, 100)
    base = dict(trajectory="normal", force="paper", randomize=False)
    plain = _run(EHSSEnv(**base), np.concatenate([np.zeros(3), actions]))
    delayed = _run(EHSSEnv(**base, params={"delay_steps": 3}), np.concatenate([actions, np.zeros(3)]))
    assert [r[0] for r in plain] == [r[0] for r in delayed]
    assert [r[1] for r in plain] == [r[1] for r in delayed]


def test_valve_saturation_clips_both_sides():
    """u_sat = 2.5 V: commands of +-5 V reach the valve as +-2.5 V and move the rod exactly as +-2.5 V commands
    do; a 1.25 V command passes unchanged. (Actions are exact in float32, so the volts are exact.)"""
    base = dict(trajectory="normal", force="none", randomize=False)
    for sign in (1.0, -1.0):
        sat = _run(EHSSEnv(**base, params={"u_sat": 2.5}), [0.5 * sign] * 20)
        plain = _run(EHSSEnv(**base), [0.25 * sign] * 20)
        assert [r[1] for r in sat] == [2.5 * sign] * 20
        assert [r[0] for r in sat] == [r[0] for r in plain]
    assert [r[1] for r in _run(EHSSEnv(**base, params={"u_sat": 2.5}), [0.125] * 3)] == [1.25] * 3


def test_dead_zone_removes_its_width_from_the_opening():
    """u_dead = 1.25 V: inside the zone (0.5 V, no leakage) nothing moves; outside, +-3.75 V open the valve as
    +-2.5 V do without a dead zone (the rod moves exactly alike)."""
    base = dict(trajectory="normal", force="none", randomize=False)
    dead = _run(EHSSEnv(**base, params={"u_dead": 1.25, "q_1": 0.0, "q_2": 0.0}), [0.05] * 20)
    assert all(r[0] == 0.0 for r in dead)
    for sign in (1.0, -1.0):
        offset = _run(EHSSEnv(**base, params={"u_dead": 1.25}), [0.375 * sign] * 50)
        plain = _run(EHSSEnv(**base), [0.25 * sign] * 50)
        assert [r[0] for r in offset] == [r[0] for r in plain] and abs(offset[-1][0]) > 1e-3


def _spool_trace(valve: dict, steps: int = 40, action: float = 0.05) -> np.ndarray:
    env = EHSSEnv(trajectory="normal", force="none", randomize=False, params=valve)
    env.reset(seed=0)
    spool = []
    for _ in range(steps):
        env.step(np.array([action], dtype=np.float32))
        spool.append(env._batch.buf[layout.State.spool, 0])
    return np.array(spool)


def test_first_order_spool_step_response():
    """A 0.5 V step from rest: spool = 0.5 (1 - exp(-t/tau)) V; measured deviation 3.2e-7 of the step (RK4),
    allowed 1e-6."""
    tau = 5e-3
    t = 1e-3 * np.arange(1, 41)
    spool = _spool_trace({"valve_order": 1, "valve_tau": tau})
    assert np.max(np.abs(spool - 0.5 * (1 - np.exp(-t / tau)))) < 1e-6 * 0.5


def test_second_order_spool_step_response():
    """A 0.5 V step from rest at omega = 2 pi 120 rad/s, zeta = 0.7: spool = 0.5 (1 - exp(-zeta omega t)
    (cos(omega_d t) + zeta / sqrt(1 - zeta^2) sin(omega_d t))) V; measured deviation 1.5e-6 of the step, allowed
    5e-6."""
    omega, zeta = 2 * math.pi * 120.0, 0.7
    omega_d = omega * math.sqrt(1 - zeta**2)
    t = 1e-3 * np.arange(1, 41)
    exact = 0.5 * (1 - np.exp(-zeta * omega * t) * (np.cos(omega_d * t)
                                                    + zeta / math.sqrt(1 - zeta**2) * np.sin(omega_d * t)))
    spool = _spool_trace({"valve_order": 2, "valve_omega": omega, "valve_zeta": zeta})
    assert np.max(np.abs(spool - exact)) < 5e-6 * 0.5


@pytest.mark.parametrize("action", [0.004, -0.004, 0.006, -0.006])
def test_stribeck_friction_at_steady_velocity(action):
    """No spring (k = 0), a constant opening: the rod settles at a constant velocity where the hydraulic force
    balances viscous and Stribeck friction, A_p P_L = f_v v + (F_c + (F_s - F_c) exp(-(v/v_s)^2)) tanh(v/v_eps).
    At 0.017 and 0.026 m/s the Stribeck part is 16-18 % of the friction; the balance is measured to 1.7e-5
    relative after 0.6 s (the rest is residual acceleration), allowed 1e-4."""
    p = PlantParams(k=0.0, F_c=20.0, F_s=25.0, v_s=0.05)
    env = EHSSEnv(trajectory="normal", force="none", randomize=False, params=p, sensors="full")
    env.reset(seed=0)
    for _ in range(600):
        _, _, _, _, info = env.step(np.array([action], dtype=np.float32))
    v = info["v"]
    friction = p.A_p * (info["P1"] - info["P2"]) - p.f_v * v
    stribeck = (p.F_c + (p.F_s - p.F_c) * math.exp(-(v / p.v_s) ** 2)) * math.tanh(v / p.v_eps)
    assert 0.015 < abs(v) < 0.03 and np.sign(v) == np.sign(action)
    assert friction == pytest.approx(stribeck, rel=1e-4)


def test_sensor_noise_is_white_gaussian_with_its_deviation_and_quantised():
    """Position noise 1 um on a 0.1 um grid, pressure noise 10 kPa on a 1 kPa grid, 4000 samples: each noise
    has its standard deviation (within 6 %, about 4 standard errors), zero mean (within 4 standard errors), no
    correlation with the previous sample or with the other sensors (|rho| < 4 / sqrt(N)), Gaussian tails (the share
    beyond 2 sigma: measured 4.4-4.5 %, the normal law 4.55 %, allowed 1.5 points), and every reading on its
    grid."""
    n = 4000
    env = EHSSEnv(trajectory="normal", force="none", randomize=False, sensors="pressure",
                  params={"noise_x": 1e-6, "quant_x": 1e-7, "noise_P": 1e4, "quant_P": 1e3})
    env.reset(seed=0)
    measured, true = np.zeros((n, 3)), np.zeros((n, 3))
    for k in range(n):
        obs, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
        measured[k] = np.array([obs[env.obs_index[key]] for key in ("x", "P1", "P2")], dtype=np.float64) * [1e-3, 1e6,
                                                                                                        1e6]
        true[k] = info["x"], info["P1"], info["P2"]
    noise = (measured - true) / [1e-6, 1e4, 1e4]  # in units of the standard deviation
    limit = 4 / math.sqrt(n)
    for j in range(3):
        assert np.std(noise[:, j]) == pytest.approx(1.0, rel=0.06)
        assert abs(np.mean(noise[:, j])) < limit
        assert abs(np.corrcoef(noise[1:, j], noise[:-1, j])[0, 1]) < limit
        assert abs(np.mean(np.abs(noise[:, j]) > 2) - 0.0455) < 0.015
    assert abs(np.corrcoef(noise[:, 0], noise[:, 1])[0, 1]) < limit
    assert abs(np.corrcoef(noise[:, 1], noise[:, 2])[0, 1]) < limit
    # float32 observation of the grid points: the x grid in mm, the pressures in MPa
    for j, step in ((0, 1e-7), (1, 1e3), (2, 1e3)):
        assert np.allclose(measured[:, j] / step, np.round(measured[:, j] / step), atol=2e-2)
    exact = EHSSEnv(trajectory="normal", force="none", randomize=False, sensors="full", params={"noise_x": 1e-6})
    rows = _run(exact, [0.0] * 50)
    assert [float(r[2][exact.obs_index["x"]]) for r in rows] == [np.float32(r[0] * 1e3) for r in rows]


def test_full_sensors_report_true_velocity_and_acceleration():
    """sensors="full" at 10 kHz: the observed v matches the central difference of the true x, and the observed a
    that of v, to O(dt^2) (measured 5.6e-5 and 9.6e-5 of their largest values; allowed 2e-4 and 3e-4)."""
    env = EHSSEnv(trajectory="normal", force="paper", randomize=False, sensors="full", control_rate=10000.0)
    env.reset(seed=0)
    xs, vs, accs = [], [], []
    for _ in range(4000):
        obs, _, _, _, info = env.step(np.array([0.01], dtype=np.float32))
        xs.append(info["x"])
        vs.append(obs[env.obs_index["v"]] * 1e-3)
        accs.append(obs[env.obs_index["a"]] * 1e-3)
    dt = env.config.dt
    x, v, a = np.array(xs), np.array(vs, dtype=np.float64), np.array(accs, dtype=np.float64)
    assert np.max(np.abs((x[2:] - x[:-2]) / (2 * dt) - v[1:-1])) < 2e-4 * np.max(np.abs(v))
    assert np.max(np.abs((v[2:] - v[:-2]) / (2 * dt) - a[1:-1])) < 3e-4 * np.max(np.abs(a))


def test_closed_valve_is_a_mass_on_the_oil_and_load_springs():
    """Valve closed (u = 0) and a step force F: the piston is a mass on the load spring k plus the oil springs
    beta_e A^2 (1/V_01 + 1/V_02), damped by f_v. It settles at F / stiffness and rings at the damped hydraulic
    frequency (PlantParams.hydraulic_omega); leakage is switched off so that the chambers are sealed."""
    params = PlantParams(C_t=0.0, q_1=0.0, q_2=0.0)
    force = 20.0
    env = EHSSEnv(trajectory="normal", force={"kind": "constant", "amplitude": force, "offset": 0.0,
                                              "ramp_tau": 0.0},
                  randomize=False, params=params, duration=1.0, control_rate=10000.0)
    env.reset(seed=0)
    xs, vs = [], []
    for _ in range(env.config.max_steps):
        _, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
        xs.append(info["x"])
        vs.append(info["v"])
    stiffness = params.beta_e * params.A_p**2 * (1 / params.V_01 + 1 / params.V_02) + params.k
    assert xs[-1] == pytest.approx(force / stiffness, rel=1e-6)
    omega = params.hydraulic_omega()
    zeta = params.f_v / (2 * params.m_p * omega)
    # velocity zero crossings are half a damped period apart
    v = np.array(vs)
    crossings = np.flatnonzero(np.sign(v[1:]) != np.sign(v[:-1]))[:6]
    half_periods = np.diff(crossings) * env.config.dt
    assert np.mean(half_periods) == pytest.approx(np.pi / (omega * np.sqrt(1 - zeta**2)), rel=5e-3)


@pytest.mark.parametrize(("P1", "P2", "u"), [(5e6, 2e6, 2.0), (8e6, 2e6, 2.0), (5e6, 8e6, -2.0),
                                             (0.5e5, 2e6, -2.0), (5e6, 0.5e5, 2.0)])
def test_valve_flow_and_chamber_equations(P1, P2, u):
    """The right-hand side against docs/model.md ("Plant"), with P_r = 1e5 Pa: the edge that feeds a chamber
    from supply gives k_t sqrt(P_s - P) o, the edge that drains it k_t sqrt(P - P_r) o, and a chamber above
    supply (8 MPa > 7.43 MPa) or below return (0.5e5 Pa) gets no flow from that edge (the sqrt clamp)."""
    p = PlantParams(P_r=1e5, C_t=2e-13, q_1=3e-12, q_2=2e-12)
    env = EHSSEnv(trajectory="normal", force="none", randomize=False, params=p)
    env.reset(seed=0)
    x, v, f = 0.01, 0.02, 5.0
    rhs = physics._rhs(x, v, P1, P2, 0.0, 0.0, u, f, env._batch.buf, 0)
    if u > 0:
        g1, g2 = math.sqrt(max(0.0, p.P_s - P1)), math.sqrt(max(0.0, P2 - p.P_r))
    else:
        g1, g2 = math.sqrt(max(0.0, P1 - p.P_r)), math.sqrt(max(0.0, p.P_s - P2))
    PL = P1 - P2
    V1, V2 = p.V_01 + p.A_p * x, p.V_02 - p.A_p * x
    expected = (v, (p.A_p * PL - p.k * x - p.f_v * v + f) / p.m_p,
                p.beta_e / V1 * (p.k_t * g1 * u - p.A_p * v - p.C_t * PL + p.q_1),
                p.beta_e / V2 * (p.A_p * v + p.C_t * PL - p.k_t * g2 * u - p.q_2))
    assert rhs[:4] == pytest.approx(expected, rel=1e-12)


def test_cavitation_floor_holds_an_expanding_chamber():
    """Valve closed, P_s = 1 MPa (chambers start at 0.55 MPa), a 400 N pull expands chamber 1 faster than its
    oil can follow: its pressure falls to the floor P_min = 50 kPa, stays there for several steps and never
    goes below (without the floor it would go negative)."""
    env = EHSSEnv(trajectory="normal", randomize=False, sensors="full", params={"P_s": 1e6, "P_r": 1e5, "P_min": 5e4},
                  force={"kind": "constant", "amplitude": 400.0, "offset": 0.0, "ramp_tau": 0.0})
    env.reset(seed=0)
    P1 = [env.step(np.zeros(1, dtype=np.float32))[4]["P1"] for _ in range(200)]
    assert min(P1) == 5e4 and sum(p == 5e4 for p in P1) >= 3


def test_reference_counting_is_off_where_numba_offers_it_and_left_on_where_not(monkeypatch):
    import numba.core.cpu

    from ehss_gym import targets

    assert targets._nrt_off() == {"_nrt": False}  # numba 0.68 has the private option
    monkeypatch.setattr(numba.core.cpu, "CPUTargetOptions", type("WithoutNrt", (), {}))
    assert targets._nrt_off() == {}


def test_compile_notice_names_the_driver_numba_compiles_and_only_that(capsys, monkeypatch):
    """The notice rides on numba's compile event, which numba sends only when it compiles (not when it loads
    from its cache); a physics function compiling, or the command line's own notice, keep it quiet."""
    from numba.core import event

    from ehss_gym import kernel

    def compile_event(dispatcher):
        with event.trigger_event("numba:compile", data={"dispatcher": dispatcher, "args": (), "return_type": None}):
            pass

    compile_event(kernel.step_one)
    assert capsys.readouterr().err.startswith("ehss_gym: compiling the plant kernel step_one (numba, about")
    compile_event(kernel._run_env)
    monkeypatch.setattr(kernel, "COMPILE_NOTICE", False)
    compile_event(kernel.run)
    assert capsys.readouterr().err == ""


def test_a_warm_start_loads_the_kernel_without_a_notice():
    import subprocess
    import sys

    env = EHSSEnv()  # fills numba's cache, if need be
    env.reset(seed=0)
    script = "import ehss_gym; env = ehss_gym.EHSSEnv(); env.reset(seed=0); env.step(env.action_space.sample())"
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert done.stderr == ""


def test_the_cache_key_of_the_drivers_holds_the_physics_source():
    """numba's key (bytecode of the function itself) plus a digest of the files whose code the drivers hold, so
    that an edit of the physics alone does not load stale drivers."""
    import hashlib
    from pathlib import Path

    from numba.core.caching import FunctionCache

    from ehss_gym import kernel, targets

    package = Path(targets.__file__).parent
    digest = hashlib.sha256(b"".join((package / name).read_bytes() for name in targets.SOURCE_FILES)).hexdigest()
    for dispatcher in (kernel.run, kernel.run_threads, kernel.step_one, kernel._run_env):
        codegen = dispatcher.targetctx.codegen()
        key = dispatcher._cache._index_key(None, codegen)
        assert key == FunctionCache(dispatcher.py_func)._index_key(None, codegen) + (digest,)
    assert {"physics.py", "signals.py", "layout.py"} <= set(targets.SOURCE_FILES)
