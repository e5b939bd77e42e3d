"""The gain scheduler's studies on its training distribution, never on a benchmark suite: trained runs (e.g. the
decision-rate study, or the seeds of a final group) and the rival they schedule on the same fresh scenarios.

The scenarios are a fresh draw of the benchmark suite's distribution for the runs' training env
(`ehss_gym.benchmark.suite.build_suite(name, resample=SEED)`: the suite's size, sensors and scoring window,
scenario i from `SeedSequence(SEED, spawn_key=(i,))`), of which the first `--scenarios` are run; `SEED` (default
`agents.seeds.RESAMPLE_SEED`) must differ from every suite's documented seed, so that no benchmark scenario is
among them. Every episode is scored by the evaluator's own code (`ehss_gym.benchmark.runner.run_episodes`: mean
|e| over the window, the limit-cycle flag, u_hf_rms, u_tv_per_s) and the runs are grouped by their parent folder
and aggregated across seeds as the sweep report does (`agents.sweep.aggregate.group_stats`: IQM over seeds x
scenarios with a stratified bootstrap, the paired ratio to the rival and the probability of improvement over it).

    ehss-gym study gain-schedule --name gains --seed 777001 --scenarios 64 RUN_DIR [RUN_DIR ...]

The committed `results/agents/ablations/gains.{md,json}` are of the final groups (`agents/sweeps/main.yml`,
trained by `ehss-gym train --algo ppo --env E --base B --seed S --hyperparams agents/hyperparams/gains-ppo.yml
--out results/agents/runs/gains-ppo-<dist>/s<S>`) and of the study's runs (not committed, like every
`results/agents/ablations/*-runs/`), each `ehss-gym train --algo ppo --env ehss_gym/EHSS-Realistic-v0 --base
eso-arise-tuned-realistic --seed 100 --hyperparams agents/hyperparams/gains-ppo-<variant>.yml --out
results/agents/ablations/gains-runs/ppo-<variant>-realistic/s100` for the variants 10hz, 50hz, 200hz,
50hz-logstd1, 50hz-logmean, 50hz-logmean-fast and 50hz-norm. The command

    ehss-gym study gain-schedule --name gains --seed 777001 --scenarios 64 \
        results/agents/ablations/gains-runs/*/s100 results/agents/runs/gains-ppo-*/s*

writes `results/agents/ablations/<name>.json` (the aggregates and, per episode, `EPISODE_KEYS`) and `<name>.md`
(the tables).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents.seeds import RESAMPLE_SEED as SEED
from agents.sweep.aggregate import group_stats
from agents.tasks.gain_schedule import default_base
from ehss_gym.io import write_atomic, write_json

OUT_DIR = Path("results/agents/ablations")
#: scenarios per distribution run by default: the first of the fresh draw (`agents.seeds.RESAMPLE`)
SCENARIOS = 64
#: the per-episode entries kept in the JSON (the aggregates are computed from the full episodes)
EPISODE_KEYS = ("index", "label", "mu_mm", "Me_mm", "failure", "limit_cycle", "u_hf_rms", "u_tv_per_s")


def _compact(episodes: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{key: ep[key] for key in EPISODE_KEYS} for ep in episodes]


def suite_for(env_id: str) -> str:
    """The benchmark suite drawn from the training distribution `env_id` (its scenarios' sensors and window)."""
    from ehss_gym.benchmark.suite import SUITES

    names = [name for name, spec in SUITES.items() if spec[2] == env_id and spec[0] is not None
             and name != "held-out"]
    if not names:
        raise ValueError(f"no benchmark suite is drawn from {env_id!r}; valid: "
                         f"{sorted({spec[2] for spec in SUITES.values()})}")
    return names[0]


def fresh_scenarios(env_id: str, seed: int) -> Any:
    """The `Suite` of a fresh draw (seed `seed`) of the distribution of `env_id`'s suite."""
    from ehss_gym.benchmark.suite import SUITES, build_suite, suite_from_dict

    documented = sorted(spec[0] for spec in SUITES.values() if spec[0] is not None)
    if seed in documented:
        raise ValueError(f"seed {seed} draws a benchmark suite's scenarios; pick one outside {documented}")
    return suite_from_dict(build_suite(suite_for(env_id), resample=seed))


def _rival_spec(env_id: str) -> tuple[str, str]:
    """(name, evaluator spec) of the rival the gain scheduler of `env_id` schedules by default."""
    from baselines.tuned import RIVALS

    name = default_base(env_id)
    return name, RIVALS[name].entry_point if name in RIVALS else name


def study(runs: Sequence[str | Path], seed: int, scenarios: int) -> dict[str, Any]:
    """Episodes and aggregates of `runs` (run folders with config.json and model.zip) and of each training
    distribution's rival, on `scenarios` fresh scenarios of that distribution (module docstring)."""
    from ehss_gym.benchmark.runner import run_episodes

    by_env: dict[str, dict[str, list[Path]]] = {}
    for run in map(Path, runs):
        config = json.loads((run / "config.json").read_text())
        if not (run / "model.zip").is_file():
            raise FileNotFoundError(f"{run} has no model.zip (training unfinished?)")
        by_env.setdefault(config["env_id"], {}).setdefault(run.parent.name, []).append(run)
    out: dict[str, Any] = {"seed": seed, "scenarios": scenarios, "distributions": {}}
    for env_id, groups in by_env.items():
        suite = fresh_scenarios(env_id, seed)
        indices = range(min(scenarios, len(suite)))
        rival, spec = _rival_spec(env_id)
        rival_eps = run_episodes(suite, spec, indices)
        dist: dict[str, Any] = {"suite_distribution": suite.name, "rival": rival, "rival_episodes": _compact(rival_eps),
                                "rival_iqm_mm": group_stats([rival_eps], {})["iqm_mm"], "groups": {}}
        dist["rival_limit_cycle_rate"] = group_stats([rival_eps], {})["limit_cycle_rate"]
        for group, folders in sorted(groups.items()):
            per_seed, rows = [], []
            for run in sorted(folders):
                config = json.loads((run / "config.json").read_text())
                evals = json.loads((run / "evaluations.json").read_text())
                eps = run_episodes(suite, str(run / "model.zip"), indices)
                per_seed.append(eps)
                stats = group_stats([eps], {rival: rival_eps})
                rows.append({"run": str(run), "seed": config["seed"], "decision_rate": config["gains"]["decision_rate"],
                             "decisions": evals["timesteps"][-1], "train_wall_s": evals["results"][-1]["wall_s"],
                             "iqm_mm": stats["iqm_mm"]["value"], "ratio": stats["vs"][rival]["ratio"]["ratio"],
                             "limit_cycle_rate": stats["limit_cycle_rate"],
                             "median_u_hf_rms": stats["median_u_hf_rms"],
                             "median_u_tv_per_s": stats["median_u_tv_per_s"], "failure_rate": stats["failure_rate"],
                             "episodes": _compact(eps)})
            dist["groups"][group] = {"runs": rows, "stats": group_stats(per_seed, {rival: rival_eps})}
        out["distributions"][env_id] = dist
    return out


def _um(mm: float) -> str:
    return f"{mm * 1e3:.3g}"


def format_table(result: dict[str, Any], command: str) -> str:
    """The study as markdown: per distribution the rival, every run and every group's aggregate."""
    lines = ["# Gain scheduler on its training distributions", "",
             f"Written by `{command}`. {result['scenarios']} fresh scenarios per distribution (a draw with seed "
             f"{result['seed']} of the distribution of the benchmark suite named, not the suite), scored by the "
             "evaluator's code. IQM of the per-scenario mean |e| in um; ratio: geometric mean of the paired "
             "error ratio to the rival (< 1: better), CI over seeds x scenarios; LC: limit-cycle rate; u_hf: "
             "median u_hf_rms.", ""]
    for env_id, dist in result["distributions"].items():
        lines += [f"## {env_id} (suite distribution `{dist['suite_distribution']}`)", "",
                  f"Rival {dist['rival']}: IQM {_um(dist['rival_iqm_mm']['value'])} um, limit cycles "
                  f"{100 * dist['rival_limit_cycle_rate']:.0f} %.", "",
                  "| run | rate [Hz] | decisions | train wall [s] | IQM [um] | ratio | LC | u_hf | u_tv [1/s] |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for group, g in dist["groups"].items():
            for row in g["runs"]:
                lines.append(f"| {group}/s{row['seed']} | {row['decision_rate']:g} | {row['decisions']} | "
                             f"{row['train_wall_s']:.0f} | {_um(row['iqm_mm'])} | {row['ratio']:.3f} | "
                             f"{100 * row['limit_cycle_rate']:.0f} % | {row['median_u_hf_rms']:.4f} | "
                             f"{row['median_u_tv_per_s']:.2f} |")
        lines += ["", "| group | seeds | IQM [um] (95 % CI) | ratio to rival (95 % CI) | P(better than rival) | LC | "
                  "u_hf |", "|---|---|---|---|---|---|---|"]
        for group, g in dist["groups"].items():
            s = g["stats"]
            vs = s["vs"][dist["rival"]]
            iq, ratio, poi = s["iqm_mm"], vs["ratio"], vs["p_improvement"]
            lines.append(f"| {group} | {s['seeds']} | {_um(iq['value'])} ({_um(iq['ci95'][0])}-{_um(iq['ci95'][1])}) | "
                         f"{ratio['ratio']:.3f} ({ratio['ci95'][0]:.3f}-{ratio['ci95'][1]:.3f}) | "
                         f"{poi['value']:.2f} | {100 * s['limit_cycle_rate']:.0f} % | {s['median_u_hf_rms']:.4f} |")
        lines.append("")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None, prog: str = "ehss-gym study gain-schedule") -> None:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="run folders (config.json, evaluations.json, model.zip)")
    parser.add_argument("--name", default="gains", help="output name: results/agents/ablations/<name>.{md,json}")
    parser.add_argument("--seed", type=int, default=SEED, help="seed of the fresh scenario draw")
    parser.add_argument("--scenarios", type=int, default=SCENARIOS, help="scenarios per distribution")
    parser.add_argument("--out", default=str(OUT_DIR), help="output folder")
    args = parser.parse_args(argv)
    tic = time.perf_counter()
    result = study(args.runs, args.seed, args.scenarios)
    command = (f"ehss-gym study gain-schedule --name {args.name} --seed {args.seed} --scenarios {args.scenarios} "
               + " ".join(args.runs))
    result["command"] = command
    out = Path(args.out)
    write_json(out / f"{args.name}.json", result)
    write_atomic(out / f"{args.name}.md", (format_table(result, command) + "\n").encode())
    print(f"wrote {out / args.name}.md and .json ({time.perf_counter() - tic:.0f} s)")

