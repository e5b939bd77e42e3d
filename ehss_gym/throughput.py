"""Throughput benchmark: EHSS env steps/s against CartPole-v1 measured in the same run; the GPU path alone."""

from __future__ import annotations

import platform
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import ehss_gym

from . import layout as L
from .distributions import TRAINING_ENVS
from .task import max_threads
from .vector_env import EHSSVectorEnv

VECTOR_SIZES = (1, 64, 1024, 4096, 16384)
CUDA_SIZES = (2**16, 2**18, 2**20)
#: what the ratios should reach on a 2-core machine (see format_markdown)
TARGETS = {"single_vs_cartpole": 3.0, "vector1024_vs_cartpole_vector1024": 1.0,
           "vector1024_1thread_vs_cartpole_vector1024": 0.5, "vector4096_vs_vector1024_per_env": 1.0}


#: envs of the breakdown (`run_breakdown`): the size of the vector-env targets
BREAKDOWN_ENVS = 1024
_NO_NOISE = {"noise_x": 0.0, "noise_P": 0.0}
#: EHSS-v0's per-step work with one part taken away at a time (overrides of its TaskConfig), then all four: the
#: external force (mixed: up to 10 sines, or up to 6 tanh steps, evaluated at 2 stage times per RK4 substep); the
#: mixed reference (its 5-derivative jet at every step) against the article's one atan-sine; the Gaussian sensor
#: noise (3 draws a step); the randomised plant, whose stiffer oil needs up to 4 substeps where the nominal needs 2
BREAKDOWN = {
    "EHSS-v0 (the full task)": {},
    "without the external force": {"force": "none"},
    "with the article's reference instead of the mixed ones": {"trajectory": "normal"},
    "without sensor noise": {"params": _NO_NOISE},
    "with the nominal plant (no randomisation)": {"randomize": False},
    "all four taken away": {"force": "none", "trajectory": "normal", "params": _NO_NOISE, "randomize": False},
}


def breakdown_kwargs(overrides: dict[str, Any]) -> dict[str, Any]:
    """EHSS-v0's env kwargs with `overrides` (a `BREAKDOWN` entry); its "params" overrides fields of the plant."""
    kwargs = TRAINING_ENVS["ehss_gym/EHSS-v0"]
    return {**kwargs, **overrides, "params": {**kwargs.get("params", {}), **overrides.get("params", {})}}


def _timed_round(run_block: Callable[[int], None], block: int, per_step: int) -> Callable[[float], float]:
    """A function calling `run_block(k)` (the `block` steps from step k of the run on) for about `seconds` and
    returning steps x `per_step` per second; the run goes on from round to round."""
    done = 0

    def round_(seconds: float) -> float:
        nonlocal done
        steps, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            run_block(done + steps)
            steps += block
        done += steps
        return steps * per_step / (time.perf_counter() - start)
    return round_


def _single_round(env: gym.Env, actions: np.ndarray) -> Callable[[float], float]:
    """`_timed_round` of the single `env` under `actions` in turn: env steps per second."""
    env.reset(seed=0)
    n = len(actions)

    def run_block(k: int) -> None:
        for j in range(1000):
            _, _, term, trunc, _ = env.step(actions[(k + j) % n])
            if term or trunc:
                env.reset()
    return _timed_round(run_block, 1000, 1)


def _vector_round(env: gym.vector.VectorEnv, actions: np.ndarray) -> Callable[[float], float]:
    """`_timed_round` of the vector `env` under `actions` in turn: env steps per second (steps x num_envs)."""
    env.reset(seed=0)
    n = len(actions)

    def run_block(k: int) -> None:
        for j in range(20):
            env.step(actions[(k + j) % n])
    return _timed_round(run_block, 20, env.num_envs)


def _kernel_round(env: EHSSVectorEnv, actions: np.ndarray) -> Callable[[float], float]:
    """`_timed_round` of `env`'s kernel calls alone under `actions` (n_steps, num_envs, 1) in turn: no scenario
    draws, outputs or info; an env whose episode ended starts its scenario again within the next call."""
    env.reset(seed=0)
    batch, n = env._batch, len(actions)
    ended = batch.buf[L.Out.terminated:L.Out.truncated + 1]

    def run_block(k: int) -> None:
        for j in range(20):
            batch.act[:] = actions[(k + j) % n, :, 0]
            batch.run(0, reset=ended.any(axis=0))
    return _timed_round(run_block, 20, env.num_envs)


def _best_interleaved(rounds: dict[str, Callable[[float], float]], seconds: float) -> dict[str, float]:
    """The best of three rounds of about seconds / 3 for each entry of `rounds`, the entries taking turns round
    by round: the two sides of a ratio then see the same swings of a shared machine's load, where measuring one
    after the other let a busy spell land on one side only."""
    best = dict.fromkeys(rounds, 0.0)
    for _ in range(3):
        for name, round_ in rounds.items():
            best[name] = max(best[name], round_(seconds / 3))
    return best


def run_bench(seconds: float = 3.0, sizes: tuple[int, ...] = VECTOR_SIZES, progress: bool = True
              ) -> dict[str, Any]:
    """Measure steps/s of EHSS-v0 (gym.make), EHSSVectorEnv of EHSS-v0 at each size in `sizes` on one thread
    and on all (`task.max_threads()`), of EHSS-Paper-Normal-v0 at 1024 envs on all threads (nominal plant, fixed
    signals: the cheapest task), and CartPole-v1 (gym.make and its native vector env at 1024 envs), each for
    about `seconds`; the measurements of a group take turns round by round (`_best_interleaved`): the single envs,
    the envs at 1024 with CartPole's vector env, and each other size. Returns the figures, the ratios and, under
    "breakdown", `run_breakdown`'s figures."""
    rng = np.random.default_rng(0)
    threads = sorted({1, max_threads()})
    at_1024 = [(f"ehss_paper_vector_1024_threads_{threads[-1]}", 1024, threads[-1]), ("cartpole_vector_1024", 1024, 1)]
    groups: list[list[tuple[str, Any, int]]] = [[("ehss_single", None, 1), ("cartpole_single", None, 1)]]
    groups += [[(f"ehss_vector_{n}_threads_{t}", n, t) for t in threads] + (at_1024 if n == 1024 else [])
               for n in sizes]
    if 1024 not in sizes:
        groups.append(at_1024)
    try:
        from tqdm.auto import tqdm

        bar = tqdm(groups, desc="bench", disable=not progress)
    except ImportError:
        bar = groups
    rates: dict[str, float] = {}
    for group in bar:
        if hasattr(bar, "set_postfix_str"):
            bar.set_postfix_str(", ".join(name for name, _, _ in group))
        envs, rounds = [], {}
        for name, n, t in group:
            if name == "ehss_single":
                env = gym.make("ehss_gym/EHSS-v0")
                rounds[name] = _single_round(env, rng.uniform(-1, 1, (4096, 1)).astype(np.float32))
            elif name == "cartpole_single":
                env = gym.make("CartPole-v1")
                rounds[name] = _single_round(env, rng.integers(0, 2, 4096))
            elif name.startswith("ehss_"):
                env_id = "ehss_gym/EHSS-Paper-Normal-v0" if "paper" in name else "ehss_gym/EHSS-v0"
                env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", num_threads=t)
                rounds[name] = _vector_round(env, rng.uniform(-1, 1, (64, n, 1)).astype(np.float32))
            else:
                env = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
                rounds[name] = _vector_round(env, rng.integers(0, 2, (64, n)))
            envs.append(env)
        rates.update(_best_interleaved(rounds, seconds))
        for env in envs:
            env.close()
    ratios = {"single_vs_cartpole": rates["ehss_single"] / rates["cartpole_single"]}
    top = f"threads_{threads[-1]}"
    if f"ehss_vector_1024_{top}" in rates:
        ratios["vector1024_vs_cartpole_vector1024"] = rates[f"ehss_vector_1024_{top}"] / rates["cartpole_vector_1024"]
        ratios["vector1024_1thread_vs_cartpole_vector1024"] = (rates["ehss_vector_1024_threads_1"]
                                                               / rates["cartpole_vector_1024"])
        if f"ehss_vector_4096_{top}" in rates:
            ratios["vector4096_vs_vector1024_per_env"] = (rates[f"ehss_vector_4096_{top}"]
                                                          / rates[f"ehss_vector_1024_{top}"])
    return {"steps_per_second": rates, "ratios": ratios, "targets": dict(TARGETS), "machine": _machine(),
            "seconds_per_measurement": seconds, "breakdown": run_breakdown(seconds, progress)}


def run_breakdown(seconds: float = 3.0, progress: bool = True) -> dict[str, Any]:
    """Where a vector env's step goes: ns per env-step of EHSSVectorEnv at BREAKDOWN_ENVS envs on one thread for
    each `BREAKDOWN` variant of EHSS-v0, of the full task's kernel alone, and of CartPole-v1's native vector env at
    the same size, all taking turns round by round (`_best_interleaved`, about `seconds` each)."""
    rng = np.random.default_rng(0)
    n = BREAKDOWN_ENVS
    actions = rng.uniform(-1, 1, (64, n, 1))
    rounds: dict[str, Callable[[float], float]] = {}
    for label, overrides in BREAKDOWN.items():
        rounds[label] = _vector_round(EHSSVectorEnv(n, num_threads=1, **breakdown_kwargs(overrides)), actions)
    rounds["kernel"] = _kernel_round(EHSSVectorEnv(n, num_threads=1, **breakdown_kwargs({})), actions)
    cartpole = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
    rounds["cartpole"] = _vector_round(cartpole, rng.integers(0, 2, (64, n)))
    if progress:
        print(f"bench: where the time goes, {len(rounds)} measurements at {n} envs", flush=True)
    rates = _best_interleaved(rounds, seconds)
    cartpole.close()
    ns = {label: 1e9 / rate for label, rate in rates.items()}
    return {"envs": n, "ns_per_env_step": {label: ns[label] for label in BREAKDOWN},
            "kernel_ns_per_env_step": ns["kernel"], "cartpole_ns_per_env_step": ns["cartpole"]}


#: the forward-pass row (`run_forward_pass`): an SB3-like MLP policy, observations -> hidden layers of tanh -> action
FORWARD_SIZES = (12, 64, 64, 1)
#: envs of the forward-pass row: the large suites' batch
FORWARD_ENVS = 128


def run_forward_pass(network: Callable[..., Callable[[np.ndarray], np.ndarray]], seconds: float = 3.0) -> float:
    """us per env-step of a network policy's forward pass at FORWARD_ENVS envs: `network(ops, low, high, squash)`
    (`ehss_gym.benchmark.network.Network`, which the CLI passes: this core module imports nothing from the
    benchmark wing) of an MLP of FORWARD_SIZES with random weights of SB3's scale and a squashed output, called on
    FORWARD_ENVS observations at a time for about `seconds` (best of three rounds)."""
    rng = np.random.default_rng(0)
    ops: list[tuple[Any, ...]] = []
    for k, m in zip(FORWARD_SIZES[:-1], FORWARD_SIZES[1:], strict=True):
        if ops:
            ops.append(("act", 2, 0.0, 0.0))  # Tanh's code in the network's ACTIVATIONS
        bound = 1.0 / np.sqrt(k)  # torch.nn.Linear's default initialisation
        ops.append(("dense", rng.uniform(-bound, bound, (k, m)), rng.uniform(-bound, bound, m)))
    forward = network(ops, -np.ones(FORWARD_SIZES[-1]), np.ones(FORWARD_SIZES[-1]), True)
    obs = rng.normal(size=(FORWARD_ENVS, FORWARD_SIZES[0])).astype(np.float32)

    def run_block(k: int) -> None:
        for _ in range(100):
            forward(obs)
    round_ = _timed_round(run_block, 100, FORWARD_ENVS)
    round_(0.01)  # compiles, or loads the compiled pass from numba's cache
    return 1e6 / max(round_(seconds / 3) for _ in range(3))


def _machine() -> dict[str, Any]:
    return {"python": platform.python_version(), "processor": platform.machine(), "numpy": np.__version__,
            "gymnasium": gym.__version__, "ehss_gym": ehss_gym.__version__, "threads": max_threads()}


def run_bench_cuda(seconds: float = 3.0, sizes: tuple[int, ...] = CUDA_SIZES, progress: bool = True
                   ) -> dict[str, Any]:
    """Steps/s of `ehss_gym.cuda.CudaVectorEnv` of EHSS-v0 at each size in `sizes` (actions already on the
    device; best of three rounds of about seconds / 3, after a first step that compiles). The GPU must exist
    (`ehss_gym.cuda.gpu_available()`); the resets before the rounds draw every scenario on the host."""
    from .cuda import CudaVectorEnv, cuda

    kwargs = ehss_gym.TRAINING_ENVS["ehss_gym/EHSS-v0"]
    rng = np.random.default_rng(0)
    rates: dict[str, float] = {}
    for n in sizes:
        if progress:
            print(f"bench: CudaVectorEnv, {n} envs", flush=True)
        env = CudaVectorEnv(n, **kwargs)
        env.reset(seed=0)
        actions = cuda.to_device(rng.uniform(-1, 1, n))
        env.step(actions)
        cuda.synchronize()
        best = 0.0
        for _ in range(3):
            steps, start = 0, time.perf_counter()
            while time.perf_counter() - start < seconds / 3:
                env.step(actions)  # copies the episode-end flags to the host, so each step has finished
                steps += 1
            best = max(best, steps * n / (time.perf_counter() - start))
        rates[f"ehss_cuda_{n}"] = best
    device = cuda.get_current_device()
    machine = {**_machine(), "gpu": device.name.decode() if isinstance(device.name, bytes) else str(device.name)}
    return {"steps_per_second": rates, "ratios": {}, "targets": {}, "machine": machine,
            "seconds_per_measurement": seconds}


def format_markdown(result: dict[str, Any]) -> str:
    """The benchmark as the Markdown of results/throughput.md."""
    r, q, tg = result["steps_per_second"], result["ratios"], result["targets"]
    lines = ["# Benchmarks", "",
             "Written by `ehss-gym throughput --markdown results/throughput.md` (numbers from one run on the machine "
             "below; CartPole-v1 measured in the same run). Env steps per second; a vector env's figure counts "
             "every sub-env step.", "",
             "| environment | threads | env-steps/s |", "|---|---:|---:|"]
    names = {"ehss_single": "EHSS-v0 via gym.make (single)", "cartpole_single": "CartPole-v1 via gym.make"}
    for key, value in r.items():
        threads = key.rsplit("_threads_", 1)[1] if "_threads_" in key else "1"
        n = key.split("_threads_")[0].rsplit("_", 1)[1]
        if key in names:
            label = names[key]
        elif key.startswith("ehss_cuda"):
            label, threads = f"CudaVectorEnv of EHSS-v0, {n} envs", f"GPU: {result['machine'].get('gpu', '?')}"
        elif key.startswith("ehss_paper"):
            label = f"EHSSVectorEnv of EHSS-Paper-Normal-v0, {n} envs"
        elif key.startswith("ehss"):
            label = f"EHSSVectorEnv of EHSS-v0, {n} envs"
        else:
            label = f"CartPole-v1 native vector env, {n} envs"
        lines.append(f"| {label} | {threads} | {value:,.0f} |")
    if q:
        lines += ["", "Ratios: EHSS env-steps/s over CartPole-v1's in the same run (the last: EHSS-v0's vector env at "
                  "4096 envs over 1024, per env); target: the project's speed goal for that ratio (met when measured "
                  ">= target), for a 2-core machine: the single env at least 3x CartPole-v1; the vector env at 1024 "
                  "envs at least CartPole's native vector env at 1024 on all threads and half of it on one; 4096 "
                  "envs at least as fast per env as 1024 (both on all threads).", "",
                  "| ratio | measured | target |", "|---|---:|---:|"]
        for key, value in q.items():
            lines.append(f"| {key} | {value:.2f} | {tg.get(key, float('nan')):.1f} |")
    if "breakdown" in result:
        lines += _breakdown_markdown(result["breakdown"], q.get("vector1024_1thread_vs_cartpole_vector1024"))
    if "forward_pass_us_per_env_step" in result:
        hidden = ", ".join(str(m) for m in FORWARD_SIZES[1:-1])
        lines += ["", f"Forward pass of a [{hidden}] tanh network, {FORWARD_ENVS} envs: "
                  f"{result['forward_pass_us_per_env_step']:.2f} us per env-step (`ehss_gym.benchmark.network`, "
                  f"one call for the {FORWARD_ENVS} observations of {FORWARD_SIZES[0]} entries; random weights; "
                  "target: at most 1.5)."]
    m = result["machine"]
    lines += ["", f"Machine: Python {m['python']} on {m['processor']}, {m['threads']} threads, numpy "
              f"{m['numpy']}, gymnasium {m['gymnasium']}, ehss-gym {m['ehss_gym']}; "
              f"{result['seconds_per_measurement']} s per measurement, best of three rounds, the two sides of each "
              "ratio taking turns round by round. Timings on a shared 2-core machine vary from run to run; the "
              "ratios, measured in the same run, vary less.", ""]
    return "\n".join(lines)


def _breakdown_markdown(b: dict[str, Any], ratio_1thread: float | None) -> list[str]:
    ns, n = b["ns_per_env_step"], b["envs"]
    full_label = next(iter(BREAKDOWN))
    full = ns[full_label]
    budget = 2.0 * b["cartpole_ns_per_env_step"]
    lines = ["", f"## Where the time goes: EHSSVectorEnv at {n} envs on one thread", "",
             "Each row is EHSS-v0 with a part of its per-step work taken away (`ehss_gym.throughput.BREAKDOWN`), "
             "under the same random actions (they drive the cylinder to a stroke end within hundreds of steps, so "
             "the step's Python side includes drawing the next scenarios); the rows take turns round by round "
             "with CartPole-v1's native vector env.", "",
             "| EHSS-v0 | ns per env-step | saved |", "|---|---:|---:|"]
    for label, value in ns.items():
        lines.append(f"| {label} | {value:,.0f} | {'' if label == full_label else f'{full - value:,.0f}'} |")
    kernel = b["kernel_ns_per_env_step"]
    lines += [f"| the full task's kernel calls alone (no scenario draws, outputs or info; an ended episode restarts "
              f"its scenario) | "
              f"{kernel:,.0f} | {full - kernel:,.0f} |",
              f"| CartPole-v1 native vector env, {n} envs | {b['cartpole_ns_per_env_step']:,.0f} | |", "",
              f"The one-thread target (half CartPole's native vector env at {n} envs) leaves {budget:,.0f} ns per "
              f"env-step; the full task takes {full / budget:.1f}x that"
              + ("" if ratio_1thread is None else f" (measured above: {ratio_1thread:.2f} of CartPole's rate)")
              + f", and with all four parts taken away it still takes {ns['all four taken away'] / budget:.1f}x."]
    return lines
