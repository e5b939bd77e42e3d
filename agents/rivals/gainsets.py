"""Many ESO-ARISE gain sets on the same scenarios in one native vector env batch, scored per episode by the
benchmark's own functions (`ehss_gym.benchmark.runner.episode_metrics`: mean |e|, failure, the limit-cycle
flag, ...).

The batch holds K gain sets x n scenarios: env k n + i runs gain set k on scenario i, driven by K `EsoArise`
controllers, each on its block of n envs, through the evaluator's own loop (`ehss_gym.benchmark.runner.drive`).
ESO-ARISE is elementwise over the batch, so every episode is the one `ehss_gym.benchmark.runner.run_episodes`
would give for that gain set alone (tests/test_rival.py checks it on suite scenarios). Scenarios are either a
benchmark suite's entries (the oracle, `agents.studies.gain_bound`) or training scenarios `training_scenarios(env_id, n,
seed)`: the scenarios `reset(seed=seed)` draws for n envs of the training env (env i seeded seed + i), the same
kind `agents.rivals.grid` scores its grid on.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from baselines.eso_arise import EsoArise
from ehss_gym.benchmark.runner import drive, episode_metrics
from ehss_gym.benchmark.scoring import M_PER_MM, error_summary, scored_error
from ehss_gym.benchmark.suite import TRANSIENT

#: the objective's price of one limit-cycle episode, in decades of its scored error (so a chattering episode
#: counts as if its error were 100x larger): a rival an engineer would install must not chatter
LIMIT_CYCLE_DECADES = 2.0


def objective(mean_log10: Any, limit_cycles: Any) -> Any:
    """The tuners' objective (lower is better): log10 of the scored error in metres (a mean over scenarios, or
    per episode) plus `LIMIT_CYCLE_DECADES` times the limit-cycle share (or flag)."""
    return mean_log10 + LIMIT_CYCLE_DECADES * limit_cycles


def training_scenarios(env_id: str, n: int, seed: int, env_kwargs: dict[str, Any] | None = None
                       ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The n scenarios that `reset(seed=seed)` draws on n envs of the registered plant task `env_id`, as
    (env kwargs, entries), entries in a suite's form: {"label", "scenario" (`Scenario.to_dict()`),
    "window" [TRANSIENT, duration]} (the suites' transient, `ehss_gym.benchmark.suite.TRANSIENT`)."""
    from agents.tasks.base import plant_kwargs
    from ehss_gym import EHSSVectorEnv

    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be a positive number of scenarios, got {n!r}")
    kwargs = plant_kwargs(env_id, env_kwargs)
    env = EHSSVectorEnv(n, **kwargs)
    env.reset(seed=seed)
    duration = env.config.duration
    env.close()
    entries = [{"label": f"{env_id.split('/')[-1]}-s{seed + i}", "scenario": sc.to_dict(),
                "window": [TRANSIENT, duration]} for i, sc in enumerate(env.scenarios)]
    return kwargs, entries


class GainSetBatch:
    """K `EsoArise` controllers over one vector env of K n envs, controller k on envs k n ... k n + n - 1 (the
    SB3-style `predict` of `baselines.base.BatchPolicy`)."""

    def __init__(self, env: Any, gain_sets: Sequence[dict[str, Any]], n: int) -> None:
        base, config = env.unwrapped, env.unwrapped.config
        if env.num_envs != len(gain_sets) * n:
            raise ValueError(f"the env has {env.num_envs} envs, {len(gain_sets)} gain sets x {n} scenarios need "
                             f"{len(gain_sets) * n}")
        self.n = n
        self.controllers = [EsoArise(base.obs_index, config.sensors, config.dt, config.u_max, n, **gains)
                            for gains in gain_sets]

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        blocks = [slice(k * self.n, (k + 1) * self.n) for k in range(len(self.controllers))]
        starts = [None if episode_start is None else episode_start[b] for b in blocks]
        return np.concatenate([c.predict(observation[b], episode_start=start)[0]
                               for b, start, c in zip(blocks, starts, self.controllers, strict=True)]), state


def run_gain_sets(env_kwargs: dict[str, Any], entries: Sequence[dict[str, Any]],
                  gain_sets: Sequence[dict[str, Any]]) -> list[list[dict[str, Any]]]:
    """Every gain set (`EsoArise` keyword arguments) on every entry (a suite's or `training_scenarios`'), in
    one batch; returns per gain set the episodes' metrics (`episode_metrics`, with "index" and "label"), in
    the entries' order. Unknown or bad gains raise before anything runs."""
    from ehss_gym import EHSSVectorEnv

    n, k_sets = len(entries), len(gain_sets)
    if n == 0 or k_sets == 0:
        raise ValueError(f"need at least one scenario and one gain set, got {n} and {k_sets}")
    env = EHSSVectorEnv(num_envs=n * k_sets, **env_kwargs)
    policy = GainSetBatch(env, gain_sets, n)
    t_end = np.tile([entry["window"][1] for entry in entries], k_sets)
    if t_end.max() > env.config.duration:
        raise ValueError(f"the entries' windows end at {t_end.max()} s, after the env's {env.config.duration} s")
    tr = drive(env, policy, t_end, "eso-arise gain sets",
               options={"scenario": [entry["scenario"] for entry in entries] * k_sets})
    env.close()
    t = np.arange(tr.error.shape[0]) * tr.dt
    out = []
    for g in range(k_sets):
        episodes = []
        for i, entry in enumerate(entries):
            j, m = g * n + i, tr.length[g * n + i] + 1
            metrics = episode_metrics(t[:m], tr.error[:m, j], tr.action[:m, j], str(tr.failure[j]), entry["window"],
                                      tr.dt)
            episodes.append({"index": i, "label": entry["label"], **metrics})
        out.append(episodes)
    return out


def aggregate(episodes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One gain set's scores over its episodes: "mean_log10" (mean log10 of the benchmark's scored error, in
    metres, the grid's objective), "iqm" and "median" [m], the "failures" and "limit_cycles" shares, and
    "objective" = mean_log10 + LIMIT_CYCLE_DECADES x limit_cycles (`objective`; lower is better). The errors are
    the benchmark's (`scored_error` [mm]) in metres, the unit of the committed studies and gains."""
    s = error_summary(scored_error(episodes) * M_PER_MM)
    cycles = float(np.mean([ep["limit_cycle"] for ep in episodes]))
    return {"objective": objective(s["mean_log10"], cycles), "mean_log10": s["mean_log10"],
            "iqm": s["iqm"], "median": s["median"],
            "failures": float(np.mean([bool(ep["failure"]) for ep in episodes])), "limit_cycles": cycles,
            "median_u_hf_rms": float(np.median([ep["u_hf_rms"] for ep in episodes]))}
