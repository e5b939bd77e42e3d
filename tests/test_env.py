"""The Gymnasium contract of EHSSEnv and EHSSVectorEnv: checkers, seeding, batch equivalence, errors."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import ehss_gym
from ehss_gym import EHSSEnv, EHSSVectorEnv, PlantParams

INFO_KEYS = ("t", "x", "v", "P1", "P2", "x_ref", "error", "u")
PARAM_KEYS = ("m_p", "A_p", "k", "f_v", "V_01", "V_02", "beta_e", "C_t", "k_t", "P_s", "P_r", "q_1", "q_2")


@pytest.mark.parametrize("env_id", ehss_gym.ENV_IDS)
def test_both_checkers_pass_without_warnings(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id)
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
        vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
        vec.reset(seed=0)
        vec.step(vec.action_space.sample())
    assert isinstance(vec.unwrapped, EHSSVectorEnv)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP


@pytest.mark.parametrize("sensors", ["position", "pressure", "full"])
def test_checkers_pass_for_every_sensor_set(sensors):
    env = gym.make("ehss_gym/EHSS-v0", sensors=sensors, duration=0.2).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)
        sb3_check_env(env)
    assert env.observation_space.shape == (len(env.obs_index),)


def _episode(env, seed, actions, options=None):
    obs, info = env.reset(seed=seed, options=options)
    rows = [(obs, 0.0, False, False, {k: info[k] for k in INFO_KEYS})]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        rows.append((obs, r, term, trunc, {k: info[k] for k in INFO_KEYS}))
        if term or trunc:
            break
    return rows


def _assert_same(rows_a, rows_b):
    assert len(rows_a) == len(rows_b)
    for (oa, ra, ta, ua, ia), (ob, rb, tb, ub, ib) in zip(rows_a, rows_b, strict=True):
        assert oa.tobytes() == ob.tobytes()
        assert ra == rb and ta == tb and ua == ub
        assert ia == ib


def test_same_seed_gives_bit_identical_episodes():
    actions = np.random.default_rng(1).uniform(-0.3, 0.3, (400, 1)).astype(np.float32)
    a = _episode(gym.make("ehss_gym/EHSS-v0"), 7, actions)
    b = _episode(gym.make("ehss_gym/EHSS-v0"), 7, actions)
    _assert_same(a, b)
    c = _episode(gym.make("ehss_gym/EHSS-v0"), 8, actions)
    assert a[-1][0].tobytes() != c[-1][0].tobytes()


def test_scenario_from_info_replays_the_episode_whatever_the_seed():
    """The scenario dict alone fixes the episode (plant, reference, force, sensor noise): replayed from another
    seed it gives the recorded episode bit for bit, while that seed alone gives a different one."""
    env = gym.make("ehss_gym/EHSS-v0")
    actions = np.full((200, 1), 0.05, dtype=np.float32)
    _, info = env.reset(seed=3)
    first = _episode(env, 3, actions)
    replay = _episode(gym.make("ehss_gym/EHSS-v0"), 4, actions, options={"scenario": info["scenario"]})
    _assert_same(first, replay)
    other = _episode(gym.make("ehss_gym/EHSS-v0"), 4, actions)
    assert other[-1][0].tobytes() != first[-1][0].tobytes()


def test_reset_info_carries_true_parameters_and_scenario():
    env = gym.make("ehss_gym/EHSS-v0")
    _, info = env.reset(seed=0)
    assert tuple(info["params"]) == PARAM_KEYS
    assert info["params"] == env.unwrapped.scenario.params.physical()
    assert set(info["scenario"]) == {"params", "trajectory", "force", "noise_seed"}
    for key in INFO_KEYS:
        assert isinstance(info[key], float)
    _, _, _, _, step_info = env.step(np.zeros(1, dtype=np.float32))
    assert step_info["failure"] == "" and step_info["clipped"] is False


@pytest.mark.parametrize("mode", ["next_step", "same_step"])
def test_vector_env_matches_single_envs_bit_for_bit(mode):
    n, steps = 4, 130
    kwargs = {"duration": 0.05}  # 50 steps: every env autoresets twice within the run
    actions = np.random.default_rng(2).uniform(-1.2, 1.2, (steps, n, 1)).astype(np.float32)
    vec = EHSSVectorEnv(num_envs=n, autoreset_mode=mode, params=ehss_gym.DEFAULT_SENSOR_NOISE, **kwargs)
    obs, info = vec.reset(seed=10)
    singles = [EHSSEnv(params=ehss_gym.DEFAULT_SENSOR_NOISE, **kwargs) for _ in range(n)]
    single_obs = [env.reset(seed=10 + i)[0] for i, env in enumerate(singles)]
    for i in range(n):
        assert obs[i].tobytes() == single_obs[i].tobytes()
        assert info["x_ref"][i] == singles[i].reset(seed=10 + i)[1]["x_ref"]
    needs_reset = [False] * n
    for k in range(steps):
        obs, reward, term, trunc, info = vec.step(actions[k])
        for i, env in enumerate(singles):
            if needs_reset[i]:  # next-step autoreset: this step is the reset
                (o, inf), r, te, tr = env.reset(), 0.0, False, False
            else:
                o, r, te, tr, inf = env.step(actions[k, i])
            if mode == "same_step" and (te or tr):
                assert info["final_obs"][i].tobytes() == o.tobytes()
                o, inf = env.reset()
            assert o.tobytes() == obs[i].tobytes(), (k, i)
            assert r == reward[i] and te == term[i] and tr == trunc[i]
            assert inf["x"] == info["x"][i] and inf["error"] == info["error"][i]
            needs_reset[i] = mode == "next_step" and (te or tr)


def test_vector_seed_list_and_reset_mask():
    vec = EHSSVectorEnv(num_envs=3, duration=0.1)
    obs, info = vec.reset(seed=[5, None, 7])
    single = EHSSEnv(duration=0.1)
    assert obs[0].tobytes() == single.reset(seed=5)[0].tobytes()
    assert obs[2].tobytes() == single.reset(seed=7)[0].tobytes()
    assert set(info["params"]) == set(PARAM_KEYS) and info["params"]["m_p"].shape == (3,)
    vec.step(np.full((3, 1), 0.2))
    x_before = vec._batch.buf[ehss_gym.kernel.S_X].copy()
    vec.reset(options={"reset_mask": np.array([False, True, False])})
    x_after = vec._batch.buf[ehss_gym.kernel.S_X]
    assert x_after[1] == 0.0 and x_after[0] == x_before[0] and x_after[2] == x_before[2]


def test_action_clipping_is_counted_and_nan_raises():
    env = EHSSEnv(trajectory="normal", force="paper", randomize=False)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([3.0], dtype=np.float32))
    assert info["clipped"] and info["n_clipped"] == 1.0 and info["u"] == pytest.approx(10.0)
    _, _, _, _, info = env.step(np.array([-0.5], dtype=np.float32))
    assert not info["clipped"] and info["n_clipped"] == 1.0 and info["u"] == pytest.approx(-5.0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan], dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2, dtype=np.float32))
    vec = EHSSVectorEnv(num_envs=2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"env\(s\) \[1\]"):
        vec.step(np.array([[0.0], [np.inf]]))


def test_stroke_end_terminates_with_failure():
    env = EHSSEnv(trajectory="normal", force="none", randomize=False)
    env.reset(seed=0)
    for _ in range(5000):
        obs, reward, term, trunc, info = env.step(np.ones(1, dtype=np.float32))
        if term:
            break
    assert term and not trunc and info["failure"] == "stroke_end"
    assert abs(info["x"]) >= PlantParams().x_stroke
    assert env.observation_space.contains(obs) and 0.0 - 0.01 <= reward <= 1.0


def test_truncation_after_duration():
    env = EHSSEnv(duration=0.01, control_rate=1000.0)
    env.reset(seed=0)
    flags = [env.step(np.zeros(1, dtype=np.float32))[3] for _ in range(10)]
    assert flags == [False] * 9 + [True]


def test_reward_scale():
    env = EHSSEnv(trajectory="normal", force="paper", randomize=False, sensors="full")
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.zeros(1, dtype=np.float32))
    e = abs(info["error"])
    expected = 1 - np.log1p(e / 1e-6) / np.log1p(1e-2 / 1e-6)
    assert reward == pytest.approx(expected, rel=1e-12)


def test_render_rgb_array():
    env = gym.make("ehss_gym/EHSS-Paper-Fast-v0", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(50):
        env.step(np.zeros(1, dtype=np.float32))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"trajectory": "zigzag"}, "zigzag"),
    ({"force": "earthquake"}, "earthquake"),
    ({"sensors": "sonar"}, "sonar"),
    ({"params": {"m_p": -1.0}}, "m_p"),
    ({"params": {"mass": 1.0}}, "mass"),
    ({"control_rate": 0.0}, "control_rate"),
    ({"duration": 0.0105}, "duration"),
    ({"ranges": {"m_p": (2.0, 1.0)}}, "m_p"),
    ({"ranges": {"valve_sign": (0, 1)}}, "valve_sign"),
    ({"render_mode": "human"}, "human"),
])
def test_bad_arguments_name_the_bad_value(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        EHSSEnv(**kwargs)


@pytest.mark.parametrize(("scenario", "match"), [
    ({"params": {}, "trajectory": {"kind": "atan_sine"}}, "force"),
    ({"params": {"k": "stiff"}, "trajectory": {}, "force": {}}, "k"),
    ("normal", "scenario"),
])
def test_malformed_scenario_raises(scenario, match):
    env = EHSSEnv()
    with pytest.raises((ValueError, TypeError), match=match):
        env.reset(seed=0, options={"scenario": scenario})


def test_unknown_reset_option_raises():
    with pytest.raises(ValueError, match="colour"):
        EHSSEnv().reset(options={"colour": "red"})
    with pytest.raises(ValueError, match="reset_mask"):
        EHSSVectorEnv(num_envs=2).reset(options={"reset_mask": [True]})


def test_native_vector_env_equals_gymnasium_sync_vector_env():
    kwargs = {"duration": 0.03, "params": ehss_gym.DEFAULT_SENSOR_NOISE}
    native = gym.make_vec("ehss_gym/EHSS-v0", num_envs=3, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec("ehss_gym/EHSS-v0", num_envs=3, vectorization_mode="sync", **kwargs)
    obs_n, _ = native.reset(seed=4)
    obs_s, _ = sync.reset(seed=4)
    actions = np.random.default_rng(0).uniform(-1, 1, (70, 3, 1)).astype(np.float32)
    for a in actions:  # 70 steps of 30-step episodes: both autoreset (next step) twice
        assert obs_n.tobytes() == obs_s.tobytes()
        obs_n, r_n, te_n, tr_n, info_n = native.step(a)
        obs_s, r_s, te_s, tr_s, info_s = sync.step(a)
        assert np.array_equal(r_n, r_s) and np.array_equal(te_n, te_s) and np.array_equal(tr_n, tr_s)
        assert np.array_equal(info_n["x"], info_s["x"])
