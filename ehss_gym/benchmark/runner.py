"""The evaluator: a policy on scenarios of a suite, in one native vector env batch, with per-episode metrics.

`run_episodes(suite, policy, indices)` is the pure core: it builds one `EHSSVectorEnv` over the scenarios at
`indices`, drives it with the policy's SB3-style `predict` (deterministic) and returns one metrics dict per
episode. Every env of the batch is independent (the kernel is bit-identical per column), so for a policy
that is elementwise over the batch (the baselines) any split of the indices gives per-episode results
identical to one batch; `ehss_gym.benchmark.backends` splits over processes or Ray on that basis. A network's matrix
products depend on the batch size in their last float32 bits, so an SB3 policy split differently agrees to
rounding only (measured relative differences of mean |e| up to 2e-6; tests/test_benchmark.py).

Per-episode metrics, all over the scenario's window t0 <= t <= t1 (the article's last two reference periods
for its cases, after a 1 s transient otherwise) unless said, e the true position error, a the policy's valve
command clipped to [-1, 1]:

==================  ==========================================================================================
Me_mm, mu_mm,       max |e|, mean |e|, std |e| (population) [mm], as the article's Tables 2-4
sigma_mm
rmse_mm             sqrt(mean e^2) [mm]
itae_mm_s2          integral of t |e| dt over the whole episode 0 <= t <= t1 [mm s^2] (weights late errors)
u_rms               sqrt(mean a^2) [-] (1 = the full valve voltage u_max)
u_tv_per_s          sum |a_k - a_(k-1)| / (t1 - t0) [1/s]: how far the command travels per second
u_hf_rms            RMS of a's content above LIMIT_CYCLE_HZ (4th-order Butterworth high-pass, zero phase)
saturation          share of steps with |action| >= 1 (the policy asks for at least the full command)
failure             "" or the env's failure: "stroke_end" (|x| reached the stroke end), "non_finite"
limit_cycle         not failed and u_hf_rms > LIMIT_CYCLE_RMS: see below
t_fail              time of the failure [s] (None if none)
predict_us          wall time of `predict` per env and step [us] (the batch's time / its size; not
                    deterministic, so never compared between runs)
==================  ==========================================================================================

Limit cycle: every reference and force of the suites has its content below 5 Hz, and a tracking command
follows them; a loop that oscillates by itself does so near the hydraulic mode (35-80 Hz) or, as chattering,
up to the sampling limit. So the flag is a sustained command oscillation above LIMIT_CYCLE_HZ = 10 Hz (the band,
defined with its causal filter in `ehss_gym.highpass`) with an RMS over LIMIT_CYCLE_RMS = 0.02 (0.2 V of the 10 V
valve input) over the window. Sensor noise fed through a well-behaved controller stays far below that (measured
values in docs/benchmark.md).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..highpass import LIMIT_CYCLE_HZ
from ..layout import FAILURES
from ..metrics import tracking_indices
from ..vector_env import EHSSVectorEnv
from .submissions import SubmissionError, load_policy
from .suite import Suite

#: the flag's threshold on the RMS of the command above `LIMIT_CYCLE_HZ` (the band, `ehss_gym.highpass`) [u / u_max]
LIMIT_CYCLE_RMS = 0.02

#: the deterministic per-episode metrics (everything but the timing), in the order of the tables
METRIC_KEYS = ("Me_mm", "mu_mm", "sigma_mm", "rmse_mm", "itae_mm_s2", "u_rms", "u_tv_per_s", "u_hf_rms",
               "saturation", "failure", "limit_cycle", "t_fail")


def _high_pass(sig: np.ndarray, dt: float) -> np.ndarray:
    from scipy.signal import butter, sosfiltfilt

    sos = butter(4, LIMIT_CYCLE_HZ, btype="highpass", fs=1.0 / dt, output="sos")
    # filtfilt needs a record longer than its padding; shorter windows have no content above the cut to measure
    if sig.size <= 3 * (2 * len(sos) + 1):
        return np.zeros_like(sig)
    return sosfiltfilt(sos, sig)


def episode_metrics(t: np.ndarray, error: np.ndarray, action: np.ndarray, failure: str,
                    window: Sequence[float], dt: float) -> dict[str, Any]:
    """The metrics of one episode (see the module docstring).

    Args:
        t: sample times [s] from the reset (t = 0) to the episode's last sample.
        error: true position error at those samples [m].
        action: the policy's action that led to each sample (sample 0's entry is unused) [-].
        failure: "" or the env's failure string at the last sample.
        window: (t0, t1) [s].
        dt: control period [s].
    """
    t0, t1 = window
    in_window = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    if not in_window.any():
        # an episode that failed before its window is scored on what it has
        in_window = t > 0
    e_mm = error[in_window] * 1e3
    a_raw = action[in_window]
    a = np.clip(a_raw, -1.0, 1.0)
    ind = tracking_indices(e_mm)
    span = max(float(t[in_window][-1] - t[in_window][0]), dt)
    abs_all = np.abs(error[1:]) * 1e3
    limit_rms = float(np.sqrt(np.mean(_high_pass(a, dt) ** 2)))
    return {
        "Me_mm": ind["Me"], "mu_mm": ind["mu"], "sigma_mm": ind["sigma"],
        "rmse_mm": float(np.sqrt(np.mean(e_mm**2))),
        "itae_mm_s2": float(np.sum(t[1:] * abs_all) * dt),
        "u_rms": float(np.sqrt(np.mean(a**2))),
        "u_tv_per_s": float(np.sum(np.abs(np.diff(a))) / span),
        "u_hf_rms": limit_rms,
        "saturation": float(np.mean(np.abs(a_raw) >= 1.0)),
        "failure": failure,
        "limit_cycle": bool(not failure and limit_rms > LIMIT_CYCLE_RMS),
        "t_fail": float(t[-1]) if failure else None,
    }


@contextmanager
def one_torch_thread() -> Iterator[None]:
    """Run policies that call torch on one torch thread (restored afterwards): a loaded zip no longer does
    (`network.py`), but an entry point may; its batched predict is small matrix products, which torch's default
    threads slowed down about 6x on this project's shared 2-core machines, and `predict_us` is only comparable
    between policies and machines with a fixed thread count."""
    torch = sys.modules.get("torch")
    if torch is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


#: the vector env's failure codes (`info["failure_code"]`) as the names the metrics report
_FAILURE_NAMES = np.array(FAILURES, dtype=object)


@dataclass(frozen=True)
class BatchTrace:
    """What `drive` recorded over the samples k = 0..steps (sample 0 the reset state) of every env of a batch."""

    #: true position error [m], shape (steps + 1, N); NaN after the episode's last sample
    error: np.ndarray
    #: the policy's action that led to each sample [-] (NaN at sample 0 and after the last sample)
    action: np.ndarray
    #: index of each episode's last sample (its failure, or its end time)
    length: np.ndarray
    #: "" or the env's failure string ("stroke_end", "non_finite") per episode
    failure: np.ndarray
    #: wall time spent in `predict` [s] and the steps it was called for (the batch's, not per env)
    predict_s: float
    steps_run: int
    #: control period [s]
    dt: float


def drive(env: EHSSVectorEnv, policy: Any, t_end: np.ndarray, name: str, seed: int | None = None,
          options: dict[str, Any] | None = None, progress: Callable[[int], Any] | None = None) -> BatchTrace:
    """Run `policy` (SB3's `predict`, deterministic) on every env of `env` from `env.reset(seed, options)` until
    each episode fails or reaches its end time `t_end` [s] (shape (N,)): the one loop behind the evaluator and
    the agents' scored runs. `name` names the policy in the one-line error a raising `predict` gives;
    `progress`, if given, is called with 1 after every step."""
    n = env.num_envs
    dt = env.config.dt
    steps = int(round(float(np.max(t_end)) / dt))
    obs, info = env.reset(seed=seed, options=options)
    err = np.full((steps + 1, n), np.nan)
    act = np.full((steps + 1, n), np.nan)
    err[0] = info["error"]
    length = np.full(n, steps)
    failure = np.full(n, "", dtype=object)
    live = np.ones(n, dtype=bool)
    all_live = True
    start = np.ones(n, dtype=bool)
    t_last = t_end - 1e-9
    # k dt >= t_last for some env exactly when it is for the earliest: until then no env reaches its end time
    t_first = float(np.min(t_last))
    predict_s, k = 0.0, 0
    for k in range(1, steps + 1):
        tic = time.perf_counter()
        try:
            action, _ = policy.predict(obs, episode_start=start, deterministic=True)
        except Exception as exc:  # a submitter's predict: any failure is a broken submission, on one line
            raise SubmissionError(f"policy {name!r}: predict raised {type(exc).__name__}: {exc}") from exc
        predict_s += time.perf_counter() - tic
        start[:] = False
        obs, _, terminated, _, info = env.step(action)
        if all_live:  # no mask to apply: the rows are written whole (the action cast to float64 as it is stored)
            err[k] = info["error"]
            act[k] = np.asarray(action).reshape(n)
            if not (k * dt >= t_first or np.count_nonzero(terminated)):  # any(), without its Python wrapper
                if progress is not None:
                    progress(1)
                continue
        else:
            err[k, live] = info["error"][live]
            act[k, live] = np.asarray(action, dtype=np.float64).reshape(n)[live]
        failed = live & terminated
        ended = failed | (live & (k * dt >= t_last))
        if np.count_nonzero(ended):  # most steps end no episode: nothing below would change
            failure[failed] = _FAILURE_NAMES[info["failure_code"][failed]]
            length[ended] = k
            live &= ~ended
            all_live = bool(live.all())
        if progress is not None:
            progress(1)
        if not np.count_nonzero(live):
            break
    return BatchTrace(err, act, length, failure, predict_s, k, dt)


def run_episodes(suite: Suite, policy: str, indices: Sequence[int], progress: Any = None) -> list[dict[str, Any]]:
    """Run `policy` (a spec for `ehss_gym.benchmark.submissions.load_policy`: a baseline name, "module:factory"
    or an SB3 .zip, loaded without unpickling) on the scenarios `indices` of `suite` in one vector env batch.

    Returns one dict per index, in the order given: "index", "label" and the metrics of `episode_metrics`,
    plus "predict_us". `progress`, if given, is called with the number of steps done after every step.
    """
    indices = [int(i) for i in indices]
    if not indices:
        return []
    bad = [i for i in indices if not 0 <= i < len(suite)]
    if bad:
        raise ValueError(f"scenario indices {bad} out of range for suite {suite.name!r} of {len(suite)}")
    entries = [suite.entries[i] for i in indices]
    n = len(entries)
    env = EHSSVectorEnv(num_envs=n, **suite.env_kwargs)
    pol = load_policy(policy, env)
    t_end = np.array([entry["window"][1] for entry in entries])
    with one_torch_thread():
        tr = drive(env, pol, t_end, policy, options={"scenario": [entry["scenario"] for entry in entries]},
                   progress=progress)
    env.close()
    t = np.arange(tr.error.shape[0]) * tr.dt
    predict_us = tr.predict_s / tr.steps_run / n * 1e6
    out = []
    for j, (i, entry) in enumerate(zip(indices, entries, strict=True)):
        m = tr.length[j] + 1
        metrics = episode_metrics(t[:m], tr.error[:m, j], tr.action[:m, j], str(tr.failure[j]), entry["window"],
                                  tr.dt)
        out.append({"index": i, "label": entry["label"], **metrics, "predict_us": predict_us})
    return out
