"""An ablation of learned agents on a training distribution: the variants of a plan file, each trained with
`agents.train` for the same seeds and decisions, then scored by the benchmark's safe loader on the same fresh
scenarios of the training distribution (never a suite), beside the base controller alone.

    ehss-gym study ablation agents/studies/plans/residual.yml --out results/agents/ablations/residual

## Plan file (YAML)
| key           | meaning                                                                                 |
|---------------|-----------------------------------------------------------------------------------------|
| env_id        | training distribution (a plant task id)                                                 |
| base          | base controller of every variant unless a variant sets its own ("none": pure RL)        |
| timesteps     | decisions per run (the same for every variant)                                          |
| seeds         | training seeds (the same for every variant)                                             |
| scenarios     | scenarios scored per run                                                                |
| scenario_seed | seed of the scored scenarios (env i gets scenario_seed + i), away from `agents.train`'s |
| variants      | name -> {algo, hyperparams (a file in agents/hyperparams), base (optional), set}, or    |
|               | name -> {algo, runs, base (optional)}: trained runs (`runs`/s<seed>/model.zip) to score |

`set` maps dotted keys of the hyperparameter file's entry to values (e.g. `ehss_gym.residual.tau: 0.005`,
`n_envs: 64`); the resolved file is written into the run folder and recorded in its `config.json`.

## Output
`<out>.json`: per variant and seed the run's settings, wall time (training, periodic evaluations included),
decisions/s and the scores of `agents.episodes.run_scenarios` (per scenario and aggregated); `<out>.md`: one
row per variant with the IQM of mean |e| over all seeds x scenarios, the medians of `u_hf_rms` and
`u_tv_per_s`, the limit-cycle and failure rates, decisions/s and wall time. Runs live in `--runs`
(default `<out>-runs/`, not committed); a finished run (model.zip) is not retrained and an interrupted one is
resumed, so rerunning the command continues where it stopped. Processes that run different variants of one
plan (`--only`) may share `--out`: each keeps the others' finished runs in the files it writes.
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from agents.episodes import run_scenarios, scored_errors
from agents.train import HYPERPARAMS_DIR, load_hyperparams, train
from ehss_gym.benchmark.scoring import iqm
from ehss_gym.benchmark.suite import TRANSIENT
from ehss_gym.io import write_atomic, write_report

_PLAN_KEYS = {"env_id", "base", "timesteps", "seeds", "scenarios", "scenario_seed", "variants"}


def load_plan(path: str | Path) -> dict[str, Any]:
    """The plan file (module docstring), checked."""
    plan = yaml.safe_load(Path(path).read_text())
    if not isinstance(plan, dict) or set(plan) != _PLAN_KEYS:
        raise ValueError(f"{path}: a plan needs exactly the keys {sorted(_PLAN_KEYS)}, got "
                         f"{sorted(plan) if isinstance(plan, dict) else plan!r}")
    from baselines import list_controllers

    if plan["base"] not in list_controllers():
        raise ValueError(f"{path}: base must be a base controller {list_controllers()} (it is scored "
                         f"alone beside the variants; a pure-RL variant sets base: none itself), got {plan['base']!r}")
    for name, v in plan["variants"].items():
        trained = isinstance(v, dict) and {"algo", "runs"} <= set(v) <= {"algo", "runs", "base"}
        if not trained and not (isinstance(v, dict) and {"algo", "hyperparams"} <= set(v) <= {"algo", "hyperparams",
                                                                                               "base", "set"}):
            raise ValueError(f"{path}: variant {name!r} needs algo and hyperparams (optional: base, set), or algo "
                             f"and runs (optional: base), got {v!r}")
    return plan


def variant_hyperparams(variant: dict[str, Any]) -> dict[str, Any]:
    """The hyperparameter file of `variant` with its `set` overrides applied (a YAML-able mapping)."""
    entry = load_hyperparams(variant["algo"], HYPERPARAMS_DIR / variant["hyperparams"])
    task_id = entry.pop("task_id")
    for dotted, value in (variant.get("set") or {}).items():
        *parents, leaf = dotted.split(".")
        node = entry
        for key in parents:
            node = node.setdefault(key, {})
        node[leaf] = value
    return {task_id: entry}


def run_variant(plan: dict[str, Any], name: str, seed: int, runs: Path) -> dict[str, Any]:
    """Train (or resume, or reuse) one variant's run for `seed` and score it; a variant with `runs` is scored
    from its existing run folder."""
    from ehss_gym.benchmark.submissions import load_policy

    variant = plan["variants"][name]
    base = variant.get("base", plan["base"])
    if "runs" in variant:
        out = Path(variant["runs"]) / f"s{seed}"
        if not (out / "model.zip").is_file():
            raise FileNotFoundError(f"variant {name!r}: {out} holds no model.zip to score")
    else:
        out = runs / name / f"s{seed}"
        hp_file = runs / name / "hyperparams.yml"
        write_atomic(hp_file, yaml.safe_dump(variant_hyperparams(variant), sort_keys=False))
    if not (out / "model.zip").is_file():
        resume = (out / "checkpoint" / "state.json").is_file()
        if (out / "config.json").exists() and not resume:
            shutil.rmtree(out)  # stopped before its first checkpoint: nothing to resume
        tic = time.perf_counter()
        train(variant["algo"], plan["env_id"], base, plan["timesteps"], seed, out, resume=resume, progress=False,
              hyperparams=hp_file)
        print(f"{name} s{seed}: trained in {time.perf_counter() - tic:.0f} s", flush=True)
    evaluations = json.loads((out / "evaluations.json").read_text())
    config = json.loads((out / "config.json").read_text())
    wall = evaluations["results"][-1]["wall_s"]
    model = str(out / "model.zip")
    scores = run_scenarios(lambda plant: load_policy(model, plant), plan["env_id"], plan["scenarios"],
                           plan["scenario_seed"])
    return {"variant": name, "seed": seed, "algo": variant["algo"], "base": base, "set": variant.get("set", {}),
            "residual": config["residual"], "n_envs": config["n_envs"], "timesteps": config["n_timesteps"],
            "wall_s": wall, "decisions_per_s": config["n_timesteps"] / wall, **scores}


#: the entries scaled by e0 (`agents.tasks.residual.ResidualObservation`), whose jitter `observation_jitter` reports
E0_ENTRIES = ("error", "z3", "de_hat", "dde_hat")


def observation_jitter(env_id: str, base: str, e0_values: list[float], n: int, seed: int,
                       duration: float = 2.0) -> dict[str, dict[str, float]]:
    """What the observation does to sensor noise: per e0 [m], the RMS change between consecutive decisions
    (1 kHz) of each entry of `E0_ENTRIES` under the base alone after the suites' 1 s `TRANSIENT` (median over `n`
    scenarios of `env_id`, env i seeded seed + i): sensor noise, and the error's own zero crossings where the
    log scale is steepest, which an actor's weights turn into command changes."""
    from agents.tasks.residual import ResidualVectorEnv

    out = {}
    for e0 in e0_values:
        env = ResidualVectorEnv(n, task=env_id, residual={"base": base, "e0": e0}, duration=duration,
                                autoreset_mode="same_step")
        obs, _ = env.reset(seed=seed)
        rows = [obs]
        for _ in range(env.config.max_steps - 1):
            rows.append(env.step(np.zeros((n, 1)))[0])
        x = np.array(rows)[int(round(TRANSIENT / env.config.dt)):]
        jitter = np.sqrt(np.mean(np.diff(x, axis=0) ** 2, axis=0))  # (n, entries)
        out[f"{e0:g}"] = {name: float(np.median(jitter[:, env.observer.names.index(name)])) for name in E0_ENTRIES}
    return out


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """One variant's aggregate over its seeds' rows (all seeds x scenarios pooled)."""
    scored = scored_errors(np.concatenate([r["mean_abs_error"] for r in rows]))
    failed = np.concatenate([r["failed"] for r in rows])
    cat = {k: np.concatenate([r[k] for r in rows]) for k in ("u_hf_rms", "u_tv_per_s", "limit_cycle")}
    return {"iqm": float(iqm(scored)), "median_u_hf_rms": float(np.median(cat["u_hf_rms"])),
            "median_u_tv_per_s": float(np.median(cat["u_tv_per_s"])),
            "limit_cycle_rate": float(np.mean(cat["limit_cycle"])), "failures": float(np.mean(failed)),
            "decisions_per_s": float(np.mean([r["decisions_per_s"] for r in rows])),
            "wall_s": float(np.mean([r["wall_s"] for r in rows]))}


def table(result: dict[str, Any]) -> str:
    """The markdown report of `result` (as `ablate` writes it)."""
    plan = result["plan"]
    lines = [f"# Ablation on {plan['env_id']} (base {plan['base']})", "",
             f"{plan['timesteps']:,} decisions per run, seeds {plan['seeds']}; every run scored on the same "
             f"{plan['scenarios']} scenarios of {plan['env_id']} (seeds {plan['scenario_seed']} + i, not a suite). "
             "IQM of the per-scenario mean |e| after 1 s over seeds x scenarios; medians of the evaluator's "
             "u_hf_rms and u_tv_per_s; limit cycle = the evaluator's flag. Decisions/s and wall time include "
             "the runs' evaluations, measured on a shared 2-core machine.", "",
             "| variant | algo | base | settings | IQM mean abs(e) [um] | median u_hf_rms | median u_tv_per_s [1/s] "
             "| limit cycles | failures | decisions/s | wall [s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    ref = result["base_alone"]
    lines.append(f"| base alone | - | {plan['base']} | - | {ref['iqm'] * 1e6:.3g} | {ref['median_u_hf_rms']:.4f} | "
                 f"{ref['median_u_tv_per_s']:.2f} | {ref['limit_cycle_rate']:.0%} | {ref['failures']:.0%} | - | - |")
    for name, s in result["summary"].items():
        v = plan["variants"][name]
        settings = ", ".join(f"{k.rsplit('.', 1)[-1]}={val}" for k, val in (v.get("set") or {}).items()) or \
            v.get("runs", "-")
        lines.append(f"| {name} | {v['algo']} | {v.get('base', plan['base'])} | {settings} | {s['iqm'] * 1e6:.3g} | "
                     f"{s['median_u_hf_rms']:.4f} | {s['median_u_tv_per_s']:.2f} | {s['limit_cycle_rate']:.0%} | "
                     f"{s['failures']:.0%} | {s['decisions_per_s']:,.0f} | {s['wall_s']:.0f} |")
    jitter = result.get("observation_jitter")
    if jitter:
        lines += ["", "What the observation does to sensor noise: RMS change of the e0-scaled entries from one "
                  "decision to the next under the base alone (median over the scenarios, after 1 s):", "",
                  "| e0 | " + " | ".join(E0_ENTRIES) + " |", "|---|" + "---|" * len(E0_ENTRIES)]
        lines += [f"| {e0} m | " + " | ".join(f"{row[k]:.3f}" for k in E0_ENTRIES) + " |" for e0, row in jitter.items()]
    return "\n".join(lines) + "\n"


def ablate(plan_path: str | Path, out: str | Path, runs: str | Path | None = None,
           only: list[str] | None = None) -> dict[str, Any]:
    """Run the plan (all variants, or those in `only`), writing `<out>.json` and `<out>.md` after every run."""
    from baselines import make_policy

    plan = load_plan(plan_path)
    unknown = sorted(set(only or ()) - set(plan["variants"]))
    if unknown:
        raise ValueError(f"--only: no variant {unknown} in {plan_path}; its variants are {list(plan['variants'])}")
    out = Path(out)
    runs = Path(runs) if runs is not None else out.parent / f"{out.name}-runs"
    path = out.with_suffix(".json")
    result = json.loads(path.read_text()) if path.is_file() else {"runs": []}
    result["plan"] = plan
    if "base_alone" not in result:
        result["base_alone"] = run_scenarios(lambda plant: make_policy(plan["base"], plant), plan["env_id"],
                                             plan["scenarios"], plan["scenario_seed"])
    if "observation_jitter" not in result:
        result["observation_jitter"] = observation_jitter(plan["env_id"], plan["base"], [1e-6, 1e-5],
                                                          plan["scenarios"], plan["scenario_seed"])
    names = [n for n in plan["variants"] if only is None or n in only]
    for name in names:
        for seed in plan["seeds"]:
            if any(r["variant"] == name and r["seed"] == seed for r in result["runs"]):
                continue
            result["runs"].append(run_variant(plan, name, seed, runs))
            _write(result, out)
    _write(result, out)
    return result


def _write(result: dict[str, Any], out: Path) -> None:
    """Write `<out>.json` and `<out>.md`, with the runs that another process (`--only` other variants, on the same
    `--out`) has written there since this one read the file: what each finishes is kept, not overwritten."""
    path = out.with_suffix(".json")
    if path.is_file():
        ours = {(r["variant"], r["seed"]) for r in result["runs"]}
        result["runs"] += [r for r in json.loads(path.read_text()).get("runs", [])
                           if (r["variant"], r["seed"]) not in ours]
    plan = result["plan"]
    result["summary"] = {name: summarize(rows) for name in plan["variants"]
                         if (rows := [r for r in result["runs"] if r["variant"] == name])}
    write_report(out, result, table(result))


def main(argv: list[str] | None = None, prog: str = "ehss-gym study ablation") -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    parser.add_argument("plan", help="plan file (YAML, see the module docstring)")
    parser.add_argument("--out", required=True, help="output stem: writes <out>.json and <out>.md")
    parser.add_argument("--runs", default=None, help="folder of the run folders (default <out>-runs)")
    parser.add_argument("--only", nargs="+", default=None, help="run only these variants")
    args = parser.parse_args(argv)
    try:
        ablate(args.plan, args.out, args.runs, args.only)
    except (ValueError, FileNotFoundError) as err:  # a bad plan or a missing run: one line, not a traceback
        parser.exit(2, f"{prog}: error: {err}\n")
    return 0

