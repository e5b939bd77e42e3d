"""What a user's tools expect of every registered id: `render_mode` in `gym.make` and `gym.make_vec` (every
vectorisation mode), pictures fast enough to record a video that plays in real time without matplotlib, and the task
vector envs in both autoreset modes, so that Gymnasium's vector wrappers take them (next-step, the default) while
training keeps same-step."""

from __future__ import annotations

import os
import subprocess
import sys
import time
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.vector import (
    ClipReward,
    FlattenObservation,
    NormalizeObservation,
    NormalizeReward,
    RecordEpisodeStatistics,
    RescaleAction,
)

import ehss_gym
from agents.tasks.gain_schedule import GainScheduleEnv, GainScheduleVectorEnv
from agents.tasks.residual import ResidualEnv, ResidualVectorEnv
from ehss_gym.render import FRAME_HEIGHT, FRAME_WIDTH, REFRESH_HZ

TASK_IDS = [ehss_gym.RESIDUAL_ENV_ID, ehss_gym.GAIN_SCHEDULE_ENV_ID]
ALL_IDS = ehss_gym.ENV_IDS + TASK_IDS
MODES = ["vector_entry_point", "sync", "async"]
#: short episodes (and for the tasks a decision rate) per id, so that a few steps cross episode ends
SHORT = {ehss_gym.RESIDUAL_ENV_ID: {"duration": 0.04, "residual": {"decision_rate": 250}},
         ehss_gym.GAIN_SCHEDULE_ENV_ID: {"duration": 0.04, "gains": {"decision_rate": 250}}}
VECTOR_ENVS = {ehss_gym.RESIDUAL_ENV_ID: ResidualVectorEnv, ehss_gym.GAIN_SCHEDULE_ENV_ID: GainScheduleVectorEnv}


def short(env_id: str) -> dict:
    return SHORT.get(env_id, {"duration": 0.04})


def _frame_ok(frame) -> bool:
    return (isinstance(frame, np.ndarray) and frame.dtype == np.uint8 and frame.shape == (FRAME_HEIGHT, FRAME_WIDTH, 3)
            and frame.std() > 0)


# ---------------------------------------------------------------------------------------------------- render_mode

@pytest.mark.parametrize("env_id", ALL_IDS)
def test_make_takes_render_mode_on_every_id(env_id):
    """`render_mode=None` (what many scripts pass) and "rgb_array" on every registered id; the task ids render the
    plant's picture, at their decision rate."""
    env = gym.make(env_id, render_mode=None, **short(env_id))
    env.reset(seed=0)
    env.step(env.action_space.sample())
    assert env.render_mode is None
    env = gym.make(env_id, render_mode="rgb_array", **short(env_id))
    assert "rgb_array" in env.metadata["render_modes"]
    steps_per_s = env.unwrapped.config.control_rate / getattr(env.unwrapped, "hold", 1)
    assert env.metadata["render_fps"] == steps_per_s
    env.reset(seed=0)
    for _ in range(3):
        env.step(env.action_space.sample())
    assert _frame_ok(env.render())


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_task_env_checkers_are_clean_when_rendering(env_id):
    env = gym.make(env_id, render_mode="rgb_array", **short(env_id))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("env_id", ALL_IDS)
def test_make_vec_takes_render_mode_in_every_vectorisation_mode(env_id, mode):
    """One frame per env from `render()`, "rgb_array" in the vector env's render modes; `render_mode=None` too."""
    env = gym.make_vec(env_id, num_envs=2, vectorization_mode=mode, render_mode=None, **short(env_id))
    env.close()
    env = gym.make_vec(env_id, num_envs=2, vectorization_mode=mode, render_mode="rgb_array", **short(env_id))
    try:
        assert env.render_mode == "rgb_array" and "rgb_array" in env.metadata["render_modes"]
        env.reset(seed=1)
        for _ in range(3):
            env.step(env.action_space.sample())
        frames = env.render()
        assert len(frames) == 2 and all(_frame_ok(f) for f in frames)
    finally:
        env.close()


def test_task_env_renders_the_plant_picture():
    """A residual of 0 on no base sends the plant 0 V, as a plant env stepped with zeros: the same picture."""
    task = gym.make(ehss_gym.RESIDUAL_ENV_ID, render_mode="rgb_array", residual={"base": "none"}, duration=0.3)
    plant = gym.make("ehss_gym/EHSS-v0", render_mode="rgb_array", duration=0.3)
    task.reset(seed=7)
    plant.reset(seed=7)
    for _ in range(123):
        task.step(np.zeros(1, dtype=np.float32))
        plant.step(np.zeros(1, dtype=np.float32))
    np.testing.assert_array_equal(task.render(), plant.render())


# ---------------------------------------------------------------------------------------------- speed and video

def test_an_episode_renders_in_well_under_a_second_a_frame_per_step():
    """RecordVideo's way: render() after every step of a 5 s episode at 1 kHz (matplotlib took 0.2 s a frame, 20
    minutes an episode); REFRESH_HZ distinct frames per simulated second, each an exact picture of its step."""
    env = gym.make("ehss_gym/EHSS-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frames = [env.render()]
    start = time.perf_counter()
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        frames.append(env.render())
        done = terminated or truncated
    elapsed = time.perf_counter() - start
    assert len(frames) == 5001 and elapsed < 15.0, elapsed  # ~1 s with the stepping, on a loaded machine
    distinct = [k for k in range(len(frames)) if k == 0 or frames[k] is not frames[k - 1]]
    assert len(distinct) == 5 * REFRESH_HZ + 1 and distinct[:3] == [0, 20, 40]
    assert env.metadata["render_fps"] == 1000  # one frame per step plays in real time


def test_rendering_needs_no_matplotlib():
    """The core env renders with numpy alone: matplotlib (the "plot" extra) made unimportable."""
    code = ("import sys; sys.modules['matplotlib'] = None\n"
            "import gymnasium as gym, numpy as np, ehss_gym\n"
            "env = gym.make('ehss_gym/EHSS-Paper-Fast-v0', render_mode='rgb_array')\n"
            "env.reset(seed=0)\n"
            "[env.step(np.zeros(1, dtype=np.float32)) for _ in range(50)]\n"
            "f = env.render()\n"
            "assert f.dtype == np.uint8 and f.ndim == 3 and f.std() > 0\n"
            "assert 'matplotlib.pyplot' not in sys.modules\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                            env={**os.environ, "MPLBACKEND": "Agg"})
    assert result.returncode == 0, result.stderr[-2000:]


def test_record_video_of_an_episode_plays_in_real_time(tmp_path):
    """Gymnasium's RecordVideo over a 0.5 s episode writes a 0.5 s video (one frame per 1 ms step) in seconds."""
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(gym.make("ehss_gym/EHSS-v0", render_mode="rgb_array", duration=0.5), str(tmp_path / "video"),
                      episode_trigger=lambda episode: episode == 0, disable_logger=True)
    start = time.perf_counter()
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        done = terminated or truncated
    env.close()
    elapsed = time.perf_counter() - start
    (video,) = (tmp_path / "video").glob("*.mp4")
    assert elapsed < 60.0, elapsed
    import imageio_ffmpeg

    n_frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(video))
    assert n_frames in (501, 502) and seconds == pytest.approx(0.5, abs=0.005)  # moviepy may repeat the last


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_the_frame_after_an_episode_s_last_step_shows_that_episode(env_id):
    """The single task env's vector env restarts at once (same-step); the frame after the last step is the ended
    episode's, then reset() shows the new one's start."""
    env = gym.make(env_id, render_mode="rgb_array", **short(env_id))
    env.reset(seed=2)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        done = terminated or truncated
    last = env.render()
    trace = env.unwrapped.vector.plant.render_trace
    np.testing.assert_array_equal(last, trace.frame(0, previous=True))
    assert trace.count[0] == 1 and not np.array_equal(last, trace.frame(0))  # the plant already runs the next
    env.reset(seed=3)
    assert env.render() is trace.frame(0)


# -------------------------------------------------------------------------------------------------- autoreset

def test_make_vec_defaults_to_next_step_while_training_asks_for_same_step():
    from agents.sb3.vecenv import make_sb3_vec_env

    for env_id in TASK_IDS:
        venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", duration=0.2)
        assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        assert make_sb3_vec_env(env_id, 2, duration=0.2).venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    for single in (ResidualEnv(duration=0.2), GainScheduleEnv(duration=0.2)):
        assert single.vector.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    with pytest.raises(ValueError, match="autoreset_mode must be one of \\['next_step', 'same_step'\\], got 'later'"):
        ResidualVectorEnv(1, autoreset_mode="later")
    with pytest.raises(ValueError, match="got <AutoresetMode.DISABLED"):
        GainScheduleVectorEnv(1, autoreset_mode=AutoresetMode.DISABLED)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("env_id", TASK_IDS)
def test_gymnasium_vector_wrappers_take_the_task_ids(env_id, mode):
    """NormalizeObservation, FlattenObservation (which refuse same-step), RescaleAction, ClipReward,
    NormalizeReward and RecordEpisodeStatistics over both task ids, across episode ends."""
    env = gym.make_vec(env_id, num_envs=2, vectorization_mode=mode, **short(env_id))
    env = RecordEpisodeStatistics(NormalizeReward(ClipReward(RescaleAction(
        FlattenObservation(NormalizeObservation(env)), -2.0, 2.0), -10.0, 10.0)))
    try:
        obs, _ = env.reset(seed=0)
        episodes = 0
        for _ in range(25):  # episodes of 10 decisions
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            assert obs.shape == env.observation_space.shape and np.isfinite(obs).all() and np.isfinite(reward).all()
            if "episode" in info:
                episodes += int(info["_episode"].sum())
                assert (info["episode"]["l"][info["_episode"]] == 10).all()
        assert episodes == 4
    finally:
        env.close()


def _policy(env):
    """A deterministic policy of the observation, so that equal episodes get equal actions."""
    w = np.random.default_rng(0).normal(size=(env.single_observation_space.shape[0], env.single_action_space.shape[0]))
    return lambda obs: np.tanh(obs.astype(np.float64) @ w)


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_next_step_follows_gymnasium_s_convention(env_id):
    """The ending step returns the last observation (no final_obs); the next returns the new episode's first,
    reward 0, the flags cleared, whatever the action; the step info masks the reset envs' step entries."""
    env = VECTOR_ENVS[env_id](2, autoreset_mode="next_step", task="ehss_gym/EHSS-v0", render_mode="rgb_array",
                              **short(env_id))
    twin = VECTOR_ENVS[env_id](2, autoreset_mode="next_step", task="ehss_gym/EHSS-v0", **short(env_id))
    for e in (env, twin):
        e.reset(seed=4)
    zero = np.zeros((2,) + env.single_action_space.shape)
    for _ in range(9):
        for e in (env, twin):
            e.step(zero)
    obs, reward, terminated, truncated, info = env.step(zero)
    twin.step(zero)
    assert truncated.all() and not terminated.any() and "final_obs" not in info and "final_info" not in info
    assert info["t"] == pytest.approx([0.04, 0.04]) and info["_failure_code"].all()
    assert env.single_observation_space.contains(obs[0]) and (reward != 0).all()
    trace = env.plant.render_trace  # the plant has restarted already: the frames show the episodes that ended
    assert trace.count[0] == 1 and env.render()[0] is trace.frame(0, previous=True)
    restart = env.step(zero)
    other = twin.step(np.ones_like(zero))  # the actions of a restart step are ignored
    for a, b in zip(restart[:4], other[:4], strict=True):
        np.testing.assert_array_equal(a, b)
    obs, reward, terminated, truncated, info = restart
    assert (reward == 0).all() and not terminated.any() and not truncated.any()
    assert (info["t"] == 0).all() and not info["_failure_code"].any() and info["_t"].all()
    assert trace.count[0] == 1 and env.render()[0] is trace.frame(0)  # the new episode's start
    assert not np.array_equal(obs, env.step(zero)[0])  # the next step moves on


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_next_step_runs_the_episodes_of_same_step(env_id):
    """Episodes that end at a decision's end (truncation): next-step mode runs same-step's episodes bit for bit,
    one restart step later each; same-step's ending step returns the next episode's first observation."""
    runs = {}
    for mode in ("same_step", "next_step"):
        env = VECTOR_ENVS[env_id](2, autoreset_mode=mode, task="ehss_gym/EHSS-Realistic-v0", **short(env_id))
        policy = _policy(env)
        obs, _ = env.reset(seed=11)
        episodes = [[[obs[i]], []] for i in range(2)]
        done = []
        restarting = np.zeros(2, dtype=bool)
        for _ in range(32):
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            ended = terminated | truncated
            for i in range(2):
                if mode == "same_step" and ended[i]:
                    episodes[i][0].append(info["final_obs"][i])
                    episodes[i][1].append(reward[i])
                    done.append(episodes[i])
                    episodes[i] = [[obs[i]], []]
                elif restarting[i]:
                    assert reward[i] == 0 and not ended[i]
                    episodes[i] = [[obs[i]], []]
                else:
                    episodes[i][0].append(obs[i])
                    episodes[i][1].append(reward[i])
                    if ended[i]:
                        done.append(episodes[i])
            restarting = ended if mode == "next_step" else restarting
        runs[mode] = done
    same, nxt = runs["same_step"], runs["next_step"]
    assert len(same) == len(nxt) == 6  # 3 episodes per env in 30 steps, or in 32 with a restart step each
    for a, b in zip(same, nxt, strict=True):
        assert len(a[0]) == len(b[0]) == 11
        np.testing.assert_array_equal(np.array(a[0]), np.array(b[0]))
        np.testing.assert_array_equal(np.array(a[1]), np.array(b[1]))


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_next_step_restarts_a_failed_env_from_the_plant_s_reset_state(env_id):
    """An episode that fails inside a decision: the restart step's observation is the one `reset()` gives on the
    scenario the plant drew (same-step has the base drive the rest of the decision instead)."""
    kw = ({"residual": {"base": "none", "scale": 1.0, "decision_rate": 250}} if env_id == ehss_gym.RESIDUAL_ENV_ID
          else {"gains": {"decision_rate": 250}, "params": {"x_stroke": 1e-4}})
    env = VECTOR_ENVS[env_id](2, autoreset_mode="next_step", task="ehss_gym/EHSS-v0", duration=0.4, **kw)
    env.reset(seed=0)
    action = np.ones((2,) + env.single_action_space.shape)
    for _ in range(100):
        obs, _, terminated, truncated, info = env.step(action)
        if terminated.any():
            break
    assert terminated.any() and (info["failure_code"][terminated] == 1).all()
    assert not np.isclose(info["t"][terminated] * 250, np.round(info["t"][terminated] * 250)).all()  # mid-decision
    i = int(np.flatnonzero(terminated)[0])
    restart, _, _, _, info = env.step(action)
    assert info["t"][i] == 0.0
    fresh = VECTOR_ENVS[env_id](1, autoreset_mode="next_step", task="ehss_gym/EHSS-v0", duration=0.4, **kw)
    first, _ = fresh.reset(options={"scenario": env.plant.scenarios[i]})
    np.testing.assert_array_equal(restart[i], first[0])
