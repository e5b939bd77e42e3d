"""The leaderboard as one static web page: OUT/site/index.html, written by `ehss-gym leaderboard`.

The page is built from the leaderboard's JSON files (OUT/<suite>.json) alone, so `ehss-gym leaderboard
--site-only` rebuilds it without evaluating anything. Everything it shows is embedded in index.html (the data as a
JSON <script>, since a page opened from file:// may not fetch; the stylesheet and the script of this folder,
written for it, inlined), and the suite figures are copied next to it (OUT/site/figures/, relative links): it
opens from the file system or any static server and fetches nothing from the network.

Per-scenario results (the drill-down) come from the "scenarios" entry that `scenario_table` adds to each suite's
JSON; a JSON written before that entry existed still builds, and its drill-down says how to get them. The wall and
predict times and the provenance stamps come from OUT/timings.json (`read_timings`), or, for a suite JSON written
before that file existed, from the JSON itself (`split_timings`). The page opens on `DEFAULT_SUITE`.
"""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ...io import write_atomic
from ..scoring import FAIL_MM, scored_error

ASSETS = Path(__file__).parent
#: policy families, as the page's filter names them
FAMILIES = {"article": "article baselines", "rival": "tuned rivals", "learned": "learned agents",
            "reference": "compensated references", "other": "other submissions"}
FIGURE_KINDS = ("bars", "errors", "profile")
#: the suite the page opens on (unless its address names another): 128 scenarios of every reference and force
#: class on the training plants, where the policies differ most in every column; the paper suites' 3 scenarios
#: say the least
DEFAULT_SUITE = "robust"
#: the leaderboard's file of timings and provenance stamps, beside the suites' JSON files
TIMINGS_FILE = "timings.json"
TIMINGS_ABOUT = ("Timings and provenance of the leaderboard files, kept apart from their results: per suite the git "
                 "commit, tree state (dirty: changes outside results/), package versions and date of the run that "
                 "last changed its results, the summed wall time of its evaluations [s], and per policy its "
                 "evaluation's wall time [s] and median predict time per env and step [us]. Rewritten for a suite "
                 "only when its results change (delete this file to record the next run's); written by "
                 "`ehss-gym leaderboard`.")
#: a suite JSON's timings and provenance stamps, which files written before timings.json existed held
SUITE_TIMINGS = ("git_commit", "git_dirty", "versions", "wall_s", "wall_s_this_run")
POLICY_TIMINGS = ("wall_s", "predict_us")
#: Debian's Chromium, which `take_screenshot` and the browser tests drive (playwright's own browser download is
#: not used), and its flags for a headless run that contacts nothing by itself
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run")


def family(spec: str) -> str:
    """The family of a leaderboard row's policy spec: one of `FAMILIES`."""
    import baselines
    from baselines.tuned import COMPENSATED, RIVALS

    if spec in baselines.list_policies():
        return "article"
    for name, registry in (("rival", RIVALS), ("reference", COMPENSATED)):
        if spec in registry or spec in {cls.entry_point for cls in registry.values()}:
            return name
    # a model file (load_policy reads SB3 zips); an entry point has a ':' and no file suffix
    if spec.endswith(".zip"):
        return "learned"
    return "other"


def _number(value: Any) -> Any:
    """A parameter value the page's JSON can carry: JSON has no infinity (e.g. u_sat = inf, no saturation)."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def scenario_table(suite: Any, episodes: dict[str, Sequence[dict[str, Any]]]) -> dict[str, Any]:
    """The per-scenario results of every policy on `suite` (a `Suite`), for the page's drill-down.

    Returns columns over the suite's scenarios, in index order: "label", the reference and force classes, the
    plant parameters that vary over the suite (SI units; the ones that do not vary say nothing about why one
    scenario is harder than another) and, per policy, the scored mean |e| [mm] (failures count as FAIL_MM),
    the failure ("" if none), the limit-cycle flag and u_hf_rms [-].
    """
    entries = suite.entries
    for name, eps in episodes.items():
        if [ep["index"] for ep in eps] != list(range(len(entries))):
            raise ValueError(f"episodes of {name!r} do not cover the {len(entries)} scenarios of suite "
                             f"{suite.name!r} in order")
    params = [e["scenario"]["params"] for e in entries]
    varying = [key for key in params[0] if len({json.dumps(p[key]) for p in params}) > 1]
    return {
        "label": [e["label"] for e in entries],
        "reference": [e["scenario"]["trajectory"]["kind"] for e in entries],
        "force": [e["scenario"]["force"]["kind"] for e in entries],
        "params": {key: [_number(p[key]) for p in params] for key in varying},
        "results": {name: {"mu_mm": scored_error(eps).tolist(), "failure": [ep["failure"] for ep in eps],
                           "limit_cycle": [ep["limit_cycle"] for ep in eps],
                           "u_hf_rms": [ep["u_hf_rms"] for ep in eps]}
                    for name, eps in episodes.items()},
    }


def read_boards(out: str | Path) -> list[dict[str, Any]]:
    """The leaderboard JSON files in `out` (every OUT/*.json with a suite hash), built-in suites first in their
    order, then the others by name."""
    from ..suite import list_suites

    boards = []
    for path in sorted(Path(out).glob("*.json")):
        try:
            data = json.loads(path.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from exc
        if isinstance(data, dict) and "suite_hash" in data:
            if not isinstance(data.get("policies"), dict) or "suite" not in data:
                raise ValueError(f"{path}: a leaderboard file needs 'suite' and 'policies'; rewrite it with "
                                 "`ehss-gym leaderboard`")
            boards.append(data)
    order = {name: i for i, name in enumerate(list_suites())}
    return sorted(boards, key=lambda b: (order.get(b["suite"], len(order)), b["suite"]))


def split_timings(board: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """`board` (a suite's JSON) without timings and provenance stamps, and those as an entry of timings.json
    (None if it holds none: a board written since timings.json exists)."""
    results = {k: v for k, v in board.items() if k not in SUITE_TIMINGS}
    results["policies"] = {name: {k: v for k, v in row.items() if k not in POLICY_TIMINGS}
                           for name, row in board["policies"].items()}
    if not any(k in board for k in SUITE_TIMINGS):
        return results, None
    return results, {"git_commit": board.get("git_commit"), "git_dirty": board.get("git_dirty"),
                     "versions": board.get("versions", {}), "date": None, "wall_s": board.get("wall_s"),
                     "policies": {name: {k: row.get(k) for k in POLICY_TIMINGS}
                                  for name, row in board["policies"].items()}}


def read_timings(out: str | Path) -> dict[str, dict[str, Any]]:
    """The suites' entries of OUT/timings.json (none if the file does not exist); a malformed file raises
    `ValueError` naming it."""
    path = Path(out) / TIMINGS_FILE
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc
    suites = data.get("suites") if isinstance(data, dict) else None
    if not isinstance(suites, dict) or not all(isinstance(t, dict) and isinstance(t.get("policies"), dict)
                                               for t in suites.values()):
        raise ValueError(f"{path}: expected {{\"suites\": {{<suite>: {{..., \"policies\": {{...}}}}}}}}; delete it "
                         "and rerun `ehss-gym leaderboard` to rewrite it")
    return suites


def default_suite(boards: Sequence[dict[str, Any]]) -> str:
    """The suite the page opens on: `DEFAULT_SUITE` if shown, else the first of those with the most scenarios."""
    names = [b["suite"] for b in boards]
    if DEFAULT_SUITE in names:
        return DEFAULT_SUITE
    return max(boards, key=lambda b: b["n_scenarios"])["suite"]


def site_data(boards: Sequence[dict[str, Any]], figures: dict[str, list[str]],
              timings: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """What the page shows: each board's results (less the profile grids, which the figures show), each policy
    with its family, the figure files of each suite (relative to the page), its timings (`timings`, the entries
    of timings.json, else those a board written before it holds; None if neither has them) and the suite to
    open on."""
    suites = []
    for board in boards:
        results, legacy = split_timings(board)
        policies = {name: {**{k: v for k, v in row.items() if k != "profile"}, "family": family(row["policy"])}
                    for name, row in results["policies"].items()}
        suites.append({**results, "policies": policies, "figures": figures.get(board["suite"], []),
                       "scenarios": board.get("scenarios"),
                       "timings": (timings or {}).get(board["suite"]) or legacy})
    return {"suites": suites, "families": FAMILIES, "fail_mm": FAIL_MM,
            "default_suite": default_suite(boards) if boards else None}


def _inline_json(obj: Any) -> str:
    # inside <script> only "</" can end the element early; JSON allows "<\/" for it
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


def site_page(out: str | Path) -> Path:
    """Where `build_site` writes the page for the leaderboard folder `out`."""
    return Path(out) / "site" / "index.html"


def build_site(out: str | Path) -> Path:
    """Write OUT/site/index.html (and copy the figures to OUT/site/figures/) from the leaderboard files in `out`;
    returns the page's path. Raises `ValueError` if `out` holds no leaderboard file."""
    out = Path(out)
    boards = read_boards(out)
    if not boards:
        raise ValueError(f"no leaderboard files (<suite>.json) in {str(out)!r}: run `ehss-gym leaderboard` first")
    site = site_page(out).parent
    # the folder holds only the figures of the boards shown (a suite's JSON may have been removed since)
    shutil.rmtree(site / "figures", ignore_errors=True)
    figures: dict[str, list[str]] = {}
    for board in boards:
        for kind in FIGURE_KINDS:
            source = out / "figures" / f"{board['suite']}-{kind}.png"
            if source.is_file():
                (site / "figures").mkdir(parents=True, exist_ok=True)
                shutil.copyfile(source, site / "figures" / source.name)
                figures.setdefault(board["suite"], []).append(f"figures/{source.name}")
    page = (ASSETS / "page.html").read_text()
    for marker, text in (("/*STYLE*/", (ASSETS / "style.css").read_text()),
                         ("/*SCRIPT*/", (ASSETS / "app.js").read_text()),
                         ("/*DATA*/", _inline_json(site_data(boards, figures, read_timings(out))))):
        page = page.replace(marker, text, 1)
    return write_atomic(site_page(out), page)


def launch_chromium(playwright: Any) -> Any:
    """A headless Debian Chromium (`CHROMIUM`) under a started playwright; a missing browser raises
    `FileNotFoundError` saying how to install it."""
    if not Path(CHROMIUM).is_file():
        raise FileNotFoundError(f"{CHROMIUM} not found: install Debian's chromium (apt-get install chromium)")
    return playwright.chromium.launch(executable_path=CHROMIUM, args=list(CHROMIUM_ARGS))


def take_screenshot(page: str | Path, png: str | Path, suite: str | None = None, width: int = 1600) -> Path:
    """Save a screenshot of the top of `page` (the view of `suite`, default the one it opens on: its table and
    the start of the drill-down of the best policy in a row of its own) to `png`, `width` CSS pixels wide."""
    from ...extras import require

    sync_api = require("playwright.sync_api", "test", "a screenshot of the leaderboard page")
    page = Path(page).resolve()
    with sync_api.sync_playwright() as pw:
        browser = launch_chromium(pw)
        try:
            view = browser.new_page(viewport={"width": width, "height": 1200})
            view.goto(page.as_uri() + (f"#suite={suite}" if suite else ""))
            # the best policy shown (the first rows may be learned groups, whose click shows their seeds)
            view.locator("#board tbody tr[data-policy]:not([hidden])").first.click()
            view.evaluate("window.scrollTo(0, 0)")
            image = view.screenshot()
        finally:
            browser.close()
    return write_atomic(png, image)
