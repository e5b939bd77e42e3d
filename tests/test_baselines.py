"""The article's controllers (`baselines`): stability on every trajectory class, adaptation bounds, ESO
convergence, batch/single equality, resets, and argument errors."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

import baselines
import ehss_gym
from baselines.eso import ExtendedStateObserver
from baselines.eso_arise import ALPHA_MAX, ALPHA_MIN
from ehss_gym.benchmark.reproduce import INDICES, run_one
from ehss_gym.layout import OBS_LAYOUT, OBS_TO_SI, SI_TO_OBS
from ehss_gym.metrics import last_periods_indices, tracking_indices
from ehss_gym.rollout import rollout
from ehss_gym.signals import MultiSine
from ehss_gym.trajectories import TRAJECTORY_CLASSES

POLICIES = baselines.list_policies()
CLASSES = sorted(TRAJECTORY_CLASSES)
DURATION = 4.0
#: max |e| [m] over an episode of the trajectory classes, measured on main: (worst class, median class) by
#: (policy, sensors). PI and BP-PID lag fast references by about 10 % of their amplitude; ARISE with measured
#: states tracks to tens of micrometres at worst, with ESO estimates to about 0.16 mm. The test allows
#: ERROR_MARGIN times these: the scenarios are fixed, so only a change of the code moves them.
MEASURED_ERROR = {("eso-arise", "full"): (1.98e-5, 4.51e-7), ("arise", "full"): (1.98e-5, 1.59e-6),
                  ("eso-arise", "pressure"): (1.57e-4, 3.41e-5), ("arise", "pressure"): (1.58e-4, 3.55e-5),
                  ("pi", "full"): (1.25e-3, 3.40e-4), ("pi", "pressure"): (1.25e-3, 3.40e-4),
                  ("bp-pid", "full"): (1.28e-3, 3.36e-4), ("bp-pid", "pressure"): (1.28e-3, 3.36e-4)}
ERROR_MARGIN = 1.5


def _scenarios(sensors: str) -> list[dict]:
    """One scenario per trajectory class on the nominal, noise-free plant with the article's force."""
    out = []
    for i, cls in enumerate(CLASSES):
        env = gym.make("ehss_gym/EHSS-v0", trajectory=cls, force="paper", randomize=False, params=None,
                       sensors=sensors, duration=DURATION)
        out.append(env.reset(seed=100 + i)[1]["scenario"])
    return out


def _vector(sensors: str, n: int, **kwargs) -> gym.vector.VectorEnv:
    return gym.make_vec("ehss_gym/EHSS-v0", num_envs=n, vectorization_mode="vector_entry_point", force="paper",
                        randomize=False, params=None, sensors=sensors, duration=DURATION, **kwargs)


def _run_vector(env, policy, options=None, record: str | None = None):
    obs, _ = env.reset(seed=0, options=options)
    n, steps = env.num_envs, env.unwrapped.config.max_steps
    errors, clipped, trace = np.zeros((steps, n)), np.zeros((steps, n), dtype=bool), []
    start = np.ones(n, dtype=bool)
    for k in range(steps):
        action, _ = policy.predict(obs, episode_start=start)
        start[:] = False
        if record:
            trace.append(np.array(getattr(policy, record)))
        obs, _, terminated, truncated, info = env.step(action)
        assert not terminated.any(), info["failure"]
        errors[k], clipped[k] = info["error"], info["clipped"]
    return errors, clipped, np.array(trace)


@pytest.mark.parametrize("sensors", ["full", "pressure"])
@pytest.mark.parametrize("name", POLICIES)
def test_every_controller_stabilises_every_trajectory_class(name, sensors):
    env = _vector(sensors, len(CLASSES))
    policy = baselines.make_policy(name, env)
    errors, clipped, _ = _run_vector(env, policy, options={"scenario": _scenarios(sensors)})
    worst = np.abs(errors).max(axis=0)
    measured_worst, measured_median = MEASURED_ERROR[(name, sensors)]
    print(f"{name} ({sensors}): max |e| worst class {worst.max():.3g} m, median class {np.median(worst):.3g} m")
    assert worst.max() < ERROR_MARGIN * measured_worst, dict(zip(CLASSES, worst.tolist(), strict=True))
    assert np.median(worst) < ERROR_MARGIN * measured_median, dict(zip(CLASSES, worst.tolist(), strict=True))
    assert clipped.mean(axis=0).max() <= 0.01, "saturation storm"


@pytest.mark.parametrize("regressor", ["phi2", "phi2_dot"])
def test_adaptation_never_leaves_its_bounds(regressor):
    # rates 1e4 times the article's drive the estimates onto the bounds within the episode
    gamma = np.array([1e-15, 2e-2, 1e-3, 5e-10]) * 1e4
    env = _vector("full", len(CLASSES))
    policy = baselines.make_policy("eso-arise", env, gamma=gamma, regressor=regressor)
    _, _, alpha = _run_vector(env, policy, options={"scenario": _scenarios("full")}, record="alpha_hat")
    assert alpha.shape == (env.unwrapped.config.max_steps, len(CLASSES), 4)
    assert np.all(alpha >= np.array(ALPHA_MIN)) and np.all(alpha <= np.array(ALPHA_MAX))
    at_bound = np.isclose(alpha, ALPHA_MIN, rtol=0, atol=0) | np.isclose(alpha, ALPHA_MAX, rtol=0, atol=0)
    assert at_bound.any(), "the test did not reach any bound: it proves nothing"


def _eso_on_its_own_model(measured_rates: bool, steps: int, delta: float = 50.0
                          ) -> tuple[ExtendedStateObserver, np.ndarray, np.ndarray]:
    """The ESO on the model x^(3) = theta1 u - theta2 x - theta3 v - theta4 a + Delta (its own, nominal theta),
    constant Delta [m/s^3], a 2 Hz command, integrated finely (RK4, 20 substeps per 1 ms). Returns the ESO, the
    final true (x, v, a) and the disturbance estimate x4h after every step."""
    theta = ehss_gym.theta(ehss_gym.PlantParams())
    dt, n_fine = 1e-3, 20
    eso = ExtendedStateObserver(100.0, dt, measured_rates=measured_rates)
    state = np.zeros(3)

    def rhs(s, u):
        return np.array([s[1], s[2], theta[0] * u - theta[1] * s[0] - theta[2] * s[1] - theta[3] * s[2] + delta])

    eso.start(np.array([True]), state[:1], state[1:2], state[2:3])
    th = np.tile(theta[:, None], (1, 1))
    x4 = np.zeros(steps)
    for k in range(steps):
        u = 1e-3 * np.sin(2 * np.pi * 2.0 * k * dt)
        h = dt / n_fine
        for _ in range(n_fine):
            k1 = rhs(state, u)
            k2 = rhs(state + 0.5 * h * k1, u)
            k3 = rhs(state + 0.5 * h * k2, u)
            k4 = rhs(state + h * k3, u)
            state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        eso.update(state[:1], np.array([u]), th, state[1:2], state[2:3])
        x4[k] = eso.z[3, 0]
    return eso, state, x4


@pytest.mark.parametrize("measured_rates", [False, True])
def test_eso_converges_on_a_known_plant(measured_rates):
    """The estimates converge to the true states and Delta. Position-only, the error dynamics have a slow pole
    near -3.3 rad/s (see `baselines.eso`), hence the longer run. Relative errors at the end measured at
    3e-5 to 7e-5 (the ESO's RK4 step over the 1 ms period), allowed 2e-4."""
    delta = 50.0
    eso, state, _ = _eso_on_its_own_model(measured_rates, 1000 if measured_rates else 3000, delta)
    est = eso.xhat[0]
    assert abs(est[3] - delta) < 2e-4 * delta
    assert abs(est[1] - state[1]) < 2e-4 * max(abs(state[1]), 1e-3)
    assert abs(est[2] - state[2]) < 2e-4 * max(abs(state[2]), 1e-1)


def test_position_only_eso_disturbance_time_constant():
    """Position-only, the model part moves the ESO's error poles to about -327, -100 +- 287j and -3.31 rad/s on
    the nominal plant (docs/model.md, "Extended state observer"): once the fast modes have died out, the
    disturbance error decays as exp(-t / 0.302 s). Measured from the log-slope between 0.5 and 1.5 s: 0.3021 s;
    allowed 2 %. With measured rates the error is gone within 0.2 s (quadruple pole -100 rad/s)."""
    delta = 50.0
    _, _, x4 = _eso_on_its_own_model(False, 1500, delta)
    error = np.abs(x4 - delta)
    tau = 1.0 / (np.log(error[499]) - np.log(error[1499]))
    print(f"disturbance time constant {tau:.4f} s")
    assert tau == pytest.approx(0.302, rel=0.02)
    _, _, x4_rates = _eso_on_its_own_model(True, 200, delta)
    assert abs(x4_rates[-1] - delta) < 1e-2 * delta


@pytest.mark.parametrize("sensors", ["full", "pressure"])
@pytest.mark.parametrize("name", POLICIES)
def test_batched_and_single_runs_give_identical_actions(name, sensors):
    n, steps, seed = 3, 300, 7
    vec = gym.make_vec("ehss_gym/EHSS-v0", num_envs=n, vectorization_mode="vector_entry_point", sensors=sensors)
    batch_policy = baselines.make_policy(name, vec)
    obs, _ = vec.reset(seed=seed)
    batched = []
    for k in range(steps):
        action, _ = batch_policy.predict(obs, episode_start=np.full(n, k == 0))
        batched.append(action)
        obs, *_ = vec.step(action)
    batched = np.array(batched)
    assert batched.dtype == np.float32 and batched.shape == (steps, n, 1)
    for i in range(n):
        env = gym.make("ehss_gym/EHSS-v0", sensors=sensors)
        policy = baselines.make_policy(name, env)
        obs, _ = env.reset(seed=seed + i)
        for k in range(steps):
            action, _ = policy.predict(obs)
            assert action.shape == (1,) and action.dtype == np.float32
            assert np.array_equal(action, batched[k, i]), f"env {i}, step {k}"
            obs, *_ = env.step(action)


@pytest.mark.parametrize("name", POLICIES)
def test_episode_start_clears_the_internal_state(name):
    env = gym.make("ehss_gym/EHSS-Paper-Fast-v0", sensors="pressure", duration=0.5)
    policy = baselines.make_policy(name, env)
    fresh = rollout(env, baselines.make_policy(name, env), seed=1)
    rollout(env, policy, seed=2, max_steps=300)  # leave state behind
    again = rollout(env, policy, seed=1)  # rollout passes episode_start=True on its first call
    assert np.array_equal(fresh["action"][1:], again["action"][1:])
    # and reset() makes the next call a start even without episode_start
    obs, _ = env.reset(seed=1)
    policy.reset()
    action, _ = policy.predict(obs)
    assert np.array_equal(action, np.float32([fresh["action"][1]]))


def test_vector_autoreset_restarts_the_policy_with_the_new_episode():
    """NEXT_STEP autoreset: the step after an episode ends resets the env (its action is ignored) and returns the
    new episode's first observation; the policy is told episode_start there and acts as a fresh one."""
    vec = gym.make_vec("ehss_gym/EHSS-Paper-Fast-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       sensors="full", duration=0.2)
    policy = baselines.make_policy("eso-arise", vec)
    obs, _ = vec.reset(seed=0)
    start = np.ones(2, dtype=bool)
    done = np.zeros(2, dtype=bool)
    actions = []
    for _ in range(2 * 200 + 1):
        action, _ = policy.predict(obs, episode_start=start)
        actions.append(action[:, 0])
        was_done = done
        obs, _, terminated, truncated, _ = vec.step(action)
        done = terminated | truncated
        start = was_done  # this step was the autoreset step: obs is the first of a new episode
    actions = np.array(actions)
    assert np.array_equal(actions[201:401], actions[:200])


def test_make_policy_reads_env_and_wrappers():
    env = gym.wrappers.RecordEpisodeStatistics(gym.make("ehss_gym/EHSS-Paper-Normal-v0", sensors="full"))
    policy = baselines.make_policy("pi", env)
    assert policy.num_envs == 1 and policy.sensors == "full" and policy.dt == 1e-3 and policy.u_max == 10.0
    vec = gym.make_vec("ehss_gym/EHSS-v0", num_envs=4, vectorization_mode="vector_entry_point")
    assert baselines.make_policy("bp-pid", vec).num_envs == 4


@pytest.mark.parametrize(("name", "gains", "error", "message"), [
    ("nope", {}, ValueError, "unknown policy 'nope'; valid names: ['eso-arise', 'arise', 'pi', 'bp-pid']"),
    ("pi", {"kP": -1.0}, ValueError, "kP must be a finite number >= 0, got -1.0"),
    ("eso-arise", {"omega0": 0.0}, ValueError, "omega0 must be a finite number > 0, got 0.0"),
    ("eso-arise", {"alpha0": [1e-4, 0.04, 3.0, 8.2e-3]}, ValueError,
     "alpha0 must lie inside [alpha_min, alpha_max], got alpha0=[0.0001, 0.04, 3.0, 0.0082]"),
    ("eso-arise", {"alpha_min": [8e-5, 0.03, 2.5, 8e-3]}, ValueError,
     "alpha_min must be <= alpha_max with alpha_min[0] > 0, got alpha_min=[8e-05, 0.03, 2.5, 0.008]"),
    ("arise", {"regressor": "phi3"}, ValueError, "regressor must be one of ('phi2', 'phi2_dot'), got 'phi3'"),
    ("eso-arise", {"gamma": [1.0, 2.0]}, ValueError, "gamma must be 4 finite number(s), got [1.0, 2.0]"),
    ("eso-arise", {"gamma": [-1.0, 0, 0, 0]}, ValueError, "gamma must be >= 0, got [-1.0, 0, 0, 0]"),
    ("bp-pid", {"momentum": 1.5}, ValueError, "momentum must be < 1, got 1.5"),
    ("bp-pid", {"span": [-1, 0, 0]}, ValueError, "span must be >= 0, got [-1, 0, 0]"),
    ("bp-pid", {"seed": 1.5}, ValueError, "seed must be an integer, got 1.5"),
    ("eso-arise", {"k9": 1.0}, TypeError, "got an unexpected keyword argument 'k9'"),
])
def test_bad_arguments_raise_errors_naming_them(name, gains, error, message):
    env = gym.make("ehss_gym/EHSS-Paper-Normal-v0")
    with pytest.raises(error, match=re.escape(message)):
        baselines.make_policy(name, env, **gains)


def test_misshapen_observation_raises():
    policy = baselines.make_policy("pi", gym.make("ehss_gym/EHSS-Paper-Normal-v0"))
    with pytest.raises(ValueError, match=re.escape("observation must have shape (10,) or (1, 10) for this pi policy "
                                                   "of num_envs=1, got (3,)")):
        policy.predict(np.zeros(3, dtype=np.float32))


def test_metrics_of_a_sine():
    t = np.linspace(0.0, 4.0, 40001)
    e = 2.0 * np.sin(2 * np.pi * t)
    m = tracking_indices(e)
    assert m["Me"] == pytest.approx(2.0, rel=1e-6)
    assert m["mu"] == pytest.approx(4.0 / np.pi, rel=1e-3)
    assert m["sigma"] == pytest.approx(2.0 * np.sqrt(0.5 - 4.0 / np.pi**2), rel=1e-3)
    # only the last two periods count
    e_late = np.where(t < 2.0, 100.0, e)
    assert last_periods_indices(t, e_late, period=1.0)["Me"] == pytest.approx(2.0, rel=1e-6)
    # a record exactly n_periods long is accepted and used whole (its first sample included)
    whole = last_periods_indices(t[:20001], np.where(t[:20001] == 0.0, 100.0, e[:20001]), period=1.0)
    assert whole["Me"] == 100.0
    with pytest.raises(ValueError, match=re.escape("the record (4 s) is shorter than 2.0 period(s) of 3.0 s")):
        last_periods_indices(t, e, period=3.0)
    with pytest.raises(ValueError, match=re.escape("t and error must have the same length, got (40000,) and (40001,)")):
        last_periods_indices(t[:-1], e, period=1.0)
    with pytest.raises(ValueError, match=re.escape("period and n_periods must be finite numbers > 0, got 0.0, 2.0")):
        last_periods_indices(t, e, period=0.0)
    with pytest.raises(ValueError, match="error must hold at least one sample"):
        tracking_indices([])
    with pytest.raises(ValueError, match="error must be finite"):
        tracking_indices([0.0, np.nan])


def _adaptation_run(gamma_scale: float, steps: int = 5000) -> tuple[np.ndarray, float]:
    """Controller II with sensors="full" (no ESO in the loop) and its RISE terms off (kr = beta = 0), so that the
    adaptation alone supplies the feedforward, on a three-tone reference (persistently exciting for the four
    regressor entries), regressor Phi2' (the proof's). alpha_hat(0) is 10-15 % off the true alpha; Gamma_i =
    gamma_scale / (theta1 Ts mean(Phi2'_i^2)) normalises the four rates. Returns the final relative error of
    alpha_hat and the mean |e| [m] over the last second."""
    traj = MultiSine(amplitudes=(0.004, 0.003, 0.002), omegas=(np.pi, 2.6 * np.pi, 6.2 * np.pi), phases=(0, 1, 2),
                     ramp_tau=0.5)
    plant = ehss_gym.PlantParams()
    true, theta1 = ehss_gym.alpha(plant), ehss_gym.theta(plant)[0]
    jet = traj.derivatives(np.arange(2.0, 22.0, 1e-3), 4)[[4, 1, 2, 3]]
    gamma = gamma_scale / (theta1 * 1e-3 * (jet**2).mean(axis=1))
    env = gym.make("ehss_gym/EHSS-v0", trajectory=traj.to_dict(), force="none", randomize=False, params=None,
                   sensors="full", duration=steps * 1e-3)
    policy = baselines.make_policy("arise", env, gamma=gamma, regressor="phi2_dot", kr=0.0, beta=0.0,
                                   alpha0=true * np.array([0.9, 1.15, 0.9, 1.15]))
    trace = rollout(env, policy, seed=0)
    return (policy.alpha_hat[0] - true) / true, float(np.mean(np.abs(trace["error"][-1000:])))


def test_adaptation_identifies_alpha3_and_lowers_the_error():
    """With Gamma raised, alpha3 (the velocity feedforward, the largest term) goes from 10 % off to within 0.5 %
    of its true value in 5 s (measured 0.32 %) and the tracking error falls by more than 5x (measured 11x)
    against gamma = 0, which leaves alpha_hat where it started. (alpha1, alpha2, alpha4 converge more slowly
    and are not asserted; with the printed regressor Phi2 the estimates drift instead: see docs/model.md.)"""
    frozen, e_frozen = _adaptation_run(0.0)
    adapted, e_adapted = _adaptation_run(1.0)
    assert np.allclose(frozen, [-0.1, 0.15, -0.1, 0.15], atol=1e-12)
    print(f"alpha3 relative error {adapted[2]:.2e}, mean |e| {e_adapted:.3g} m against {e_frozen:.3g} m")
    assert abs(adapted[2]) < 5e-3
    assert e_adapted < e_frozen / 5


@pytest.mark.parametrize(("error_um", "dx_mm"), [(50.0, 0.01), (50.0, -0.01), (-50.0, 0.01), (-50.0, -0.01)])
def test_bp_network_moves_the_gains_to_lower_the_error(error_um, dx_mm):
    """One learning step of the BP-PID, seen through the gains it gives for the same inputs before and after:
    the increment (K_after - K_before) . dU/dK has the sign of eps * sign(dy/du), i.e. the next command moves
    the output toward the reference (gradient descent on J = eps^2 / 2, with the plant's Jacobian replaced by
    its sign). Both signs of the error and of the estimated Jacobian are covered."""
    env = gym.make("ehss_gym/EHSS-Paper-Normal-v0")
    policy = baselines.make_policy("bp-pid", env, momentum=0.0)
    index, dt, u_max = env.unwrapped.obs_index, env.unwrapped.config.dt, env.unwrapped.config.u_max

    def obs(x_mm: float, e_um: float) -> np.ndarray:
        o = np.zeros(policy.n_obs, dtype=np.float32)
        o[index["x"]], o[index["error"]], o[index["x_ref"]] = x_mm, e_um, x_mm - e_um * 1e-3
        return o

    # a history with eps, the output and the command all changing, then the same observation twice
    history = [obs(0.0, 0.0), obs(dx_mm, 0.3 * error_um), obs(2 * dx_mm, 0.6 * error_um), obs(3 * dx_mm, error_um)]
    actions = [policy.predict(o, episode_start=np.array([k == 0]))[0][0] for k, o in enumerate(history)]
    gains_before = policy.gains[0].copy()
    policy.predict(history[-1])
    gains_after = policy.gains[0]
    eps = -np.array([history[k][index["error"]] for k in (3, 2, 1)], dtype=np.float64) * 1e-6
    du_dk = np.array([eps[0] - eps[1], dt * eps[0], (eps[0] - 2 * eps[1] + eps[2]) / dt])
    u_applied = np.clip(np.array(actions, dtype=np.float64) * u_max, -u_max, u_max)
    jacobian_sign = np.sign(dx_mm) * np.sign(u_applied[2] - u_applied[1])
    assert jacobian_sign != 0
    change = float((gains_after - gains_before) @ du_dk)
    assert change != 0.0 and np.sign(change) == np.sign(eps[0] * jacobian_sign)


def test_pi_law_on_a_constant_error():
    """u = -(kP e + kI sum(e) Ts), the integral by the right-rectangle rule: with e = 2 um held, the k-th call
    (k = 1, 2, ...) gives -(kP e + kI k e Ts) / u_max."""
    env = gym.make("ehss_gym/EHSS-Paper-Normal-v0")
    policy = baselines.make_policy("pi", env, kP=400.0, kI=50.0)
    obs = np.zeros(policy.n_obs, dtype=np.float32)
    obs[env.unwrapped.obs_index["error"]] = 2.0
    e, dt, u_max = 2e-6, env.unwrapped.config.dt, env.unwrapped.config.u_max
    for k in range(1, 4):
        action, _ = policy.predict(obs)
        assert action[0] == pytest.approx(-(400.0 * e + 50.0 * k * e * dt) / u_max, rel=1e-6)


@pytest.mark.parametrize(("case", "measured"), [("normal", 0.0065), ("fast", 0.057)])
def test_bp_pid_stays_close_to_pi(case, measured):
    """With the default box around the PI gains the network's gains move little within an episode (Kp by at most
    4.1 V/m of its +-10, measured on the fast case), so controller IV stays close to III: the largest relative
    difference of an index is `measured` (Me; mu and sigma differ by under 0.6 %), allowed 1.5x. (The article
    lists IV within 0.1 % of III; ours is a different network tuning, see `baselines.bp_pid`.)"""
    bp, pi = run_one("pressure", case, "bp-pid"), run_one("pressure", case, "pi")
    differences = [abs(bp["metrics"][k] / pi["metrics"][k] - 1) for k in INDICES]
    assert max(differences) < 1.5 * measured
    moved = np.abs(bp["gains"] - bp["gains"][0]).max(axis=0)
    assert np.all(moved < 1.5 * np.array([4.1, 2.5, 0.016]))


def test_defaults_are_the_articles_gains():
    """Section 6 of the article (and the documented BP-PID box around its PI gains)."""
    env = gym.make("ehss_gym/EHSS-Paper-Normal-v0")
    for name in ("eso-arise", "arise"):
        p = baselines.make_policy(name, env)
        assert (p.k1, p.k2, p.k3, p.k3r, p.kr, p.beta, p.eso.omega0) == (200.0, 180.0, 0.08, 0.08, 0.012, 0.05, 100.0)
        assert p.alpha_min.tolist() == [5e-5, 0.03, 2.5, 8e-3] and p.alpha_max.tolist() == [7e-5, 0.07, 3.5, 20.2e-3]
        assert p.alpha0.tolist() == [6.5e-5, 0.04, 3.0, 8.2e-3] and p.gamma.tolist() == [1e-15, 2e-2, 1e-3, 5e-10]
        assert p.regressor == "phi2" and p.alpha_hat.tolist() == [p.alpha0.tolist()]
    pi = baselines.make_policy("pi", env)
    assert (pi.kP, pi.kI) == (410.0, 10.0)
    bp = baselines.make_policy("bp-pid", env)
    assert (bp.lr, bp.momentum, bp.x_scale, bp.error_scale, bp.init_scale) == (0.28, 0.3, 0.01, 1e-3, 0.5)
    assert bp.center.tolist() == [410.0, 10.0, 0.05] and bp.span.tolist() == [10.0, 10.0, 0.05]
    assert np.abs(bp.w_hidden).max() <= 0.5 and np.abs(bp.w_hidden).max() > 0.4
    # constructed directly, a policy is for one env
    assert baselines.PI(pi.obs_index, "pressure", 1e-3, 10.0).num_envs == 1
    assert baselines.BPPID(pi.obs_index, "pressure", 1e-3, 10.0).num_envs == 1
    assert baselines.EsoArise(pi.obs_index, "pressure", 1e-3, 10.0).num_envs == 1


GAINS = {"eso-arise": ("k1", "k2", "k3", "k3r", "kr", "beta", "omega0"), "pi": ("kP", "kI"),
         "bp-pid": ("lr", "momentum", "x_scale", "error_scale", "init_scale")}


@pytest.mark.parametrize(("name", "gain"), [(name, gain) for name, gains in GAINS.items() for gain in gains])
def test_every_gain_is_checked_by_name(name, gain):
    env = gym.make("ehss_gym/EHSS-Paper-Normal-v0")
    with pytest.raises(ValueError, match=re.escape(f"{gain} must be a finite number ")):
        baselines.make_policy(name, env, **{gain: -1.0})


@pytest.mark.parametrize(("name", "vector"), [("eso-arise", "alpha_min"), ("eso-arise", "alpha_max"),
                                              ("eso-arise", "alpha0"), ("eso-arise", "gamma"),
                                              ("bp-pid", "center"), ("bp-pid", "span")])
def test_every_vector_gain_is_checked_by_name(name, vector):
    env = gym.make("ehss_gym/EHSS-Paper-Normal-v0")
    n = 4 if name == "eso-arise" else 3
    with pytest.raises(ValueError, match=re.escape(f"{vector} must be {n} finite number(s), got [1.0, 2.0]")):
        baselines.make_policy(name, env, **{vector: [1.0, 2.0]})


@pytest.mark.parametrize("sensors", ["position", "pressure", "full"])
def test_observation_columns_reach_the_controllers_in_si_units(sensors):
    """Every entry a controller reads, from its own column and scaled to SI: error um -> m, x and the reference
    jet mm -> m (per s^k), u_prev a fraction of u_max -> V, v and a (full only) mm -> m."""
    env = gym.make("ehss_gym/EHSS-v0", sensors=sensors)
    index = env.unwrapped.obs_index
    policy = baselines.make_policy("pi", env)
    obs = np.zeros(len(index))
    for j, name in enumerate(index):
        obs[index[name]] = j + 1.0
    s = policy._signals(obs[None, :])
    value = {name: index[name] + 1.0 for name in index}
    assert s.e[0] == value["error"] * OBS_TO_SI["error"] and s.x[0] == value["x"] * OBS_TO_SI["x"]
    assert s.e[0] == pytest.approx(value["error"] * 1e-6) and s.x[0] == pytest.approx(value["x"] * 1e-3)
    refs = ("x_ref", "dx_ref", "d2x_ref", "d3x_ref", "d4x_ref")
    assert s.xd[:, 0] == pytest.approx([value[k] * 1e-3 for k in refs])
    assert s.u_prev[0] == pytest.approx(value["u_prev"] * 10.0)
    if sensors == "full":
        assert (s.v[0], s.a[0]) == pytest.approx((value["v"] * 1e-3, value["a"] * 1e-3))
    else:
        assert s.v is None and s.a is None


def test_observation_units_are_defined_once_with_exact_reciprocals():
    """The readers multiply by `OBS_TO_SI`, the kernel by `SI_TO_OBS`: the very literals each side always used
    (1e-6, 1e-3, 1e6 and 1e6, 1e3, 1e-6), the reciprocals rounding exactly onto each other."""
    assert OBS_TO_SI == {"error": 1e-6, "x": 1e-3, "v": 1e-3, "a": 1e-3, "P1": 1e6, "P2": 1e6, "x_ref": 1e-3,
                         "dx_ref": 1e-3, "d2x_ref": 1e-3, "d3x_ref": 1e-3, "d4x_ref": 1e-3}
    literal = {1e-6: 1e6, 1e-3: 1e3, 1e6: 1e-6}
    assert all(SI_TO_OBS[name] == literal[unit] for name, unit in OBS_TO_SI.items())
    assert {name for layout in OBS_LAYOUT.values() for name, _, _ in layout} == {*OBS_TO_SI, "u_prev"}


@pytest.mark.parametrize(("build", "message"), [
    (lambda idx: baselines.PI(idx, "pressure", 0.0, 10.0), "dt must be a finite number > 0, got 0.0"),
    (lambda idx: baselines.PI(idx, "pressure", 1e-3, 0.0), "u_max must be a finite number > 0, got 0.0"),
    (lambda idx: baselines.PI(idx, "pressure", 1e-3, 10.0, kP=True), "kP must be a real number, got True"),
    (lambda idx: baselines.BPPID(idx, "pressure", 1e-3, 10.0, momentum=1.0), "momentum must be < 1, got 1.0"),
    (lambda idx: baselines.BPPID(idx, "pressure", 1e-3, 10.0, error_scale=0.0),
     "error_scale must be a finite number > 0, got 0.0"),
    (lambda idx: ExtendedStateObserver(dt=0.0), "dt must be a finite number > 0, got 0.0"),
    (lambda idx: ExtendedStateObserver(refresh_rtol=-1.0), "refresh_rtol must be a finite number >= 0, got -1.0"),
    (lambda idx: ExtendedStateObserver(measured_rates=True).update(np.zeros(1), np.zeros(1), np.ones((4, 1))),
     "this ESO uses measured rates: update() needs v and a"),
])
def test_boundary_arguments_are_refused_by_name(build, message):
    index = gym.make("ehss_gym/EHSS-Paper-Normal-v0").unwrapped.obs_index
    with pytest.raises(ValueError, match=re.escape(message)):
        build(index)


def test_bp_pid_without_learning_keeps_its_initial_network():
    """lr = 0 with momentum: nothing to carry, so the weights never leave their initial values (a start clears
    the momentum terms to zero)."""
    env = gym.make("ehss_gym/EHSS-Paper-Fast-v0", duration=0.3)
    policy = baselines.make_policy("bp-pid", env, lr=0.0, momentum=0.3)
    w_hidden, w_out = policy.w_hidden.copy(), policy.w_out.copy()
    rollout(env, policy, seed=0)
    assert np.array_equal(policy.w_hidden, w_hidden) and np.array_equal(policy.w_out, w_out)
