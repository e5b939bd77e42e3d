"""`ehss-gym reproduce`: the article's four controllers on its three cases, in two sensor settings.

Runs controllers I-IV (`baselines`) on the paper tasks `ehss_gym/EHSS-Paper-{Normal,Low,Fast}-v0` (nominal plant
at Ps = 7.43 MPa, the article's force, no noise) with sensors="pressure" (the controllers' velocity and
acceleration come from the ESO) and sensors="full" (measured, the setting the article's numbers appear to come
from), and writes to `out` (default results/paper/): metrics.json, tables.md, the figures of the article's
Figures 3-12 as PNG, and a README.md whose numbers are read from this run.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..extras import require
from ..io import write_atomic, write_json
from ..trajectories import PAPER_CASES

SENSOR_SETTINGS = ("pressure", "full")
CASES = ("normal", "low", "fast")
POLICIES = ("eso-arise", "arise", "pi", "bp-pid")
ROMAN = {"eso-arise": "I", "arise": "II", "pi": "III", "bp-pid": "IV"}
ENV_IDS = {case: f"ehss_gym/EHSS-Paper-{case.capitalize()}-v0" for case in CASES}
#: reference period of each case [s] (x_d = 10 atan(sin(omega t)) (1 - e^-t) / 0.7854 mm): 2, 10 and 0.5 s
PERIODS = {case: 2.0 * np.pi / PAPER_CASES[case] for case in CASES}
TABLE_OF_CASE = {"normal": 2, "low": 3, "fast": 4}
INDICES = ("Me_mm", "mu_mm", "sigma_mm")

#: The article's Tables 2-4 [mm]: case -> policy -> (Me, mu, sigma).
ARTICLE: dict[str, dict[str, tuple[float, float, float]]] = {
    "normal": {"eso-arise": (0.00304985, 0.000778897, 0.00084379), "arise": (0.010971, 0.00364635, 0.00293964),
               "pi": (0.63097, 0.299917, 0.197092), "bp-pid": (0.630986, 0.299916, 0.197092)},
    "low": {"eso-arise": (9.508e-5, 6.536e-6, 8.833e-6), "arise": (9.58784e-5, 2.87371e-5, 1.02822e-5),
            "pi": (7.5716e-2, 3.14012e-2, 2.00589e-2), "bp-pid": (7.57345e-2, 3.13926e-2, 2.00719e-2)},
    "fast": {"eso-arise": (1.34e-2, 4.14e-3, 5.53e-3), "arise": (4.20256e-2, 1.63032e-2, 1.30355e-2),
             "pi": (1.238558, 0.598359, 0.391225), "bp-pid": (1.238657, 0.598359, 0.391224)},
}


def run_one(sensors: str, case: str, policy: str, duration_scale: float = 1.0) -> dict[str, Any]:
    """One episode of `policy` on `case` with `sensors`; returns the rollout trace and its indices [mm]."""
    import gymnasium as gym

    import baselines

    from .. import PAPER_TASKS
    from ..metrics import last_periods_indices
    from ..rollout import rollout

    duration = round(PAPER_TASKS[case.capitalize()][1] * duration_scale, 3)
    env = gym.make(ENV_IDS[case], sensors=sensors, duration=duration)
    pol = baselines.make_policy(policy, env)
    record = {"eso-arise": ("alpha_hat",), "arise": ("alpha_hat",), "bp-pid": ("gains",)}.get(policy, ())
    trace = rollout(env, pol, seed=0, record=record)
    if str(trace["failure"]):
        raise RuntimeError(f"{policy} on {case} ({sensors}) failed: {trace['failure']}")
    # a shortened horizon may hold less than the article's two periods
    n_periods = min(2.0, (trace["t"][-1] - trace["t"][0]) / PERIODS[case])
    m = last_periods_indices(trace["t"], trace["error"] * 1e3, PERIODS[case], n_periods)
    trace["metrics"] = {"Me_mm": m["Me"], "mu_mm": m["mu"], "sigma_mm": m["sigma"]}
    trace["clipped_fraction"] = float(np.mean(np.abs(trace["action"][1:]) >= 1.0))
    return trace


def run_all(duration_scale: float = 1.0, jobs: int | None = None, progress: bool = True
            ) -> dict[tuple[str, str, str], dict[str, Any]]:
    """Every (sensor setting, case, policy) run, in `jobs` worker processes (default: the CPU count, at most
    4; 1 runs here; `ehss_gym.benchmark.backends.run_tasks`); a tqdm bar counts finished runs unless `progress`
    is False. Returned in the order the runs were started, whatever the order they finished in."""
    from .backends import run_tasks

    tqdm = require("tqdm", "tools", "ehss-gym reproduce").tqdm

    work = [(s, c, p, duration_scale) for s in SENSOR_SETTINGS for c in CASES for p in POLICIES]
    # the long runs first, so that the workers finish together
    work.sort(key=lambda j: -{"low": 3, "normal": 1, "fast": 0.5}[j[1]] * (2 if "arise" in j[2] else 1))
    jobs = min(4, os.cpu_count() or 1) if jobs is None else jobs
    traces: dict[int, dict[str, Any]] = {}
    with tqdm(total=len(work), desc="reproduce", unit="run", disable=not progress) as bar:
        for i, trace in run_tasks(run_one, work, jobs):
            traces[i] = trace
            bar.update()
    return {job[:3]: traces[i] for i, job in enumerate(work)}


def metrics_json(results: dict[tuple[str, str, str], dict[str, Any]]) -> dict[str, Any]:
    """{sensor_setting: {case: {policy: {"Me_mm", "mu_mm", "sigma_mm"}}}}."""
    return {s: {c: {p: results[(s, c, p)]["metrics"] for p in POLICIES} for c in CASES} for s in SENSOR_SETTINGS}


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def tables_markdown(metrics: dict[str, Any]) -> str:
    """Tables 2-4 of the article side by side with ours and the ratio ours/article, per sensor setting."""
    lines = ["# The article's Tables 2-4 against this reproduction", "",
             "Indices over the last two reference periods [mm]: Me = max|e|, mu = mean|e|, sigma = std|e|.",
             "Controllers: I eso-arise, II arise, III pi, IV bp-pid. Generated by `ehss-gym reproduce`.", ""]
    for sensors in SENSOR_SETTINGS:
        for case in CASES:
            lines += [f"## Table {TABLE_OF_CASE[case]} ({case} motion), sensors = {sensors}", "",
                      "| controller | Me ours | Me article | ratio | mu ours | mu article | ratio "
                      "| sigma ours | sigma article | ratio |",
                      "|---|---|---|---|---|---|---|---|---|---|"]
            for policy in POLICIES:
                cells = []
                for j, key in enumerate(INDICES):
                    ours, theirs = metrics[sensors][case][policy][key], ARTICLE[case][policy][j]
                    cells += [_fmt(ours), _fmt(theirs), f"{ours / theirs:.3g}"]
                lines.append(f"| {ROMAN[policy]} ({policy}) | " + " | ".join(cells) + " |")
            lines.append("")
    return "\n".join(lines)


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return buf.getvalue()


def write_figures(results: dict[tuple[str, str, str], dict[str, Any]], out: Path) -> list[str]:
    """The article's Figures 3-12 for both sensor settings; returns the file names."""
    require("matplotlib", "tools", "ehss-gym reproduce").use("Agg")
    import matplotlib.pyplot as plt

    names = []

    def save(fig: Any, name: str) -> None:
        write_atomic(out / name, _png(fig))
        plt.close(fig)
        names.append(name)

    for sensors in SENSOR_SETTINGS:
        for case in CASES:
            tr = results[(sensors, case, "eso-arise")]
            fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
            ax1.plot(tr["t"], tr["x_ref"] * 1e3, "k--", lw=1, label="x_d")
            ax1.plot(tr["t"], tr["x"] * 1e3, "r", lw=0.8, label="x (controller I)")
            ax1.set_ylabel("position [mm]")
            ax1.legend(loc="upper right", fontsize=8)
            ax2.plot(tr["t"], tr["error"] * 1e3, "r", lw=0.8)
            ax2.set_ylabel("error [mm]")
            ax2.set_xlabel("t [s]")
            fig.suptitle(f"Tracking of controller I, {case} motion (sensors={sensors})")
            save(fig, f"tracking_{case}_{sensors}.png")

            fig, ax = plt.subplots(figsize=(7, 3))
            ax.plot(tr["t"], tr["u"], "b", lw=0.8)
            ax.set_xlabel("t [s]")
            ax.set_ylabel("u [V]")
            ax.set_title(f"Control input of controller I, {case} motion (sensors={sensors})")
            fig.tight_layout()
            save(fig, f"control_{case}_{sensors}.png")

            fig, axes = plt.subplots(4, 1, figsize=(7, 7), sharex=True)
            for ax, policy in zip(axes, POLICIES, strict=True):
                trp = results[(sensors, case, policy)]
                ax.plot(trp["t"], trp["error"] * 1e3, lw=0.8)
                ax.set_ylabel(f"{ROMAN[policy]} [mm]")
            axes[-1].set_xlabel("t [s]")
            fig.suptitle(f"Tracking errors of the four controllers, {case} motion (sensors={sensors})")
            save(fig, f"errors_{case}_{sensors}.png")

        tr = results[(sensors, "normal", "eso-arise")]
        fig, axes = plt.subplots(4, 1, figsize=(7, 7), sharex=True)
        alpha0 = tr["alpha_hat"][0, 0]
        for j, ax in enumerate(axes):
            # relative change in ppm: with the article's Gamma the estimates move by parts per million
            ax.plot(tr["t"], (tr["alpha_hat"][:, 0, j] / alpha0[j] - 1) * 1e6, "g", lw=0.8)
            ax.set_ylabel(f"alpha{j + 1} [ppm]")
        axes[-1].set_xlabel("t [s]")
        fig.suptitle(f"Parameter adaptation of controller I, normal motion (sensors={sensors}):\n"
                     f"change from alpha_hat(0) = {', '.join(f'{a:.3g}' for a in alpha0)}")
        fig.tight_layout()
        save(fig, f"adaptation_normal_{sensors}.png")
    return names


def readme_markdown(metrics: dict[str, Any], results: dict[tuple[str, str, str], dict[str, Any]],
                    duration_scale: float, figures: list[str]) -> str:
    """Plain-words account of what reproduces and what does not, with every number read from this run (and no
    wall time, which `ehss-gym reproduce` prints: a rerun that reproduces every number leaves the file as it
    was)."""
    from ..params import P_S_NOMINAL

    def ratio(sensors: str, case: str, policy: str, key: str) -> float:
        return metrics[sensors][case][policy][key] / ARTICLE[case][policy][INDICES.index(key)]

    full, press = metrics["full"], metrics["pressure"]
    pi_ratios = {case: [ratio("full", case, "pi", k) for k in INDICES] for case in CASES}
    within = {case: all(abs(r - 1) <= 0.10 for r in pi_ratios[case]) for case in CASES}
    pi_gain = {case: full[case]["pi"]["mu_mm"] / full[case]["eso-arise"]["mu_mm"] for case in CASES}
    i_le_ii = {case: all(full[case]["eso-arise"][k] <= full[case]["arise"][k] for k in INDICES) for case in CASES}
    lag = {case: press[case]["eso-arise"]["mu_mm"] / full[case]["eso-arise"]["mu_mm"] for case in CASES}
    ii_vs_i_press = {case: press[case]["arise"]["mu_mm"] / press[case]["eso-arise"]["mu_mm"] for case in CASES}
    iv_vs_iii = {case: max(abs(full[case]["bp-pid"][k] / full[case]["pi"][k] - 1) for k in INDICES)
                 for case in CASES}
    art_iv_vs_iii = {case: max(abs(ARTICLE[case]["bp-pid"][j] / ARTICLE[case]["pi"][j] - 1) for j in range(3))
                     for case in CASES}
    drift = max(float(np.max(np.abs(results[(s, c, p)]["alpha_hat"][-1, 0] / results[(s, c, p)]["alpha_hat"][0, 0]
                                    - 1)))
                for s in SENSOR_SETTINGS for c in CASES for p in ("eso-arise", "arise"))
    clipped = max(results[key]["clipped_fraction"] for key in results)
    gains = [results[(s, c, "bp-pid")]["gains"][:, 0] for s in SENSOR_SETTINGS for c in CASES]
    gain_first = gains[0][0]
    gain_move = max(float(np.max(np.abs(g - g[0]))) for g in gains)

    def pct(r: float) -> str:
        return f"{100 * (r - 1):+.1f} %"

    lines = ["# Reproduction of the article's simulations", "",
             "Generated by `ehss-gym reproduce`; every number below is read from this run"
             + (f" (horizons scaled by {duration_scale:g})" if duration_scale != 1 else "") + ".",
             "Files: `metrics.json` (our indices), `tables.md` (Tables 2-4 with the article's values and the ratio "
             "ours/article, both sensor settings), and the figures " + ", ".join(f"`{n}`" for n in figures) + ".",
             "", "## Set-up", "",
             f"- Plant: Table 1 of the article at supply pressure Ps = {P_S_NOMINAL / 1e6:.2f} MPa (the article "
             "gives none; it is the value at which every true alpha lies inside the article's bounds and "
             "alpha2 equals its initial estimate, see `ehss_gym/params.py`), the article's force f(t), no "
             "sensor noise, valve flow switched by sign(u) (the arctan smoothing is a design device).",
             "- Sensor settings: `full` gives the controllers the true velocity and acceleration (the article's "
             "numbers look like they were made so); `pressure` gives only position (and chamber pressures, "
             "unused), so z3 of controllers I and II is built from the ESO's estimates (omega0 = 100 rad/s).",
             "- Indices over the last two reference periods: Me = max|e|, mu = mean|e|, sigma = std of |e| (the "
             "only reading consistent with the article's sigma < mu for PI; `ehss_gym/metrics.py`).",
             "- Controllers with the article's gains. The ESO is integrated by RK4 over each 1 ms period with the "
             "applied (saturated) command and a first-order hold of the measurement. The adaptation uses "
             "r dt = dz3 + k3 z3 dt and the printed regressor Phi2, with discrete projection onto the bounds. "
             "Controller IV's network tunes the PID gains inside a small box around the PI gains (Kp 400-420 V/m, "
             "Ki 0-20 V/(m s), Kd 0-0.1 V s/m), because gains in (0, 1) V/m cannot control this plant.",
             "", "## What reproduces", ""]
    for case in ("low", "fast"):
        r = pi_ratios[case]
        lines.append(f"- PI (III), Table {TABLE_OF_CASE[case]} ({case}): ours/article = {r[0]:.3f} (Me), "
                     f"{r[1]:.3f} (mu), {r[2]:.3f} (sigma): "
                     + ("within 10 % of the article." if within[case] else "not all within 10 % of the article."))
    lines.append("- With measured states (`full`) the ARISE controllers beat PI by "
                 + ", ".join(f"{pi_gain[c]:.0f}x ({c})" for c in CASES) + " in mu, and controller I is "
                 + ("at least as good as II in every index of every case."
                    if all(i_le_ii.values()) else
                    "at least as good as II in every index only for "
                    + (", ".join(c for c in CASES if i_le_ii[c]) or "no case") + "."))
    lines.append("- BP-PID (IV) stays close to PI (III): largest relative difference of an index "
                 + ", ".join(f"{100 * iv_vs_iii[c]:.1f} % ({c})" for c in CASES)
                 + " (article: " + ", ".join(f"{100 * art_iv_vs_iii[c]:.2f} %" for c in CASES)
                 + f"). Its initial gains are Kp = {gain_first[0]:.1f} V/m, Ki = {gain_first[1]:.2f} V/(m s), "
                 f"Kd = {gain_first[2]:.3f} V s/m, and over a whole run no gain moves by more than "
                 f"{gain_move:.2g} (in its unit) from its first value: the gradient is the error times the one-sample "
                 "change of the PID increments, small at 1 kHz, so IV stays a PID near the box centre, whose Kd "
                 "and small gain drift make the difference to III.")
    lines += [f"- The adaptation stays inside its bounds and barely moves with the article's Gamma: the largest "
              f"relative change of any alpha_hat over a run is {drift:.2g}.",
              f"- No run saturates the valve for long: the largest fraction of clipped actions is {clipped:.3g}.",
              "", "## What does not reproduce, and why", ""]
    r2 = pi_ratios["normal"]
    lines.append(f"- PI (III), Table 2 (normal): ours/article = {r2[0]:.3f} (Me), {r2[1]:.3f} (mu), {r2[2]:.3f} "
                 "(sigma). The article's Tables 2-4 cannot all come from one plant: with one plant that matches "
                 "Tables 3 and 4 the normal-motion PI error comes out different (docs/model.md, section \"The "
                 "article's tables\"); the plant and gains were not tuned to hit the digits.")
    ratios_i = ", ".join(f"{ratio('full', c, 'eso-arise', 'Me_mm'):.3g} ({c})" for c in CASES)
    ratios_ii = ", ".join(f"{ratio('full', c, 'arise', 'Me_mm'):.3g} ({c})" for c in CASES)
    lines.append(f"- ARISE errors (`full`): ours/article Me = {ratios_i} for I and {ratios_ii} for II. These "
                 "microscale errors depend on details the article leaves open (discretisation, where z3's "
                 "states come from, the solver, the valve switching), "
                 "so only their order of magnitude and the ranking are meaningful.")
    lines.append("- Observer lag (`pressure`): controller I's mu grows by "
                 + ", ".join(f"{lag[c]:.0f}x ({c})" for c in CASES)
                 + " against `full`, because z3 is then built from the ESO's velocity and acceleration estimates "
                 "(weighted by k1 + k2 = 380 and 1), which lag at omega0 = 100 rad/s; moreover, with estimated "
                 "rates in its model part the ESO's error dynamics are no longer (s + omega0)^4 but have a slow "
                 "pole near -3.3 rad/s on this plant (theta3 > omega0^2), so its disturbance estimate is slow. "
                 "The disturbance compensation then hardly "
                 "matters: mu of II / mu of I = " + ", ".join(f"{ii_vs_i_press[c]:.3f} ({c})" for c in CASES)
                 + ". ARISE still beats PI in this setting ("
                 + ", ".join(f"{press[c]['pi']['mu_mm'] / press[c]['eso-arise']['mu_mm']:.0f}x ({c})"
                             for c in CASES) + " in mu).")
    lines += ["", "## Ambiguities of the article and the choices made", "",
              "- Supply pressure: not given; Ps = 7.43 MPa (see above).",
              "- Eq 18 prints theta3 x3 where theta4 x3 belongs, and true x2, x3 in the observer; we use theta4 and "
              "the measured (full) or estimated (pressure) rates.",
              "- Eq 31: k3 appears both as the volt-per-(m/s^2) gain of u_s1 and as the 1/s gain of r; both 0.08, "
              "exposed as two arguments (`k3`, `k3r`).",
              "- Adaptation: Theorem 1 prints tau = -r Phi2, its proof needs Phi2'; both are offered "
              "(`regressor`), Phi2 is the default; r is not measurable, so the update is integrated by parts.",
              "- Controller IV: the article gives only the structure (3-5-3, eta = 0.28, momentum 0.3); the "
              "scaling of the outputs to gains is ours (`baselines/bp_pid.py`).", ""]
    return "\n".join(lines)


def reproduce(out: str | os.PathLike = "results/paper", duration_scale: float = 1.0, jobs: int | None = None,
              progress: bool = True) -> dict[str, Any]:
    """Run everything and write metrics.json, tables.md, the figures and README.md into `out`; returns the
    metrics dict."""
    if not (np.isfinite(duration_scale) and 0 < duration_scale <= 1):
        raise ValueError(f"duration_scale must be in (0, 1], got {duration_scale!r}")
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ValueError(f"jobs must be an integer >= 1 or None, got {jobs!r}")
    # fail before the long run, not after it
    for module in ("tqdm", "matplotlib"):
        require(module, "tools", "ehss-gym reproduce")
    out = Path(out)
    results = run_all(duration_scale, jobs, progress)
    metrics = metrics_json(results)
    write_json(out / "metrics.json", metrics)
    write_atomic(out / "tables.md", tables_markdown(metrics))
    figures = write_figures(results, out)
    write_atomic(out / "README.md", readme_markdown(metrics, results, duration_scale, figures))
    return json.loads(json.dumps(metrics))
