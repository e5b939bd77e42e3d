"""`agents.sb3.vecenv`: the native vector env under SB3 behaves as `DummyVecEnv` of single envs, and trains."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

import ehss_gym  # noqa: F401  (registers the env ids)
from agents.sb3.vecenv import SB3VecEnv, make_sb3_vec_env

ENV_ID = "ehss_gym/EHSS-v0"  # randomised plant, references and sensor noise: every seed matters
DURATION = 0.03  # s: 30 steps at 1 kHz, so that episodes end often


def _dummy(num_envs: int, seed: int) -> DummyVecEnv:
    env = DummyVecEnv([lambda: gym.make(ENV_ID, duration=DURATION) for _ in range(num_envs)])
    env.seed(seed)
    return env


def test_steps_equal_dummy_vec_env() -> None:
    n, seed = 4, 11
    ours, ref = make_sb3_vec_env(ENV_ID, n, seed=seed, duration=DURATION), _dummy(n, seed)
    obs, ref_obs = ours.reset(), ref.reset()
    assert obs.dtype == ref_obs.dtype and np.array_equal(obs, ref_obs)
    assert ours.reset_infos[2]["scenario"] == ref.reset_infos[2]["scenario"]
    rng = np.random.default_rng(0)
    ends = {"terminated": 0, "truncated": 0}
    for _ in range(100):
        actions = rng.uniform(-1, 1, size=(n, 1)).astype(np.float32)
        actions[0] = 1.0  # env 0 runs into the stroke end (terminated after about 19 steps)
        obs, rew, dones, infos = ours.step(actions)
        ref_obs, ref_rew, ref_dones, ref_infos = ref.step(actions)
        assert np.array_equal(obs, ref_obs) and np.array_equal(dones, ref_dones)
        assert rew.dtype == ref_rew.dtype and np.array_equal(rew, ref_rew)
        for info, ref_info in zip(infos, ref_infos, strict=True):
            assert set(info) == set(ref_info)
            for key, value in ref_info.items():
                assert np.array_equal(info[key], value), key
        for i in np.flatnonzero(dones):
            ends["truncated" if infos[i]["TimeLimit.truncated"] else "terminated"] += 1
            assert ours.reset_infos[i]["scenario"] == ref.reset_infos[i]["scenario"]
    assert ends["terminated"] >= 4 and ends["truncated"] >= 9  # both kinds of episode end were compared


def test_contract_errors() -> None:
    next_step = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="autoreset_mode='same_step'"):
        SB3VecEnv(next_step)
    env = make_sb3_vec_env(ENV_ID, 3, seed=0, duration=DURATION)
    assert env.get_attr("render_mode") == [None] * 3 and env.get_attr("num_envs", indices=[1]) == [3]
    assert env.env_is_wrapped(gym.Wrapper) == [False] * 3
    with pytest.raises(ValueError, match="acts on the whole vector env"):
        env.set_attr("render_mode", None, indices=[0])
    env.set_options([{"scenario": None}, {}, {}])
    with pytest.raises(ValueError, match="options must be the same for all envs"):
        env.reset()


@pytest.mark.parametrize("algo", [PPO, SAC])
def test_trains_with_vecnormalize_vecmonitor_evalcallback(algo: type, tmp_path) -> None:
    n, steps = 4, int(round(DURATION * 1000))
    train = VecNormalize(VecMonitor(make_sb3_vec_env(ENV_ID, n, seed=0, duration=DURATION)))
    evaluation = VecNormalize(VecMonitor(make_sb3_vec_env(ENV_ID, 2, seed=100, duration=DURATION)), training=False)
    callback = EvalCallback(evaluation, n_eval_episodes=2, eval_freq=20, log_path=str(tmp_path), verbose=0)
    kwargs = {"n_steps": 16, "batch_size": 32, "n_epochs": 1} if algo is PPO else {"learning_starts": 40,
                                                                                   "batch_size": 32}
    model = algo("MlpPolicy", train, policy_kwargs={"net_arch": [16]}, seed=0, device="cpu", **kwargs)
    model.learn(20 * n * 4, callback=callback)
    # episodes last `steps` unless the stroke end cuts them; VecMonitor counted them through the autoresets
    assert len(model.ep_info_buffer) >= n and all(1 <= ep["l"] <= steps for ep in model.ep_info_buffer)
    lengths = np.asarray(callback.evaluations_length)
    assert lengths.shape == (4, 2) and lengths.min() >= 1 and lengths.max() <= steps
    assert np.array_equal(evaluation.obs_rms.mean, train.obs_rms.mean)  # EvalCallback synced the statistics
    assert train.obs_rms.count > 20 * n * 4


def test_env_without_native_vector_env_uses_sync_vector_env() -> None:
    ours = make_sb3_vec_env("Pendulum-v1", 2, seed=5, max_episode_steps=20)
    ref = DummyVecEnv([lambda: gym.make("Pendulum-v1", max_episode_steps=20) for _ in range(2)])
    ref.seed(5)
    assert np.array_equal(ours.reset(), ref.reset())
    rng = np.random.default_rng(0)
    for step in range(1, 46):
        actions = rng.uniform(-2, 2, size=(2, 1)).astype(np.float32)
        obs, rew, dones, infos = ours.step(actions)
        ref_obs, ref_rew, ref_dones, ref_infos = ref.step(actions)
        assert np.array_equal(obs, ref_obs) and np.array_equal(rew, ref_rew) and np.array_equal(dones, ref_dones)
        assert dones.all() == (step % 20 == 0)
        for i in np.flatnonzero(dones):
            assert infos[i]["TimeLimit.truncated"] and ref_infos[i]["TimeLimit.truncated"]
            assert np.array_equal(infos[i]["terminal_observation"], ref_infos[i]["terminal_observation"])
