"""The residual results: learning curves of the training runs and their paired comparisons on the benchmark
suites, written from the files the commands of results/residual/README.md leave behind.

Reads `RUNS/<name>/{config,evaluations}.json` and `model.zip` (from `ehss-gym train`) and the episode files of
`ehss-gym evaluate --out EVAL` (`EVAL/<suite>/<policy key>.json`); writes `OUT/tables.md`, `OUT/summary.json`
and `OUT/learning_curves.png`. Runs are grouped by their base controller; across seeds a group reports the
mean and the range of the per-seed statistics, each seed's statistic carrying its bootstrap interval over
scenarios (`ehss_gym.scoring`).

    python -m agents.report [--runs results/residual/runs] [--eval results/residual/eval] [--out results/residual]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from baselines.tuned import GRID_RIVALS, strongest
from ehss_gym.evaluate import policy_key
from ehss_gym.io import write_atomic, write_json
from ehss_gym.scoring import iqm, paired_ratio, scored_error

SUITES = ("paper", "robust", "wide", "realistic", "held-out")
#: the strongest tuned rival of each training distribution (`baselines.tuned.strongest`: TPE's where it beat the
#: grid): (name, policy spec of `ehss-gym evaluate`)
TUNED = {cls.distribution: (strongest(cls.distribution).name, strongest(cls.distribution).entry_point)
         for cls in GRID_RIVALS}
LABELS = {"eso-arise": "residual SAC on eso-arise", "eso-arise-tuned": "residual SAC on eso-arise-tuned",
          "none": "pure SAC"}


def load_runs(runs: Path) -> dict[str, list[dict[str, Any]]]:
    """Finished runs (those with a model.zip) grouped by base controller, in seed order."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for folder in sorted(runs.iterdir()):
        if not (folder / "model.zip").is_file():
            continue
        config = json.loads((folder / "config.json").read_text())
        curve = json.loads((folder / "evaluations.json").read_text())
        groups.setdefault(config["residual"]["base"], []).append(
            {"name": folder.name, "seed": config["seed"], "config": config, "curve": curve,
             "model": folder / "model.zip"})
    for members in groups.values():
        members.sort(key=lambda run: run["seed"])
    return groups


def _episodes(eval_dir: Path, suite: str, policy: str) -> list[dict[str, Any]] | None:
    path = eval_dir / suite / f"{policy_key(policy)}.json"
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    return data["episodes"] if data.get("complete") else None


def references(groups: dict[str, list[dict[str, Any]]]) -> dict[str, str]:
    """Reference label -> policy spec of `ehss-gym evaluate`: the article's ESO-ARISE and the rival tuned on the
    runs' training distribution (one distribution per runs folder)."""
    envs = {run["config"]["env_id"] for members in groups.values() for run in members}
    if len(envs) != 1 or next(iter(envs)) not in TUNED:
        raise ValueError(f"the runs must share one training distribution with a tuned rival {sorted(TUNED)}, "
                         f"got {sorted(envs)}")
    name, spec = TUNED[envs.pop()]
    return {"eso-arise": "eso-arise", name: spec}


def suite_rows(groups: dict[str, list[dict[str, Any]]], eval_dir: Path, suite: str) -> list[dict[str, Any]]:
    """Per reference and per group: IQM of mean abs(e) [mm], paired ratios against the references, failure and
    limit-cycle rates; None where an evaluation file is missing."""
    refs = {name: _episodes(eval_dir, suite, spec) for name, spec in references(groups).items()}
    rows = [_row(name, [eps]) for name, eps in refs.items() if eps is not None]
    for base, members in groups.items():
        per_seed = [_episodes(eval_dir, suite, str(run["model"])) for run in members]
        done = [eps for eps in per_seed if eps is not None]
        if not done:
            continue
        row = _row(LABELS.get(base, f"residual SAC on {base}"), done)
        for ref, ref_eps in refs.items():
            if ref_eps is not None:
                row["vs"][ref] = [paired_ratio(scored_error(eps), scored_error(ref_eps)) for eps in done]
        rows.append(row)
    return rows


def _row(policy: str, per_seed: list[list[dict[str, Any]]]) -> dict[str, Any]:
    """A table row of `policy` from its episodes on the suite, one list per seed (the "vs" entries empty)."""
    return {"policy": policy, "seeds": len(per_seed), "iqm_mm": [float(iqm(scored_error(eps))) for eps in per_seed],
            "limit_cycles": [float(np.mean([ep["limit_cycle"] for ep in eps])) for eps in per_seed],
            "failures": [float(np.mean([bool(ep["failure"]) for ep in eps])) for eps in per_seed], "vs": {}}


def _spread(values: list[float], fmt: str = ".3g") -> str:
    if len(values) == 1:
        return format(values[0], fmt)
    return f"{format(float(np.mean(values)), fmt)} [{format(min(values), fmt)}, {format(max(values), fmt)}]"


def _ratio(ratios: list[dict[str, Any]]) -> str:
    values = ", ".join(f"{r['ratio']:.2f} [{r['ci95'][0]:.2f}, {r['ci95'][1]:.2f}]" for r in ratios)
    return values or "-"


def format_tables(groups: dict[str, list[dict[str, Any]]], tables: dict[str, list[dict[str, Any]]]) -> str:
    lines = ["# Residual SAC: tables", "", "Written by `python -m agents.report`. IQM of the per-scenario mean "
             "abs(e) [mm] (failures count as 50 mm); over seeds: mean [min, max] of the per-seed values. Error "
             "ratio: geometric mean over scenarios of the agent's scored error over the reference's, paired by "
             "scenario, one entry per seed with its 95 % bootstrap interval over scenarios (< 1: the agent is "
             "better).", ""]
    lines += ["## Training runs", "", "| run | base | steps | wall [s] | final eval IQM [um] | base alone [um] |",
              "|---|---|---|---|---|---|"]
    for base, members in groups.items():
        for run in members:
            last = run["curve"]["results"][-1]
            lines.append(f"| {run['name']} | {base} | {run['curve']['timesteps'][-1]} | {last['wall_s']:.0f} | "
                         f"{last['iqm'] * 1e6:.3g} | {run['curve']['base']['iqm'] * 1e6:.3g} |")
    tuned = [name for name in references(groups) if name != "eso-arise"][0]
    for suite, rows in tables.items():
        if not rows:
            continue
        lines += ["", f"## Suite `{suite}`", "",
                  f"| policy | seeds | IQM mean abs(e) [mm] | ratio vs eso-arise | ratio vs {tuned} | "
                  "limit cycles | failures |", "|---|---|---|---|---|---|---|"]
        for row in rows:
            lines.append(f"| {row['policy']} | {row['seeds']} | {_spread(row['iqm_mm'])} | "
                         f"{_ratio(row['vs'].get('eso-arise', []))} | {_ratio(row['vs'].get(tuned, []))} "
                         f"| {_spread([100 * v for v in row['limit_cycles']], '.0f')} % | "
                         f"{_spread([100 * v for v in row['failures']], '.0f')} % |")
    return "\n".join(lines) + "\n"


def plot_curves(groups: dict[str, list[dict[str, Any]]], path: Path) -> None:
    """IQM of mean abs(e) on the evaluation scenarios against training steps, one line per seed, the base
    controllers alone dashed."""
    from ehss_gym.extras import require

    plt = require("matplotlib.pyplot", "plot", "the learning-curve figure")
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, (base, members) in enumerate(groups.items()):
        color = f"C{k}"
        for j, run in enumerate(members):
            curve = run["curve"]
            ax.plot(curve["timesteps"], [r["iqm"] * 1e6 for r in curve["results"]], color=color, alpha=0.8,
                    label=f"{LABELS.get(base, base)} ({len(members)} seeds)" if j == 0 else None)
        if base != "none":
            ax.axhline(members[0]["curve"]["base"]["iqm"] * 1e6, color=color, linestyle="--", linewidth=1,
                       label=f"{base} alone")
    ax.set_yscale("log")
    ax.set_xlabel("training steps (agent decisions, all envs)")
    ax.set_ylabel("IQM mean abs(e) [um], 8 evaluation scenarios")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(runs: Path, eval_dir: Path, out: Path) -> dict[str, Any]:
    groups = load_runs(runs)
    tables = {suite: suite_rows(groups, eval_dir, suite) for suite in SUITES}
    write_atomic(out / "tables.md", format_tables(groups, tables))
    plot_curves(groups, out / "learning_curves.png")
    summary = {"training_env": next(iter(groups.values()))[0]["config"]["env_id"], "references": references(groups),
               "runs": {base: [run["name"] for run in members] for base, members in groups.items()},
               "suites": tables}
    write_json(out / "summary.json", summary)
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.report", description=__doc__.split("\n")[0])
    parser.add_argument("--runs", default="results/residual/runs", help="folder of training runs")
    parser.add_argument("--eval", default="results/residual/eval", help="`ehss-gym evaluate --out` folder")
    parser.add_argument("--out", default="results/residual", help="output folder")
    args = parser.parse_args(argv)
    report(Path(args.runs), Path(args.eval), Path(args.out))
    print(f"wrote {args.out}/tables.md, summary.json and learning_curves.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
