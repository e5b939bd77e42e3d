"""A stronger rival: optuna's TPE over all of ESO-ARISE's gains on a training distribution, against the grid.

Search space (log-uniform, around the article's values, section 6 of the article):

==============  =========  =====================  ==============================================
gain            article    range                  unit
==============  =========  =====================  ==============================================
k1              200        50 - 800               1/s
k2              180        45 - 720               1/s
k3              0.08       0.005 - 0.32           V/(m/s^2)
kr              0.012      0.00075 - 0.048        V/(m/s^2)
beta            0.05       0.005 - 0.5            V/s
omega0          100        20 - 1600              rad/s
gamma_scale     1          0.01 - 100             factor on the adaptation rates Gamma (all four)
==============  =========  =====================  ==============================================

k3r keeps the article's 0.08 and the projection bounds theirs. The ranges hold every point of `agents.rivals.grid`'s
grid (omega0 25-1130 rad/s, k3 0.01-0.16, kr 0.0015-0.024).

Objective (lower is better), on `TRIAL_SCENARIOS` scenarios of the training env drawn by `reset(seed=TUNE_SEED)`
(the first of the grid's `agents.rivals.grid.TUNE_SCENARIOS`, so the same kind and seeds), episodes cut to
`TRIAL_DURATION` = 3 s (the budget: 3 x 300 trials on one shared core) and scored after the 1 s transient:
`agents.rivals.gainsets.aggregate`'s "objective", the grid's mean log10 error plus `LIMIT_CYCLE_DECADES` per
limit-cycle episode (the benchmark's flag: a tuning that chatters is no rival).

Trial 0 is the grid's winner (`baselines/tuned_gains.json`) and trial 1 the article's gains, so TPE starts from
what the grid found. The sampler of trial t is `TPESampler(seed=seed + t, multivariate=True)`: trial t is a
function of the seed and trials 0..t-1 alone, so a study resumed from its journal (`study.json`, rewritten
atomically after every trial) is the same as one run without a break. The winner: the `RERANK` best trials and
the grid's winner re-scored on all `TUNE_SCENARIOS` tuning scenarios with full 5 s episodes, the lowest
objective there (the grid's winner itself if none beats it: then there is no TPE rival). Then the
winner and the grid's winner are compared on `HOLDOUT_SCENARIOS` held-back training scenarios (seed
`HOLDOUT_SEED`: neither the tuning seeds, nor agents.train's EVAL_SEED, nor any suite; `agents.seeds`). The TPE
winner is installed as a rival (`baselines/tpe_gains.json`) only where it is better there: a lower objective and no more
limit cycles.
"""

from __future__ import annotations

import io
import json
import time
from pathlib import Path
from typing import Any

from agents.rivals.gainsets import LIMIT_CYCLE_DECADES, aggregate, run_gain_sets, training_scenarios
from agents.seeds import HOLDOUT_SCENARIOS, HOLDOUT_SEED, SAMPLER_SEED, TUNE_SCENARIOS, TUNE_SEED
from baselines.eso_arise import ARTICLE_GAINS, GAMMA
from baselines.tuned import GAINS_FILE, TPE_GAINS_FILE

#: name -> (article value, low, high) of the log-uniform search space (the article's: `ARTICLE_GAINS`; its Gamma
#: is gamma_scale 1)
SPACE: dict[str, tuple[float, float, float]] = {
    "k1": (ARTICLE_GAINS["k1"], 50.0, 800.0),
    "k2": (ARTICLE_GAINS["k2"], 45.0, 720.0),
    "k3": (ARTICLE_GAINS["k3"], 0.005, 0.32),
    "kr": (ARTICLE_GAINS["kr"], 0.00075, 0.048),
    "beta": (ARTICLE_GAINS["beta"], 0.005, 0.5),
    "omega0": (ARTICLE_GAINS["omega0"], 20.0, 1600.0),
    "gamma_scale": (1.0, 0.01, 100.0),
}
TRIALS = 300
TRIAL_SCENARIOS = 32
#: episode length of a trial [s] (metrics over [1 s, TRIAL_DURATION]): the budget of 3 x 300 trials on one
#: shared core; the re-ranking and the held-back comparison run the full 5 s episodes
TRIAL_DURATION = 3.0
RERANK = 10


def gains_of(params: dict[str, float]) -> dict[str, Any]:
    """`EsoArise` keyword arguments of a point of `SPACE` (gamma_scale multiplies the article's Gamma); gains
    absent from `params` keep the article's values."""
    unknown = set(params) - set(SPACE)
    if unknown:
        raise ValueError(f"unknown search parameters {sorted(unknown)}; valid: {list(SPACE)}")
    gains: dict[str, Any] = {key: float(value) for key, value in params.items() if key != "gamma_scale"}
    if "gamma_scale" in params:
        gains["gamma"] = [float(params["gamma_scale"]) * g for g in GAMMA]
    return gains


def params_of(gains: dict[str, Any]) -> dict[str, float]:
    """The point of `SPACE` of a gain set (the article's value for every gain it does not set)."""
    params = {key: float(gains.get(key, article)) for key, (article, _, _) in SPACE.items() if key != "gamma_scale"}
    gamma = gains.get("gamma", GAMMA)
    params["gamma_scale"] = float(gamma[0] / GAMMA[0])
    if any(abs(g / a - params["gamma_scale"]) > 1e-9 * params["gamma_scale"] for g, a in zip(gamma, GAMMA,
                                                                                             strict=True)):
        raise ValueError(f"gamma {gamma!r} is not a common scale of the article's {GAMMA}")
    return params


def grid_gains(env_id: str, gains_file: str | Path = GAINS_FILE) -> dict[str, Any]:
    """The grid's winner on `env_id` (`ehss-gym tune`, baselines/tuned_gains.json)."""
    table = json.loads(Path(gains_file).read_text())
    if env_id not in table:
        raise ValueError(f"no grid-tuned gains for {env_id!r} in {gains_file}; run `ehss-gym tune --env {env_id}`")
    return dict(table[env_id]["gains"])


def _distributions() -> dict[str, Any]:
    from optuna.distributions import FloatDistribution

    return {key: FloatDistribution(low, high, log=True) for key, (_, low, high) in SPACE.items()}


def _load_journal(path: Path, meta: dict[str, Any]) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    journal = json.loads(path.read_text())
    if journal["meta"] != meta:
        raise ValueError(f"{path} is a study of {journal['meta']}, not of {meta}: use another --out folder")
    return journal["trials"]


def run_study(env_id: str, out: str | Path, trials: int = TRIALS, scenarios: int = TRIAL_SCENARIOS,
              seed: int = SAMPLER_SEED, duration: float = TRIAL_DURATION, progress: bool = True,
              grid_file: str | Path = GAINS_FILE) -> list[dict]:
    """Run (or resume) the TPE study of `env_id` in folder `out` up to `trials` trials; returns the journal's
    trials: {"number", "params", "gains", "scores" (`aggregate`), "seconds"}."""
    import optuna
    from tqdm import tqdm

    from ehss_gym.io import write_json

    for label, value in (("trials", trials), ("scenarios", scenarios)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{label} must be a positive integer, got {value!r}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    out = Path(out)
    path = out / "study.json"
    start_points = [params_of(grid_gains(env_id, grid_file)), params_of({})]
    meta = {"env_id": env_id, "scenarios": scenarios, "duration": duration, "tune_seed": TUNE_SEED,
            "sampler_seed": seed,
            "space": {key: list(v) for key, v in SPACE.items()}, "limit_cycle_decades": LIMIT_CYCLE_DECADES,
            "start_points": start_points}
    done = _load_journal(path, meta)
    kwargs, entries = training_scenarios(env_id, scenarios, TUNE_SEED, {"duration": duration})
    dists = _distributions()
    study = optuna.create_study(direction="minimize")
    study.add_trials([optuna.trial.create_trial(params=row["params"], distributions=dists,
                                                value=row["scores"]["objective"]) for row in done])
    bar = tqdm(total=trials, initial=min(len(done), trials), desc=f"tpe {env_id}", disable=not progress)
    while len(done) < trials:
        number = len(done)
        study.sampler = optuna.samplers.TPESampler(seed=seed + number, multivariate=True)
        if number < len(start_points):
            study.enqueue_trial(start_points[number])
        trial = study.ask(dists)
        tic = time.perf_counter()
        scores = aggregate(run_gain_sets(kwargs, entries, [gains_of(trial.params)])[0])
        study.tell(trial, scores["objective"])
        done.append({"number": number, "params": trial.params, "gains": gains_of(trial.params), "scores": scores,
                     "seconds": time.perf_counter() - tic})
        write_json(path, {"meta": meta, "trials": done})
        bar.update(1)
        bar.set_postfix(best=f"{min(row['scores']['objective'] for row in done):.3f}")
    bar.close()
    return done[:trials]


def select(env_id: str, rows: list[dict[str, Any]], rerank: int = RERANK, n: int = TUNE_SCENARIOS
           ) -> dict[str, Any]:
    """The winner of a study: its `rerank` best trials (by objective) and trial 0 (the grid's winner) re-scored
    on `n` tuning scenarios (seed TUNE_SEED) with full episodes, the lowest there; returns {"number", "gains",
    "params", "scores" (on the n scenarios), "reranked": [[number, objective], ...]}."""
    best = sorted(rows, key=lambda row: row["scores"]["objective"])[:rerank]
    # the grid's winner (trial 0) competes at full length too: the trials' shorter episodes can hide a limit
    # cycle that builds up later, so a trial ahead of it there need not be ahead over 5 s
    if all(row["number"] != 0 for row in best):
        best.append(next(row for row in rows if row["number"] == 0))
    kwargs, entries = training_scenarios(env_id, n, TUNE_SEED)
    scores = [aggregate(eps) for eps in run_gain_sets(kwargs, entries, [row["gains"] for row in best])]
    k = min(range(len(best)), key=lambda i: scores[i]["objective"])
    return {"number": best[k]["number"], "gains": best[k]["gains"], "params": best[k]["params"],
            "scores": scores[k], "reranked": [[row["number"], s["objective"]] for row, s in zip(best, scores,
                                                                                             strict=True)]}


def compare(env_id: str, candidates: dict[str, dict[str, Any]], n: int = HOLDOUT_SCENARIOS,
            seed: int = HOLDOUT_SEED) -> dict[str, dict[str, Any]]:
    """Each candidate gain set (name -> gains) on `n` held-back training scenarios drawn with `seed`:
    name -> `aggregate` scores."""
    kwargs, entries = training_scenarios(env_id, n, seed)
    names = list(candidates)
    results = run_gain_sets(kwargs, entries, [candidates[name] for name in names])
    return {name: aggregate(eps) for name, eps in zip(names, results, strict=True)}


def better(tpe: dict[str, Any], grid: dict[str, Any]) -> bool:
    """Whether TPE's held-back scores beat the grid's: a lower objective and no more limit cycles."""
    return tpe["objective"] < grid["objective"] and tpe["limit_cycles"] <= grid["limit_cycles"]


#: training distribution -> (short name, the TPE rival's name); the grid's rivals are `baselines.tuned.RIVALS`
DISTRIBUTIONS = {
    "ehss_gym/EHSS-Robust-v0": ("robust", "eso-arise-tpe"),
    "ehss_gym/EHSS-v0": ("wide", "eso-arise-tpe-wide"),
    "ehss_gym/EHSS-Realistic-v0": ("realistic", "eso-arise-tpe-realistic"),
}


def default_out(env_id: str) -> Path:
    """The run folder of `env_id`'s study: results/agents/rivals/<robust|wide|realistic>."""
    if env_id not in DISTRIBUTIONS:
        raise ValueError(f"no TPE rival is defined for {env_id!r}; valid: {list(DISTRIBUTIONS)}")
    return Path("results/agents/rivals") / DISTRIBUTIONS[env_id][0]


def plot_objective(rows: list[dict[str, Any]], path: str | Path, title: str) -> Path:
    """The objective of every trial and its running best against the trial number, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ehss_gym.io import write_atomic

    x = np.array([row["number"] for row in rows])
    y = np.array([row["scores"]["objective"] for row in rows])
    cycles = np.array([row["scores"]["limit_cycles"] > 0 for row in rows])
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    ax.scatter(x[~cycles], y[~cycles], s=9, color="tab:blue", label="trial, no limit cycle")
    ax.scatter(x[cycles], y[cycles], s=9, color="tab:orange", label="trial with limit cycles (penalised)")
    ax.plot(x, np.minimum.accumulate(y), color="black", lw=1.5, label="best so far")
    ax.axhline(y[0], color="tab:green", ls="--", lw=1, label="trial 0: the grid's winner")
    # the worst trials (failures, chatter) would squash the range where the search converges
    ax.set_ylim(np.min(y) - 0.05, np.percentile(y, 90) + 0.2)
    ax.set_xlabel("trial")
    ax.set_ylabel(f"mean log10(error / m) + {LIMIT_CYCLE_DECADES:g} x limit-cycle share")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return write_atomic(path, buf.getvalue())


def _row(name: str, s: dict[str, Any]) -> str:
    return (f"| {name} | {s['objective']:.3f} | {s['mean_log10']:.3f} | {s['iqm'] * 1e6:.3g} | "
            f"{s['median'] * 1e6:.3g} | {100 * s['limit_cycles']:.1f} % | {100 * s['failures']:.1f} % | "
            f"{s['median_u_hf_rms']:.4f} |")


def report(env_id: str, out: str | Path, rows: list[dict[str, Any]], grid_file: str | Path = GAINS_FILE,
           gains_file: str | Path = TPE_GAINS_FILE) -> dict[str, Any]:
    """The study's summary in `out` (summary.json, summary.md, objective.png): its best trial, the winner
    (`select`), the held-back comparison with the grid's winner and the article's gains (`compare`); where
    the winner is `better`, its gains become the entry of `env_id` in `gains_file` (else that entry is
    removed). Returns the summary."""
    from ehss_gym.benchmark.evaluate import provenance
    from ehss_gym.io import write_atomic, write_json

    out = Path(out)
    short, rival = DISTRIBUTIONS[env_id]
    winner = select(env_id, rows)
    held = compare(env_id, {"tpe": winner["gains"], "grid": grid_gains(env_id, grid_file), "article": {}})
    wins = better(held["tpe"], held["grid"])
    best = min(rows, key=lambda row: row["scores"]["objective"])
    meta = json.loads((out / "study.json").read_text())["meta"]
    summary = {
        "env_id": env_id, "trials": len(rows), "trial_scenarios": meta["scenarios"],
        "trial_duration": meta["duration"], "sampler_seed": meta["sampler_seed"], "tune_seed": TUNE_SEED,
        "holdout_seed": HOLDOUT_SEED, "holdout_scenarios": HOLDOUT_SCENARIOS,
        "limit_cycle_decades": LIMIT_CYCLE_DECADES, "space": {key: list(v) for key, v in SPACE.items()},
        "best_trial": {key: best[key] for key in ("number", "params", "gains", "scores")},
        "winner": winner, "grid_gains": grid_gains(env_id, grid_file), "holdout": held, "tpe_better": wins,
        "rival": rival if wins else None, "seconds": sum(row["seconds"] for row in rows),
        "provenance": provenance(),
    }
    write_json(out / "summary.json", summary)
    plot_objective(rows, out / "objective.png", f"TPE on {env_id}: {len(rows)} trials, "
                   f"{summary['trial_scenarios']} scenarios of {meta['duration']:g} s each (seed {TUNE_SEED})")
    fmt = {key: f"{value:.4g}" for key, value in winner["params"].items()}
    lines = [
        f"# TPE rival on {env_id}", "",
        f"{len(rows)} TPE trials (optuna, multivariate, sampler seed of trial t = {meta['sampler_seed']} + t), "
        f"{summary['trial_scenarios']} training scenarios of {meta['duration']:g} s each (`reset(seed={TUNE_SEED})`), "
        f"objective = mean log10 of the scored mean |e| [m] + {LIMIT_CYCLE_DECADES:g} per limit-cycle share. "
        f"Winner: the best {RERANK} trials and trial 0 (the grid's winner) re-scored on {TUNE_SCENARIOS} tuning "
        f"scenarios with 5 s episodes; trial {winner['number']}: "
        + ", ".join(f"{key} {value}" for key, value in fmt.items()) + ".", "",
        f"Held-back training scenarios (`reset(seed={HOLDOUT_SEED})`, {HOLDOUT_SCENARIOS} scenarios, no suite):", "",
        "| gains | objective | mean log10 | IQM [um] | median [um] | limit cycles | failures | median u_hf_rms |",
        "|---|---|---|---|---|---|---|---|",
        _row(f"TPE winner (trial {winner['number']})", held["tpe"]),
        _row(f"grid winner {summary['grid_gains']}", held["grid"]),
        _row("article", held["article"]), "",
        (f"TPE is better (lower objective, no more limit cycles): installed as `{rival}` "
         f"(`baselines.tuned:{rival.replace('-', '_')}`, gains in baselines/tpe_gains.json)." if wins else
         "TPE is not better than the grid on the held-back scenarios: no TPE rival for this distribution."),
        "", f"Regenerate: `ehss-gym tune --method tpe --env {env_id} --out {out}` (resumes the study in "
        f"{out}/study.json; objective over trials: objective.png).", ""]
    write_atomic(out / "summary.md", "\n".join(lines))
    write_atomic(out.parent / "tables.md", overview(out.parent))
    _install(env_id, summary if wins else None, out, gains_file)
    return summary


def overview(folder: str | Path) -> str:
    """The markdown table of every study summary in `folder`'s subfolders: grid winner against TPE winner on the
    held-back training scenarios."""
    lines = ["# TPE rivals against the grid's, on held-back training scenarios", "",
             f"Each distribution: {HOLDOUT_SCENARIOS} scenarios of `reset(seed={HOLDOUT_SEED})` (neither the tuning "
             "seeds nor a suite), 5 s episodes scored after 1 s. Objective = mean log10 of the scored mean |e| [m] "
             f"+ {LIMIT_CYCLE_DECADES:g} x the limit-cycle share (lower is better). Written by "
             "`ehss-gym tune --method tpe --env ID` (one folder per distribution: summary.md, objective.png).", "",
             "| distribution, gains | objective | mean log10 | IQM [um] | median [um] | limit cycles | failures "
             "| median u_hf_rms |", "|---|---|---|---|---|---|---|---|"]
    for env_id, (short, _) in DISTRIBUTIONS.items():
        path = Path(folder) / short / "summary.json"
        if not path.is_file():
            continue
        summary = json.loads(path.read_text())
        held = summary["holdout"]
        number = summary["winner"]["number"]
        verdict = (f"rival `{summary['rival']}`" if summary["tpe_better"] else
                   "no trial beat the grid's winner over 5 s: no rival" if number == 0 else "not better: no rival")
        lines += [_row(f"{env_id}: TPE (trial {number} of {summary['trials']}; {verdict})", held["tpe"]),
                  _row(f"{env_id}: grid {summary['grid_gains']}", held["grid"]),
                  _row(f"{env_id}: article", held["article"])]
    return "\n".join(lines) + "\n"


def _install(env_id: str, summary: dict[str, Any] | None, out: Path, gains_file: str | Path) -> None:
    from ehss_gym.io import write_json

    path = Path(gains_file)
    table = json.loads(path.read_text()) if path.is_file() else {}
    table.pop(env_id, None)
    if summary is not None:
        table[env_id] = {"gains": summary["winner"]["gains"], "params": summary["winner"]["params"],
                         "study": str(out / "study.json"), "trial": summary["winner"]["number"],
                         "trials": summary["trials"], "trial_scenarios": summary["trial_scenarios"],
                         "trial_duration": summary["trial_duration"],
                         "tune_seed": TUNE_SEED, "holdout": summary["holdout"], "holdout_seed": HOLDOUT_SEED,
                         "holdout_scenarios": HOLDOUT_SCENARIOS, "git_commit": summary["provenance"]["git_commit"]}
    write_json(path, dict(sorted(table.items())))
