"""`ehss-gym leaderboard`: the four baselines and the listed submissions on every suite, as tables and figures.

For each suite, every policy is evaluated (`ehss_gym.benchmark.evaluate`) and out/<suite>.json, .csv and .md are written
with the figures out/figures/<suite>-{bars,errors,profile}.png; out/README.md gathers one line per policy and
suite. The per-episode results go to out/runs/<suite>/<policy>.json, the checkpoints an interrupted run resumes
from (keyed by suite hash and policy); they are not committed, so that the command run on a fresh checkout
recomputes every number. Delete them to recompute after changing the code.

Submissions are listed in a committed JSON file (default results/leaderboard/submissions.json):
{"submissions": [{"name": "...", "policy": "<baseline name | module:factory | path/to/model.zip>"}]}.
"""

from __future__ import annotations

import csv
import io
import json
import time
from pathlib import Path
from typing import Any

from ..extras import require
from ..io import write_atomic, write_json
from .evaluate import evaluate, provenance
from .evaluate import format_ci as _ci
from .scoring import BOOTSTRAP_SEED, FAIL_MM, FLOOR_MM, scored_error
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
                progress: bool = True, address: str | None = None
                ) -> tuple[dict[str, Any], dict[str, list[dict[str, Any]]]]:
    """Evaluate every policy on one suite; returns the leaderboard record (the .json's content) and the
    episodes of each policy."""
    suite = load_suite(suite_spec)
    rows, episodes = {}, {}
    tic = time.perf_counter()
    for name, spec in policies.items():
        result = evaluate(suite, spec, out=out / "runs", workers=workers, backend=backend, progress=progress,
                          address=address)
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
            "policies": dict(sorted(rows.items(), key=lambda kv: kv[1]["mu_mm"]["iqm"]["value"]))}, episodes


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


def figures(board: dict[str, Any], episodes: dict[str, list[dict[str, Any]]], folder: Path) -> None:
    """Bars of IQM and score with their CIs, per-scenario errors on a log scale, performance profiles."""
    mpl = require("matplotlib", "tools", "ehss-gym leaderboard (figures)")
    mpl.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    name, rows = board["suite"], board["policies"]
    labels = list(rows)
    x = np.arange(len(labels))
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, key, title, log in ((axes[0], "iqm", "IQM of mean |e| [mm]", True), (axes[1], None, "score", False)):
        d = [rows[p]["mu_mm"]["iqm"] if key else rows[p]["score"] for p in labels]
        v = np.array([e["value"] for e in d])
        err = np.array([[e["value"] - e["ci95"][0], e["ci95"][1] - e["value"]] for e in d]).T
        ax.bar(x, v, yerr=err, capsize=4, color="C0")
        ax.set_xticks(x, labels, rotation=20)
        ax.set_title(title)
        if log:
            ax.set_yscale("log")
    fig.suptitle(f"suite {name}: 95 % CIs")
    fig.tight_layout()
    write_atomic(folder / f"{name}-bars.png", _png(fig, plt))

    fig, ax = plt.subplots(figsize=(7, 3.6))
    rng = np.random.default_rng(0)
    for j, p in enumerate(labels):
        e = scored_error(episodes[p])
        ax.scatter(j + rng.uniform(-0.25, 0.25, e.size), e, s=6, alpha=0.6)
        ax.boxplot(e, positions=[j], widths=0.6, showfliers=False)
    ax.set_yscale("log")
    ax.set_ylim(FLOOR_MM * 0.5 if ax.get_ylim()[0] < FLOOR_MM else None, FAIL_MM * 2)
    ax.set_xticks(x, labels)
    ax.set_ylabel("mean |e| per scenario [mm]")
    ax.set_title(f"suite {name}: per-scenario error (failures at {FAIL_MM:g} mm)")
    fig.tight_layout()
    write_atomic(folder / f"{name}-errors.png", _png(fig, plt))

    fig, ax = plt.subplots(figsize=(6, 3.6))
    for p in labels:
        # the exact empirical profile of the scenarios (the JSON holds it on a fixed grid of tau)
        e = np.sort(scored_error(episodes[p]))
        ax.step(np.concatenate(([FLOOR_MM], e, [FAIL_MM * 2])), np.concatenate(([0.0], np.arange(1, e.size + 1)
                / e.size, [1.0])), where="post", label=p)
    ax.set_xscale("log")
    ax.set_xlabel("tau [mm]")
    ax.set_ylabel("share of scenarios with mean |e| < tau")
    ax.set_title(f"suite {name}: performance profile")
    ax.legend()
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
             "limit-cycle rates; score (PI = 0, ESO-ARISE = 100). See docs/benchmark.md.", "",
             "| suite | scenarios | policy | IQM mean abs(e) [mm] | failures | limit cycles | score | wall [s] |",
             "|---|---|---|---|---|---|---|---|"]
    for board in boards:
        for name, row in board["policies"].items():
            lines.append(f"| [{board['suite']}]({board['suite']}.md) | {board['n_scenarios']} | {name} | "
                         f"{_ci(row['mu_mm']['iqm'], '.3g')} | {_pct(row['failure_rate'])} | "
                         f"{_pct(row['limit_cycle_rate'])} | {_ci(row['score'], '.0f')} | {row['wall_s']:.1f} |")
    return "\n".join(lines) + "\n"


def leaderboard(suites: list[str] | None = None, out: str | Path = DEFAULT_OUT, submissions: str | Path | None = None,
                workers: int = 1, backend: str = "local", progress: bool = True, address: str | None = None
                ) -> list[dict[str, Any]]:
    """Evaluate the baselines and submissions on `suites` (names or suite files; default: all built-in) and
    write the leaderboard files."""
    out = Path(out)
    suites = list_suites() if suites is None else suites
    if submissions is not None and not Path(submissions).is_file():
        raise ValueError(f"submissions file {str(submissions)!r} does not exist")
    policies = _policies(read_submissions(submissions if submissions is not None else out / "submissions.json"))
    boards = []
    for spec in suites:
        board, episodes = suite_board(spec, policies, out, workers, backend, progress, address)
        name = board["suite"]
        figures(board, episodes, out / "figures")
        write_json(out / f"{name}.json", board)
        write_atomic(out / f"{name}.csv", to_csv(board))
        write_atomic(out / f"{name}.md", to_markdown(board))
        boards.append(board)
    if set(suites) == set(list_suites()):
        write_atomic(out / "README.md", index_markdown(boards))
    return boards
