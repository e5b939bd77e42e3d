"""The Gymnasium contract of EHSSEnv and EHSSVectorEnv: checkers, seeding, batch equivalence, errors."""

from __future__ import annotations

import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import ehss_gym
from ehss_gym import EHSSEnv, EHSSVectorEnv, PlantParams, Scenario, kernel, layout, task
from ehss_gym import env as env_module

INFO_KEYS = ("t", "x", "v", "P1", "P2", "x_ref", "error", "u")


CHECKED = [(env_id, {}) for env_id in ehss_gym.ENV_IDS] + [("ehss_gym/EHSS-v0", {"sensors": s})
                                                           for s in ("position", "full")]


@pytest.mark.parametrize(("env_id", "kwargs"), CHECKED)
def test_both_checkers_pass_without_warnings(env_id, kwargs):
    """Every registered id, and every sensor set (EHSS-v0's default is "pressure"): Gymnasium's and SB3's checkers
    with warnings as errors, and a vector reset and step inside the batched spaces."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, **kwargs)
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
        vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", **kwargs)
        obs, info = vec.reset(seed=0)
        assert vec.observation_space.contains(obs) and info["x"].shape == (3,)
        obs, reward, terminated, truncated, info = vec.step(vec.action_space.sample())
    assert env.observation_space.shape == (len(env.unwrapped.obs_index),)
    assert vec.observation_space.contains(obs)
    assert reward.shape == terminated.shape == truncated.shape == (3,) and info["failure_code"].tolist() == [0] * 3
    assert isinstance(vec.unwrapped, EHSSVectorEnv)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP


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


#: Table 1 of the article, with P_s = 7.43 MPa and P_r = 0 (docs/model.md), in the order of info["params"]
TABLE_1 = {"m_p": 0.76167, "A_p": 2.5e-4, "k": 10900.0, "f_v": 100.0, "V_01": 1e-3, "V_02": 1e-3, "beta_e": 2e8,
           "C_t": 1e-13, "k_t": 5.656e-8, "P_s": 7.43e6, "P_r": 0.0, "q_1": 1e-12, "q_2": 1e-12}


def test_reset_info_carries_true_parameters_and_scenario():
    _, info = gym.make("ehss_gym/EHSS-Paper-Normal-v0").reset(seed=0)
    assert info["params"] == TABLE_1 and tuple(info["params"]) == tuple(TABLE_1)
    env = gym.make("ehss_gym/EHSS-v0")
    _, info = env.reset(seed=0)
    assert set(info["scenario"]) == {"params", "trajectory", "force", "noise_seed"}
    assert info["params"] == {k: info["scenario"]["params"][k] for k in TABLE_1}
    for name, (low, high, _) in ehss_gym.DEFAULT_RANGES.items():
        assert low <= info["params"][name] <= high
    _, other = env.reset(seed=1)
    assert all(other["params"][name] != info["params"][name] for name in ehss_gym.DEFAULT_RANGES)
    for key in INFO_KEYS:
        assert isinstance(info[key], float)
    _, _, _, _, step_info = env.step(np.zeros(1, dtype=np.float32))
    assert step_info["failure"] == "" and step_info["failure_code"] == 0 and step_info["clipped"] is False


def test_episodes_start_at_rest_at_mid_pressure():
    """x = 0, v = 0, P1 = P2 = (P_s + P_r)/2 whatever the (randomised) supply and return pressures."""
    env = EHSSEnv(params={"P_r": 2e5, "P_min": 0.0}, sensors="full")
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        p = env.scenario.params
        assert (info["x"], info["v"], info["t"]) == (0.0, 0.0, 0.0)
        assert info["P1"] == info["P2"] == 0.5 * (p.P_s + p.P_r)
        assert obs[env.obs_index["P1"]] == np.float32(0.5 * (p.P_s + p.P_r) * 1e-6)


def test_params_kwarg_replaces_the_registered_default():
    """EHSS-v0 registers the sensor noise as its default `params`; a `params` kwarg replaces it whole."""
    noisy = gym.make("ehss_gym/EHSS-v0").unwrapped.config.params
    assert (noisy.noise_x, noisy.quant_x, noisy.noise_P, noisy.quant_P) == (2e-7, 1e-7, 1e4, 1e3)
    replaced = gym.make("ehss_gym/EHSS-v0", params={"beta_e": 1e9}).unwrapped.config.params
    assert replaced == PlantParams(beta_e=1e9)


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
                assert vec.reset_info(i)["scenario"] == inf["scenario"] and not _has(info, "failure_code", i)
            else:
                o, r, te, tr, inf = env.step(actions[k, i])
                if mode == "next_step" or not (te or tr):  # else this step also began a new episode
                    assert info["_failure_code"][i] and info["failure_code"][i] == inf["failure_code"]
            if mode == "same_step" and (te or tr):
                assert info["final_obs"][i].tobytes() == o.tobytes()
                final = info["final_info"]
                assert info["_final_obs"][i] and info["_final_info"][i]
                assert all(final[key][i] == inf[key] and final[f"_{key}"][i]
                           for key in INFO_KEYS + ("failure_code", "clipped", "n_clipped"))
                assert ehss_gym.FAILURES[final["failure_code"][i]] == inf["failure"]
                o, inf = env.reset()
                assert vec.reset_info(i)["scenario"] == inf["scenario"] and not _has(info, "failure_code", i)
            assert o.tobytes() == obs[i].tobytes(), (k, i)
            assert r == reward[i] and te == term[i] and tr == trunc[i]
            assert inf["x"] == info["x"][i] and inf["error"] == info["error"][i]
            needs_reset[i] = mode == "next_step" and (te or tr)


def _has(info, key, i):
    """Whether env i has the entry `key` in a vector info (by its mask; left out if no env has it)."""
    return key in info and info[f"_{key}"][i]


def test_threads_give_each_env_the_bits_of_one_thread():
    """Blocks of envs on numba's threads: every output bit for bit that of the one-thread kernel (and so of the
    single env, by the test above), over episodes with autoresets; bad thread counts are named."""
    n, steps = 3 * kernel.BLOCK + 5, 60
    kwargs = {"duration": 0.025, "params": ehss_gym.DEFAULT_SENSOR_NOISE}
    actions = np.random.default_rng(3).uniform(-1.2, 1.2, (steps, n, 1))
    runs = []
    for threads in (1, task.max_threads()):
        vec = EHSSVectorEnv(num_envs=n, num_threads=threads, **kwargs)
        record = [vec.reset(seed=4)[0].tobytes()]
        for k in range(steps):
            obs, reward, term, trunc, info = vec.step(actions[k])
            record += [obs.tobytes(), reward.tobytes(), term.tobytes(), trunc.tobytes()]
            record += [info[key].tobytes() for key in layout.INFO_KEYS]
        runs.append(record)
    assert runs[0] == runs[1]
    with pytest.raises(ValueError, match=r"num_threads must be an integer in 1\.\.\d+ \(NUMBA_NUM_THREADS\), got 0"):
        EHSSVectorEnv(num_envs=2, num_threads=0)
    with pytest.raises(ValueError, match="num_threads must be an integer"):
        ehss_gym.set_num_threads(task.max_threads() + 1)


def test_vector_seed_list_and_reset_mask():
    vec = EHSSVectorEnv(num_envs=3, duration=0.1)
    obs, info = vec.reset(seed=[5, None, 7])
    single = EHSSEnv(duration=0.1)
    assert obs[0].tobytes() == single.reset(seed=5)[0].tobytes()
    assert obs[2].tobytes() == single.reset(seed=7)[0].tobytes()
    assert set(vec.true_params()) == set(TABLE_1) and vec.true_params()["m_p"].shape == (3,)
    assert vec.true_params()["m_p"][2] == single.unwrapped.scenario.params.m_p == vec.reset_info(2)["params"]["m_p"]
    vec.step(np.full((3, 1), 0.2))
    x_before = vec._batch.buf[ehss_gym.layout.State.x].copy()
    vec.reset(options={"reset_mask": np.array([False, True, False])})
    x_after = vec._batch.buf[ehss_gym.layout.State.x]
    assert x_after[1] == 0.0 and x_after[0] == x_before[0] and x_after[2] == x_before[2]


def test_action_clipping_is_counted_and_nan_raises():
    env = EHSSEnv(trajectory="normal", force="paper", randomize=False)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([3.0], dtype=np.float32))
    assert info["clipped"] and info["n_clipped"] == 1.0 and info["u"] == pytest.approx(10.0)
    _, _, _, _, info = env.step(np.array([-0.5], dtype=np.float32))
    assert not info["clipped"] and info["n_clipped"] == 1.0 and info["u"] == pytest.approx(-5.0)
    with pytest.raises(ValueError, match=re.escape("action must be finite, got array([nan], dtype=float32)")):
        env.step(np.array([np.nan], dtype=np.float32))
    with pytest.raises(ValueError, match=re.escape("action must have shape (1,), got shape (2,)")):
        env.step(np.zeros(2, dtype=np.float32))
    vec = EHSSVectorEnv(num_envs=2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=re.escape("actions must be finite; env(s) [1] got [inf]")):
        vec.step(np.array([[0.0], [np.inf]]))
    with pytest.raises(ValueError, match=re.escape("actions must be finite; env(s) [0] got [nan]")):
        vec.step(np.array([np.nan, 0.5], dtype=np.float32))
    with pytest.raises(ValueError, match=re.escape("actions must have shape (2, 1), got (3, 1)")):
        vec.step(np.zeros((3, 1)))


def test_actions_in_every_accepted_form_act_alike():
    """(1,) float32 (the fast path), (1, 1) and 0-d arrays, a one-entry list and a Python float give the same
    step; a list of two entries is refused. The vector env accepts (N, 1) and (N,)."""
    def first_step(action):
        env = EHSSEnv(trajectory="normal", force="paper", randomize=False)
        env.reset(seed=0)
        return env.step(action)[0].tobytes()

    reference = first_step(np.array([0.25], dtype=np.float32))
    for action in (np.array([[0.25]]), np.array(0.25), [0.25], (0.25,), 0.25):
        assert first_step(action) == reference, action
    with pytest.raises(ValueError, match=re.escape("action must have one entry, got [0.25, 0.5]")):
        first_step([0.25, 0.5])
    vectors = [EHSSVectorEnv(num_envs=2, trajectory="normal", force="paper", randomize=False) for _ in range(2)]
    for vec in vectors:
        vec.reset(seed=0)
    assert vectors[0].step(np.full((2, 1), 0.25))[0].tobytes() == vectors[1].step(np.full(2, 0.25))[0].tobytes()


def test_every_step_returns_fresh_observation_and_info():
    """The single env hands out each step's observation as a row of a block it never writes again: over more
    than a block, no two observations share memory, each keeps its values after later steps, and no info dict is
    handed out twice; a key a user adds to one step's info appears in no other (they share a key table)."""
    env = EHSSEnv()
    obs, info = env.reset(seed=0)
    kept, infos = [obs], [info]
    for _ in range(env_module.OBS_BLOCK + 2):
        obs, _, _, _, info = env.step(np.full(1, 0.1, dtype=np.float32))
        assert list(info) == [*layout.INFO_KEYS, "failure", "failure_code", "clipped"]
        info["added"] = len(infos)  # on a dict whose keys came from the shared table
        kept.append(obs)
        infos.append(info)
    assert [i["added"] for i in infos[1:]] == list(range(1, len(infos)))
    values = [o.copy() for o in kept]
    for _ in range(3):
        env.step(np.full(1, -0.1, dtype=np.float32))
    assert all(a.tobytes() == b.tobytes() for a, b in zip(kept, values, strict=True))
    assert not any(np.shares_memory(a, b) for a, b in zip(kept, kept[1:], strict=False))
    assert len({id(i) for i in infos}) == len(infos)


def test_stroke_end_terminates_with_failure():
    env = EHSSEnv(trajectory="normal", force="none", randomize=False)
    env.reset(seed=0)
    for _ in range(5000):
        obs, reward, term, trunc, info = env.step(np.ones(1, dtype=np.float32))
        if term:
            break
    assert term and not trunc and info["failure"] == "stroke_end" == ehss_gym.FAILURES[info["failure_code"]]
    assert abs(info["x"]) >= PlantParams().x_stroke
    assert env.observation_space.contains(obs) and 0.0 - 0.01 <= reward <= 1.0


def test_truncation_after_duration():
    env = EHSSEnv(duration=0.01, control_rate=1000.0)
    env.reset(seed=0)
    flags = [env.step(np.zeros(1, dtype=np.float32))[3] for _ in range(10)]
    assert flags == [False] * 9 + [True]


@pytest.mark.parametrize(("kwargs", "action"), [({}, 0.0), ({}, 0.5), ({"reward_effort": 0.1}, -0.5),
                                                ({"reward_effort": 0.1}, 3.0),
                                                ({"reward_e0": 1e-5, "reward_emax": 1e-3}, 0.25),
                                                ({"reward_effort": 0.0}, 0.5)])
def test_reward_is_log_tracking_minus_effort(kwargs, action):
    """r = 1 - min(1, ln(1 + |e|/e0) / ln(1 + e_max/e0)) - c_u a^2, a the action after clipping to [-1, 1]."""
    env = EHSSEnv(trajectory="normal", force="paper", randomize=False, sensors="full", **kwargs)
    env.reset(seed=0)
    e0, emax, cu = kwargs.get("reward_e0", 1e-6), kwargs.get("reward_emax", 1e-2), kwargs.get("reward_effort", 0.01)
    for _ in range(3):
        _, reward, _, _, info = env.step(np.array([action], dtype=np.float32))
        track = min(1.0, np.log1p(abs(info["error"]) / e0) / np.log1p(emax / e0))
        assert reward == pytest.approx(1 - track - cu * min(abs(action), 1.0) ** 2, rel=1e-12, abs=1e-15)


def test_render_rgb_array():
    env = gym.make("ehss_gym/EHSS-Paper-Fast-v0", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(50):
        env.step(np.zeros(1, dtype=np.float32))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0


@pytest.mark.parametrize(("kwargs", "error", "message"), [
    ({"trajectory": "zigzag"}, ValueError, "unknown trajectory class 'zigzag'; valid names: ['chirp',"),
    ({"force": "earthquake"}, ValueError, "unknown force class 'earthquake'; valid names: ['constant',"),
    ({"sensors": "sonar"}, ValueError, "sensors must be one of ('position', 'pressure', 'full'), got 'sonar'"),
    ({"params": {"m_p": -1.0}}, ValueError, "PlantParams.m_p must be > 0, got -1.0"),
    ({"params": {"mass": 1.0}}, ValueError, "unknown plant parameter(s) ['mass']; valid: ['m_p',"),
    ({"params": 3}, TypeError, "params must be a PlantParams, a dict of its fields or None, got int"),
    ({"control_rate": 0.0}, ValueError, "control_rate must be a finite number > 0, got 0.0"),
    ({"duration": 0.0105}, ValueError, "duration * control_rate must be a whole number of steps >= 1, got 0.0105 s"),
    ({"u_max": 0.0}, ValueError, "u_max must be a finite number > 0, got 0.0"),
    ({"u_max": float("inf")}, ValueError, "u_max must be a finite number > 0, got inf"),
    ({"u_max": True}, ValueError, "u_max must be a finite number > 0, got True"),
    ({"ranges": [("m_p", 1.0, 2.0)]}, TypeError,
     "ranges must be a dict name -> (low, high, 'uniform'|'log'), got list"),
    ({"reward_e0": -1.0}, ValueError, "reward_e0 must be a finite number > 0, got -1.0"),
    ({"reward_emax": 0.0}, ValueError, "reward_emax must be a finite number > 0, got 0.0"),
    ({"reward_effort": -0.1}, ValueError, "reward_effort must be a finite number >= 0, got -0.1"),
    ({"randomize": 1}, TypeError, "randomize must be True or False, got 1"),
    ({"ranges": {"m_p": (2.0, 1.0)}}, ValueError, "range of 'm_p' must have finite low <= high, got (2.0, 1.0)"),
    ({"ranges": {"beta_e": (0.0, 1e9, "log")}}, ValueError,
     "range of 'beta_e': a log-uniform range needs low > 0, got 0.0"),
    ({"ranges": {"beta_e": (1e8, 1e9, "normal")}}, ValueError,
     "range of 'beta_e': distribution must be 'uniform' or 'log', got 'normal'"),
    ({"ranges": {"valve_sign": (0, 1)}}, ValueError, "cannot randomise 'valve_sign': not a real-valued PlantParams"),
    ({"render_mode": "human"}, ValueError, "render_mode must be None or one of ['rgb_array'], got 'human'"),
])
def test_bad_arguments_name_the_bad_value(kwargs, error, message):
    with pytest.raises(error, match=re.escape(message)):
        EHSSEnv(**kwargs)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"num_envs": 0}, "num_envs must be an integer >= 1, got 0"),
    ({"num_envs": 2.5}, "num_envs must be an integer >= 1, got 2.5"),
    ({"autoreset_mode": "later"}, "autoreset_mode must be one of ['next_step', 'same_step', 'disabled'], got 'later'"),
    ({"autoreset_mode": 3}, "autoreset_mode must be one of ['next_step', 'same_step', 'disabled'], got 3"),
])
def test_bad_vector_arguments_name_the_bad_value(kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        EHSSVectorEnv(**kwargs)


def test_vector_reset_rejects_lists_of_the_wrong_length():
    vec = EHSSVectorEnv(num_envs=3)
    with pytest.raises(ValueError, match=re.escape("seed must be None, an int or a list of 3 ints/None, got [1, 2]")):
        vec.reset(seed=[1, 2])
    scenario = EHSSEnv().reset(seed=0)[1]["scenario"]
    with pytest.raises(ValueError, match=re.escape("options['scenario'] must be one scenario or a list of 3, got 2")):
        vec.reset(seed=0, options={"scenario": [scenario, scenario]})


@pytest.mark.parametrize(("scenario", "error", "message"), [
    ({"params": {}, "trajectory": {"kind": "atan_sine"}}, ValueError,
     "a scenario dict needs the keys ['force', 'params', 'trajectory'] (and optionally 'noise_seed'); "
     "missing ['force']"),
    ({"params": {"k": "stiff"}, "trajectory": {}, "force": {}}, TypeError, "PlantParams.k must be a real number, "
                                                                          "got 'stiff'"),
    ("normal", TypeError, "a scenario must be a Scenario or a dict with keys params, trajectory, force; got str"),
])
def test_malformed_scenario_raises(scenario, error, message):
    env = EHSSEnv()
    with pytest.raises(error, match=re.escape(message)):
        env.reset(seed=0, options={"scenario": scenario})


def test_unknown_reset_option_raises():
    with pytest.raises(ValueError, match=re.escape("unknown reset option(s) ['colour']; valid: ['scenario']")):
        EHSSEnv().reset(options={"colour": "red"})
    with pytest.raises(ValueError, match=re.escape("reset_mask must be a bool array of shape (2,), got [True]")):
        EHSSVectorEnv(num_envs=2).reset(options={"reset_mask": [True]})
    with pytest.raises(ValueError, match=re.escape("unknown reset option(s) ['colour']; valid: ['reset_mask', "
                                                   "'scenario']")):
        EHSSVectorEnv(num_envs=2).reset(options={"colour": "red"})


def test_ranges_as_pairs_and_scenarios_holding_objects():
    """A range given as (low, high) is uniform; a scenario dict may hold the PlantParams and Signal objects
    themselves; a Scenario of the wrong parts names the part."""
    env = EHSSEnv(ranges={"m_p": (0.7, 0.8)})
    _, info = env.reset(seed=0)
    assert 0.7 <= info["params"]["m_p"] <= 0.8 and env.config.ranges == {"m_p": (0.7, 0.8, "uniform")}
    sc = env.scenario
    again = EHSSEnv().reset(seed=1, options={"scenario": {"params": sc.params, "trajectory": sc.trajectory,
                                                          "force": sc.force, "noise_seed": sc.noise_seed}})
    assert again[1]["scenario"] == info["scenario"]
    with pytest.raises(TypeError, match=re.escape("Scenario.params must be a PlantParams, got int")):
        Scenario(params=1, trajectory=sc.trajectory, force=sc.force)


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


def test_vector_reset_seeds_and_scenarios():
    """reset(seed=s) re-seeds every env (the same episodes again after any history), reset() continues each env's
    generator (two fresh copies agree), and options["scenario"] with one scenario per env replays those
    scenarios whatever the seed."""
    a, b = EHSSVectorEnv(num_envs=2, duration=0.1), EHSSVectorEnv(num_envs=2, duration=0.1)
    first, info = a.reset(seed=5)
    a.step(np.full((2, 1), 0.3))
    assert a.reset(seed=5)[0].tobytes() == first.tobytes()
    b.reset(seed=5)
    assert a.reset()[0].tobytes() == b.reset()[0].tobytes()
    a.reset(seed=5)
    scenarios = [sc.to_dict() for sc in a.scenarios]
    again = EHSSVectorEnv(num_envs=2, duration=0.1)
    replay, _ = again.reset(seed=99, options={"scenario": scenarios})
    assert replay.tobytes() == first.tobytes() and [sc.to_dict() for sc in again.scenarios] == scenarios
