"""Gain scheduling: ESO-ARISE's bumpless per-env gains, the task's spaces, reward and checkers, and the submission
policy reproducing the env's commands."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ehss_gym
from agents.tasks.gain_schedule import (
    ACTION_SPACE,
    GainScheduleConfig,
    GainScheduleEnv,
    GainScheduleVectorEnv,
    policy_from_submission,
)
from baselines import make_policy
from baselines.tuned import tuned_gains

TASK = "ehss_gym/EHSS-Realistic-v0"


def _run_controller(changes, ramp_steps=10, steps=260, seed=3):
    """ESO-ARISE (realistic rival) on one realistic scenario, `changes` = {step: multipliers}; per step the
    action, u_s2, z3, kr."""
    env = gym.make(TASK)
    obs, _ = env.reset(seed=seed)
    p = make_policy("eso-arise-tuned-realistic", env, ramp_steps=ramp_steps)
    rows = []
    for k in range(steps):
        if k in changes:
            p.set_multipliers(np.array(changes[k]))
        a, _ = p.predict(obs, episode_start=np.array([k == 0]))
        rows.append((float(a[0]), p.u_s2[0], p.z3[0], p.gains["kr"][0]))
        obs = env.step(a)[0]
    return np.array(rows), p


def test_rise_term_is_the_integral_of_its_increments():
    """d u_s2 = -kr dz3 - (kr k3r z3 + beta sign z3) dt, with constant and with scheduled gains."""
    for changes in ({}, {100: [2.0, 3.0, 3.0], 180: [0.5, 0.3, 0.3]}):
        rows, p = _run_controller(changes)
        u_s2, z3, kr = rows[:, 1], rows[:, 2], rows[:, 3]
        inc = np.zeros_like(u_s2)
        for k in range(1, len(u_s2)):
            inc[k] = inc[k - 1] - kr[k] * (z3[k] - z3[k - 1]) - (kr[k] * p.k3r * z3[k - 1]
                                                                 + p.beta * np.sign(z3[k - 1])) * p.dt
        assert np.abs(u_s2).max() > 1e-3
        np.testing.assert_allclose(u_s2, inc, rtol=0, atol=1e-12 * np.abs(u_s2).max())


def test_multiplier_steps_are_bumpless():
    """Large multiplier steps change the command by no more than its own step-to-step change without them;
    without the ramp (ramp_steps=1) the same step jumps the command."""
    base, _ = _run_controller({})
    du_base = np.abs(np.diff(base[:, 0]))[196:204].max()
    for m in ([8.0, 4.0, 4.0], [1.0, 4.0, 4.0], [0.5, 0.25, 0.25]):
        rows, p = _run_controller({200: m})
        assert np.abs(np.diff(rows[:, 0]))[196:204].max() < 1.5 * du_base + 1e-4
        np.testing.assert_allclose(p.gains["k3"], p.k3 * m[1])
        np.testing.assert_allclose(p.gains["omega0"], p.eso.omega0 * m[0])
    jump, _ = _run_controller({200: [8.0, 4.0, 4.0]}, ramp_steps=1)
    assert np.abs(np.diff(jump[:, 0]))[196:204].max() > 10 * du_base


def test_unit_multipliers_leave_the_controller_bit_for_bit():
    rows, _ = _run_controller({50: [1.0, 1.0, 1.0]})
    ref, _ = _run_controller({})
    np.testing.assert_array_equal(rows, ref)


def test_episode_start_restores_the_base_gains():
    env = gym.make_vec(TASK, num_envs=2, vectorization_mode="vector_entry_point")
    obs, _ = env.reset(seed=0)
    p = make_policy("eso-arise-tuned-realistic", env, ramp_steps=2)
    p.predict(obs)
    p.set_multipliers(np.array([[4.0, 2.0, 2.0], [1.0, 1.0, 1.0]]))
    for _ in range(3):
        p.predict(obs)
    assert p.gains["omega0"].tolist() == [4 * p.eso.omega0, p.eso.omega0]
    p.predict(obs, episode_start=np.array([True, False]))
    assert p.gains["omega0"].tolist() == [p.eso.omega0] * 2 and p.gains["k3"].tolist() == [p.k3] * 2
    np.testing.assert_array_equal(p.multipliers, np.ones((2, 3)))


def test_bad_multipliers_and_settings_are_rejected():
    env = gym.make(TASK)
    p = make_policy("eso-arise-tuned-realistic", env)
    for bad in ([1.0, -1.0, 1.0], [np.nan, 1.0, 1.0], [1.0, 1.0], [0.0, 1.0, 1.0]):
        with pytest.raises(ValueError, match="multipliers"):
            p.set_multipliers(np.array(bad))
    with pytest.raises(ValueError, match="ramp_steps"):
        make_policy("eso-arise", env, ramp_steps=0)
    with pytest.raises(ValueError, match="omega0"):
        p.eso.set_omega0(np.array([-5.0]), np.array([True]))
    with pytest.raises(ValueError, match="k_range"):
        GainScheduleConfig(k_range=(2.0, 4.0))
    with pytest.raises(ValueError, match="base"):
        GainScheduleConfig(base="pi")
    with pytest.raises(ValueError, match="divide"):
        GainScheduleVectorEnv(1, task=TASK, gains={"decision_rate": 300})
    venv = GainScheduleVectorEnv(2, task=TASK, duration=0.2)
    venv.reset(seed=0)
    for bad in (np.full((2, 2), np.nan), np.zeros((2, 3))):
        with pytest.raises(ValueError, match="log-multipliers"):
            venv.step(bad)


def test_env_checkers_spaces_and_seeds():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(ehss_gym.GAIN_SCHEDULE_ENV_ID, task=TASK, gains={"decision_rate": 100}, duration=0.2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
    g = env.unwrapped
    assert isinstance(g, GainScheduleEnv) and g.gains.base == "eso-arise-tuned-realistic" and g.hold == 10
    # the rival's gains are pinned in the config (a retune of baselines/tuned_gains.json leaves it as trained)
    assert g.gains.base_kwargs == tuned_gains(TASK) and g.vector.base.k3 == tuned_gains(TASK)["k3"]
    assert g.action_space == ACTION_SPACE
    names = g.vector.observer.names
    assert g.observation_space.shape == (len(names),) and names[-2:] == ["a_w", "a_k"] and "P_L" in names
    assert GainScheduleEnv(task=TASK, sensors="position").observation_space.shape == (len(names) - 3,)
    runs = []
    for _ in range(2):
        obs = [g.reset(seed=4)[0]]
        obs += [g.step(np.array([0.7, -0.4], dtype=np.float32))[0] for _ in range(5)]
        runs.append(np.array(obs))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0][1], runs[0][2])


def test_high_pass_is_scipys_butterworth_and_measures_chatter():
    from scipy.signal import butter, sosfilt

    from agents.tasks.gain_schedule import DecisionWindow
    from ehss_gym.highpass import high_pass

    b, a = high_pass(10.0, 1e-3)
    sos = butter(2, 10.0, "highpass", fs=1000.0, output="sos")[0]
    np.testing.assert_allclose(np.r_[b, a], sos, rtol=1e-12)
    t = np.arange(1000) * 1e-3
    u = np.stack([0.3 + 0.2 * np.sin(2 * np.pi * 1.0 * t), 0.3 + 0.05 * np.sin(2 * np.pi * 40.0 * t)], axis=1)
    window = DecisionWindow(2, 1e-3)
    for k in range(1000):
        window.add_command(u[k])
        if k == 499:
            window.new_decision(np.ones(2, dtype=bool))
    np.testing.assert_allclose(window.hf_rms()[1], 0.05 / np.sqrt(2), rtol=0.05)
    # at rest at the first command, as scipy's filter with that initial state
    y = sosfilt(sos[None], u[:, 0], zi=[[-b[0] * u[0, 0], b[2] * u[0, 0]]])[0]
    np.testing.assert_allclose(window.hf_rms()[0], np.sqrt(np.mean(y[500:] ** 2)), rtol=1e-9)
    assert window.hf_rms()[0] < 0.005


def test_multipliers_map_the_action_ranges():
    c = GainScheduleConfig(omega0_range=(0.5, 8.0), k_range=(0.25, 4.0))
    m = c.multipliers(np.array([[0.0, 0.0], [1.0, -1.0], [-1.0, 0.5]]))
    np.testing.assert_allclose(m, [[1, 1, 1], [8, 0.25, 0.25], [0.5, 2, 2]])


def test_reward_penalises_chatter():
    """The same episode with and without the penalty: the rewards differ by c_hf log10(1 + (hf_rms/hf0)^2),
    which for gains that make the loop chatter costs more than the tracking they could buy."""
    rewards = {}
    for c_hf in (0.0, 1.0):
        env = GainScheduleVectorEnv(1, task=TASK, gains={"c_hf": c_hf, "decision_rate": 20}, duration=1.0)
        env.reset(seed=2)
        out = [env.step(np.array([[1.0, 1.0]])) for _ in range(10)]
        rewards[c_hf] = np.array([o[1][0] for o in out])
        hf = np.array([o[4]["hf_rms"][0] for o in out])
        tracking = np.array([o[4]["tracking"][0] for o in out])
    np.testing.assert_allclose(rewards[1.0], rewards[0.0] - np.log10(1.0 + (hf / env.gains.hf0) ** 2), rtol=1e-12)
    np.testing.assert_array_equal(rewards[0.0], tracking)
    assert hf[-1] > 10 * env.gains.hf0 and rewards[1.0][-1] < rewards[0.0][-1] - 2.0
    # a flatter penalty below hf0 costs the same 2 points per decade above it
    env = GainScheduleVectorEnv(1, task=TASK, gains={"hf_power": 4.0, "decision_rate": 20}, duration=1.0)
    env.reset(seed=2)
    flat = np.array([env.step(np.array([[1.0, 1.0]]))[1][0] for _ in range(10)])
    np.testing.assert_allclose(flat, rewards[0.0] - 0.5 * np.log10(1.0 + (hf / env.gains.hf0) ** 4), rtol=1e-12)


def test_submission_policy_reproduces_the_env_commands(tmp_path):
    """An untrained (non-zero) actor exported and loaded by the benchmark's safe loader (wrapper "gains") sends
    the plant the env's commands bit for bit, on two scenarios of the randomised task."""
    from stable_baselines3 import PPO

    from ehss_gym.benchmark.submissions import export_sb3_model, load_policy

    n, decisions = 2, 12
    config = GainScheduleConfig(decision_rate=100).resolved(TASK)
    env = GainScheduleVectorEnv(n, task=TASK, gains=config)
    model = PPO("MlpPolicy", GainScheduleEnv(task=TASK, gains=config), seed=0, n_steps=64, batch_size=64,
                policy_kwargs={"net_arch": [16]})
    with __import__("torch").no_grad():
        model.policy.action_net.bias.fill_(0.5)
    sent = []
    plant_step = env.plant.step
    env.plant.step = lambda u: (sent.append(np.array(u).reshape(n)), plant_step(u))[1]
    obs, _ = env.reset(seed=11)
    actions = []
    for _ in range(decisions):
        a = model.policy.predict(obs, deterministic=True)[0]
        actions.append(a)
        obs = env.step(a)[0]
    path = export_sb3_model(model, tmp_path / "model.zip", {"wrapper": "gains", "wrapper_kwargs": config.to_dict()})
    plant = gym.make_vec(TASK, num_envs=n, vectorization_mode="vector_entry_point")
    policy = load_policy(str(path), plant)
    raw, _ = plant.reset(seed=11)
    applied, start = [], np.ones(n, dtype=bool)
    for _ in range(decisions * env.hold):
        u, _ = policy.predict(raw, episode_start=start)
        start[:] = False
        applied.append(u.reshape(n))
        raw = plant.step(u)[0]
    assert np.ptp(np.array(actions)) > 0.01 and not np.allclose(policy.base.multipliers, 1.0)
    np.testing.assert_array_equal(np.array(applied), np.array(sent))
    with pytest.raises(ValueError, match="observation space"):
        policy_from_submission(policy.actor, gym.make_vec(TASK, num_envs=n, vectorization_mode="vector_entry_point",
                                                          sensors="position"),
                               {"wrapper_kwargs": config.to_dict()})


def test_study_draws_fresh_scenarios_never_a_suite():
    from agents.studies.gain_schedule import fresh_scenarios, suite_for
    from ehss_gym.benchmark.suite import load_suite

    assert suite_for("ehss_gym/EHSS-v0") == "wide" and suite_for(TASK) == "realistic"
    with pytest.raises(ValueError, match="benchmark suite"):
        fresh_scenarios(TASK, load_suite("realistic").seed)
    fresh = fresh_scenarios(TASK, 777001)
    suite = load_suite("realistic")
    assert fresh.env_kwargs == suite.env_kwargs and len(fresh) == len(suite)
    assert not {str(e["scenario"]) for e in fresh.entries} & {str(e["scenario"]) for e in suite.entries}


def test_log_mean_tracking_scores_the_decisions_mean_error():
    from agents.tasks.base import tracking_reward

    env = GainScheduleVectorEnv(2, task=TASK, gains={"tracking": "log_mean", "decision_rate": 100}, duration=0.5)
    errors = []
    plant_step = env.plant.step
    env.plant.step = lambda u: (lambda out: (errors.append(np.abs(out[4]["error"])), out)[1])(plant_step(u))
    env.reset(seed=1)
    for _ in range(3):
        errors.clear()
        info = env.step(np.array([[0.2, -0.3], [0.0, 0.0]]))[4]
        assert len(errors) == env.hold
        np.testing.assert_array_equal(info["tracking"], tracking_reward(np.sum(errors, axis=0) / env.hold, env.gains))
    with pytest.raises(ValueError, match="tracking"):
        GainScheduleConfig(tracking="median")
