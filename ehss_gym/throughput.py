"""Throughput benchmark: EHSS env steps/s against CartPole-v1 measured in the same run."""

from __future__ import annotations

import platform
import time
from typing import Any

import gymnasium as gym
import numpy as np

import ehss_gym

VECTOR_SIZES = (1, 64, 1024, 4096)


def _rate_single(env: gym.Env, actions: np.ndarray, seconds: float) -> float:
    """Env steps per second of a single env over about `seconds` of stepping (best of three rounds)."""
    env.reset(seed=0)
    n = len(actions)
    best = 0.0
    for _ in range(3):
        steps, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds / 3:
            for j in range(1000):
                _, _, term, trunc, _ = env.step(actions[(steps + j) % n])
                if term or trunc:
                    env.reset()
            steps += 1000
        best = max(best, steps / (time.perf_counter() - start))
    return best


def _rate_vector(env: gym.vector.VectorEnv, actions: np.ndarray, seconds: float) -> float:
    """Env steps per second (steps x num_envs) of a vector env, best of three rounds."""
    env.reset(seed=0)
    n, best = len(actions), 0.0
    for _ in range(3):
        steps, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds / 3:
            for j in range(20):
                env.step(actions[(steps + j) % n])
            steps += 20
        best = max(best, steps * env.num_envs / (time.perf_counter() - start))
    return best


def run_bench(seconds: float = 3.0, sizes: tuple[int, ...] = VECTOR_SIZES, progress: bool = True
              ) -> dict[str, Any]:
    """Measure steps/s of EHSS-v0 (gym.make), EHSSVectorEnv of EHSS-v0 at each size in `sizes` and of
    EHSS-Paper-Normal-v0 at 1024 envs (nominal plant, fixed signals: the cheapest task), and CartPole-v1 (gym.make
    and its native vector env at 1024 envs), each for about `seconds`; returns the figures and ratios."""
    rng = np.random.default_rng(0)
    jobs: list[tuple[str, Any]] = [("ehss_single", None), ("cartpole_single", None)]
    jobs += [(f"ehss_vector_{n}", n) for n in sizes] + [("ehss_paper_vector_1024", 1024),
                                                        ("cartpole_vector_1024", 1024)]
    try:
        from tqdm.auto import tqdm

        bar = tqdm(jobs, desc="bench", disable=not progress)
    except ImportError:
        bar = jobs
    rates: dict[str, float] = {}
    for name, n in bar:
        if hasattr(bar, "set_postfix_str"):
            bar.set_postfix_str(name)
        if name == "ehss_single":
            env = gym.make("ehss_gym/EHSS-v0")
            rates[name] = _rate_single(env, rng.uniform(-1, 1, (4096, 1)).astype(np.float32), seconds)
        elif name == "cartpole_single":
            env = gym.make("CartPole-v1")
            rates[name] = _rate_single(env, rng.integers(0, 2, 4096), seconds)
        elif name.startswith("ehss_"):
            env_id = "ehss_gym/EHSS-Paper-Normal-v0" if "paper" in name else "ehss_gym/EHSS-v0"
            env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
            rates[name] = _rate_vector(env, rng.uniform(-1, 1, (64, n, 1)).astype(np.float32), seconds)
        else:
            env = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
            rates[name] = _rate_vector(env, rng.integers(0, 2, (64, n)), seconds)
        env.close()
    ratios = {"single_vs_cartpole": rates["ehss_single"] / rates["cartpole_single"]}
    if "ehss_vector_1024" in rates:
        ratios["vector1024_vs_cartpole_vector1024"] = rates["ehss_vector_1024"] / rates["cartpole_vector_1024"]
    return {"steps_per_second": rates, "ratios": ratios,
            "targets": {"single_vs_cartpole": 4.0, "vector1024_vs_cartpole_vector1024": 1.5},
            "machine": {"python": platform.python_version(), "processor": platform.machine(),
                        "numpy": np.__version__, "gymnasium": gym.__version__, "ehss_gym": ehss_gym.__version__},
            "seconds_per_measurement": seconds}


def format_markdown(result: dict[str, Any]) -> str:
    """The benchmark as the Markdown of results/benchmarks.md."""
    r, q, tg = result["steps_per_second"], result["ratios"], result["targets"]
    lines = ["# Benchmarks", "",
             "Written by `ehss-gym bench --markdown results/benchmarks.md` (numbers from one run on the machine "
             "below; CartPole-v1 measured in the same run). Env steps per second; a vector env's figure counts "
             "every sub-env step.", "",
             "| environment | env-steps/s |", "|---|---:|"]
    names = {"ehss_single": "EHSS-v0 via gym.make (single)", "cartpole_single": "CartPole-v1 via gym.make"}
    for key, value in r.items():
        n = key.rsplit("_", 1)[1]
        if key in names:
            label = names[key]
        elif key.startswith("ehss_paper"):
            label = f"EHSSVectorEnv of EHSS-Paper-Normal-v0, {n} envs"
        elif key.startswith("ehss"):
            label = f"EHSSVectorEnv of EHSS-v0, {n} envs"
        else:
            label = f"CartPole-v1 native vector env, {n} envs"
        lines.append(f"| {label} | {value:,.0f} |")
    lines += ["", "Ratios: EHSS env-steps/s over CartPole-v1's in the same run; target: the project's speed goal for "
              "that ratio (met when measured >= target).", "", "| ratio | measured | target |", "|---|---:|---:|"]
    for key, value in q.items():
        lines.append(f"| {key} | {value:.2f} | {tg.get(key, float('nan')):.1f} |")
    m = result["machine"]
    lines += ["", f"Machine: Python {m['python']} on {m['processor']}, numpy {m['numpy']}, gymnasium "
              f"{m['gymnasium']}, ehss-gym {m['ehss_gym']}; {result['seconds_per_measurement']} s per "
              "measurement, best of three rounds. Timings on a shared 2-core machine vary from run to run; "
              "the ratios, measured in the same run, vary less.", ""]
    return "\n".join(lines)
