"""What a hydraulics engineer's standard compensations buy a rival: dither, dead-zone feedforward, pressure feedback.

Gain tuning is exhausted on EHSS-Realistic-v0: optuna's TPE over all of ESO-ARISE's gains found nothing better than
the grid's rival (results/agents/rivals), and every learned residual that cut the error a lot did it with a limit
cycle (results/agents/ablations/README.md). What the realistic plant has and the article's has not, a valve dead
zone, Stribeck friction, spool dynamics and a one-sample delay, engineers answer with structure, not gains:
a dither (`baselines.EsoArise`'s `dither`, optionally with a governor that backs it off where the loop amplifies
it, `dither_limit`), a dead-zone feedforward on the reference's direction of motion (`deadzone_ff`) and dynamic
pressure feedback (`pressure_feedback`); `baselines.eso_arise` gives the laws.

This study runs the full factorial of the values given per option on fresh training scenarios (never a suite),
scores each setting with the ablations' scorer (`agents.episodes.run_scenarios`), ranks the settings by the
tuners' objective (mean log10 of the scored error plus `agents.rivals.gainsets.LIMIT_CYCLE_DECADES` per limit-cycle
share), and re-scores the winner and the base alone on held-back training scenarios (the TPE rivals' held-back
set, `agents.seeds.HOLDOUT_SEED`), so that the winner's figures are not those it was picked on. With `--install`
the winner's setting goes to `baselines/compensated.json`, the settings of the compensated reference of that
distribution (`baselines.tuned`: eso-arise-compensated-realistic, on the realistic rival), whatever the held-back
check says: the reference is a classical controller to compare with, not a rival.

    ehss-gym study compensation --env ehss_gym/EHSS-Realistic-v0 --base eso-arise-tuned-realistic \\
        --grid dither=0.1,0.15,0.2 --grid dither_limit=0,0.016,0.018 --grid deadzone_ff=0.05,0.08,0.12 \\
        --grid pressure_feedback=2e-7,3e-7 --out results/agents/ablations/compensation-realistic-governed --install

(results/agents/ablations/README.md has the other two studies of the realistic rival and what each found.)
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path
from typing import Any

# the settings are ranked on the ablations' training scenarios (the dither study's), the winner re-scored on the
# TPE rivals' held-back ones
from agents.seeds import ABLATION_SCENARIOS as SCENARIOS
from agents.seeds import ABLATION_SEED as SEED
from agents.seeds import HOLDOUT_SCENARIOS, HOLDOUT_SEED

#: the options this study varies (`baselines.EsoArise` keywords) and their units
UNITS = {"dither": "V, at 250 Hz", "dither_limit": "u / u_max", "deadzone_ff": "V", "pressure_feedback": "V/Pa"}
OPTIONS = tuple(UNITS)


def objective(result: dict[str, Any]) -> float:
    """The tuners' objective (`agents.rivals.gainsets.objective`) of a `run_scenarios` result (lower is better)."""
    from agents.rivals.gainsets import objective as tuners_objective

    return tuners_objective(result["mean_log10"], result["limit_cycle_rate"])


def study(env_id: str, base: str, grid: dict[str, list[float]], n: int = SCENARIOS, seed: int = SEED,
          holdout: int | None = None, holdout_seed: int | None = None, progress: bool = True) -> dict[str, Any]:
    """Every setting of the factorial `grid` (option -> values) of `base` on n training scenarios of `env_id`
    (env i seeded seed + i), ranked by `objective`; the winner and the base alone re-scored on `holdout` scenarios
    of `holdout_seed` (default: the TPE rivals' held-back set)."""
    from tqdm import tqdm

    from agents.episodes import run_scenarios, scored_errors
    from agents.tasks.base import plant_kwargs
    from baselines import make_policy
    from ehss_gym import EHSSVectorEnv
    from ehss_gym.benchmark.scoring import paired_ratio_by_scenario

    holdout = HOLDOUT_SCENARIOS if holdout is None else holdout
    if n < 1 or holdout < 1:
        raise ValueError(f"need at least one scenario and one held-back scenario, got {n} and {holdout}")
    holdout_seed = HOLDOUT_SEED if holdout_seed is None else holdout_seed
    unknown = sorted(set(grid) - set(OPTIONS))
    if unknown or not grid:
        raise ValueError(f"grid options must be some of {list(OPTIONS)}, got {sorted(grid)}")
    empty = [name for name, values in grid.items() if not values]
    if empty:
        raise ValueError(f"grid options {empty} have no values")
    settings = [dict(zip(grid, values, strict=True)) for values in itertools.product(*grid.values())]
    # a bad value (negative, or pressure feedback without pressure sensors) fails here, before any scenario runs
    probe = EHSSVectorEnv(1, **plant_kwargs(env_id))
    for setting in settings:
        try:
            make_policy(base, probe, **setting)
        except TypeError:
            raise ValueError(f"the base {base!r} takes none of {list(OPTIONS)} (ESO-ARISE, ARISE and their tuned "
                             "rivals do)") from None

    def run(setting: dict[str, float], count: int, first: int) -> dict[str, Any]:
        return run_scenarios(lambda plant: make_policy(base, plant, **setting), env_id, count, first)

    alone = run({}, n, seed)
    base_error = scored_errors(alone["mean_abs_error"])
    rows = []
    for setting in tqdm(settings, desc=f"compensations on {n} scenarios", unit="setting", disable=not progress):
        result = run(setting, n, seed)
        rows.append({"setting": setting, **result, "objective": objective(result),
                     "vs_base": paired_ratio_by_scenario(scored_errors(result["mean_abs_error"]), base_error)})
    winner = min(range(len(rows)), key=lambda i: rows[i]["objective"])
    held_base = run({}, holdout, holdout_seed)
    held = run(rows[winner]["setting"], holdout, holdout_seed)
    held_ratio = paired_ratio_by_scenario(scored_errors(held["mean_abs_error"]),
                                          scored_errors(held_base["mean_abs_error"]))
    return {"env_id": env_id, "base": base, "scenarios": n, "scenario_seed": seed,
            "base_alone": {**alone, "objective": objective(alone)}, "rows": rows, "winner": winner,
            "holdout": {"scenarios": holdout, "seed": holdout_seed,
                        "base_alone": {**held_base, "objective": objective(held_base)},
                        "winner": {**held, "objective": objective(held), "vs_base": held_ratio}}}


def check_installable(env_id: str, base: str) -> None:
    """Refuse a study whose winner `install` could not install: `base` on `env_id` must be the rival of a
    compensated reference of `baselines.tuned`."""
    from baselines.tuned import REFERENCES

    if not any(cls.distribution == env_id and cls.rival == base for cls in REFERENCES):
        known = {cls.distribution: cls.rival for cls in REFERENCES}
        raise ValueError(f"--install needs the base of a compensated reference (distribution -> base: {known}), "
                         f"got {base!r} on {env_id!r}")


def install(result: dict[str, Any], out: str, path: Path | None = None) -> Path:
    """Write the winner's setting of `result` as the compensations of its distribution into `path` (default
    `baselines.tuned.COMPENSATED_FILE`, other distributions' entries kept); `check_installable` first."""
    from baselines.tuned import COMPENSATED_FILE
    from ehss_gym.io import write_json

    check_installable(result["env_id"], result["base"])
    path = COMPENSATED_FILE if path is None else Path(path)
    win = result["rows"][result["winner"]]
    held = result["holdout"]
    table = json.loads(path.read_text()) if path.is_file() else {}
    table[result["env_id"]] = {
        "base": result["base"], "setting": win["setting"], "study": out, "objective": win["objective"],
        "scenarios": result["scenarios"], "scenario_seed": result["scenario_seed"],
        "holdout": {"scenarios": held["scenarios"], "seed": held["seed"],
                    **{key: {k: held[key][k] for k in ("iqm", "limit_cycle_rate", "objective")}
                       for key in ("base_alone", "winner")}}}
    return write_json(path, table)


def _cells(s: dict[str, Any]) -> str:
    return (f"{s['iqm'] * 1e6:.4g} | {s['median_u_hf_rms']:.4f} | {s['limit_cycle_rate']:.1%} | {s['failures']:.0%} | "
            f"{s['objective']:.3f}")


def _ratio(r: dict[str, Any]) -> str:
    return f"{r['ratio']:.3f} [{r['ci95'][0]:.3f}, {r['ci95'][1]:.3f}]"


def table(result: dict[str, Any]) -> str:
    """The study as Markdown: the held-back check of the winner, then every setting, best objective first."""
    from agents.rivals.gainsets import LIMIT_CYCLE_DECADES
    from ehss_gym.benchmark.runner import LIMIT_CYCLE_HZ, LIMIT_CYCLE_RMS
    from ehss_gym.benchmark.suite import TRANSIENT

    names = list(result["rows"][0]["setting"])
    units = ", ".join(f"{name} [{UNITS[name]}]" for name in names)
    held = result["holdout"]
    win = result["rows"][result["winner"]]
    head = "| IQM mean abs(e) [um] | median u_hf_rms | limit cycles | failures | objective | ratio to the base |"
    lines = [f"# Compensations on {result['base']} ({result['env_id']})", "",
             f"Full factorial of the `baselines.EsoArise` options {units} on {result['scenarios']} training "
             "scenarios "
             f"(seeds {result['scenario_seed']} + i, not a suite). IQM of the per-scenario mean |e| after "
             f"{TRANSIENT:g} s; limit cycle = the evaluator's flag (RMS of the command above {LIMIT_CYCLE_HZ:g} Hz "
             f"over {LIMIT_CYCLE_RMS:g}); objective = mean log10 of the scored error [m] + {LIMIT_CYCLE_DECADES:g} "
             "per limit-cycle share (lower is better), on which the winner is picked; "
             "ratio = paired geometric mean of the per-scenario error over the base's, with its 95 % bootstrap "
             "interval.", "",
             f"## The winner on {held['scenarios']} held-back training scenarios (seeds {held['seed']} + i)", "",
             "| policy " + head, "|---" * 7 + "|",
             f"| {result['base']} | {_cells(held['base_alone'])} | 1 |",
             f"| + {', '.join(f'{k} {v:g}' for k, v in win['setting'].items())} | {_cells(held['winner'])} | "
             f"{_ratio(held['winner']['vs_base'])} |", "",
             f"## Every setting on the {result['scenarios']} training scenarios", "",
             "| " + " | ".join(names) + " " + head, "|---" * (len(names) + 6) + "|",
             f"| {' | '.join('-' for _ in names)} | {_cells(result['base_alone'])} | 1 |"]
    for row in sorted(result["rows"], key=lambda r: r["objective"]):
        values = " | ".join(f"{row['setting'][k]:g}" for k in names)
        lines.append(f"| {values} | {_cells(row)} | {_ratio(row['vs_base'])} |")
    return "\n".join(lines) + "\n"


def _option(text: str) -> tuple[str, list[float]]:
    name, sep, values = text.partition("=")
    if not sep or name not in OPTIONS:
        raise argparse.ArgumentTypeError(f"expected OPTION=v1,v2,... with OPTION one of {list(OPTIONS)}, got {text!r}")
    try:
        return name, [float(v) for v in values.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers after {name}=, got {values!r}") from None


def main(argv: list[str] | None = None, prog: str = "ehss-gym study compensation") -> int:
    from agents.studies import study_main

    parser = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="ehss_gym/EHSS-Realistic-v0", help="plant task")
    parser.add_argument("--base", default="eso-arise-tuned-realistic", help="base controller (ESO-ARISE or a rival)")
    parser.add_argument("--grid", type=_option, action="append", required=True,
                        help=f"OPTION=v1,v2,... (repeatable; OPTION one of {', '.join(OPTIONS)})")
    parser.add_argument("--scenarios", type=int, default=SCENARIOS, help="training scenarios to rank on")
    parser.add_argument("--seed", type=int, default=SEED, help="seed of those scenarios (env i gets seed + i)")
    parser.add_argument("--holdout", type=int, default=None, help="held-back scenarios (default: the TPE rivals' 128)")
    parser.add_argument("--install", action="store_true",
                        help="write the winner to baselines/compensated.json (the compensated reference)")

    def run(args: argparse.Namespace) -> dict[str, Any]:
        if args.install:
            check_installable(args.env, args.base)
        result = study(args.env, args.base, _grid(args.grid), args.scenarios, args.seed, args.holdout,
                       progress=not args.quiet)
        if args.install:
            print(f"installed the winner in {install(result, args.out)}")
        return result

    return study_main(parser, argv, run, table)


def _grid(options: list[tuple[str, list[float]]]) -> dict[str, list[float]]:
    names = [name for name, _ in options]
    twice = sorted({name for name in names if names.count(name) > 1})
    if twice:
        raise ValueError(f"--grid names {twice} more than once; give each option's values in one --grid")
    return dict(options)

