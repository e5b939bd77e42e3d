"""Learned groups across seeds, the way rliable aggregates runs over tasks (Agarwal et al. 2021, "Deep
reinforcement learning at the edge of the statistical precipice"), with the benchmark suites' scenarios as the
tasks; written from the files `ehss-gym sweep` leaves behind (`agents.sweep.stages`).

For a group with R seeds on a suite of T scenarios, X[r, t] is seed r's scored error on scenario t
(`ehss_gym.benchmark.scoring.scored_error`: mean |e| [mm], failures counted as 50 mm); a reference (a scripted
controller, deterministic) has one row.

- **IQM** of all R x T values (`scoring.iqm`), with a 95 % **stratified bootstrap** interval: each resample
  draws, for every scenario independently, R seeds with replacement (rliable's `StratifiedBootstrap`), so the
  interval is the uncertainty over training seeds on this suite's scenarios.
- **Probability of improvement** over a reference Y: P(X < Y) = mean over scenarios t and seeds r of
  [X[r,t] < Y[t]] + 0.5 [X[r,t] = Y[t]] (rliable's `probability_of_improvement` for lower-is-better scores),
  same stratified bootstrap.
- **Paired ratio** against a reference: the geometric mean over seeds and scenarios of X[r,t] / Y[t] (< 1: the
  group is better), with a bootstrap that resamples scenarios (paired with the reference) and, within each, seeds:
  here the scenarios are a sample of a distribution as well, so both levels count.
- **Limit-cycle and failure rates** over all R x T episodes, **median u_hf_rms and u_tv_per_s** (the command's
  high-frequency RMS and its travel per second, `ehss_gym.benchmark.runner`).

The statistics (`stratified_iqm`, `probability_of_improvement`, `paired_ratio_by_seed_and_scenario`) are defined in
`ehss_gym.benchmark.scoring`, which the leaderboard's learned groups use as well; resamples: `N_RESAMPLES` from
`scoring.BOOTSTRAP_SEED`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from agents.sweep.stages import Sweep, references, run_state
from ehss_gym.benchmark.evaluate import policy_key
from ehss_gym.benchmark.scoring import (
    iqm,
    paired_ratio_by_seed_and_scenario,
    probability_of_improvement,
    scored_error,
    stratified_iqm,
)
from ehss_gym.io import write_atomic, write_json


def episodes_file(eval_dir: Path, suite: str, policy: str) -> list[dict[str, Any]] | None:
    """The episodes of `policy` on `suite` from `ehss-gym evaluate`'s result file, None if absent or partial."""
    path = eval_dir / suite / f"{policy_key(policy)}.json"
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    return data["episodes"] if data.get("complete") else None


def group_stats(per_seed: list[list[dict[str, Any]]], refs: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """Every aggregate of a group (one episode list per seed) against each reference's episodes."""
    x = np.stack([scored_error(eps) for eps in per_seed])
    flat = [ep for eps in per_seed for ep in eps]
    stats: dict[str, Any] = {
        "seeds": len(per_seed),
        "iqm_mm": stratified_iqm(x),
        "iqm_mm_per_seed": [float(iqm(row)) for row in x],
        "limit_cycle_rate": float(np.mean([ep["limit_cycle"] for ep in flat])),
        "failure_rate": float(np.mean([bool(ep["failure"]) for ep in flat])),
        "median_u_hf_rms": float(np.median([ep["u_hf_rms"] for ep in flat])),
        "median_u_tv_per_s": float(np.median([ep["u_tv_per_s"] for ep in flat])),
        "vs": {},
    }
    for name, eps in refs.items():
        y = scored_error(eps)
        stats["vs"][name] = {"ratio": paired_ratio_by_seed_and_scenario(x, y),
                             "p_improvement": probability_of_improvement(x, y)}
    return stats


def load_curves(sweep: Sweep) -> dict[str, list[dict[str, Any]]]:
    """Group name -> the learning curves (`evaluations.json`) of its finished runs, in seed order."""
    curves: dict[str, list[dict[str, Any]]] = {}
    for group, seed in sweep.runs():
        run_dir = group.run_dir(sweep.out, seed)
        if run_state(run_dir) == "done":
            curves.setdefault(group.name, []).append(
                {"seed": seed, "curve": json.loads((run_dir / "evaluations.json").read_text())})
    return curves


def suite_table(sweep: Sweep, suite: str) -> dict[str, Any]:
    """The references' and the groups' aggregates on one suite (groups with no evaluated seed left out)."""
    eval_dir, suite = sweep.out / "eval", sweep.eval_name(suite)
    refs = {name: episodes_file(eval_dir, suite, spec) for name, spec in references(sweep).items()}
    refs = {name: eps for name, eps in refs.items() if eps is not None}
    rows = {name: group_stats([eps], {}) for name, eps in refs.items()}
    groups = {}
    for group in sweep.groups:
        per_seed = [episodes_file(eval_dir, suite, str(group.run_dir(sweep.out, s) / "model.zip"))
                    for s in group.seeds]
        done = [eps for eps in per_seed if eps is not None]
        if done:
            groups[group.name] = group_stats(done, refs)
    return {"references": rows, "groups": groups}


#: the no-chatter goal's suites, and its margins: a limit-cycle rate at most the base's + LC_MARGIN, a median
#: u_hf_rms at most HF_MAX wherever the base's is (a group with no base: absolute bounds LC_MARGIN and HF_MAX)
SMOOTH_SUITES = ("nominal", "robust", "paper")
LC_MARGIN, HF_MAX = 0.02, 0.01
#: the tracking goal: IQM at most BEAT x the suite's rival's, on the suite each distribution is scored on
BEAT = 0.7
NO_HARM, NO_HARM_SUITES = 1.05, ("nominal", "paper")


def goals(sweep: Sweep, tables: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """Issue 11's goals checked on the tables: one record per check, with the numbers it compares."""
    from agents.sweep.stages import suite_rival

    checks = []
    for group in sweep.groups:
        for suite in SMOOTH_SUITES:
            row = tables.get(suite, {}).get("groups", {}).get(group.name)
            if row is None:
                continue
            base = tables[suite]["references"].get(group.base)
            lc_max = LC_MARGIN + (base["limit_cycle_rate"] if base else 0.0)
            checks.append({"goal": "no chatter: limit cycles", "group": group.name, "suite": suite, "unit": "share",
                           "value": row["limit_cycle_rate"], "bound": lc_max, "ok": row["limit_cycle_rate"] <= lc_max})
            if base is None or base["median_u_hf_rms"] <= HF_MAX:
                checks.append({"goal": "no chatter: median u_hf_rms", "group": group.name, "suite": suite,
                               "unit": "u/u_max", "value": row["median_u_hf_rms"], "bound": HF_MAX,
                               "ok": row["median_u_hf_rms"] <= HF_MAX})
        if group.base != "none":
            for suite in NO_HARM_SUITES:
                row = tables.get(suite, {}).get("groups", {}).get(group.name)
                base = tables.get(suite, {}).get("references", {}).get(group.base)
                if row is None or base is None:
                    continue
                bound = NO_HARM * base["iqm_mm"]["value"]
                checks.append({"goal": "no harm vs base", "group": group.name, "suite": suite, "unit": "mm",
                               "value": row["iqm_mm"]["value"], "bound": bound, "ok": row["iqm_mm"]["value"] <= bound})
    for suite in ("realistic", "wide", "robust"):
        table = tables.get(suite)
        rival = suite_rival(suite)
        if table is None or rival is None or rival[0] not in table["references"] or not table["groups"]:
            continue
        ref = table["references"][rival[0]]
        best_name, best = min(table["groups"].items(), key=lambda kv: kv[1]["iqm_mm"]["value"])
        bound = BEAT * ref["iqm_mm"]["value"]
        ratio = best["vs"][rival[0]]["ratio"]
        ok = best["iqm_mm"]["value"] <= bound
        if suite == "realistic":
            ok = ok and best["limit_cycle_rate"] <= ref["limit_cycle_rate"] and ratio["ci95"][1] < 1.0
        checks.append({"goal": f"beat {rival[0]} (IQM <= {BEAT}x" + (", limit cycles <= rival's, ratio CI < 1)"
                                                                    if suite == "realistic" else ")"),
                       "group": best_name, "suite": suite, "unit": "mm", "value": best["iqm_mm"]["value"],
                       "bound": bound,
                       "ratio": ratio, "limit_cycles": [best["limit_cycle_rate"], ref["limit_cycle_rate"]], "ok": ok})
    return checks


def _um(mm: float) -> str:
    return f"{mm * 1e3:.3g}"


def _ci_um(d: dict[str, Any]) -> str:
    return f"{_um(d['value'])} [{_um(d['ci95'][0])}, {_um(d['ci95'][1])}]"


def format_tables(sweep: Sweep, tables: dict[str, dict[str, Any]], checks: list[dict[str, Any]],
                  curves: dict[str, list[dict[str, Any]]]) -> str:
    from agents.sweep.stages import suite_rival

    labels = {g.name: g.label or g.name for g in sweep.groups}
    lines = [f"# Learned agents: `{sweep.path.as_posix()}`", "",
             "Written by `ehss-gym sweep " + sweep.path.as_posix() + "` (stage report; `agents/sweep/aggregate.py` "
             "says how each number is computed). Errors: IQM of the per-scenario mean abs(e) [um] over seeds x "
             "scenarios (failures count as 50 mm) with its stratified-bootstrap 95 % interval over seeds; ratio: "
             "geometric mean of the error over the rival's, paired by scenario, over seeds x scenarios (< 1: "
             "better); P(better): probability of improvement over the rival; LC: limit-cycle rate; u_hf: median "
             "RMS of the command above 10 Hz [u/u_max]; u_tv: median command travel [u/u_max per s].", "",
             "## Training runs", "", "| group | seeds | decisions per seed | wall per seed [s] | decisions/s | "
             "eval IQM of the zip's policy [um], per seed | base alone [um] |", "|---|---|---|---|---|---|---|"]
    for name, runs in curves.items():
        steps = [r["curve"]["timesteps"][-1] for r in runs]
        walls = [r["curve"]["results"][-1]["wall_s"] for r in runs]
        # the evaluation whose policy the zip holds: the last, or the one `select: best` picked
        finals = ", ".join(_um(r["curve"]["results"][r["curve"].get("selected", -1)]["iqm"] * 1e3) for r in runs)
        base = runs[0]["curve"].get("base")
        lines.append(f"| {labels[name]} | {len(runs)} | {int(np.median(steps))} | {np.median(walls):.0f} | "
                     f"{np.median(steps) / np.median(walls):.0f} | {finals} | "
                     f"{_um(base['iqm'] * 1e3) if base else '-'} |")
    for suite, table in tables.items():
        rival = suite_rival(suite)
        rname = rival[0] if rival else "eso-arise"
        lines += ["", f"## Suite `{suite}` (rival: {rname})", "",
                  "| policy | seeds | IQM [um] | per seed [um] | ratio vs rival | P(better than rival) | LC | "
                  "failures | u_hf | u_tv |", "|---|---|---|---|---|---|---|---|---|---|"]
        rows = [(name, row, True) for name, row in table["references"].items()]
        rows += [(labels[name], row, False) for name, row in table["groups"].items()]
        for name, row, is_ref in rows:
            vs = row["vs"].get(rname)
            ratio = (f"{vs['ratio']['ratio']:.2f} [{vs['ratio']['ci95'][0]:.2f}, {vs['ratio']['ci95'][1]:.2f}]"
                     if vs else "-")
            poi = (f"{vs['p_improvement']['value']:.2f} [{vs['p_improvement']['ci95'][0]:.2f}, "
                   f"{vs['p_improvement']['ci95'][1]:.2f}]" if vs else "-")
            per_seed = "-" if is_ref else ", ".join(_um(v) for v in row["iqm_mm_per_seed"])
            lines.append(f"| {name} | {row['seeds']} | {_ci_um(row['iqm_mm'])} | {per_seed} | {ratio} | {poi} | "
                         f"{100 * row['limit_cycle_rate']:.0f} % | {100 * row['failure_rate']:.0f} % | "
                         f"{row['median_u_hf_rms']:.4f} | {row['median_u_tv_per_s']:.3g} |")
    lines += ["", "## Goals (issue 11)", "", "| goal | group | suite | value | bound | met |",
              "|---|---|---|---|---|---|"]
    for c in checks:
        um = c["unit"] == "mm"
        value, bound = (_um(c["value"]), _um(c["bound"])) if um else (f"{c['value']:.3g}", f"{c['bound']:.3g}")
        lines.append(f"| {c['goal']} | {labels.get(c['group'], c['group'])} | {c['suite']} | {value}"
                     f"{' um' if um else ''} | {bound}{' um' if um else ''} | {'yes' if c['ok'] else 'NO'} |")
    return "\n".join(lines) + "\n"


def plot_curves(sweep: Sweep, curves: dict[str, list[dict[str, Any]]], path: Path) -> None:
    """IQM on the training runs' evaluation scenarios against decisions and against wall time: the median over
    seeds bold, each seed thin, each group's base controller alone dotted (the legend names the groups by colour
    and the three kinds of line by style)."""
    from ehss_gym.extras import require

    plt = require("matplotlib.pyplot", "plot", "the learning-curve figure")
    from matplotlib.lines import Line2D
    from matplotlib.ticker import EngFormatter

    labels = {g.name: g.label or g.name for g in sweep.groups}
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), sharey=True, layout="constrained")
    # dotted is the base controllers' line: the groups past 10 colours go dashed, then dash-dotted
    styles = ["-", "--", "-."]
    handles = []
    for k, (name, runs) in enumerate(curves.items()):
        color, style = f"C{k % 10}", styles[(k // 10) % len(styles)]
        n = min(len(r["curve"]["timesteps"]) for r in runs)
        iqm_um = np.array([[res["iqm"] * 1e6 for res in r["curve"]["results"][:n]] for r in runs])
        for ax, key in zip(axes, ("timesteps", "wall_s"), strict=True):
            xs = np.array([r["curve"]["timesteps"][:n] if key == "timesteps"
                           else [res["wall_s"] for res in r["curve"]["results"][:n]] for r in runs])
            for x, y in zip(xs, iqm_um, strict=True):
                ax.plot(x, y, color=color, linestyle=style, alpha=0.25, linewidth=0.8)
            ax.plot(np.median(xs, axis=0), np.median(iqm_um, axis=0), color=color, linestyle=style, linewidth=2)
            base = runs[0]["curve"].get("base")
            if base:
                ax.axhline(base["iqm"] * 1e6, color=color, linestyle=":", linewidth=1)
        handles.append(Line2D([], [], color=color, linestyle=style, linewidth=2,
                              label=f"{labels[name]} ({len(runs)} seeds)"))
    grey = "0.35"
    handles += [Line2D([], [], color="none", label=" "),
                Line2D([], [], color=grey, linewidth=2, label="median over the seeds"),
                Line2D([], [], color=grey, linewidth=0.8, alpha=0.5, label="one seed"),
                Line2D([], [], color=grey, linestyle=":", linewidth=1, label="the group's base controller alone")]
    axes[0].set_xlabel("agent decisions per seed (all envs)")
    # 500k, 1M, 1.5M: no offset text ("1e6") to collide with the axis label
    axes[0].xaxis.set_major_formatter(EngFormatter(sep=""))
    axes[1].set_xlabel("wall time per seed [s]")
    axes[0].set_ylabel("IQM mean abs(e) [um]\n(evaluation scenarios of the training distribution)")
    for ax in axes:
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
    fig.legend(handles=handles, fontsize=8, loc="outside right upper", frameon=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(sweep: Sweep) -> dict[str, Any]:
    """Write OUT/tables.md, OUT/summary.json and OUT/learning_curves.png; returns the summary."""
    tables = {suite: suite_table(sweep, suite) for suite in sweep.suites}
    curves = load_curves(sweep)
    checks = goals(sweep, tables)
    write_atomic(sweep.out / "tables.md", format_tables(sweep, tables, checks, curves))
    if curves:
        plot_curves(sweep, curves, sweep.out / "learning_curves.png")
    summary = {"sweep": sweep.path.as_posix(), "references": references(sweep),
               "groups": {g.name: {"algo": g.algo, "env": g.env, "base": g.base, "hyperparams": g.hyperparams,
                                   "seeds": list(g.seeds), "label": g.label} for g in sweep.groups},
               "suites": tables, "goals": checks}
    write_json(sweep.out / "summary.json", summary)
    return summary
