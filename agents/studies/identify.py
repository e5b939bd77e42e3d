"""Can a policy tell, from what it observes, which ESO-ARISE gain set suits a scenario? The best-gains bound's headroom,
tested out of sample on training scenarios.

The best-gains bound (`agents.studies.gain_bound`) picks per scenario the best of the grid's gain sets by looking at the
outcome, and its error is a fraction of the rival's. A gain scheduler can only win that back if the choice is
predictable from something it could know. This study draws n training scenarios of a plant task (never a suite),
runs every grid gain set the gain-scheduling task can reach from its base
(`agents.tasks.gain_schedule.GainScheduleConfig`'s default multiplier ranges around the rival's gains) on each
(`agents.rivals.gainsets.run_gain_sets`), and scores, with k-fold cross-validation over scenarios, selectors that
choose one gain set per scenario from

- "observation at t s": the gain scheduler's observation (`agents.tasks.gain_schedule.GainObservation`, decisions at
  50 Hz) after t seconds under the base's gains, what a scheduler sees before it has changed anything;
- "true parameters": every numeric plant parameter of the scenario (`Scenario.to_dict()["params"]`: the
  hydraulics, valve, friction, dead zone, sensor noise, delay) and the reference's class, which no policy sees:
  an upper bound on identification.

A selector is fitted on the other folds' scenarios only (features and every gain set's outcome) and predicts the
objective of every gain set for the held-out ones, choosing the lowest: ridge regression on standardised
features (`RIDGE`), or the mean over the `KNN` nearest training scenarios. The objective of an episode is
`agents.rivals.gainsets`': log10 of the scored mean |e| plus `LIMIT_CYCLE_DECADES` for a limit cycle. Beside them: the
rival (the base's gains), the best single gain set of the training folds, the best single gain set per reference
class, and the best gains in hindsight (a bound). Every row is scored on the same scenarios: IQM of the scored mean
|e| (`ehss_gym.benchmark.scoring`), limit-cycle rate and the paired geometric-mean ratio to the rival with its
bootstrap interval.

    ehss-gym study identify --env ehss_gym/EHSS-Realistic-v0 --out results/agents/ablations/gain-identification
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from agents.rivals.gainsets import LIMIT_CYCLE_DECADES, run_gain_sets, training_scenarios
from agents.rivals.gainsets import objective as tuners_objective

#: scenarios of the study and their seed (`agents.seeds.IDENTIFY`: disjoint from the suites and every other range)
from agents.seeds import IDENTIFY_SCENARIOS as SCENARIOS
from agents.seeds import IDENTIFY_SEED as SEED

#: times [s] at which the gain scheduler's observation is taken
TIMES = (0.2, 0.5, 1.0)
FOLDS = 4
#: ridge penalty on the standardised features, and the neighbours of the kNN selector
RIDGE, KNN = 10.0, 20
#: gain sets per batch of `run_gain_sets` (as `agents.studies.gain_bound`)
CHUNK = 10


def reachable_sets(env_id: str) -> tuple[list[dict[str, float]], int]:
    """The grid's gain sets (`agents.rivals.grid.grid()`) that the gain-scheduling task's default multiplier ranges
    reach from its base (the rival of `env_id`), and the index of the base's own gains among them."""
    from agents.rivals.grid import grid
    from agents.tasks.gain_schedule import GainScheduleConfig

    config = GainScheduleConfig().resolved(env_id)
    base = config.base_kwargs
    (w_lo, w_hi), (k_lo, k_hi) = config.omega0_range, config.k_range

    def within(ratio: float, lo: float, hi: float) -> bool:
        return lo * (1 - 1e-9) <= ratio <= hi * (1 + 1e-9)

    sets = [g for g in grid() if within(g["omega0"] / base["omega0"], w_lo, w_hi)
            and within(g["k3"] / base["k3"], k_lo, k_hi)]
    matches = [i for i, g in enumerate(sets) if all(np.isclose(g[key], base[key]) for key in ("omega0", "k3", "kr"))]
    if not matches:
        raise ValueError(f"the base gains {base} of {env_id} are not a point of the grid")
    return sets, matches[0]


def observation_features(env_kwargs: dict[str, Any], entries: Sequence[dict[str, Any]], env_id: str,
                         times: Sequence[float] = TIMES) -> tuple[dict[float, np.ndarray], list[str]]:
    """The gain scheduler's observation (N, n_obs) after each of `times` [s] on every entry, the base's gains held
    (action 0), and the observation's entry names."""
    from agents.tasks.gain_schedule import GainScheduleVectorEnv

    n = len(entries)
    env = GainScheduleVectorEnv(n, task=env_id, gains={"decision_rate": 50.0}, autoreset_mode="same_step",
                                **env_kwargs)
    period = env.hold * env.config.dt
    steps = {t: int(round(t / period)) for t in times}
    bad = [t for t, k in steps.items() if k < 1 or not np.isclose(k * period, t)]
    if bad:
        raise ValueError(f"times must be positive multiples of the decision period {period} s, got {bad}")
    env.reset(options={"scenario": [entry["scenario"] for entry in entries]})
    out = {}
    for k in range(1, max(steps.values()) + 1):
        obs, *_ = env.step(np.zeros((n, 2)))
        out.update({t: obs.astype(np.float64) for t, kt in steps.items() if kt == k})
    names = list(env.observer.names)
    env.close()
    return out, names


def parameter_features(entries: Sequence[dict[str, Any]]) -> tuple[np.ndarray, list[str]]:
    """(N, n) features no policy sees: the scenario's finite numeric plant parameters as sign(p) log(1 + |p| /
    mean |p|), and the reference's class one-hot."""
    params = [entry["scenario"]["params"] for entry in entries]
    keys = [key for key, value in params[0].items() if isinstance(value, (int, float)) and not isinstance(value, bool)
            and all(np.isfinite(float(p[key])) for p in params)]
    p = np.array([[float(row[key]) for key in keys] for row in params])
    scale = np.abs(p).mean(axis=0)
    scaled = np.sign(p) * np.log1p(np.abs(p) / np.where(scale > 0, scale, 1.0))
    kinds = sorted({entry["scenario"]["trajectory"]["kind"] for entry in entries})
    one_hot = np.array([[entry["scenario"]["trajectory"]["kind"] == kind for kind in kinds] for entry in entries],
                       dtype=np.float64)
    return np.hstack([scaled, one_hot]), keys + [f"trajectory={kind}" for kind in kinds]


def folds_of(n: int, k: int = FOLDS, seed: int = 0) -> np.ndarray:
    """The fold (0 .. k-1) of each of n scenarios: a fixed random partition."""
    if not 2 <= k <= n:
        raise ValueError(f"need 2 <= folds <= scenarios, got {k} folds for {n} scenarios")
    return np.random.default_rng(seed).permutation(n) % k


def _standardise(train: np.ndarray, test: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    keep = train.std(axis=0) > 1e-12
    mu, sd = train[:, keep].mean(axis=0), train[:, keep].std(axis=0)
    return (train[:, keep] - mu) / sd, (test[:, keep] - mu) / sd


def ridge(x_train: np.ndarray, y_train: np.ndarray, x_test: np.ndarray, lam: float = RIDGE) -> np.ndarray:
    """Predicted objectives (N_test, K): ridge regression of every gain set's objective on standardised features
    (intercept unpenalised)."""
    a, b = _standardise(x_train, x_test)
    a1, b1 = np.c_[a, np.ones(len(a))], np.c_[b, np.ones(len(b))]
    penalty = lam * np.eye(a1.shape[1])
    penalty[-1, -1] = 0.0
    return b1 @ np.linalg.solve(a1.T @ a1 + penalty, a1.T @ y_train)


def nearest(x_train: np.ndarray, y_train: np.ndarray, x_test: np.ndarray, k: int = KNN) -> np.ndarray:
    """Predicted objectives (N_test, K): the mean over the k nearest training scenarios (standardised features)."""
    a, b = _standardise(x_train, x_test)
    d = ((b[:, None, :] - a[None, :, :]) ** 2).sum(axis=-1)
    return y_train[np.argsort(d, axis=1, kind="stable")[:, :min(k, len(a))]].mean(axis=1)


def cross_validated(predict: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray], x: np.ndarray,
                    objective: np.ndarray, folds: np.ndarray) -> np.ndarray:
    """Per scenario, the gain set with the lowest objective `predict` gives it when fitted on the other folds
    (features `x` (N, n), objectives (N, K)): the choice never sees the scenario's own outcomes."""
    choice = np.zeros(len(x), dtype=np.int64)
    for f in np.unique(folds):
        test = folds == f
        choice[test] = np.argmin(predict(x[~test], objective[~test], x[test]), axis=1)
    return choice


def by_class(classes: np.ndarray, objective: np.ndarray, folds: np.ndarray) -> np.ndarray:
    """Per scenario, the gain set with the lowest mean objective over the other folds' scenarios of its class
    (over all of them where none shares it)."""
    choice = np.zeros(len(classes), dtype=np.int64)
    for f in np.unique(folds):
        test, train = folds == f, folds != f
        for c in np.unique(classes[test]):
            same = train & (classes == c)
            choice[test & (classes == c)] = np.argmin(objective[same if same.any() else train].mean(axis=0))
    return choice


def score(choice: np.ndarray, errors: np.ndarray, cycles: np.ndarray, objective: np.ndarray, rival: int
          ) -> dict[str, Any]:
    """The chosen episodes' IQM of the scored mean |e| [mm], limit-cycle rate, mean objective, paired ratio to the
    rival's and the number of distinct gain sets chosen (errors, cycles, objectives: (N, K))."""
    from ehss_gym.benchmark.scoring import iqm, paired_ratio_by_scenario

    rows = np.arange(len(choice))
    e = errors[rows, choice]
    return {"iqm_mm": float(iqm(e)), "limit_cycles": float(np.mean(cycles[rows, choice])),
            "mean_objective": float(np.mean(objective[rows, choice])),
            "vs_rival": paired_ratio_by_scenario(e, errors[:, rival]), "distinct": len(set(choice.tolist()))}


def study(env_id: str, n: int = SCENARIOS, seed: int = SEED, times: Sequence[float] = TIMES, folds: int = FOLDS,
          sets: Sequence[dict[str, float]] | None = None, rival: int | None = None,
          progress: bool = True) -> dict[str, Any]:
    """The study of the module docstring on n training scenarios of `env_id` drawn with `seed`; `sets` (and the
    index `rival` of the base's gains among them) default to `reachable_sets(env_id)`."""
    from tqdm import tqdm

    from ehss_gym.benchmark.scoring import M_PER_MM, scored_error

    if sets is None:
        sets, rival = reachable_sets(env_id)
    elif rival is None or not 0 <= rival < len(sets):
        raise ValueError(f"rival must index the {len(sets)} given gain sets, got {rival!r}")
    env_kwargs, entries = training_scenarios(env_id, n, seed)
    per_set: list[list[dict[str, Any]]] = []
    for first in tqdm(range(0, len(sets), CHUNK), desc=f"gain sets on {n} scenarios", unit="batch",
                      disable=not progress):
        per_set += run_gain_sets(env_kwargs, entries, sets[first:first + CHUNK])
    errors = np.stack([scored_error(episodes) for episodes in per_set], axis=1)
    cycles = np.array([[ep["limit_cycle"] for ep in episodes] for episodes in per_set]).T
    # per episode, on the error in metres as `agents.rivals.gainsets.aggregate` (whose objective it is)
    objective = tuners_objective(np.log10(errors * M_PER_MM), cycles)
    split = folds_of(n, folds)
    observed, obs_names = observation_features(env_kwargs, entries, env_id, times)
    true_x, true_names = parameter_features(entries)
    classes = np.array([entry["scenario"]["trajectory"]["kind"] for entry in entries])
    rows: dict[str, np.ndarray] = {
        "rival (the base's gains)": np.full(n, rival),
        "best single gain set (training folds)": cross_validated(
            lambda _x, y, xt: np.broadcast_to(y.mean(axis=0), (len(xt), y.shape[1])), true_x, objective, split),
        "best gain set per reference class (training folds)": by_class(classes, objective, split),
    }
    for label, x in [*((f"observation at {t:g} s", observed[t]) for t in times), ("true parameters", true_x)]:
        rows[f"{label}, ridge"] = cross_validated(ridge, x, objective, split)
        rows[f"{label}, {KNN}-nearest"] = cross_validated(nearest, x, objective, split)
    rows["BEST GAINS (in hindsight)"] = np.argmin(objective, axis=1)
    ordered = np.sort(objective, axis=1)
    return {"env_id": env_id, "scenarios": n, "seed": seed, "folds": folds, "times": list(times), "sets": list(sets),
            "rival": rival, "features": {"observation": obs_names, "true parameters": true_names},
            "median_gap_decades": {"best_to_second": float(np.median(ordered[:, 1] - ordered[:, 0])),
                                   "best_to_rival": float(np.median(objective[:, rival] - ordered[:, 0]))},
            "rows": {label: {**score(choice, errors, cycles, objective, rival), "choice": choice.tolist()}
                     for label, choice in rows.items()}}


def table(result: dict[str, Any]) -> str:
    """The study as markdown."""
    gap = result["median_gap_decades"]
    lines = [f"# Can the best gains be predicted? ({result['env_id']})", "",
             f"{len(result['sets'])} grid gain sets within the gain scheduler's reach, each run on the same "
             f"{result['scenarios']} training scenarios (seeds {result['seed']} + i, not a suite); each selector "
             f"picks one gain set per scenario, fitted on the other scenarios of a {result['folds']}-fold split "
             "(`agents/studies/identify.py`). IQM of the scored mean abs(e), limit-cycle rate, mean objective "
             "(log10 of the "
             f"scored error in m, plus {LIMIT_CYCLE_DECADES:g} for a limit cycle: what the selectors minimise), "
             "paired geometric-mean ratio to the rival with its 95 % bootstrap interval (< 1: better).", "",
             "| selector | IQM [um] | limit cycles | mean objective | ratio to rival | distinct gain sets |",
             "|---|---|---|---|---|---|"]
    for label, row in result["rows"].items():
        r = row["vs_rival"]
        lines.append(f"| {label} | {row['iqm_mm'] * 1e3:.3g} | {100 * row['limit_cycles']:.1f} % | "
                     f"{row['mean_objective']:.3f} | {r['ratio']:.3f} [{r['ci95'][0]:.3f}, {r['ci95'][1]:.3f}] | "
                     f"{row['distinct']} |")
    lines += ["", f"Median over scenarios of the objective's gap (decades of error, a limit cycle counting "
              f"{LIMIT_CYCLE_DECADES:g}): from the best gain set to the second best {gap['best_to_second']:.3f}, "
              f"to the rival's {gap['best_to_rival']:.3f}."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None, prog: str = "ehss-gym study identify") -> int:
    from agents.studies import study_main

    parser = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="ehss_gym/EHSS-Realistic-v0", help="plant task with a tuned rival")
    parser.add_argument("--scenarios", type=int, default=SCENARIOS, help="training scenarios")
    parser.add_argument("--seed", type=int, default=SEED, help="seed of the scenarios (env i gets seed + i)")
    return study_main(parser, argv, lambda args: study(args.env, args.scenarios, args.seed,
                                                       progress=not args.quiet), table)

