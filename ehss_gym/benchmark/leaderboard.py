"""`ehss-gym leaderboard`: the four baselines and the listed submissions on every suite, as tables and figures.

For each suite, every policy is evaluated (`ehss_gym.benchmark.evaluate`) and out/<suite>.json, .csv and .md
are written with the figures out/figures/<suite>-{bars,errors,profile}.png; out/README.md gathers one line per
policy and suite, and out/site/index.html shows them all as one page to browse (`ehss_gym.benchmark.site`). The
per-episode results go to out/runs/<suite>/<policy>.json, the checkpoints an interrupted run resumes from (keyed
by suite hash and policy); they are not committed, so that the command run on a fresh checkout recomputes every
number. Delete them to recompute after changing the code.

Those files hold results only. What changes from run to run without any result changing, the wall and predict
times and the provenance stamps (commit, tree state, package versions, date), is kept apart in out/timings.json,
one entry per suite, and that entry is rewritten only when the suite's results change (or it has none): a rerun
that reproduces every result leaves every file as it was, and the times and commit it shows are those of the
run that computed the results. Delete out/timings.json to record the next run's.

Submissions are listed in a committed JSON file (default results/leaderboard/submissions.json):
{"submissions": [{"name": "...", "policy": "<baseline name | module:factory | path/to/model.zip>"}]}. An entry
may name its learned group, {..., "group": "<name>"}: the seeds of one agent share it, and each board gets a
"groups" section, one record per group aggregated over its seeds (`ehss_gym.benchmark.scoring.summarize_group`),
beside the per-seed rows (each submission is still scored on its own).
"""

from __future__ import annotations

import csv
import io
import json
import re
import sys
import time
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from ..extras import require
from ..io import write_atomic, write_json
from .evaluate import evaluate, provenance
from .evaluate import format_ci as _ci
from .scoring import BOOTSTRAP_SEED, FAIL_MM, FLOOR_MM, scored_error, summarize_group
from .site import TIMINGS_FILE, build_site, read_timings, scenario_table, split_timings
from .suite import Suite, list_suites, load_suite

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
    for sub in subs:
        group = sub.get("group")
        if group is not None and (not isinstance(group, str) or not group.strip()):
            raise ValueError(f"{path}: submission {sub['name']!r} has group {group!r}: a group is the non-empty "
                             "name its seeds share")
    return subs


def learned_groups(submissions: list[dict[str, str]], policies: dict[str, str]) -> dict[str, list[str]]:
    """Group name -> the names of its submissions (its seeds), in the file's order; a group named like a policy
    raises `ValueError` (the page shows both as rows)."""
    groups: dict[str, list[str]] = {}
    for sub in submissions:
        if "group" in sub:
            groups.setdefault(sub["group"], []).append(sub["name"])
    for name in groups:
        if name in policies:
            raise ValueError(f"group name {name!r} is already a policy's name")
    return groups


def _policies(submissions: list[dict[str, str]]) -> dict[str, str]:
    import baselines

    policies = {name: name for name in baselines.list_policies()}
    for sub in submissions:
        if sub["name"] in policies:
            raise ValueError(f"submission name {sub['name']!r} is already taken")
        policies[sub["name"]] = sub["policy"]
    return policies


def suite_board(suite_spec: str | Suite, policies: dict[str, str], out: Path, workers: int = 1,
                backend: str = "local", progress: bool | _Progress = True, address: str | None = None,
                counter: int = 1, groups: dict[str, list[str]] | None = None,
                ) -> tuple[dict[str, Any], dict[str, Any], dict[str, list[dict[str, Any]]]]:
    """Evaluate every policy on one suite; returns the leaderboard record (the .json's content: results only),
    its timings (wall and predict times, provenance: its entry of timings.json) and the episodes of each policy.
    `progress`: a `_Progress` (the leaderboard's counters and estimate; `counter` is this suite's number in it),
    or whether to draw the evaluator's bars. `groups`: learned group -> its seeds (policies' names), aggregated
    in the record's "groups" (`group_records`)."""
    suite = suite_spec if isinstance(suite_spec, Suite) else load_suite(suite_spec)
    rows, times, episodes = {}, {}, {}
    tracker = progress if isinstance(progress, _Progress) else None
    for j, name, result, seconds, waited in _evaluations(suite, policies, out / "runs", workers, backend, progress,
                                                         address, tracker, counter):
        s = result["summary"]
        rows[name] = {"policy": policies[name], "policy_key": result["policy_key"], "mu_mm": s["mu_mm"],
                      "failure_rate": s["failure_rate"], "limit_cycle_rate": s["limit_cycle_rate"],
                      "score": s["score"], "vs_reference": s["vs_reference"], "profile": s["profile"],
                      "metric_means": s["metric_means"]}
        times[name] = {"wall_s": result["provenance"]["wall_s"], "predict_us": s["predict_us"]}
        episodes[name] = result["episodes"]
        if tracker is not None:
            tracker.finished(counter, j, suite, name, seconds, waited)
    rows, times, episodes = ({name: d[name] for name in policies} for d in (rows, times, episodes))
    order = sorted(rows, key=lambda name: rows[name]["mu_mm"]["iqm"]["value"])
    prov = provenance()
    board = {"suite": suite.name, "suite_hash": suite.sha256, "version": suite.version,
             "description": suite.description, "n_scenarios": len(suite), "training_env": suite.training_env,
             "seeds": {"suite": suite.seed, "bootstrap": BOOTSTRAP_SEED},
             "policies": {name: rows[name] for name in order},
             "groups": group_records(groups or {}, rows, episodes),
             "scenarios": scenario_table(suite, episodes)}
    timings = {"git_commit": prov["git_commit"], "git_dirty": prov["git_dirty"], "versions": prov["versions"],
               "date": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
               "wall_s": sum(t["wall_s"] for t in times.values()),
               "policies": {name: times[name] for name in order}}
    return board, timings, episodes


def _evaluate_quietly(suite: Suite, out: Path, spec: str) -> tuple[dict[str, Any], float]:
    """`evaluate` of one policy in one batch, without bars, and its wall time [s]: a side-by-side worker's task."""
    tic = time.perf_counter()
    return evaluate(suite, spec, out=out, progress=False), time.perf_counter() - tic


def _evaluations(suite: Suite, policies: dict[str, str], out: Path, workers: int, backend: str,
                 progress: bool | _Progress, address: str | None, tracker: _Progress | None, counter: int):
    """Yield (j, name, evaluate's result, its wall time [s], the wall time since the previous one finished or None)
    for every policy, j its number in `policies` (from 1). In turn, each split over the workers; or, where
    `side_by_side`, the references of the scores first (every evaluation reads their episodes) and then the
    other policies side by side on the local workers, yielded as they finish."""
    from .evaluate import SCORE_REFERENCES

    items = list(enumerate(policies.items(), 1))
    if side_by_side(suite, workers) and backend == "local":
        first = [item for item in items if item[1][1] in SCORE_REFERENCES]
        rest = [item for item in items if item[1][1] not in SCORE_REFERENCES]
    else:
        first, rest = items, []
    for j, (name, spec) in first:
        tic = time.perf_counter()
        label = tracker.label(counter, j, suite) if tracker is not None else suite.name
        result = evaluate(suite, spec, out=out, workers=workers, backend=backend, progress=bool(progress),
                          address=address, label=label, leave=tracker is None)
        yield j, name, result, time.perf_counter() - tic, None
    if not rest:
        return
    from .backends import run_tasks

    if tracker is None and progress:
        print(f"{suite.name}: {len(rest)} policies, {workers} at a time", file=sys.stderr, flush=True)
    last = time.perf_counter()
    for i, (result, seconds) in run_tasks(_evaluate_quietly, [(spec,) for _, (_, spec) in rest], workers,
                                          shared=(suite, out), persistent=True):
        now = time.perf_counter()
        j, (name, _) = rest[i]
        yield j, name, result, seconds, now - last
        last = now


def group_records(groups: dict[str, list[str]], rows: dict[str, dict[str, Any]],
                  episodes: dict[str, list[dict[str, Any]]]) -> dict[str, dict[str, Any]]:
    """The "groups" section of a board: per learned group its seeds and `summarize_group` of their episodes,
    against the reference of its seeds' paired ratio (the per-policy rows'); best IQM first."""
    records = {}
    for name, seeds in groups.items():
        reference = rows[seeds[0]]["vs_reference"]["reference"]
        records[name] = {"seeds": seeds, **summarize_group([episodes[s] for s in seeds], episodes[reference],
                                                           reference)}
    return dict(sorted(records.items(), key=lambda kv: kv[1]["iqm_mm"]["value"]))


#: what one step of a batch costs besides its envs' own share, in env-steps (the policy's predict call and the
#: Python around the kernel): fitted on the committed leaderboard's per-policy wall times, about 0.45 ms a batch
#: step and 0.009 ms an env-step; it makes the 3 scenarios of 30 s of the paper suites cost about twice as much
#: as 128 scenarios of 5 s, as they do
BATCH_STEP_COST = 50


#: the fewest envs a worker's batch gets when one policy's scenarios are split over the workers: below it (the
#: paper suites' 3 scenarios) a batch step costs about as much as a full one (`BATCH_STEP_COST`), so the workers
#: run whole policies side by side instead, each its suite in one batch
MIN_SPLIT_ENVS = 16


def side_by_side(suite: Suite, workers: int) -> bool:
    """Whether the local workers evaluate whole policies side by side on `suite` rather than each policy's
    scenarios split among them (`MIN_SPLIT_ENVS`)."""
    return workers > 1 and len(suite) < workers * MIN_SPLIT_ENVS


def suite_cost(suite: Suite, workers: int = 1) -> float:
    """The work of evaluating one policy on `suite` on `workers` workers (one batch each, at most one per
    scenario, or whole policies side by side: `side_by_side`), in env-steps of wall time: the estimate of the
    time left counts the work done in these units."""
    steps = int(round(suite.env_kwargs["duration"] * suite.env_kwargs["control_rate"]))
    if side_by_side(suite, workers):
        return steps * (BATCH_STEP_COST + len(suite)) / workers
    return float(steps * (BATCH_STEP_COST + -(-len(suite) // min(workers, len(suite)))))


def _pending_share(out: Path, suite: Suite, spec: str, key: str) -> float:
    """The share of `suite`'s episodes of `spec` that out/runs holds no result of (1.0 for a file that is not one:
    the evaluation will say so)."""
    from .evaluate import _read_done, _stamp

    try:
        done, _ = _read_done(out / "runs" / suite.name / f"{key}.json", suite, key, _stamp(spec))
    except (ValueError, OSError):
        return 1.0
    return 1.0 - len(done) / len(suite)


def time_left(seconds: float) -> str:
    """An estimate of `seconds` left, to the minute: "under a minute left", "about 7 min left", "about 1 h 05
    min left"."""
    minutes = int(round(seconds / 60))
    if minutes < 1:
        return "under a minute left"
    return f"about {minutes} min left" if minutes < 60 else f"about {minutes // 60} h {minutes % 60:02d} min left"


class _Progress:
    """The leaderboard's progress: each evaluation is named "[suite k/K, policy j/J] <suite>", and one line on
    stderr after each says how long it took and about how long the rest will take. The estimate counts the work
    left in `suite_cost` units, less what out/runs already holds, at the pace of the work computed so far, so it
    holds from the first policy on, whichever suite comes first."""

    def __init__(self, suites: list[Suite], policies: dict[str, str], out: Path, workers: int) -> None:
        from .evaluate import policy_key

        self.n_suites, self.n_policies = len(suites), len(policies)
        keys = {spec: policy_key(spec) for spec in policies.values()}
        self.left = {(k, name): suite_cost(suite, workers) * _pending_share(out, suite, spec, keys[spec])
                     for k, suite in enumerate(suites, 1) for name, spec in policies.items()}
        self.spent_s = self.done = 0.0

    def label(self, k: int, j: int, suite: Suite) -> str:
        return f"[suite {k}/{self.n_suites}, policy {j}/{self.n_policies}] {suite.name}"

    def estimate(self) -> float | None:
        """Seconds left at the pace so far (None before any work was computed)."""
        if self.done <= 0:
            return None
        return self.spent_s / self.done * sum(self.left.values())

    def finished(self, k: int, j: int, suite: Suite, name: str, seconds: float, waited: float | None = None
                 ) -> None:
        """Evaluation j of suite k took `seconds`; `waited`: the wall time since the one before finished, when
        evaluations run side by side (the pace is of wall time, which they share)."""
        units = self.left.pop((k, name))
        if units > 0:
            self.spent_s += seconds if waited is None else waited
            self.done += units
        line = f"{self.label(k, j, suite)}: {name} {seconds:.1f} s"
        if units == 0:
            line += " (episodes saved in runs/)"
        left = self.estimate()
        if self.left and left is not None:
            line += f"; {time_left(left)}"
        print(line, file=sys.stderr, flush=True)


CSV_FIELDS = ("policy", "iqm_mm", "iqm_lo", "iqm_hi", "median_mm", "median_lo", "median_hi", "mean_mm", "mean_lo",
              "mean_hi", "failure_rate", "failure_lo", "failure_hi", "limit_cycle_rate", "limit_cycle_lo",
              "limit_cycle_hi", "score", "score_lo", "score_hi", "ratio_vs_ref", "ratio_lo", "ratio_hi",
              "u_tv_per_s", "saturation")


def _csv_row(name: str, row: dict[str, Any]) -> list[Any]:
    mu, f, lc, sc, vs = row["mu_mm"], row["failure_rate"], row["limit_cycle_rate"], row["score"], row["vs_reference"]
    out: list[Any] = [name]
    for d in (mu["iqm"], mu["median"], mu["mean"], f, lc, sc):
        out += [d["value"], *d["ci95"]]
    return out + [vs["ratio"], *vs["ci95"], row["metric_means"]["u_tv_per_s"], row["metric_means"]["saturation"]]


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
             "eso-arise |", "|---|---|---|---|---|---|---|"]
    for name, row in board["policies"].items():
        vs = row["vs_reference"]
        lines.append(f"| {name} | {_ci(row['mu_mm']['iqm'], '.3g')} | {_ci(row['mu_mm']['median'], '.3g')} | "
                     f"{_pct(row['failure_rate'])} | {_pct(row['limit_cycle_rate'])} | {_ci(row['score'], '.0f')} | "
                     f"{vs['ratio']:.3g} [{vs['ci95'][0]:.3g}, {vs['ci95'][1]:.3g}] |")
    return lines


def group_table_rows(board: dict[str, Any]) -> list[str]:
    """The Markdown table of a board's learned groups (none if it has none): one row per group, best IQM first."""
    if not board.get("groups"):
        return []
    lines = ["## Learned groups", "",
             "Each learned agent's seeds together: IQM over seeds x scenarios with its stratified-bootstrap 95 % "
             "interval (seeds resampled within each scenario), rates over all its episodes, the medians over them of "
             "the command's RMS above 10 Hz [u/u_max] and of its travel [u/u_max per s], and the geometric-mean "
             "error ratio vs eso-arise over seeds x scenarios (bootstrap over scenarios, then seeds).", "",
             "| group | seeds | IQM mean abs(e) [mm] | per seed [mm] | failures | limit cycles | median u_hf_rms | "
             "median u_tv_per_s | error ratio vs eso-arise |", "|---|---|---|---|---|---|---|---|---|"]
    for name, g in board["groups"].items():
        vs = g["vs_reference"]
        lines.append(f"| {name} | {', '.join(g['seeds'])} | {_ci(g['iqm_mm'], '.3g')} | "
                     f"{', '.join(f'{v:.3g}' for v in g['iqm_mm_per_seed'])} | {_pct(g['failure_rate'])} | "
                     f"{_pct(g['limit_cycle_rate'])} | {g['median_u_hf_rms']:.3g} | {g['median_u_tv_per_s']:.3g} | "
                     f"{vs['ratio']:.3g} [{vs['ci95'][0]:.3g}, {vs['ci95'][1]:.3g}] |")
    return [*lines, ""]


def to_markdown(board: dict[str, Any]) -> str:
    name = board["suite"]
    kwargs = board["training_env"]["kwargs"]
    lines = [f"# Leaderboard: suite `{name}`", "",
             f"{board['n_scenarios']} scenarios, suite sha256 `{board['suite_hash']}`, training distribution "
             f"`{board['training_env']['id']}`{' ' + str(kwargs) if kwargs else ''}. "
             f"Written by `ehss-gym leaderboard`; the wall and predict times of the evaluations and the commit they "
             f"ran at: [{TIMINGS_FILE}]({TIMINGS_FILE}).", "",
             board["description"], "",
             "95 % intervals in brackets (bootstrap over scenarios; Wilson for rates). Failed episodes count as "
             f"{FAIL_MM:g} mm. Score: PI = 0, ESO-ARISE = 100 on a log-error scale (docs/benchmark.md).", "",
             *table_rows(board), "", *group_table_rows(board),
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

    groups = profile_groups(rows)
    fig, ax = plt.subplots(figsize=(11, max(4.5, 1.6 + 0.2 * len(groups))), layout="constrained")
    solo = [label for label, names in groups.items() if len(names) == 1]
    seeds = [label for label, names in groups.items() if len(names) > 1]
    # the policies alone solid (dotted past 10 colours), the groups of seeds dashed (dash-dotted past 10)
    styles = {label: {"color": f"C{k % 10}", "linestyle": "-" if k < 10 else ":"} for k, label in enumerate(solo)}
    styles.update({label: {"color": f"C{k % 10}", "linestyle": "--" if k < 10 else "-."}
                   for k, label in enumerate(seeds)})
    lowest = FAIL_MM
    for label in solo + seeds:
        names = groups[label]
        # the exact empirical profile of the scenarios (the JSON holds it on a fixed grid of tau); a group's seeds
        # as their median at every tau, their range shaded
        errors = [np.sort(scored_error(episodes[p])) for p in names]
        tau = np.unique(np.concatenate(errors))
        lowest = min(lowest, tau[0])
        shares = np.array([np.searchsorted(e, tau, side="right") / e.size for e in errors])
        x = np.concatenate(([FLOOR_MM], tau, [FAIL_MM * 2]))

        def padded(share: np.ndarray) -> np.ndarray:
            return np.concatenate(([0.0], share, [1.0]))

        ax.step(x, padded(np.median(shares, axis=0)), where="post",
                label=label if len(names) == 1 else f"{label} ({len(names)} seeds)", **styles[label])
        if len(names) > 1:
            ax.fill_between(x, padded(shares.min(axis=0)), padded(shares.max(axis=0)), step="post", alpha=0.1,
                            color=styles[label]["color"], linewidth=0)
    ax.set_xscale("log")
    ax.set_xlim(max(FLOOR_MM, lowest / 2), FAIL_MM * 2)
    ax.set_xlabel("tau [mm] (log scale)")
    ax.set_ylabel("share of scenarios with mean |e| <= tau")
    ax.grid(alpha=0.3)
    ax.set_title(f"suite {name}: performance profile")
    fig.legend(loc="outside right upper", fontsize="small", frameon=False, ncol=1 if len(groups) <= 26 else 2,
               title="solid: one policy each\ndashed: a learned agent's seeds,\nmedian and range (shaded)"
               if seeds else None, title_fontsize="small", alignment="left")
    write_atomic(folder / f"{name}-profile.png", _png(fig, plt))


def profile_groups(rows: dict[str, dict[str, Any]]) -> dict[str, list[str]]:
    """The lines of the performance profile, label -> the policies drawn as one: the seeds of a learned agent
    (model files named "<group>-s<seed>") as the group "<group>", every other policy alone under its name; in
    the board's order (best IQM first) of each group's best."""
    from .site import family

    groups: dict[tuple[str, str], list[str]] = {}
    for name, row in rows.items():
        seed = re.fullmatch(r"(.+)-s\d+", name) if family(row["policy"]) == "learned" else None
        groups.setdefault(("group", seed.group(1)) if seed else ("policy", name), []).append(name)
    alone = {names[0] for names in groups.values() if len(names) == 1}
    # a group of one seed is that policy; a group named like a policy (e.g. "x" and "x-s0", "x-s1") says "-s*"
    return {names[0] if len(names) == 1 else key if key not in alone else f"{key}-s*": names
            for (_, key), names in groups.items()}


def _png(fig: Any, plt: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def index_markdown(boards: list[dict[str, Any]]) -> str:
    lines = ["# Leaderboards", "", "Written by `ehss-gym leaderboard`; one file per suite with its description, "
             "figures and the full table. IQM of the per-scenario mean abs(e) [mm] with its 95 % CI; failure and "
             "limit-cycle rates; score (PI = 0, ESO-ARISE = 100). See docs/benchmark.md. To sort, filter and see each "
             "policy's per-scenario results, open [site/index.html](site/index.html) in a browser. Wall and predict "
             f"times, and the commit they were measured at: [{TIMINGS_FILE}]({TIMINGS_FILE}).", "",
             "| suite | scenarios | policy | IQM mean abs(e) [mm] | failures | limit cycles | score |",
             "|---|---|---|---|---|---|---|"]
    for board in boards:
        for name, row in board["policies"].items():
            lines.append(f"| [{board['suite']}]({board['suite']}.md) | {board['n_scenarios']} | {name} | "
                         f"{_ci(row['mu_mm']['iqm'], '.3g')} | {_pct(row['failure_rate'])} | "
                         f"{_pct(row['limit_cycle_rate'])} | {_ci(row['score'], '.0f')} |")
    return "\n".join(lines) + "\n"


def _timings_to_write(out: Path, board: dict[str, Any], timings: dict[str, Any]) -> dict[str, Any]:
    """The timings entry of `board`'s suite: the one recorded (in timings.json, or in a board file written
    before it existed) while the suite's results stay as out/<suite>.json holds them, else this run's."""
    try:
        old = json.loads((out / f"{board['suite']}.json").read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return timings
    if not isinstance(old, dict) or not isinstance(old.get("policies"), dict):
        return timings
    old_results, legacy = split_timings(old)
    recorded = read_timings(out).get(board["suite"]) or legacy
    if recorded is not None and _same_json(old_results, board):
        return recorded
    return timings


def _write_timings(out: Path, name: str, entry: dict[str, Any]) -> None:
    """Put `entry` in out/timings.json as suite `name`'s; the suites in their order (built-in first), whatever
    order they ran in."""
    from .site import TIMINGS_ABOUT

    suites = {**read_timings(out), name: entry}
    order = {suite: i for i, suite in enumerate(list_suites())}
    suites = dict(sorted(suites.items(), key=lambda kv: (order.get(kv[0], len(order)), kv[0])))
    write_json(out / TIMINGS_FILE, {"about": TIMINGS_ABOUT, "suites": suites})


def _same_json(a: Any, b: Any) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def leaderboard(suites: list[str] | None = None, out: str | Path = DEFAULT_OUT, submissions: str | Path | None = None,
                workers: int = 1, backend: str = "local", progress: bool = True, address: str | None = None,
                on_start: Callable[[list[Suite]], Any] | None = None,
                on_board: Callable[[dict[str, Any], float], Any] | None = None) -> list[dict[str, Any]]:
    """Evaluate the baselines and submissions on `suites` (names or suite files; default: all built-in) and
    write the leaderboard files. The suites, the submissions file and out/timings.json are read before anything
    runs: a bad name or file fails at once and writes nothing; then `on_start`, if given, is called with the
    suites, and `on_board` with each suite's record and the seconds this run spent on it as soon as that suite's
    files are written. With
    `progress`, each evaluation is counted and followed by a line with the time it took and an estimate of the
    time left (`_Progress`); the evaluator's bars are drawn on a terminal only."""
    out = Path(out)
    specs = list_suites() if suites is None else suites
    loaded = [load_suite(spec) for spec in specs]
    if submissions is not None and not Path(submissions).is_file():
        raise ValueError(f"submissions file {str(submissions)!r} does not exist")
    listed = read_submissions(submissions if submissions is not None else out / "submissions.json")
    policies = _policies(listed)
    groups = learned_groups(listed, policies)
    read_timings(out)
    if on_start is not None:
        on_start(loaded)
    tracker = _Progress(loaded, policies, out, workers) if progress else False
    boards = []
    for i, suite in enumerate(loaded, 1):
        tic = time.perf_counter()
        board, timings, episodes = suite_board(suite, policies, out, workers, backend, tracker, address, counter=i,
                                               groups=groups)
        name = board["suite"]
        timings = _timings_to_write(out, board, timings)
        figures(board, episodes, out / "figures")
        write_json(out / f"{name}.json", board)
        write_atomic(out / f"{name}.csv", to_csv(board))
        write_atomic(out / f"{name}.md", to_markdown(board))
        _write_timings(out, name, timings)
        boards.append(board)
        if on_board is not None:
            on_board(board, time.perf_counter() - tic)
    if set(specs) == set(list_suites()):
        order = {name: i for i, name in enumerate(list_suites())}
        write_atomic(out / "README.md", index_markdown(sorted(boards, key=lambda b: order.get(b["suite"], len(order)))))
    build_site(out)
    return boards
