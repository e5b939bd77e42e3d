"""`SB3VecEnv`: a Gymnasium `VectorEnv` (e.g. ehss-gym's native `EHSSVectorEnv`) as a Stable-Baselines3 `VecEnv`,
so that one batched step serves all envs, where `make_vec_env` would step N single envs one after the other.

SB3's contract is met as `DummyVecEnv` meets it for single envs: an env that ends is reset within the same step,
its last observation is in `infos[i]["terminal_observation"]`, `infos[i]["TimeLimit.truncated"]` says whether it
was cut by the time limit rather than terminated, rewards are float32, and `seed(s)` / `set_options(...)` apply
at the next `reset()` (env i gets seed s + i). The vector env must use `autoreset_mode="same_step"`, which gives
exactly these semantics (Gymnasium's default "next_step" spends one extra step per episode on the reset).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from ehss_gym import FAILURES, EHSSVectorEnv

_FINAL_KEYS = ("final_obs", "_final_obs", "final_info", "_final_info")


def split_info(info: dict[str, Any], num_envs: int) -> list[dict[str, Any]]:
    """Gymnasium's vector info (key -> array over envs, optional mask "_key", nested dicts) as one dict per env.

    Entries whose mask is False for an env are left out of its dict; 1-D numeric arrays become Python scalars,
    as the single env returns them.
    """
    out: list[dict[str, Any]] = [{} for _ in range(num_envs)]
    for key, value in info.items():
        if key.startswith("_"):
            continue
        if isinstance(value, dict):
            rows: Sequence[Any] = split_info(value, num_envs)
        elif isinstance(value, np.ndarray) and value.ndim == 1 and value.dtype != object:
            rows = value.tolist()
        else:
            rows = list(value)
        mask = info.get(f"_{key}")
        if mask is None:  # the common case, run for every key of every step: the cheapest loop measured
            for row, item in zip(out, rows, strict=True):
                row[key] = item
        else:
            for i in np.flatnonzero(mask):
                out[i][key] = rows[i]
    return out


class SB3VecEnv(VecEnv):
    """SB3 `VecEnv` over `vector_env`, a Gymnasium `VectorEnv` with `autoreset_mode="same_step"`.

    The vector env is one object, not N: `get_attr(name)` returns its attribute once per requested index, and
    `set_attr` / `env_method` act on it once and only for all envs together (a subset raises `ValueError`).
    `env_is_wrapped` is False for every env (there are no per-env Gymnasium wrappers). Options set with
    `set_options` must be the same for all envs (the vector env takes one `options` dict for the batch).
    Rendering: `get_images` returns the vector env's frames when its `render_mode` is "rgb_array".
    """

    def __init__(self, vector_env: VectorEnv) -> None:
        if not isinstance(vector_env, VectorEnv):
            raise TypeError(f"vector_env must be a gymnasium VectorEnv, got {type(vector_env).__name__}")
        mode = vector_env.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"vector_env must use autoreset_mode='same_step', got {mode!r}")
        self.venv = vector_env
        self._actions: np.ndarray | None = None
        # ehss-gym's native vector env keeps its info numeric (for array and tensor libraries), where its single env
        # also names the failure and, at reset, describes the episode: both added back, as DummyVecEnv has them
        self._ehss = vector_env.unwrapped if isinstance(vector_env.unwrapped, EHSSVectorEnv) else None
        super().__init__(vector_env.num_envs, vector_env.single_observation_space, vector_env.single_action_space)

    def reset(self) -> VecEnvObs:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = self._options[0] if self._options else {}
        if any(o != options for o in self._options):
            raise ValueError(f"options must be the same for all envs of a vector env, got {self._options!r}")
        obs, info = self.venv.reset(seed=seeds, options=options or None)
        self.reset_infos = split_info(info, self.num_envs)
        if self._ehss is not None:
            for i, reset_info in enumerate(self.reset_infos):
                reset_info.update(self._ehss.reset_info(i))
        self._reset_seeds()
        self._reset_options()
        return self._obs(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without a pending step_async(actions)")
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        dones = np.logical_or(terminated, truncated)
        current = split_info({k: v for k, v in info.items() if k not in _FINAL_KEYS}, self.num_envs)
        infos = current
        if dones.any():
            final_info = split_info(info["final_info"], self.num_envs)
            for i in np.flatnonzero(dones):
                self.reset_infos[i] = current[i]
                if self._ehss is not None:
                    current[i].update(self._ehss.reset_info(i))
                infos[i] = final_info[i]
                infos[i]["terminal_observation"] = self._obs(info["final_obs"][i])
        for i, info_i in enumerate(infos):
            info_i["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            if self._ehss is not None:
                info_i["failure"] = FAILURES[info_i["failure_code"]]
        return self._obs(obs), np.asarray(reward, dtype=np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._require_all(indices, f"set_attr({attr_name!r})")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        self._require_all(indices, f"env_method({method_name!r})")
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result] * self.num_envs

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None] * self.num_envs
        return list(self.venv.render())

    def _require_all(self, indices: VecEnvIndices, what: str) -> None:
        if sorted(self._get_indices(indices)) != list(range(self.num_envs)):
            raise ValueError(f"{what} acts on the whole vector env; indices {indices!r} select only some envs")

    def _obs(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs, dtype=self.observation_space.dtype)


def make_sb3_vec_env(env_id: str, num_envs: int, seed: int | None = None, **kwargs: Any) -> SB3VecEnv:
    """`num_envs` copies of the registered `env_id` as an `SB3VecEnv`, seeded with seed, seed + 1, ... at the
    first reset. Uses the id's native vector env when it has one (ehss-gym's ids do), Gymnasium's
    `SyncVectorEnv` otherwise; `kwargs` go to the env constructor (e.g. `duration=0.5`)."""
    spec = gym.spec(env_id)
    if spec.vector_entry_point is not None:
        venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                            autoreset_mode="same_step", **kwargs)
    else:
        venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync",
                            vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}, **kwargs)
    env = SB3VecEnv(venv)
    if seed is not None:
        env.seed(seed)
    return env
