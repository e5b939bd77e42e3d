"""Episodes of a policy on freshly drawn scenarios of a plant task, in one vector env batch, scored as the
benchmark scores them: per scenario the mean abs(e) after a 1 s transient (the references ramp in), a failed
episode counted as the half stroke (`ehss_gym.scoring.FAIL_MM`), and over scenarios the interquartile mean, the
median, the mean log10 error (the benchmark's log-error score is built on it) and the share of failures."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ehss_gym.scoring import FAIL_MM, FLOOR_MM

TRANSIENT = 1.0
#: a failed episode's error [m] (the half stroke) and the floor that keeps logarithms finite [m]: the
#: benchmark's scoring constants in metres
FAIL_ERROR = FAIL_MM * 1e-3
FLOOR_ERROR = FLOOR_MM * 1e-3


def run_scenarios(make_policy: Callable[[Any], Any], env_id: str, n: int, seed: int,
                  env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run `make_policy(plant)` (anything with SB3's `predict`) on `n` scenarios of the registered plant task
    `env_id` (env i seeded `seed + i`), for one episode each.

    Returns "mean_abs_error", "max_abs_error" (per scenario, after `TRANSIENT`) [m], "failed" (per scenario),
    "u_hf_rms", "u_tv_per_s", "limit_cycle" (per scenario, the evaluator's `episode_metrics` over the same
    window), and "iqm", "median" [m], "mean_log10" (mean of log10 of the scored error in m), "failures"
    (share), "limit_cycle_rate" (share), "median_u_hf_rms", "median_u_tv_per_s".
    """
    from ehss_gym import EHSSVectorEnv
    from ehss_gym.benchmark import episode_metrics

    from .residual import plant_kwargs

    plant = EHSSVectorEnv(n, **plant_kwargs(env_id, env_kwargs))
    policy = make_policy(plant)
    obs, info = plant.reset(seed=seed)
    steps, dt = plant.config.max_steps, plant.config.dt
    err, act = np.zeros((steps + 1, n)), np.zeros((steps + 1, n))
    err[0] = info["error"]
    length = np.full(n, steps)  # last sample of each episode
    failure = np.full(n, "", dtype=object)
    live = np.ones(n, dtype=bool)
    start = np.ones(n, dtype=bool)
    for k in range(1, steps + 1):
        action, _ = policy.predict(obs, episode_start=start)
        start[:] = False
        obs, _, terminated, _, info = plant.step(action)
        err[k, live] = info["error"][live]
        act[k, live] = np.asarray(action, dtype=np.float64).reshape(n)[live]
        failed = live & terminated
        failure[failed] = info["failure"][failed]
        length[failed] = k
        live &= ~failed
    t = np.arange(steps + 1) * dt
    after = t >= TRANSIENT - 1e-9
    episodes = [episode_metrics(t[:m + 1], err[:m + 1, j], act[:m + 1, j], str(failure[j]), (TRANSIENT, t[-1]), dt)
                for j, m in enumerate(length)]
    failed = failure != ""
    abs_err = np.abs(err[1:]) * (np.arange(1, steps + 1)[:, None] <= length) * after[1:, None]
    mean_abs = np.where(failed, FAIL_ERROR, abs_err.sum(axis=0) / max(int(after[1:].sum()), 1))
    scored = np.clip(mean_abs, FLOOR_ERROR, FAIL_ERROR)
    hf = np.array([ep["u_hf_rms"] for ep in episodes])
    tv = np.array([ep["u_tv_per_s"] for ep in episodes])
    cycles = np.array([ep["limit_cycle"] for ep in episodes])
    return {"mean_abs_error": mean_abs.tolist(),
            "max_abs_error": np.where(failed, FAIL_ERROR, abs_err.max(axis=0)).tolist(),
            "failed": failed.tolist(), "u_hf_rms": hf.tolist(), "u_tv_per_s": tv.tolist(),
            "limit_cycle": cycles.tolist(), "iqm": iqm(scored), "median": float(np.median(scored)),
            "mean_log10": float(np.mean(np.log10(scored))), "failures": float(failed.mean()),
            "limit_cycle_rate": float(cycles.mean()), "median_u_hf_rms": float(np.median(hf)),
            "median_u_tv_per_s": float(np.median(tv))}


def iqm(values: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle half of the sorted values (25 % cut at each end)."""
    x = np.sort(np.asarray(values, dtype=np.float64))
    k = x.size // 4
    return float(x[k:x.size - k].mean())
