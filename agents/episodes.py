"""Episodes of a policy on freshly drawn scenarios of a plant task, in one vector env batch, run by the
evaluator's own loop (`ehss_gym.benchmark.runner.drive`) and scored with the benchmark's constants: per scenario
the mean abs(e) after the suites' transient (`ehss_gym.benchmark.suite.TRANSIENT`: the references ramp in), a
failed episode counted as the half stroke (`ehss_gym.benchmark.scoring.FAIL_MM`), and over scenarios the
interquartile mean, the median and the mean log10 error (the benchmark's log-error score is built on it), by
`ehss_gym.benchmark.scoring.error_summary`, and the share of failures. Errors are in metres (`M_PER_MM` per mm of
the scoring module), the unit of the learning curves, ablations and tuned gains committed from them."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ehss_gym.benchmark.runner import drive, episode_metrics
from ehss_gym.benchmark.scoring import FAIL_MM, FLOOR_MM, M_PER_MM, clip_scored, error_summary
from ehss_gym.benchmark.suite import TRANSIENT

#: a failed episode's error [m] (the half stroke) and the floor that keeps logarithms finite [m]: the
#: benchmark's scoring constants in metres, the unit of this module's (committed) outputs
FAIL_ERROR = FAIL_MM * M_PER_MM
FLOOR_ERROR = FLOOR_MM * M_PER_MM


def scored_errors(mean_abs_error: Any) -> np.ndarray:
    """Per-scenario mean |e| [m] as the benchmark scores it: clipped to [FLOOR_ERROR, FAIL_ERROR]."""
    return clip_scored(mean_abs_error, M_PER_MM)


def run_scenarios(make_policy: Callable[[Any], Any], env_id: str, n: int, seed: int,
                  env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run `make_policy(plant)` (anything with SB3's `predict`) on `n` scenarios of the registered plant task
    `env_id` (env i seeded `seed + i`), for one episode each.

    Returns "mean_abs_error", "max_abs_error" (per scenario, after `TRANSIENT`) [m], "failed" (per scenario),
    "u_hf_rms", "u_tv_per_s", "limit_cycle" (per scenario, the evaluator's `episode_metrics` over the same
    window), and "iqm", "median" [m], "mean_log10" (mean of log10 of the scored error in m), "failures"
    (share), "limit_cycle_rate" (share), "median_u_hf_rms", "median_u_tv_per_s".
    """
    from agents.tasks.base import plant_kwargs
    from ehss_gym import EHSSVectorEnv

    plant = EHSSVectorEnv(n, **plant_kwargs(env_id, env_kwargs))
    trace = drive(plant, make_policy(plant), np.full(n, plant.config.max_steps * plant.config.dt), env_id,
                  seed=seed)
    failed = trace.failure != ""
    t = np.arange(trace.error.shape[0]) * trace.dt
    window = np.abs(trace.error[t >= TRANSIENT - 1e-9])
    # summed in step order (a cumulative sum, never pairwise), in metres: the learning curves, ablations and
    # tuned gains committed so far were computed so. The evaluator's mu_mm of the same window (`episode_metrics`,
    # below: a pairwise mean of |e| in mm) differs from it in the last bits, so this stays its own sum
    abs_sum = np.cumsum(window, axis=0)[-1] if len(window) else np.zeros(n)
    mean_abs = np.where(failed, FAIL_ERROR, abs_sum / max(len(window), 1))
    peak = np.where(failed, FAIL_ERROR, window.max(axis=0, initial=0.0))
    scored = scored_errors(mean_abs)
    command = [episode_metrics(t[:m + 1], trace.error[:m + 1, j], trace.action[:m + 1, j], str(trace.failure[j]),
                               (TRANSIENT, t[-1]), trace.dt) for j, m in enumerate(trace.length)]
    hf, tv, cycles = (np.array([ep[key] for ep in command]) for key in ("u_hf_rms", "u_tv_per_s", "limit_cycle"))
    return {"mean_abs_error": mean_abs.tolist(), "max_abs_error": peak.tolist(),
            "failed": failed.tolist(), "u_hf_rms": hf.tolist(), "u_tv_per_s": tv.tolist(),
            "limit_cycle": cycles.tolist(), **error_summary(scored), "failures": float(failed.mean()),
            "limit_cycle_rate": float(cycles.mean()), "median_u_hf_rms": float(np.median(hf)),
            "median_u_tv_per_s": float(np.median(tv))}
