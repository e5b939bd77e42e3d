"""The best-gains bound: for each scenario of a benchmark suite, the best of `agents.rivals.grid.grid()`'s 60
ESO-ARISE gain sets, chosen by looking at that scenario's outcome.

This is a bound, not a policy: no controller can know the outcome before the episode, so it is never a
leaderboard entry and selects nothing (no hyperparameter, checkpoint or rival is chosen with it). It measures the
headroom of a gain scheduler that picks ESO-ARISE's gains from what it observes: how far the per-scenario best
fixed gain set is below the rival's one gain set per distribution.

Every gain set runs on every scenario of the suite (`agents.rivals.gainsets.run_gain_sets`, batched); per scenario the
bound keeps the episode with the lowest scored mean |e| (`ehss_gym.benchmark.scoring.scored_error`: failures
count as the half stroke; ties go to the earlier gain set of the grid), and the bound without limit cycles the
lowest among the episodes the benchmark does not flag as limit cycles (the bound of a scheduler that must not
chatter; where every gain set chatters, the lowest of all). Their IQM (with the bootstrap interval),
failure and limit-cycle rates are computed by the functions the leaderboard uses (`ehss_gym.benchmark.scoring`),
and so are those of the suite's grid rival (the winner of `ehss-gym tune` on the suite's training distribution,
a point of the grid) and of the best single gain set in hindsight (the grid point with the lowest IQM on the
suite: also chosen in hindsight).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.rivals.gainsets import run_gain_sets
from agents.rivals.grid import grid
from ehss_gym.benchmark.scoring import episode_rates, iqm, paired_ratio_by_scenario, scored_error, with_ci

#: the suites whose training distributions have a tuned rival
SUITES = ("robust", "wide", "realistic")
#: gain sets per batch: 10 x 128 scenarios keeps the recorded error and command arrays near 100 MB
CHUNK = 10


def pick(per_set: Sequence[Sequence[dict[str, Any]]], smooth: bool = False) -> list[int]:
    """Per scenario, the index of the gain set whose episode has the lowest scored mean |e| (the first on ties);
    `per_set[k][i]` is gain set k's episode on scenario i. With `smooth`, among the episodes without a limit
    cycle only, where there is one."""
    errors = np.stack([scored_error(episodes) for episodes in per_set])
    if smooth:
        cycles = np.array([[ep["limit_cycle"] for ep in episodes] for episodes in per_set])
        errors = np.where(cycles & ~cycles.all(axis=0), np.inf, errors)
    return [int(k) for k in np.argmin(errors, axis=0)]


def stats(episodes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """IQM and median of the scored mean |e| [mm] with their bootstrap intervals, failure and limit-cycle rates
    (Wilson intervals): the pieces of the leaderboard's `ehss_gym.benchmark.scoring.summarize` (`with_ci`,
    `episode_rates`), under this study's keys."""
    e = scored_error(episodes)
    return {"n": len(e), "iqm_mm": with_ci(e, "iqm"), "median_mm": with_ci(e, "median"), **episode_rates(episodes),
            "median_u_hf_rms": float(np.median([ep["u_hf_rms"] for ep in episodes]))}


def gain_bound(suite_name: str, chunk: int = CHUNK, progress: bool = True) -> dict[str, Any]:
    """The best-gains bound of suite `suite_name` (module docstring): per scenario the chosen gain set and its episode,
    and the aggregates of the bound, the grid rival and the best single gain set in hindsight."""
    from tqdm import tqdm

    from baselines.tuned import tuned_gains
    from ehss_gym.benchmark.suite import load_suite

    suite = load_suite(suite_name)
    sets = grid()
    per_set: list[list[dict[str, Any]]] = []
    for first in tqdm(range(0, len(sets), chunk), desc=f"gain bound {suite_name}", unit="batch",
                      disable=not progress):
        per_set += run_gain_sets(suite.env_kwargs, suite.entries, sets[first:first + chunk])
    chosen, calm = pick(per_set), pick(per_set, smooth=True)
    episodes = [per_set[k][i] for i, k in enumerate(chosen)]
    calm_episodes = [per_set[k][i] for i, k in enumerate(calm)]
    env_id = suite.training_env["id"]
    rival_gains = tuned_gains(env_id)
    rival = sets.index(rival_gains) if rival_gains in sets else None
    single = int(np.argmin([iqm(scored_error(eps)) for eps in per_set]))
    e = scored_error(episodes)
    out = {
        "suite": suite_name, "sha256": suite.sha256, "training_env": env_id,
        "label": "BEST-GAINS BOUND: per scenario the best of the 60 grid gain sets, chosen by looking at the outcome "
                 "(a bound on what a gain scheduler could reach, not a policy)",
        "grid": sets,
        "bound": {**stats(episodes), "distinct_gain_sets": len(set(chosen))},
        "bound_without_limit_cycles": {**stats(calm_episodes), "distinct_gain_sets": len(set(calm))},
        "best_single_in_hindsight": {"gains": sets[single], **stats(per_set[single])},
        "rival": None,
        "scenarios": [{"index": ep["index"], "label": ep["label"], "grid_index": k, "gains": sets[k],
                       **{key: ep[key] for key in ("mu_mm", "failure", "limit_cycle", "u_hf_rms")},
                       "smooth": {"grid_index": j, **{key: calm_ep[key] for key in ("mu_mm", "limit_cycle")}}}
                      for k, ep, j, calm_ep in zip(chosen, episodes, calm, calm_episodes, strict=True)],
    }
    if rival is not None:
        r = scored_error(per_set[rival])
        out["rival"] = {"gains": rival_gains, **stats(per_set[rival]), "bound_vs_rival": paired_ratio_by_scenario(e, r),
                        "bound_without_limit_cycles_vs_rival": paired_ratio_by_scenario(scored_error(calm_episodes), r)}
    return out


def _line(name: str, s: dict[str, Any]) -> str:
    i, m = s["iqm_mm"], s["median_mm"]
    return (f"| {name} | {i['value'] * 1e3:.3g} [{i['ci95'][0] * 1e3:.3g}, {i['ci95'][1] * 1e3:.3g}] | "
            f"{m['value'] * 1e3:.3g} | {100 * s['failure_rate']['value']:.1f} % | "
            f"{100 * s['limit_cycle_rate']['value']:.1f} % | {s['median_u_hf_rms']:.4f} |")


def table(results: Sequence[dict[str, Any]]) -> str:
    """A markdown table of best-gains bounds (one block of rows per suite)."""
    lines = ["# The best-gains bound (a bound, not a policy)", "",
             "Per scenario of each suite, the best of `agents.rivals.grid.grid()`'s 60 ESO-ARISE gain sets, chosen by "
             "looking at the outcome; no controller can do this, so it is never a leaderboard entry. Errors: "
             "the scored mean |e| after the transient (failures count as 50 mm), IQM with its 95 % bootstrap "
             "interval, as the leaderboard. `ehss-gym study gain-bound --suite all --out results/agents/gain-bound` "
             "writes it.",
             "", "| suite, gains | IQM [um] | median [um] | failures | limit cycles | median u_hf_rms |",
             "|---|---|---|---|---|---|"]
    for res in results:
        name = res["suite"]
        lines.append(_line(f"**{name}: best-gains bound** ({res['bound']['distinct_gain_sets']} distinct gain sets)",
                           res["bound"]))
        lines.append(_line(f"**{name}: best-gains bound without limit cycles** "
                           f"({res['bound_without_limit_cycles']['distinct_gain_sets']} distinct gain sets)",
                           res["bound_without_limit_cycles"]))
        if res["rival"] is not None:
            ratios = [res["rival"][key] for key in ("bound_vs_rival", "bound_without_limit_cycles_vs_rival")]
            lines.append(_line(f"{name}: grid rival {res['rival']['gains']} (paired ratio bound / rival "
                               + ", without limit cycles ".join(f"{r['ratio']:.2f} [{r['ci95'][0]:.2f}, "
                                                                 f"{r['ci95'][1]:.2f}]" for r in ratios) + ")",
                               res["rival"]))
        best = res["best_single_in_hindsight"]
        lines.append(_line(f"{name}: best single gain set in hindsight {best['gains']}", best))
    return "\n".join(lines) + "\n"


def write(result: dict[str, Any], out: str | Path) -> Path:
    """`result` as out/<suite>.json, and out/tables.md rebuilt from every <suite>.json of `SUITES` in `out`."""
    from ehss_gym.io import write_atomic, write_json

    out = Path(out)
    path = write_json(out / f"{result['suite']}.json", result)
    done = [json.loads((out / f"{name}.json").read_text()) for name in SUITES if (out / f"{name}.json").is_file()]
    write_atomic(out / "tables.md", table(done))
    return path


def main(argv: list[str] | None = None, prog: str = "ehss-gym study gain-bound") -> int:
    import argparse

    from ehss_gym.extras import require

    parser = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    parser.add_argument("--suite", choices=[*SUITES, "all"], default="all", help="suite (default all three)")
    parser.add_argument("--out", default="results/agents/gain-bound", help="output folder")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    require("tqdm", "tools", prog)
    require("scipy", "tools", prog)
    for name in SUITES if args.suite == "all" else [args.suite]:
        result = gain_bound(name, progress=not args.quiet)
        path = write(result, args.out)
        o = result["bound"]
        print(f"{name}: best-gains bound IQM {o['iqm_mm']['value'] * 1e3:.3g} um, "
              f"{100 * o['limit_cycle_rate']['value']:.1f} % limit cycles, {o['distinct_gain_sets']} distinct gain "
              f"sets; wrote {path}")
    return 0
