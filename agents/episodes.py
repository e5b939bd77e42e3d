"""Episodes of a policy on freshly drawn scenarios of a plant task, in one vector env batch, scored as the
benchmark scores them: per scenario the mean abs(e) after a 1 s transient (the references ramp in), a failed
episode counted as the half stroke (`ehss_gym.benchmark.scoring.FAIL_MM`), and over scenarios the interquartile
mean, the median, the mean log10 error (the benchmark's log-error score is built on it) and the share of
failures."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ehss_gym.benchmark.scoring import FAIL_MM, FLOOR_MM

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
    and "iqm", "median" [m], "mean_log10" (mean of log10 of the scored error in m), "failures" (share).
    """
    from ehss_gym import EHSSVectorEnv

    from .residual import plant_kwargs

    plant = EHSSVectorEnv(n, **plant_kwargs(env_id, env_kwargs))
    policy = make_policy(plant)
    obs, _ = plant.reset(seed=seed)
    start = np.ones(n, dtype=bool)
    abs_sum, peak, count = np.zeros(n), np.zeros(n), 0
    failed = np.zeros(n, dtype=bool)
    for _ in range(plant.config.max_steps):
        action, _ = policy.predict(obs, episode_start=start)
        start[:] = False
        obs, _, terminated, _, info = plant.step(action)
        failed |= terminated
        if info["t"][0] >= TRANSIENT - 1e-9:
            err = np.abs(info["error"])
            abs_sum += err
            peak = np.maximum(peak, err)
            count += 1
    mean_abs = np.where(failed, FAIL_ERROR, abs_sum / max(count, 1))
    scored = np.clip(mean_abs, FLOOR_ERROR, FAIL_ERROR)
    return {"mean_abs_error": mean_abs.tolist(), "max_abs_error": np.where(failed, FAIL_ERROR, peak).tolist(),
            "failed": failed.tolist(), "iqm": iqm(scored), "median": float(np.median(scored)),
            "mean_log10": float(np.mean(np.log10(scored))), "failures": float(failed.mean())}


def iqm(values: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle half of the sorted values (25 % cut at each end)."""
    x = np.sort(np.asarray(values, dtype=np.float64))
    k = x.size // 4
    return float(x[k:x.size - k].mean())
