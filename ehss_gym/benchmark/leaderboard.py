"""`ehss-gym leaderboard`: the four baselines and the listed submissions on every suite, as tables and figures.

For each suite, every policy is evaluated (`ehss_gym.benchmark.evaluate`) and out/<suite>.json, .csv and .md
are written with the figures out/figures/<suite>-{bars,errors,profile}.png; out/README.md gathers one line per
policy and suite, and out/site/index.html shows them all as one page to browse (`ehss_gym.benchmark.site`). The
per-episode results go to out/runs/<suite>/<policy>.json, the checkpoints an interrupted run resumes from (keyed
by suite hash and policy); they are not committed, so that the command run on a fresh checkout recomputes every
number. Delete them to recompute after changing the code.

Submissions are listed in a committed JSON file (default results/leaderboard/submissions.json):
{"submissions": [{"name": "...", "policy": "<baseline name | module:factory | path/to/model.zip>"}]}.
"""

from __future__ import annotations

import csv
import io
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..extras import require
from ..io import write_atomic, write_json
from .evaluate import evaluate, provenance
from .evaluate import format_ci as _ci
from .scoring import BOOTSTRAP_SEED, FAIL_MM, FLOOR_MM, scored_error
from .site import build_site, scenario_table
from .suite import list_suites, load_suite

DEFAULT_OUT = "results/leaderboard"


def read_submissions(path: str | Path) -> list[dict[str, str]]:
    """The submissions listed in `path` (none if the file does not exist); a malformed file raises
    `ValueError` naming what is wrong."""
    path = Path(path)
    if not path.is_file():
        return []
    try:
        data = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc
    subs = data.get("submissions") if isinstance(data, dict) else None
    if not isinstance(subs, list) or not all(isinstance(s, dict) and {"name", "policy"} <= set(s) for s in subs):
        raise ValueError(f"{path}: expected {{\"submissions\": [{{\"name\": ..., \"policy\": ...}}, ...]}}")
    return subs


def _policies(submissions: list[dict[str, str]]) -> dict[str, str]:
    import baselines

    policies = {name: name for name in baselines.list_policies()}
    for sub in submissions:
        if sub["name"] in policies:
            raise ValueError(f"submission name {sub['name']!r} is already taken")
        policies[sub["name"]] = sub["policy"]
    return policies


def suite_board(suite_spec: str, policies: dict[str, str], out: Path, workers: int = 1, backend: str = "local",
                progress: bool = True, address: str | None = None, counter: str = ""
                ) -> tuple[dict[str, Any], dict[str, list[dict[str, Any]]]]:
    """Evaluate every policy on one suite; returns the leaderboard record (the .json's content) and the
    episodes of each policy. `counter` (e.g. "suite 2/7") starts the progress bars' names."""
    suite = load_suite(suite_spec)
    rows, episodes = {}, {}
    tic = time.perf_counter()
    label = f"[{counter}] {suite.name}" if counter else suite.name
    for name, spec in policies.items():
        result = evaluate(suite, spec, out=out / "runs", workers=workers, backend=backend, progress=progress,
                          address=address, label=label)
        s = result["summary"]
        rows[name] = {"policy": spec, "policy_key": result["policy_key"], "mu_mm": s["mu_mm"],
                      "failure_rate": s["failure_rate"], "limit_cycle_rate": s["limit_cycle_rate"],
                      "score": s["score"], "vs_reference": s["vs_reference"], "profile": s["profile"],
                      "metric_means": s["metric_means"], "predict_us": s["predict_us"],
                      "wall_s": result["provenance"]["wall_s"]}
        episodes[name] = result["episodes"]
    prov = provenance()
    return {"suite": suite.name, "suite_hash": suite.sha256, "version": suite.version,
            "description": suite.description, "n_scenarios": len(suite), "training_env": suite.training_env,
            "git_commit": prov["git_commit"], "git_dirty": prov["git_dirty"], "versions": prov["versions"],
            "seeds": {"suite": suite.seed, "bootstrap": BOOTSTRAP_SEED},
            "wall_s": sum(row["wall_s"] for row in rows.values()),
            "wall_s_this_run": time.perf_counter() - tic,
            "policies": dict(sorted(rows.items(), key=lambda kv: kv[1]["mu_mm"]["iqm"]["value"])),
            "scenarios": scenario_table(suite, episodes)}, episodes


CSV_FIELDS = ("policy", "iqm_mm", "iqm_lo", "iqm_hi", "median_mm", "median_lo", "median_hi", "mean_mm", "mean_lo",
              "mean_hi", "failure_rate", "failure_lo", "failure_hi", "limit_cycle_rate", "limit_cycle_lo",
              "limit_cycle_hi", "score", "score_lo", "score_hi", "ratio_vs_ref", "ratio_lo", "ratio_hi",
              "u_tv_per_s", "saturation", "predict_us", "wall_s")


def _csv_row(name: str, row: dict[str, Any]) -> list[Any]:
    mu, f, lc, sc, vs = row["mu_mm"], row["failure_rate"], row["limit_cycle_rate"], row["score"], row["vs_reference"]
    out: list[Any] = [name]
    for d in (mu["iqm"], mu["median"], mu["mean"], f, lc, sc):
        out += [d["value"], *d["ci95"]]
    return out + [vs["ratio"], *vs["ci95"], row["metric_means"]["u_tv_per_s"], row["metric_means"]["saturation"],
                  row["predict_us"], row["wall_s"]]


def to_csv(board: dict[str, Any]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(CSV_FIELDS)
    for name, row in board["policies"].items():
        writer.writerow([f"{v:.6g}" if isinstance(v, float) else v for v in _csv_row(name, row)])
    return buf.getvalue()


def _pct(d: dict[str, Any]) -> str:
    return f"{100 * d['value']:.0f} % [{100 * d['ci95'][0]:.0f}, {100 * d['ci95'][1]:.0f}]"


def table_rows(board: dict[str, Any]) -> list[str]:
    """The Markdown table of one suite: one row per policy, best IQM first."""
    lines = ["| policy | IQM mean abs(e) [mm] | median [mm] | failures | limit cycles | score | error ratio vs "
             "eso-arise | predict [us/env-step] | wall [s] |", "|---|---|---|---|---|---|---|---|---|"]
    for name, row in board["policies"].items():
        vs = row["vs_reference"]
        lines.append(f"| {name} | {_ci(row['mu_mm']['iqm'], '.3g')} | {_ci(row['mu_mm']['median'], '.3g')} | "
                     f"{_pct(row['failure_rate'])} | {_pct(row['limit_cycle_rate'])} | {_ci(row['score'], '.0f')} | "
                     f"{vs['ratio']:.3g} [{vs['ci95'][0]:.3g}, {vs['ci95'][1]:.3g}] | {row['predict_us']:.2f} | "
                     f"{row['wall_s']:.1f} |")
    return lines


def to_markdown(board: dict[str, Any]) -> str:
    name = board["suite"]
    kwargs = board["training_env"]["kwargs"]
    lines = [f"# Leaderboard: suite `{name}`", "",
             f"{board['n_scenarios']} scenarios, suite sha256 `{board['suite_hash']}`, training distribution "
             f"`{board['training_env']['id']}`{' ' + str(kwargs) if kwargs else ''}. "
             f"Written by "
             f"`ehss-gym leaderboard`; git commit `{board['git_commit']}`"
             f"{' (with local changes)' if board['git_dirty'] else ''}; wall time {board['wall_s']:.0f} s.", "",
             board["description"], "",
             "95 % intervals in brackets (bootstrap over scenarios; Wilson for rates). Failed episodes count as "
             f"{FAIL_MM:g} mm. Score: PI = 0, ESO-ARISE = 100 on a log-error scale (docs/benchmark.md).", "",
             *table_rows(board), "",
             f"![IQM and score](figures/{name}-bars.png)", f"![errors per scenario](figures/{name}-errors.png)",
             f"![performance profile](figures/{name}-profile.png)", ""]
    return "\n".join(lines)


def _styles(n: int) -> list[dict[str, Any]]:
    """n distinct (colour, line style) pairs: 10 colours against 4 styles, whose cycles meet again only at 20."""
    styles = ("-", "--", ":", "-.")
    return [{"color": f"C{i % 10}", "linestyle": styles[i % len(styles)]} for i in range(n)]


def figures(board: dict[str, Any], episodes: dict[str, list[dict[str, Any]]], folder: Path) -> None:
    """Bars of IQM and score with their CIs, per-scenario errors on a log scale, performance profiles; one row
    per policy (best IQM on top), names on the y axis, so that 13-19 policies stay readable."""
    mpl = require("matplotlib", "tools", "ehss-gym leaderboard (figures)")
    mpl.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.patches import Patch

    from .site import FAMILIES, family

    name, rows = board["suite"], board["policies"]
    labels = list(rows)
    y = np.arange(len(labels))
    height = 1.3 + 0.28 * len(labels)
    families = [family(rows[p]["policy"]) for p in labels]
    family_colour = {key: f"C{i}" for i, key in enumerate(FAMILIES)}
    present = [key for key in FAMILIES if key in families]
    handles = [Patch(color=family_colour[k], label=FAMILIES[k]) for k in present]
    fig, axes = plt.subplots(1, 2, figsize=(10, height + 0.4), sharey=True, layout="constrained")
    for ax, key, xlabel in ((axes[0], "iqm", "IQM of mean |e| [mm] (log scale)"),
                            (axes[1], None, "score (PI = 0, ESO-ARISE = 100)")):
        d = [rows[p]["mu_mm"]["iqm"] if key else rows[p]["score"] for p in labels]
        v = np.array([e["value"] for e in d])
        err = np.array([[e["value"] - e["ci95"][0], e["ci95"][1] - e["value"]] for e in d]).T
        ax.barh(y, v, xerr=err, capsize=3, color=[family_colour[f] for f in families])
        ax.set_xlabel(xlabel)
        ax.grid(axis="x", alpha=0.3)
        if key:
            ax.set_xscale("log")
    axes[0].set_yticks(y, labels)
    axes[0].invert_yaxis()
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), frameon=False)
    fig.suptitle(f"suite {name}: IQM and score with 95 % CIs")
    write_atomic(folder / f"{name}-bars.png", _png(fig, plt))

    fig, ax = plt.subplots(figsize=(8, height + 0.4), layout="constrained")
    rng = np.random.default_rng(0)
    for j, p in enumerate(labels):
        e = scored_error(episodes[p])
        ax.scatter(e, j + rng.uniform(-0.25, 0.25, e.size), s=6, alpha=0.6, color=family_colour[families[j]])
        # black medians: the default orange is the tuned rivals' colour
        ax.boxplot(e, positions=[j], widths=0.6, showfliers=False, orientation="horizontal", medianprops={"color": "k"})
    ax.set_xscale("log")
    ax.set_xlim(FLOOR_MM * 0.5 if ax.get_xlim()[0] < FLOOR_MM else None, FAIL_MM * 2)
    ax.axvline(FAIL_MM, color="0.5", linestyle="--", linewidth=1)
    ax.set_yticks(y, labels)
    ax.invert_yaxis()
    ax.set_xlabel(f"mean |e| per scenario [mm] (log scale; failures at {FAIL_MM:g} mm, dashed)")
    ax.grid(axis="x", alpha=0.3)
    ax.set_title(f"suite {name}: per-scenario error")
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), frameon=False)
    write_atomic(folder / f"{name}-errors.png", _png(fig, plt))

    fig, ax = plt.subplots(figsize=(10, max(4.0, 0.9 + 0.22 * len(labels))))
    for p, style in zip(labels, _styles(len(labels)), strict=True):
        # the exact empirical profile of the scenarios (the JSON holds it on a fixed grid of tau)
        e = np.sort(scored_error(episodes[p]))
        ax.step(np.concatenate(([FLOOR_MM], e, [FAIL_MM * 2])), np.concatenate(([0.0], np.arange(1, e.size + 1)
                / e.size, [1.0])), where="post", label=p, **style)
    ax.set_xscale("log")
    ax.set_xlabel("tau [mm] (log scale)")
    ax.set_ylabel("share of scenarios with mean |e| < tau")
    ax.grid(alpha=0.3)
    ax.set_title(f"suite {name}: performance profile")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    fig.tight_layout()
    write_atomic(folder / f"{name}-profile.png", _png(fig, plt))


def _png(fig: Any, plt: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def index_markdown(boards: list[dict[str, Any]]) -> str:
    lines = ["# Leaderboards", "", "Written by `ehss-gym leaderboard`; one file per suite with its description, "
             "figures and the full table. IQM of the per-scenario mean abs(e) [mm] with its 95 % CI; failure and "
             "limit-cycle rates; score (PI = 0, ESO-ARISE = 100). See docs/benchmark.md. To sort, filter and see each "
             "policy's per-scenario results, open [site/index.html](site/index.html) in a browser.", "",
             "| suite | scenarios | policy | IQM mean abs(e) [mm] | failures | limit cycles | score | wall [s] |",
             "|---|---|---|---|---|---|---|---|"]
    for board in boards:
        for name, row in board["policies"].items():
            lines.append(f"| [{board['suite']}]({board['suite']}.md) | {board['n_scenarios']} | {name} | "
                         f"{_ci(row['mu_mm']['iqm'], '.3g')} | {_pct(row['failure_rate'])} | "
                         f"{_pct(row['limit_cycle_rate'])} | {_ci(row['score'], '.0f')} | {row['wall_s']:.1f} |")
    return "\n".join(lines) + "\n"


def leaderboard(suites: list[str] | None = None, out: str | Path = DEFAULT_OUT, submissions: str | Path | None = None,
                workers: int = 1, backend: str = "local", progress: bool = True, address: str | None = None,
                on_board: Callable[[dict[str, Any]], Any] | None = None) -> list[dict[str, Any]]:
    """Evaluate the baselines and submissions on `suites` (names or suite files; default: all built-in) and
    write the leaderboard files; `on_board`, if given, is called with each suite's record as soon as that
    suite's files are written."""
    out = Path(out)
    suites = list_suites() if suites is None else suites
    if submissions is not None and not Path(submissions).is_file():
        raise ValueError(f"submissions file {str(submissions)!r} does not exist")
    policies = _policies(read_submissions(submissions if submissions is not None else out / "submissions.json"))
    boards = []
    for i, spec in enumerate(suites, 1):
        board, episodes = suite_board(spec, policies, out, workers, backend, progress, address,
                                      counter=f"suite {i}/{len(suites)}")
        name = board["suite"]
        figures(board, episodes, out / "figures")
        write_json(out / f"{name}.json", board)
        write_atomic(out / f"{name}.csv", to_csv(board))
        write_atomic(out / f"{name}.md", to_markdown(board))
        boards.append(board)
        if on_board is not None:
            on_board(board)
    if set(suites) == set(list_suites()):
        write_atomic(out / "README.md", index_markdown(boards))
    build_site(out)
    return boards
