"""The residual task: env checkers, zero residual = base alone, reward scale, autoreset, and the submission
policy reproducing the env's commands."""

import dataclasses
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ehss_gym
from agents.tasks.residual import (
    FEEDBACK_ENTRIES,
    AppliedResidual,
    ResidualConfig,
    ResidualEnv,
    ResidualVectorEnv,
    hf_hinge,
    observed_hf_cost,
    policy_from_submission,
    tracking_reward,
)
from baselines import make_policy
from ehss_gym.highpass import CommandHighPass

TASK = "ehss_gym/EHSS-Paper-Normal-v0"
RANDOM_TASK = "ehss_gym/EHSS-v0"


def test_env_checkers_are_clean():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(ehss_gym.RESIDUAL_ENV_ID, task=TASK, residual={"decision_rate": 250}, duration=0.2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
    assert isinstance(env.unwrapped, ResidualEnv)


def test_zero_residual_applies_the_base_commands_bit_for_bit():
    """With a = 0 the plant gets exactly what ESO-ARISE alone sends it: the base inside sees every step."""
    n, steps = 2, 300
    env = ResidualVectorEnv(n, task="ehss_gym/EHSS-v0", residual={"decision_rate": 1000})
    env.reset(seed=5)
    u_res = [env.step(np.zeros((n, 1)))[4]["u"] for _ in range(steps)]
    plant = gym.make_vec("ehss_gym/EHSS-v0", num_envs=n, vectorization_mode="vector_entry_point")
    base = make_policy("eso-arise", plant)
    obs, _ = plant.reset(seed=5)
    u_base, start = [], np.ones(n, dtype=bool)
    for _ in range(steps):
        action, _ = base.predict(obs, episode_start=start)
        start[:] = False
        obs, _, _, _, info = plant.step(action)
        u_base.append(info["u"])
    assert np.abs(np.array(u_base)).max() > 0.05  # the comparison is of real commands, not of zeros
    np.testing.assert_array_equal(np.array(u_res), np.array(u_base))


def test_tracking_reward_counts_decades():
    c = ResidualConfig()  # e_max 10 mm, eps 0.1 um
    r = tracking_reward(np.array([1.0, 1e-2, -1e-3, 1e-5, 1e-6, 0.0]), c)
    # eps moves the value at 10 um by 2.2e-5: checked to 1e-4
    np.testing.assert_allclose(r, [0.0, 0.0, 1.0, 3.0, 4.0 - 0.5 * np.log10(1.01), 5.0], atol=1e-4)


def test_residual_is_scaled_and_penalised():
    c = ResidualConfig(decision_rate=1000, scale=0.05, c_residual=0.1, c_rate=0.2)
    env = ResidualVectorEnv(1, task=TASK, residual=c)
    env.reset(seed=0)
    u_base = env.step(np.full((1, 1), 0.5))[4]["u_base"][0]  # the base's command for the next step
    obs, reward, _, _, info = env.step(np.full((1, 1), -0.5))
    assert info["residual"][0] == pytest.approx(-0.025)
    assert info["u"][0] == pytest.approx(10.0 * (u_base - 0.025), rel=1e-6)  # float32 command
    assert obs[0, env.observer.names.index("a_prev")] == pytest.approx(-0.5)
    penalty = 0.1 * 0.25 + 0.2 * 1.0
    assert reward[0] == pytest.approx(tracking_reward(info["error"], c)[0] - penalty, abs=1e-12)


def test_episode_end_autoresets_with_final_obs():
    env = ResidualVectorEnv(2, task=TASK, residual={"decision_rate": 250}, duration=0.02, autoreset_mode="same_step")
    env.reset(seed=3)
    for k in range(5):
        obs, _, terminated, truncated, info = env.step(np.zeros((2, 1)))
        assert not terminated.any()
        assert truncated.all() == (k == 4)
    assert info["_final_obs"].all() and info["final_info"]["t"] == pytest.approx([0.02, 0.02])
    assert info["t"] == pytest.approx([0.0, 0.0])  # the next episodes have started
    assert env.single_observation_space.contains(info["final_obs"][0])


def test_bad_settings_are_rejected():
    with pytest.raises(ValueError, match="decision_rate"):
        ResidualVectorEnv(1, task=TASK, residual={"decision_rate": 300})
    with pytest.raises(ValueError, match="scale"):
        ResidualConfig(scale=-1.0)
    with pytest.raises(ValueError, match="task"):
        ResidualVectorEnv(1, task="CartPole-v1")
    with pytest.raises(ValueError, match="unknown ResidualConfig"):
        ResidualConfig.from_dict({"hold": 3})


# the guard on PI: ESO-ARISE's observer keeps its RK4 map across a restart while theta_hat stays within its
# refresh_rtol, so its second episode may differ from a fresh one in the last bits, which the restart checked
# here would blame on the policy (a guarded residual moves theta_hat differently from the others)
@pytest.mark.parametrize(("base", "shaping"), [("eso-arise", {}), ("none", {}),
                                               ("eso-arise", {"tau": 0.01, "rate_limit": 5.0}),
                                               ("eso-arise", {"tau": 0.01, "c_hf": 1.0, "hf0": 1e-3}),
                                               ("pi", {"hf0": 5e-4, "hf_guard": 2e-3}),
                                               ("eso-arise", {"tau": 0.01, "observation": "feedforward"})])
def test_submission_policy_reproduces_the_env_commands(base, shaping):
    """An untrained (non-zero) actor on the randomised task (noise, two different plants): the policy on the raw
    plant sends the same commands as the residual env, bit for bit."""
    from stable_baselines3 import SAC

    n, decisions = 2, 60
    config = ResidualConfig(base=base, decision_rate=250, scale=0.2, **shaping)
    env = ResidualVectorEnv(n, task=RANDOM_TASK, residual=config)
    model = SAC("MlpPolicy", ResidualEnv(task=RANDOM_TASK, residual=config), seed=0, policy_kwargs={"net_arch": [16]})
    sent = []
    plant_step = env.plant.step
    env.plant.step = lambda u: (sent.append(np.array(u).reshape(n)), plant_step(u))[1]
    obs, _ = env.reset(seed=11)
    for _ in range(decisions):
        obs = env.step(model.policy.predict(obs, deterministic=True)[0])[0]
    plant = gym.make_vec(RANDOM_TASK, num_envs=n, vectorization_mode="vector_entry_point")
    policy = policy_from_submission(model.policy, plant, {"wrapper_kwargs": config.to_dict()})
    for _ in range(2):  # the second episode restarts the policy mid-hold: it must repeat the first
        raw, _ = plant.reset(seed=11)
        applied, start = [], np.ones(n, dtype=bool)
        for _ in range(decisions * env.hold - 1):
            u, _ = policy.predict(raw, episode_start=start)
            start[:] = False
            applied.append(u.reshape(n))
            raw = plant.step(u)[0]
    sent = sent[:-1]
    assert np.array(sent).shape == (decisions * env.hold - 1, n)
    assert np.ptp(np.array(sent)) > 1e-3 and np.abs(np.diff(np.array(sent)[:, 0])).max() > 0
    np.testing.assert_array_equal(np.array(applied), np.array(sent))


def test_low_pass_is_the_exact_discretisation_of_its_step_response():
    """A held step s a through the low-pass: r_k = s a (1 - exp(-k dt / tau)) at every plant step, to rounding."""
    tau, dt, n = 0.005, 1e-3, 40
    applied = AppliedResidual(ResidualConfig(scale=0.2, tau=tau), dt, 2)
    a, active = np.array([1.0, -0.5]), np.ones(2, dtype=bool)
    r = np.array([applied.step(a, active).copy() for _ in range(n)])
    t = dt * np.arange(1, n + 1)[:, None]
    np.testing.assert_allclose(r, 0.2 * a * (1.0 - np.exp(-t / tau)), rtol=1e-12, atol=1e-15)


def test_rate_limit_bounds_the_applied_residual_s_change():
    """A step of 0.2 under a limit of 20 /s: a ramp of 0.02 per 1 ms step, reaching the target after 10 steps."""
    applied = AppliedResidual(ResidualConfig(scale=0.2, rate_limit=20.0), 1e-3, 1)
    r = np.array([applied.step(np.ones(1), np.ones(1, dtype=bool))[0] for _ in range(12)])
    np.testing.assert_allclose(r, np.minimum(0.02 * np.arange(1, 13), 0.2), rtol=1e-12)
    # an inactive env (its episode ended inside a decision) gets no residual and restarts from 0
    assert applied.step(np.ones(1), np.zeros(1, dtype=bool))[0] == 0.0
    assert applied.step(np.ones(1), np.ones(1, dtype=bool))[0] == pytest.approx(0.02)


def test_filter_state_is_observed_and_command_changes_are_priced():
    c = ResidualConfig(decision_rate=250, scale=0.1, tau=0.01, c_du=0.5, du_ref=0.01, c_residual=0.0, c_rate=0.0)
    env = ResidualVectorEnv(1, task=TASK, residual=c)
    assert env.observer.names[-9] == "r"  # before the base's 8 internal signals
    env.reset(seed=0)
    sent = _record_commands(env)
    obs, reward, _, _, info = env.step(np.ones((1, 1)))
    r_expected = 0.1 * (1.0 - np.exp(-4e-3 / 0.01))
    assert info["residual"][0] == pytest.approx(r_expected, rel=1e-12)
    assert obs[0, env.observer.names.index("r")] == pytest.approx(r_expected / 0.1, rel=1e-6)
    u = np.array([0.0] + sent)
    du_cost = np.sum((np.diff(u) / 0.01) ** 2) / 4
    env.reset(seed=0)
    env.residual = dataclasses.replace(c, c_du=0.0)
    unpriced = env.step(np.ones((1, 1)))[1]
    assert du_cost > 0.1 and reward[0] == pytest.approx(unpriced[0] - 0.5 * du_cost, rel=1e-9)


def _record_commands(env: ResidualVectorEnv) -> list[float]:
    """The list that env 0's commands to the plant are appended to, step by step, from now on."""
    sent: list[float] = []
    plant_step = env.plant.step
    env.plant.step = lambda u: (sent.append(float(np.asarray(u).reshape(-1)[0])), plant_step(u))[1]
    return sent


def _flipping_residual_run(env: ResidualVectorEnv, config: ResidualConfig, decisions: int, sent: list[float]
                           ) -> tuple[list, np.ndarray, np.ndarray]:
    """One episode start of `env` under `config` with the residual action flipping sign at every decision:
    the step outputs, the actions, and the running mean square of the commands sent (scipy's filter)."""
    env.residual = config
    env.reset(seed=0)
    sent.clear()
    actions = np.where(np.arange(decisions) % 2 == 0, 1.0, -1.0)
    out = [env.step(np.full((1, 1), a)) for a in actions]
    return out, actions, _scipy_high_frequency(np.array(sent, dtype=np.float64), 1e-3, config.hf_tau)[1]


def _scipy_high_frequency(u: np.ndarray, dt: float, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """u_hf of the commands u (steps,) through scipy's Butterworth high-pass, at rest at u[0], and its running
    mean square with time constant tau."""
    from scipy.signal import butter, lfilter

    b, a = butter(2, 10.0, "highpass", fs=1.0 / dt)
    hf = lfilter(b, a, u, zi=np.array([-b[0] * u[0], b[2] * u[0]]))[0]
    lam = np.exp(-dt / tau)
    m = lfilter([1.0 - lam], [1.0, -lam], hf * hf)
    return hf, m


def test_the_limit_cycle_band_is_defined_once():
    """The causal filter's cut-off and the evaluator's zero-phase one are one constant, the core's."""
    from ehss_gym import highpass
    from ehss_gym.benchmark import runner

    assert runner.LIMIT_CYCLE_HZ is highpass.LIMIT_CYCLE_HZ == 10.0


def test_command_high_pass_is_butterworth_with_a_running_mean_square():
    dt, tau, steps = 1e-3, 0.05, 400
    t = dt * np.arange(steps)
    u = np.stack([0.3 + 0.2 * np.sin(2 * np.pi * t), 0.1 + 0.05 * np.sin(2 * np.pi * 60.0 * t)], axis=1)
    hp = CommandHighPass(dt, 2, tau)
    hf, m = [], []
    for k in range(steps):
        if k == 200:  # env 1 starts a new episode at its next command
            hp.restart(np.array([False, True]))
            assert hp.mean_square[1] == 0.0 and hp.mean_square[0] > 0.0
        hf.append(hp.step(u[k]))
        m.append(hp.mean_square)
    hf, m = np.array(hf), np.array(m)
    ref_hf, ref_m = _scipy_high_frequency(u[:, 0], dt, tau)
    np.testing.assert_allclose(hf[:, 0], ref_hf, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(m[:, 0], ref_m, rtol=1e-9, atol=1e-16)
    ref_hf, ref_m = _scipy_high_frequency(u[200:, 1], dt, tau)
    np.testing.assert_allclose(hf[200:, 1], ref_hf, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(m[200:, 1], ref_m, rtol=1e-9, atol=1e-16)
    # the 60 Hz oscillation of RMS 0.05 / sqrt(2) passes, the 1 Hz one does not
    assert np.sqrt(m[-1, 1]) == pytest.approx(0.05 / np.sqrt(2), rel=0.1) and np.sqrt(m[-1, 0]) < 0.005
    hp.mean_square = np.array([0.005, 0.02]) ** 2
    np.testing.assert_allclose(hf_hinge(hp, 0.01), [0.0, 1.0], rtol=1e-12)


def test_running_high_frequency_is_observed_and_priced_beyond_hf0():
    """A residual flipping sign at every decision (a 500 Hz command oscillation): the reward differs from the
    unpriced one by c_hf times the mean over the decision of max(0, sqrt(m) / hf0 - 1)^2, computed here from
    the commands sent by scipy's filter, and the observation carries log10(1 + sqrt(m) / hf0)."""
    c = ResidualConfig(scale=0.1, c_hf=0.5, hf0=0.01, hf_tau=0.02, c_residual=0.0, c_rate=0.0)
    env = ResidualVectorEnv(1, task=TASK, residual=c)
    assert env.observer.names[-9] == "hf_rms"  # before the base's 8 internal signals
    sent = _record_commands(env)
    rewards = {}
    for c_hf in (0.5, 0.0):
        out, _, m = _flipping_residual_run(env, dataclasses.replace(c, c_hf=c_hf), 60, sent)
        rewards[c_hf] = np.array([o[1][0] for o in out])
        if c_hf:
            obs = out[-1][0][0]
    cost = np.maximum(0.0, np.sqrt(m) / 0.01 - 1.0) ** 2
    assert cost[-1] > 10.0
    np.testing.assert_allclose(rewards[0.5], rewards[0.0] - 0.5 * cost, rtol=1e-9, atol=1e-12)
    assert obs[env.observer.names.index("hf_rms")] == pytest.approx(np.log10(1.0 + np.sqrt(m[-1]) / 0.01), rel=1e-6)
    # the hinge capped at hf_cap, as the reward and as a learner counts it from the observation
    out, _, _ = _flipping_residual_run(env, dataclasses.replace(c, hf_cap=1.0), 60, sent)
    capped = np.array([o[1][0] for o in out])
    np.testing.assert_allclose(capped, rewards[0.0] - 0.5 * np.minimum(cost, 1.0), rtol=1e-9, atol=1e-12)
    hf_rms = np.array([o[0][0][env.observer.names.index("hf_rms")] for o in out])
    np.testing.assert_allclose(observed_hf_cost(hf_rms, 1.0), np.minimum(cost, 1.0), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(observed_hf_cost(hf_rms), cost, rtol=1e-4, atol=1e-5)
    # the weight in force is the env's c_hf: the config's until set
    env.c_hf = 2.0
    out, _, _ = _flipping_residual_run(env, c, 60, sent)
    np.testing.assert_allclose([o[1][0] for o in out], rewards[0.0] - 2.0 * cost, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="c_hf must be a finite number >= 0"):
        env.c_hf = -1.0
    env.residual = dataclasses.replace(c, c_hf=0.0)
    with pytest.raises(ValueError, match="where the config prices the hinge"):
        env.c_hf = 1.0


def test_chatter_guard_fades_the_residual_as_the_command_s_high_frequency_rises():
    """The residual flipping sign at every decision: what reaches the valve is s a times the authority
    clip((hf_guard - sqrt(m)) / (hf_guard - hf0), 0, 1) of the running mean square m after the previous command
    (computed here from the commands sent, by scipy's filter); the guard holds the oscillation's RMS near
    hf_guard where the unguarded one grows far beyond it."""
    c = ResidualConfig(scale=0.1, hf0=0.01, hf_guard=0.02, hf_tau=0.02)
    env = ResidualVectorEnv(1, task=TASK, residual=c)
    assert "hf_rms" in env.observer.names
    sent = _record_commands(env)
    rms = {}
    for guard in (0.02, 0.0):
        out, actions, m = _flipping_residual_run(env, dataclasses.replace(c, hf_guard=guard), 200, sent)
        applied = np.array([o[4]["residual"][0] for o in out])
        rms[guard] = np.sqrt(m[-50:].mean())
        if guard:
            g = np.clip((0.02 - np.sqrt(np.r_[0.0, m[:-1]])) / 0.01, 0.0, 1.0)
            np.testing.assert_allclose(applied, 0.1 * actions * g, rtol=1e-9, atol=1e-12)
            assert g.min() < 0.5
    assert rms[0.02] < 0.025 < 2 * rms[0.02] < rms[0.0]
    with pytest.raises(ValueError, match="hf_guard must exceed hf0"):
        ResidualConfig(hf0=0.01, hf_guard=0.01)


def test_feedforward_observation_is_the_full_one_without_the_feedback_entries():
    full, ff = (ResidualVectorEnv(2, task=RANDOM_TASK, residual={"tau": 0.01, "observation": kind})
                for kind in ("full", "feedforward"))
    kept = [name for name in full.observer.names if name not in FEEDBACK_ENTRIES]
    assert ff.observer.names == kept and "dist" in kept and "error" in full.observer.names
    assert len(kept) == len(full.observer.names) - len(FEEDBACK_ENTRIES)  # EHSS-v0 measures the pressures
    cols = [full.observer.names.index(name) for name in kept]
    np.testing.assert_array_equal(ff.single_observation_space.low, full.single_observation_space.low[cols])
    obs = [env.reset(seed=5)[0] for env in (full, ff)]
    for _ in range(30):
        np.testing.assert_array_equal(obs[1], obs[0][:, cols])
        obs = [env.step(np.full((2, 1), 0.5))[0] for env in (full, ff)]
    assert np.ptp(obs[1][:, kept.index("dist")]) > 0
    with pytest.raises(ValueError, match="observation must be 'full' or 'feedforward'"):
        ResidualConfig(observation="ff")


def test_old_configs_load_with_the_old_task():
    """A zip's wrapper_kwargs written before the smoothing options: no filter, no r entry, no c_du term."""
    old = {"base": "eso-arise", "base_kwargs": {}, "scale": 0.1, "decision_rate": 1000.0, "e0": 1e-6, "eps": 1e-7,
           "e_max": 1e-2, "c_residual": 0.01, "c_rate": 0.01}
    c = ResidualConfig.from_dict(old)
    assert (c.tau, c.rate_limit, c.c_du, c.c_hf, c.hf_guard) == (0.0, 0.0, 0.0, 0.0, 0.0)
    env = ResidualVectorEnv(1, task=TASK, residual=old)
    assert "r" not in env.observer.names and "hf_rms" not in env.observer.names
    assert env.single_observation_space.shape == (19,)
    with pytest.raises(ValueError, match="tau"):
        ResidualConfig(tau=-0.01)
    with pytest.raises(ValueError, match="du_ref"):
        ResidualConfig(du_ref=0.0)
