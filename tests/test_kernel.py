"""The plant kernel: accuracy against DOP853, finiteness under any input, and the optional plant features."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from ehss_gym import DEFAULT_RANGES, EHSSEnv, PlantParams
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


@pytest.mark.slow
@pytest.mark.parametrize("beta_e", [2e8, 1.5e9])
@pytest.mark.parametrize("command", [_square_input, _smooth_input])
def test_rk4_matches_dop853_within_a_nanometre_over_10_s(beta_e, command):
    """Open-loop commands that reverse sign (so the valve's sqrt switches branches), default substeps."""
    params = PlantParams(beta_e=beta_e)
    worst = _max_error_vs_dop853(params, command, 10.0)
    print(f"{command.__name__} beta_e={beta_e:.1e}: substeps={params.substeps(1e-3)}, "
          f"max |x_rk4 - x_dop853| over 10 s = {worst:.2e} m")
    assert worst < 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("beta_e", [2e8, 1.5e9])
def test_rk4_converges_at_fourth_order(beta_e):
    errors = [_max_error_vs_dop853(PlantParams(beta_e=beta_e, n_substeps=n), _square_input, 3.0) for n in (1, 2, 4)]
    print(f"square beta_e={beta_e:.1e}: max error over 3 s with 1, 2, 4 substeps: "
          + ", ".join(f"{e:.2e} m" for e in errors))
    # halving h divides a 4th-order global error by 16; allow for the sample-edge restarts and rounding
    assert errors[0] / errors[1] > 10 and errors[1] / errors[2] > 10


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
    return params, actions, sensors


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_cases())
def test_observations_stay_finite_and_in_space(case):
    params, actions, sensors = case
    env = EHSSEnv(params=params, randomize=False, sensors=sensors, duration=0.5, trajectory="mixed",
                  force="mixed")
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    for a in actions * 3:
        obs, reward, term, trunc, info = env.step(np.array([a], dtype=np.float32))
        assert np.isfinite(obs).all() and env.observation_space.contains(obs)
        assert math.isfinite(reward) and -0.011 <= reward <= 1.0
        assert math.isfinite(info["x"]) and info["P1"] >= params.P_min and info["P2"] >= params.P_min
        if term or trunc:
            break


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


def test_valve_saturation_and_dead_zone():
    base = dict(trajectory="normal", force="none", randomize=False)
    sat = _run(EHSSEnv(**base, params={"u_sat": 2.0}), [0.5] * 5)
    assert all(r[1] == 2.0 for r in sat)
    dead = _run(EHSSEnv(**base, params={"u_dead": 1.0, "q_1": 0.0, "q_2": 0.0}), [0.05] * 20)
    assert all(r[0] == 0.0 for r in dead)  # 0.5 V inside a 1 V dead zone (and no leakage): no flow, no motion


@pytest.mark.parametrize("valve", [{"valve_order": 1, "valve_tau": 5e-3}, {"valve_order": 2}])
def test_spool_dynamics_slow_the_response(valve):
    base = dict(trajectory="normal", force="none", randomize=False)
    ideal = _run(EHSSEnv(**base), [0.05] * 10)
    slow = _run(EHSSEnv(**base, params=valve), [0.05] * 10)
    assert 0 < slow[2][0] < ideal[2][0]
    assert slow[-1][0] > 0


def test_friction_opposes_motion():
    base = dict(trajectory="normal", force="none", randomize=False)
    free = _run(EHSSEnv(**base), [0.02] * 200)
    rubbing = _run(EHSSEnv(**base, params={"F_c": 30.0, "F_s": 40.0}), [0.02] * 200)
    assert 0 < rubbing[-1][0] < free[-1][0]


def test_sensor_noise_and_quantisation():
    base = dict(trajectory="normal", force="none", randomize=False, sensors="pressure")
    env = EHSSEnv(**base, params={"noise_x": 1e-6, "quant_x": 1e-7})
    rows = _run(env, [0.0] * 2000)
    x_idx, err_idx = env.obs_index["x"], env.obs_index["error"]
    measured = np.array([r[2][x_idx] for r in rows], dtype=np.float64) * 1e-3
    true = np.array([r[0] for r in rows])
    noise = measured - true
    assert np.std(noise) == pytest.approx(1e-6, rel=0.1)
    assert abs(np.mean(noise)) < 1e-7
    steps = measured / 1e-7
    assert np.allclose(steps, np.round(steps), atol=1e-3)
    assert np.isfinite([r[2][err_idx] for r in rows]).all()
    exact = EHSSEnv(**{**base, "sensors": "full"}, params={"noise_x": 1e-6})
    rows = _run(exact, [0.0] * 50)
    assert [float(r[2][exact.obs_index["x"]]) for r in rows] == [np.float32(r[0] * 1e3) for r in rows]


def test_full_sensors_report_true_velocity_and_acceleration():
    env = EHSSEnv(trajectory="normal", force="paper", randomize=False, sensors="full")
    env.reset(seed=0)
    xs, vs, accs = [], [], []
    for _ in range(400):
        obs, _, _, _, info = env.step(np.array([0.01], dtype=np.float32))
        xs.append(info["x"])
        vs.append(obs[env.obs_index["v"]] * 1e-3)
        accs.append(obs[env.obs_index["a"]] * 1e-3)
        assert obs[env.obs_index["v"]] == np.float32(info["v"] * 1e3)
    dt = env.config.dt
    # trapezoid rule between samples: (v[k+1] - v[k]) / dt = (a[k] + a[k+1]) / 2 + O(dt^2 a'')
    v, a = np.array(vs, dtype=np.float64), np.array(accs, dtype=np.float64)
    deviation = np.diff(v) / dt - 0.5 * (a[1:] + a[:-1])
    assert np.max(np.abs(deviation)) < 0.01 * np.max(np.abs(a))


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
