"""Drive any policy with an SB3-style `predict` through one episode of a single env and record it."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

#: info keys recorded at every sample, under the same names (units of the env's info: s, m, V)
INFO_RECORDED = ("t", "x", "x_ref", "error", "u")


def rollout(env: gym.Env, policy: Any, seed: int | None = None, options: dict[str, Any] | None = None,
            record: Sequence[str] = (), max_steps: int | None = None) -> dict[str, np.ndarray]:
    """Run one episode of `env` (a single env, possibly wrapped) under `policy` and return its trace.

    The policy sees only observations: `policy.predict(obs, episode_start=...)` with episode_start True on the
    first call. Sample 0 is the reset state (u = 0, reward 0); sample k >= 1 is the state after step k, with
    u the valve voltage applied during that step.

    Args:
        env: the env; reset with `seed` and `options`.
        policy: any object with `predict(observation, state=None, episode_start=None, deterministic=True)`.
        seed, options: passed to `env.reset`.
        record: names of policy attributes (e.g. "alpha_hat") copied after every `predict` call; sample 0
            holds the value after the first call, so that every sample has one.
        max_steps: stop after this many steps (default: at episode end).

    Returns:
        Arrays over samples: "t" [s], "x", "x_ref", "error" (true x - x_ref) [m], "u" [V], "reward", "action"
        (the policy's action, NaN at sample 0), plus one array per `record` name (sample axis first), and
        "failure" (the failure string of the last step, "" when none).
    """
    for name in record:
        if not isinstance(name, str):
            raise TypeError(f"record must hold attribute names (str), got {name!r}")
    obs, info = env.reset(seed=seed, options=options)
    trace: dict[str, list] = {key: [info[key]] for key in INFO_RECORDED}
    trace["reward"], trace["action"] = [0.0], [np.nan]
    recorded: dict[str, list] = {name: [] for name in record}
    state, start, steps, failure = None, True, 0, ""
    while max_steps is None or steps < max_steps:
        action, state = policy.predict(obs, state=state, episode_start=np.array([start]), deterministic=True)
        start = False
        for name in record:
            if not hasattr(policy, name):
                raise AttributeError(f"policy {type(policy).__name__} has no attribute {name!r} to record")
            recorded[name].append(np.array(getattr(policy, name), dtype=np.float64, copy=True))
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        for key in INFO_RECORDED:
            trace[key].append(info[key])
        trace["reward"].append(float(reward))
        trace["action"].append(float(np.asarray(action).reshape(-1)[0]))
        if terminated or truncated:
            failure = info.get("failure", "")
            break
    out = {key: np.asarray(values, dtype=np.float64) for key, values in trace.items()}
    for name, values in recorded.items():
        out[name] = np.stack([values[0]] + values) if values else np.empty((0,))
    out["failure"] = np.array(failure)
    return out
