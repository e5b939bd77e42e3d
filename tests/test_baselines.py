"""The article's controllers (`baselines`): stability on every trajectory class, adaptation bounds, ESO
convergence, batch/single equality, resets, and argument errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import baselines
import ehss_gym
from baselines.eso import ExtendedStateObserver
from baselines.eso_arise import ALPHA_MAX, ALPHA_MIN
from ehss_gym.evaluation import rollout
from ehss_gym.metrics import last_periods_indices, tracking_indices
from ehss_gym.trajectories import TRAJECTORY_CLASSES

POLICIES = baselines.list_policies()
CLASSES = sorted(TRAJECTORY_CLASSES)
DURATION = 4.0
#: bound on max |e| [m] over an episode of every trajectory class, by (policy, sensors). PI and BP-PID lag
#: fast references by about 10 % of their amplitude (1.3 mm on the article's 2 Hz case); ARISE with
#: measured states tracks to micrometres, with ESO estimates to about a tenth of a millimetre.
ERROR_BOUND = {("eso-arise", "full"): 1e-4, ("arise", "full"): 1e-4, ("eso-arise", "pressure"): 1e-3,
               ("arise", "pressure"): 1e-3, ("pi", "full"): 3e-3, ("pi", "pressure"): 3e-3,
               ("bp-pid", "full"): 3e-3, ("bp-pid", "pressure"): 3e-3}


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
    bad = {cls: float(w) for cls, w in zip(CLASSES, worst, strict=True) if not w < ERROR_BOUND[(name, sensors)]}
    assert not bad, f"{name} ({sensors}): max |e| [m] above {ERROR_BOUND[(name, sensors)]} for {bad}"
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


@pytest.mark.parametrize("measured_rates", [False, True])
def test_eso_converges_on_a_known_plant(measured_rates):
    """x''' = theta1 u - theta2 x - theta3 v - theta4 a + Delta with the ESO's own model and constant Delta:
    the estimates must converge to the true states and Delta. Position-only, the error dynamics have a slow
    pole near -3.3 rad/s (see `baselines.eso`), hence the longer run."""
    theta = ehss_gym.theta(ehss_gym.PlantParams())
    delta, dt, n_fine = 50.0, 1e-3, 20
    steps = 1000 if measured_rates else 3000
    eso = ExtendedStateObserver(100.0, dt, measured_rates=measured_rates)
    state = np.zeros(3)

    def rhs(s, u):
        return np.array([s[1], s[2], theta[0] * u - theta[1] * s[0] - theta[2] * s[1] - theta[3] * s[2] + delta])

    eso.start(np.array([True]), state[:1], state[1:2], state[2:3])
    th = np.tile(theta[:, None], (1, 1))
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
    est = eso.xhat[0]
    assert abs(est[3] - delta) < 1e-3 * delta
    assert abs(est[1] - state[1]) < 1e-3 * max(abs(state[1]), 1e-3)
    assert abs(est[2] - state[2]) < 1e-3 * max(abs(state[2]), 1e-1)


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


def test_bad_arguments_raise_errors_naming_them():
    env = gym.make("ehss_gym/EHSS-Paper-Normal-v0")
    with pytest.raises(ValueError, match="'nope'.*eso-arise"):
        baselines.make_policy("nope", env)
    with pytest.raises(ValueError, match="kP"):
        baselines.make_policy("pi", env, kP=-1.0)
    with pytest.raises(ValueError, match="alpha0"):
        baselines.make_policy("eso-arise", env, alpha0=[1e-4, 0.04, 3.0, 8.2e-3])
    with pytest.raises(ValueError, match="regressor"):
        baselines.make_policy("arise", env, regressor="phi3")
    with pytest.raises(ValueError, match="gamma"):
        baselines.make_policy("eso-arise", env, gamma=[1.0, 2.0])
    with pytest.raises(ValueError, match="momentum"):
        baselines.make_policy("bp-pid", env, momentum=1.5)
    with pytest.raises(TypeError, match="k9"):
        baselines.make_policy("eso-arise", env, k9=1.0)
    policy = baselines.make_policy("pi", env)
    with pytest.raises(ValueError, match="observation must have shape"):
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
    with pytest.raises(ValueError, match="shorter"):
        last_periods_indices(t, e, period=3.0)
    with pytest.raises(ValueError, match="same length"):
        last_periods_indices(t[:-1], e, period=1.0)
