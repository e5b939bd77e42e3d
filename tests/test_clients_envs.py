"""The envs under the tools users bring: copies (`copy.deepcopy`, pickle), Gymnasium's own vector envs and vector
wrappers, TorchRL. Each test runs the env through the tool beside a reference that needs no tool (the original
env, `SyncVectorEnv` of single envs, the env driven by hand) and asks for the same bits."""

from __future__ import annotations

import copy
import pickle
import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers import vector as vector_wrappers

import ehss_gym
from ehss_gym import EHSSEnv, EHSSVectorEnv, layout

DURATION = 0.03  # s: 30 steps at 1 kHz, so that episodes end often
MODES = ["next_step", "same_step", "disabled"]
#: the single env's info entries that are not numbers (the failure's name, the episode's description): the native
#: vector env's info leaves them out (`EHSSVectorEnv.reset_info`, `ehss_gym.FAILURES` give them)
DESCRIBED = ("failure", "params", "scenario")

COPIES = {
    "deepcopy": copy.deepcopy,
    "pickle": lambda env: pickle.loads(pickle.dumps(env)),
    "deepcopy of a pickled copy": lambda env: copy.deepcopy(pickle.loads(pickle.dumps(env))),
    "pickle of a deepcopy": lambda env: pickle.loads(pickle.dumps(copy.deepcopy(env))),
}


def _same(a, b) -> bool:
    """Whether a and b are the same bits: nested dicts (the same keys, in any order), tuples and lists, arrays
    (dtype, shape and bytes; object arrays entry by entry) and scalars (NaN equal to NaN)."""
    if isinstance(a, dict) or isinstance(b, dict):
        return isinstance(a, dict) and isinstance(b, dict) and set(a) == set(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)) or isinstance(b, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)) or (a.dtype, a.shape) != (b.dtype, b.shape):
            return False
        if a.dtype == object:
            return all(_same(x, y) for x, y in zip(a.ravel(), b.ravel(), strict=True))
        return a.tobytes() == b.tobytes()
    if isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b):
        return True
    return type(a) is type(b) and a == b


def _actions(steps: int, n: int | None = None, seed: int = 0) -> np.ndarray:
    """Random valve commands, some outside [-1, 1], with a stretch of full command that drives the cylinder into
    its stroke end (a terminated episode) besides the truncated ones."""
    shape = (steps, 1) if n is None else (steps, n, 1)
    actions = np.random.default_rng(seed).uniform(-1.2, 1.2, shape).astype(np.float32)
    actions[steps // 3: steps // 3 + 40, ..., 0] = 1.0
    return actions


def _run_single(env: gym.Env, actions: np.ndarray) -> list:
    """Everything `env` returns for `actions`, reset (without a seed) whenever an episode ends."""
    rows = []
    for a in actions:
        out = env.step(a)
        rows.append(out)
        if out[2] or out[3]:
            rows.append(env.reset())
    return rows


def _run_vector(env, actions: np.ndarray) -> list:
    """Everything the vector env `env` returns for `actions`; with autoreset "disabled" the envs that ended are
    reset (reset_mask) before the next step, as Gymnasium asks."""
    disabled = env.metadata["autoreset_mode"] == AutoresetMode.DISABLED
    rows = []
    for a in actions:
        out = env.step(a)
        rows.append(out)
        ended = np.logical_or(out[2], out[3])
        if disabled and ended.any():
            rows.append(env.reset(options={"reset_mask": ended}))
    return rows


def _count_ends(rows: list) -> tuple[int, int]:
    """(terminated, truncated) episode ends in the step outputs of `rows`."""
    steps = [row for row in rows if len(row) == 5]
    return int(sum(np.sum(row[2]) for row in steps)), int(sum(np.sum(row[3]) for row in steps))


# -- copies ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", ehss_gym.ENV_IDS)
def test_single_env_copies_continue_as_the_original(env_id):
    """gym.make's env (wrappers included) copied mid-episode by deepcopy, pickle and copies of copies: each copy
    gives the original's observations, rewards, flags and info for the same actions over a few hundred steps and
    several episodes (terminated and truncated), and `reset(seed)` then gives a fresh env's episode.
    (Before: pickle failed on the bound kernel, and a deep copy's reset returned the old state.)"""
    env = gym.make(env_id, duration=DURATION)
    env.reset(seed=3)
    actions = _actions(200)
    _run_single(env, actions[:12])  # mid-episode
    copies = {name: make(env) for name, make in COPIES.items()}
    copies["copy of a copy after steps"] = copy.deepcopy(copies["deepcopy"])
    expected = _run_single(env, actions[12:])
    assert all(n >= 2 for n in _count_ends(expected))
    for name, clone in copies.items():
        assert type(clone) is type(env) and clone.unwrapped is not env.unwrapped
        assert _same(_run_single(clone, actions[12:]), expected), name
    fresh = gym.make(env_id, duration=DURATION)
    expected = [fresh.reset(seed=0), *_run_single(fresh, actions[:50])]
    for name, clone in copies.items():
        assert _same([clone.reset(seed=0), *_run_single(clone, actions[:50])], expected), name


def test_single_env_copy_keeps_its_kernel_bound_to_its_own_arrays():
    """The copy's reset reports its own new state, not the original's: the views of its buffer are its own."""
    env = EHSSEnv(duration=DURATION)
    env.reset(seed=1)
    for _ in range(10):
        env.step(np.ones(1, dtype=np.float32))
    clone = copy.deepcopy(env)
    obs, info = clone.reset(seed=2)
    fresh_obs, fresh_info = EHSSEnv(duration=DURATION).reset(seed=2)
    assert info["t"] == 0.0 and _same((obs, info), (fresh_obs, fresh_info))
    assert env.unwrapped._batch.buf[layout.Out.t, 0] == pytest.approx(0.010)  # the original is where it was


@pytest.mark.parametrize("mode", MODES)
def test_vector_env_copies_continue_as_the_original(mode):
    """EHSSVectorEnv copied mid-episode in each autoreset mode: every copy gives the original's outputs (info
    included) for the same actions, across autoresets, and `reset(seed)` gives a fresh env's episodes.
    (Before: a copy's views of the kernel buffer became arrays of their own, so it ignored its actions and never
    reset.)"""
    n = 3
    env = EHSSVectorEnv(n, autoreset_mode=mode, duration=DURATION, params=ehss_gym.DEFAULT_SENSOR_NOISE)
    env.reset(seed=5)
    actions = _actions(200, n)
    _run_vector(env, actions[:17])
    copies = {name: make(env) for name, make in COPIES.items()}
    expected = _run_vector(env, actions[17:])
    assert all(k >= 2 for k in _count_ends(expected))
    for name, clone in copies.items():
        assert clone._batch.buf.flags.f_contiguous and np.shares_memory(clone._batch.act, clone._batch.buf)
        assert _same(_run_vector(clone, actions[17:]), expected), name
    fresh = EHSSVectorEnv(n, autoreset_mode=mode, duration=DURATION, params=ehss_gym.DEFAULT_SENSOR_NOISE)
    expected = [fresh.reset(seed=0), *_run_vector(fresh, actions[:60])]
    for name, clone in copies.items():
        assert _same([clone.reset(seed=0), *_run_vector(clone, actions[:60])], expected), name
    # copies of a copy that has run on
    again = COPIES["pickle"](copies["deepcopy"])
    assert _same(_run_vector(again, actions[60:120]), _run_vector(copies["deepcopy"], actions[60:120]))


def test_vector_env_copy_obeys_its_actions_and_resets():
    """The issue's symptoms, directly: a copy moves with its actions (+1 and -1 apart) and autoresets."""
    env = EHSSVectorEnv(2, duration=0.01, trajectory="normal", force="none", randomize=False)
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(10):
        _, _, _, truncated, info = clone.step(np.array([[1.0], [-1.0]]))
    assert truncated.all() and info["x"][0] > 0 > info["x"][1]
    _, _, _, truncated, info = clone.step(np.zeros((2, 1)))
    assert not truncated.any() and info["t"].tolist() == [0.0, 0.0]
    assert clone.reset(seed=0)[1]["t"].tolist() == [0.0, 0.0]


@pytest.mark.parametrize("env_id", ehss_gym.ENV_IDS)
def test_make_vec_copies_continue_as_the_original(env_id):
    """gym.make_vec's native vector env of every registered plant id, deep-copied and pickled mid-episode."""
    env = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", autoreset_mode="same_step",
                       duration=DURATION)
    env.reset(seed=7)
    actions = _actions(120, 2, seed=1)
    _run_vector(env, actions[:9])
    copies = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    expected = _run_vector(env, actions[9:])
    for clone in copies:
        assert _same(_run_vector(clone, actions[9:]), expected)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # the simulator's uint64 noise hash
def test_cuda_env_copies_continue_as_the_original():
    """`ehss_gym.cuda.CudaVectorEnv` (on numba's CUDA simulator without a GPU, tests/conftest.py): deepcopy and
    pickle mid-episode continue as the original, across an autoreset. (Before: copying failed on the CUDA
    module it holds.)"""
    cuda = pytest.importorskip("ehss_gym.cuda")
    try:
        env = cuda.CudaVectorEnv(2, duration=0.005)
    except ImportError as exc:  # numba-cuda missing
        pytest.skip(str(exc))
    env.reset(seed=1)
    actions = _actions(12, 2)[:, :, 0].astype(np.float64)
    for k in range(3):
        env.step(actions[k])
    copies = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    for k in range(3, 12):
        expected = [a.copy_to_host() for a in env.step(actions[k])]
        for clone in copies:
            assert _same([a.copy_to_host() for a in clone.step(actions[k])], expected), k
    fresh = cuda.CudaVectorEnv(2, duration=0.005)
    assert _same(copies[0].reset(seed=4).copy_to_host(), fresh.reset(seed=4).copy_to_host())


# -- info beside Gymnasium's own vector env -------------------------------------------------------------------------


def _env_entries(info: dict, i: int) -> dict:
    """Env i's entries of a vector info (what its mask gives it), nested dicts included."""
    out = {}
    for key, value in info.items():
        if key.startswith("_") or not info[f"_{key}"][i]:
            continue
        out[key] = _env_entries(value, i) if isinstance(value, dict) else value[i]
    return out


def _check_masks(info: dict, n: int) -> None:
    """Every entry is an array over the n envs (or a dict of such) with a boolean mask "_<key>" of shape (n,)."""
    for key, value in info.items():
        if key.startswith("_"):
            assert key[1:] in info, f"mask {key} without its entry"
            continue
        mask = info.get(f"_{key}")
        assert isinstance(mask, np.ndarray) and mask.dtype == bool and mask.shape == (n,), key
        if isinstance(value, dict):
            _check_masks(value, n)
        else:
            assert isinstance(value, np.ndarray) and value.shape[:1] == (n,), key


def _compare_masked(ours: dict, theirs: dict, mask: np.ndarray | None = None) -> None:
    """`ours` and `theirs` (vector infos) have the same keys, masks, and values where masked in (an entry's mask
    is its "_<key>", else its dict's)."""
    assert set(ours) == set(theirs)
    for key, value in ours.items():
        if key.startswith("_"):
            assert value.tolist() == theirs[key].tolist(), key
            continue
        where = ours.get(f"_{key}", mask)
        if isinstance(value, dict):
            _compare_masked(value, theirs[key], where)
        elif value.dtype == object:
            assert all(_same(value[i], theirs[key][i]) for i in np.flatnonzero(where)), key
        else:
            assert value.dtype == theirs[key].dtype and value[where].tobytes() == theirs[key][where].tobytes(), key


def _strip_described(info):
    """An info (a dict, or DictInfoToList's list of dicts) without the single env's `DESCRIBED` entries."""
    if isinstance(info, list):
        return [_strip_described(entry) for entry in info]
    if isinstance(info, dict):
        return {k: _strip_described(v) for k, v in info.items() if k.lstrip("_") not in DESCRIBED}
    return info


def _compare_info(native_env: EHSSVectorEnv, ours: dict, theirs: dict, n: int) -> None:
    """`ours` (the native vector env's info) against `theirs` (SyncVectorEnv's of single envs): every entry with
    its mask, the same keys and masks but the single env's `DESCRIBED` entries, the same values where masked in;
    those entries from the native env's failure codes (final_info's too) and `reset_info`."""
    _check_masks(ours, n)
    _check_masks(theirs, n)
    _compare_masked(ours, _strip_described(theirs))
    for level, theirs_level in ((ours, theirs), (ours.get("final_info"), theirs.get("final_info"))):
        for i in range(n) if level is not None else ():
            described = {k: v for k, v in _env_entries(theirs_level, i).items() if k in DESCRIBED}
            if "failure" in described:
                assert described["failure"] == ehss_gym.FAILURES[level["failure_code"][i]]
            if "scenario" in described:
                assert _plain(described["scenario"]) == native_env.reset_info(i)["scenario"]
                assert _plain(described["params"]) == native_env.reset_info(i)["params"]


def _plain(value):
    """Env i's entries as SyncVectorEnv's arrays hand them back, with numpy's scalars as Python's."""
    if isinstance(value, dict):
        return {key: _plain(v) for key, v in value.items()}
    return value.item() if isinstance(value, np.generic) else value


@pytest.mark.parametrize("mode", MODES)
def test_vector_info_has_sync_vector_envs_keys_and_masks(mode):
    """The native vector env's info against `gym.make_vec(..., vectorization_mode="sync")` of single envs over the
    same episodes: every entry an array with its boolean mask, the same keys and masks (final_obs / final_info in
    the same step included) and the same values, except the single env's failure name and episode description
    (`DESCRIBED`), which are numbers or the env's instead. (Before: no masks, a stray "_final_obs" in final_info,
    "scenario" but not "params" at an autoreset, no "disabled" mode.)"""
    n, env_id = 3, "ehss_gym/EHSS-v0"
    native = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode,
                          duration=DURATION)
    sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", duration=DURATION,
                        vector_kwargs={"autoreset_mode": AutoresetMode[mode.upper()]})
    assert native.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"] == native.autoreset_mode
    (obs_n, info_n), (obs_s, info_s) = native.reset(seed=4), sync.reset(seed=4)
    assert obs_n.tobytes() == obs_s.tobytes()
    _compare_info(native.unwrapped, info_n, info_s, n)
    actions = _actions(100, n)
    actions[:, 0] = 1.0  # env 0 runs into the stroke end again and again
    ends = np.zeros(2, dtype=int)
    for a in actions:
        out_n, out_s = native.step(a), sync.step(a)
        for ours, theirs in zip(out_n[:4], out_s[:4], strict=True):
            assert ours.tobytes() == theirs.tobytes()
        _compare_info(native.unwrapped, out_n[4], out_s[4], n)
        ended = out_n[2] | out_n[3]
        ends += out_n[2].sum(), out_n[3].sum()
        assert ("final_info" in out_n[4]) == (mode == "same_step" and ended.any())
        if mode == "disabled" and ended.any():
            (obs_n, info_n), (obs_s, info_s) = (env.reset(options={"reset_mask": ended}) for env in (native, sync))
            assert obs_n.tobytes() == obs_s.tobytes()
            _compare_info(native.unwrapped, info_n, info_s, n)
    assert ends[0] >= 4 and ends[1] >= 2


def test_disabled_autoreset_refuses_to_step_an_ended_env():
    env = EHSSVectorEnv(2, autoreset_mode="disabled", duration=0.002)
    env.reset(seed=0)
    env.step(np.zeros((2, 1)))
    _, _, _, truncated, _ = env.step(np.zeros((2, 1)))
    assert truncated.all()
    with pytest.raises(ValueError, match=r"env\(s\) \[0, 1\] ended and autoreset_mode is 'disabled'"):
        env.step(np.zeros((2, 1)))
    env.reset(options={"reset_mask": np.array([True, False])})
    with pytest.raises(ValueError, match=r"env\(s\) \[1\] ended"):
        env.step(np.zeros((2, 1)))
    env.reset(options={"reset_mask": np.array([False, True])})
    assert env.step(np.zeros((2, 1)))[4]["t"].tolist() == [0.001, 0.001]


# -- Gymnasium's vector wrappers ------------------------------------------------------------------------------------

WRAPPERS = {
    "NormalizeObservation": vector_wrappers.NormalizeObservation,
    "FlattenObservation": vector_wrappers.FlattenObservation,
    "DtypeObservation": lambda env: vector_wrappers.DtypeObservation(env, np.float64),
    "RescaleObservation": lambda env: vector_wrappers.RescaleObservation(env, -1.0, 1.0),
    "TransformObservation": lambda env: vector_wrappers.TransformObservation(env, lambda obs: 2.0 * obs),
    "NormalizeReward": vector_wrappers.NormalizeReward,
    "ClipReward": lambda env: vector_wrappers.ClipReward(env, 0.2, 0.8),
    "ClipAction": vector_wrappers.ClipAction,
    "RescaleAction": lambda env: vector_wrappers.RescaleAction(env, -2.0, 2.0),
    "RecordEpisodeStatistics": vector_wrappers.RecordEpisodeStatistics,
    "DictInfoToList": vector_wrappers.DictInfoToList,
}


@pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")  # Gymnasium's Box checks of
@pytest.mark.filterwarnings("ignore:.*precision lowered by casting:UserWarning")  # its wrappers' spaces
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("wrapper", list(WRAPPERS))
def test_gymnasium_vector_wrappers_over_the_plant_vector_env(wrapper, mode):
    """Each of Gymnasium's vector wrappers over the native plant vector env does what it does over SyncVectorEnv of
    single envs: the same observations, rewards, flags and info (but `DESCRIBED`) over episodes with
    autoresets, or the same refusal where Gymnasium refuses the autoreset mode (its observation wrappers take
    next_step and disabled only, NormalizeObservation next_step only)."""
    n, env_id = 2, "ehss_gym/EHSS-v0"
    native = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode,
                          duration=DURATION)
    sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", duration=DURATION,
                        vector_kwargs={"autoreset_mode": AutoresetMode[mode.upper()]})
    try:
        theirs = WRAPPERS[wrapper](sync)
    except ValueError as refusal:
        with pytest.raises(ValueError, match=f"^{re.escape(str(refusal))}$"):
            WRAPPERS[wrapper](native)
        assert mode != "next_step"
        return
    ours = WRAPPERS[wrapper](native)
    assert ours.observation_space == theirs.observation_space and ours.action_space == theirs.action_space
    (obs_n, info_n), (obs_s, info_s) = ours.reset(seed=2), theirs.reset(seed=2)
    assert _same(obs_n, obs_s)
    # SyncVectorEnv.reset pops "reset_mask" from the options it is handed, so that RecordEpisodeStatistics over it
    # takes a partial reset for a full one and restarts every env's statistics (Gymnasium 1.4); the native env
    # leaves the options alone, and the wrapper's statistics are then each episode's own: checked against sums
    partial_reset_quirk = wrapper == "RecordEpisodeStatistics" and mode == "disabled"
    returns = np.zeros(n)
    actions = 1.5 * _actions(80, n)
    for a in actions:
        out_n, out_s = ours.step(a), theirs.step(a)
        assert _same(list(out_n[:4]), list(out_s[:4]))
        info_n, info_s = out_n[4], _strip_described(out_s[4])
        for info in (info_n, info_s):  # RecordEpisodeStatistics' wall time
            if isinstance(info, dict) and "episode" in info:
                del info["episode"]["t"]
        if partial_reset_quirk:
            returns += out_n[1]
            if "episode" in info_n:
                done = info_n["_episode"]
                assert info_n["episode"]["r"][done].tobytes() == returns[done].tobytes()
            for info in (info_n, info_s):
                info.pop("episode", None), info.pop("_episode", None)
        if isinstance(info_n, dict):
            _compare_masked(info_n, info_s)
        else:  # DictInfoToList: env i's entries, by the masks
            assert _same(info_n, info_s), wrapper
        ended = np.logical_or(out_n[2], out_n[3])
        if mode == "disabled" and ended.any():
            assert _same(ours.reset(options={"reset_mask": ended})[0], theirs.reset(options={"reset_mask": ended})[0])
            returns[ended] = 0.0


# -- TorchRL --------------------------------------------------------------------------------------------------------


def _torchrl():
    return pytest.importorskip("torchrl", reason="TorchRL is not installed (pip install torchrl)")


@pytest.mark.parametrize("mode", ["same_step", "disabled"])
def test_torchrl_gym_wrapper_over_the_native_vector_env(mode):
    """TorchRL's batched path: `GymWrapper(EHSSVectorEnv(...))` passes `check_env_specs`, and a rollout across
    episode ends holds exactly what the env gives for the same actions, driven by hand (the next observation of an
    ending step is the episode's last, from final_obs; the info entries are TorchRL's). TorchRL takes the
    autoreset modes same_step and disabled (which it prefers). (Before: no `autoreset_mode` attribute, object
    arrays of scenario dicts, None entries and failure strings in the info.)"""
    _torchrl()
    import torch
    from torchrl.envs import GymWrapper
    from torchrl.envs.utils import check_env_specs

    n, steps = 3, 130
    venv = EHSSVectorEnv(n, autoreset_mode=mode, duration=0.04, params=ehss_gym.DEFAULT_SENSOR_NOISE)
    env = GymWrapper(venv)
    check_env_specs(env)
    replay = copy.deepcopy(venv)  # where the rollout starts from
    generator = torch.Generator().manual_seed(0)

    def policy(td):  # env 0 runs into its stroke end (after about 19 steps), the others to the end of their episodes
        action = torch.rand((n, 1), generator=generator) * 2.0 - 1.0
        action[0] = 1.0
        return td.set("action", action)

    td = env.rollout(steps, policy, break_when_any_done=False)
    assert td.batch_size == (n, steps)
    assert int(td["next", "terminated"][0].sum()) >= 4 and int(td["next", "truncated"][1:].sum()) >= 4
    obs, info = replay.reset()
    for k in range(steps):
        assert np.array_equal(td["observation"][:, k].numpy(), obs), k
        obs, reward, terminated, truncated, info = replay.step(td["action"][:, k].numpy())
        ended = terminated | truncated
        last = obs.copy()
        if mode == "same_step":
            for i in np.flatnonzero(ended):
                last[i] = info["final_obs"][i]
            final_info = info.get("final_info", info)
            # (an entry that no env has is left out: failure_code when every env has just been reset)
            final = {key: np.where(ended, final_info[key], info.get(key, 0)) for key in ("t", "x", "failure_code")}
            for key, value in final.items():
                assert np.array_equal(td["next", key][:, k].numpy(), value), (key, k)
            if ended.all():  # TorchRL resets every env itself then (VecGymEnvTransform), else it keeps ours
                obs = replay.reset()[0]
        elif ended.any():
            obs = replay.reset(options={"reset_mask": ended})[0]
        assert np.array_equal(td["next", "observation"][:, k].numpy(), last), k
        assert np.array_equal(td["next", "reward"][:, k, 0].numpy(), reward.astype(np.float32))
        assert np.array_equal(td["next", "terminated"][:, k, 0].numpy(), terminated)
        assert np.array_equal(td["next", "truncated"][:, k, 0].numpy(), truncated)


def test_torchrl_refuses_next_step_autoreset_as_it_does_for_gymnasiums_own_envs():
    _torchrl()
    from torchrl.envs import GymWrapper

    for venv in (EHSSVectorEnv(2), gym.make_vec("ehss_gym/EHSS-v0", num_envs=2, vectorization_mode="sync")):
        with pytest.raises(RuntimeError, match="auto-reset mode must be one of SAME_STEP or DISABLED"):
            GymWrapper(venv)


def test_torchrl_gym_env_over_the_single_env():
    """TorchRL's single-env path: `GymEnv(id)` passes `check_env_specs` and rolls out across episode ends."""
    _torchrl()
    import torch
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv("ehss_gym/EHSS-v0", duration=0.02)
    check_env_specs(env)
    torch.manual_seed(0)
    td = env.rollout(70, break_when_any_done=False)
    assert td.batch_size == (70,) and int(td["next", "done"].sum()) >= 3
    space = gym.make("ehss_gym/EHSS-v0").observation_space
    assert all(space.contains(o) for o in td["next", "observation"].numpy())


def test_the_readme_lines_for_gymnasiums_vector_wrappers_and_torchrl_run_as_written():
    """docs/libraries.md's python block for Gymnasium's vector wrappers and TorchRL, run as it stands there, then
    stepped."""
    _torchrl()
    import re
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    section = (root / "docs" / "libraries.md").read_text()  # the README's section points there
    block = next(b for b in re.findall(r"```python\n(.*?)```", section, re.S) if "GymWrapper" in b)
    script = "\n".join(line[2:] if line.startswith("  ") else line for line in block.splitlines()) + (
        "\nobs, _ = vec.reset(seed=0)\nobs, *_ = vec.step(vec.action_space.sample())\n"
        "print(obs.shape, batched.rollout(3).batch_size, single.rollout(3).batch_size)\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=root, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split("(", 1)[1].startswith("4, ") and "torch.Size([4, 3])" in out.stdout
