"""Tuning ESO-ARISE on a training distribution: the gains of the rival `eso-arise-tuned` (`baselines.tuned`).

A grid over the observer bandwidth omega0 and a common scale of the feedback gains k3 and kr (the gains the
plant's stiff oil and delays make or break; k1, k2, k3r, beta and the adaptation keep the article's values),
each gain set run on the same `TUNE_SCENARIOS` scenarios of the training env (seed `TUNE_SEED` of `agents.seeds`,
so disjoint from the benchmark suites, which no `reset(seed=n)` reproduces: see `ehss_gym.benchmark.suite`). The
objective is the mean over scenarios of log10 of the scored mean abs(e) (`agents.episodes`), the quantity the
benchmark's normalised score is built on: every decade counts the same, and a failure or a limit cycle costs its
decades.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from agents.episodes import run_scenarios
from agents.seeds import TUNE_SCENARIOS, TUNE_SEED
from baselines import make_policy
from baselines.eso_arise import ARTICLE_GAINS, EsoArise
from baselines.tuned import GAINS_FILE

#: observer bandwidths [rad/s], a factor sqrt(2) apart around the article's 100
OMEGA0 = (25.0, 35.0, 50.0, 70.0, 100.0, 140.0, 200.0, 280.0, 400.0, 560.0, 800.0, 1130.0)
#: factors on the article's k3 = 0.08 and kr = 0.012 (applied to both)
FEEDBACK_SCALE = (0.125, 0.25, 0.5, 1.0, 2.0)


def grid() -> list[dict[str, float]]:
    """The candidate gain sets, as `EsoArise` keyword arguments."""
    return [{"omega0": w, "k3": ARTICLE_GAINS["k3"] * s, "kr": ARTICLE_GAINS["kr"] * s} for w in OMEGA0
            for s in FEEDBACK_SCALE]


def tune(env_id: str, n: int = TUNE_SCENARIOS, seed: int = TUNE_SEED, progress: bool = True) -> dict[str, Any]:
    """Every gain set of `grid()` on `n` scenarios of `env_id`; returns the best (lowest mean log10 error) with
    the whole grid's scores."""
    from tqdm import tqdm

    rows = []
    for gains in tqdm(grid(), desc=f"tune {env_id}", disable=not progress):
        r = run_scenarios(lambda plant, g=gains: make_policy("eso-arise", plant, **g), env_id, n, seed)
        rows.append({"gains": gains, "mean_log10": r["mean_log10"], "iqm": r["iqm"], "median": r["median"],
                     "failures": r["failures"]})
    best = min(rows, key=lambda row: row["mean_log10"])
    article = next(row for row in rows if row["gains"] == {key: ARTICLE_GAINS[key] for key in ("omega0", "k3", "kr")})
    return {"gains": best["gains"], "mean_log10": best["mean_log10"], "iqm": best["iqm"],
            "article_mean_log10": article["mean_log10"], "article_iqm": article["iqm"], "scenarios": n,
            "seed": seed, "grid": rows}


def write_tuned(env_id: str, result: dict[str, Any], path: str | Path = GAINS_FILE) -> Path:
    """Store `result` as the entry of `env_id` in the gains file (the other entries are kept)."""
    from ehss_gym.io import write_json

    path = Path(path)
    table = json.loads(path.read_text()) if path.is_file() else {}
    table[env_id] = result
    unknown = set(result["gains"]) - set(EsoArise.__init__.__kwdefaults__)
    if unknown:
        raise ValueError(f"tuned gains {sorted(unknown)} are not EsoArise gains")
    return write_json(path, dict(sorted(table.items())))
