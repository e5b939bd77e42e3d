"""The leaderboard page in a real browser (Debian's headless Chromium driven by playwright): every suite and policy
row of the JSON with its numbers (errors in um) and its timings, sorting, the family filter, the per-scenario
drill-down, the suite it opens on, a table that fits a 1400 px window, figures loaded at once, no console errors and
no request that leaves the page's own origin; from the file system and from a static server."""

import functools
import http.server
import json
import re
import shutil
import threading
from pathlib import Path

import numpy as np
import pytest
from test_benchmark import tiny_suite

from ehss_gym.benchmark.leaderboard import leaderboard
from ehss_gym.benchmark.site import (
    DEFAULT_SUITE,
    FAMILIES,
    build_site,
    family,
    launch_chromium,
    read_boards,
    read_timings,
    split_timings,
)
from ehss_gym.benchmark.suite import suite_text

sync_api = pytest.importorskip("playwright.sync_api", reason="the browser tests need the 'test' extra")

COMMITTED = Path(__file__).parents[1] / "results" / "leaderboard"
NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e[+-]?\d+)?")


def full_open(env):
    """An entry point whose policy opens the valve fully: every episode fails at the stroke end."""

    class FullOpen:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.ones((len(obs), 1), dtype=np.float32), state

    return FullOpen()


@pytest.fixture(scope="module")
def browser():
    # a started playwright holds this thread's event loop until the module ends: the CLI's screenshot, which
    # starts its own, is tested in test_site_cli.py
    with sync_api.sync_playwright() as pw:
        browser = launch_chromium(pw)
        yield browser
        browser.close()


@pytest.fixture
def page(browser):
    """A fresh page that records console errors, page errors and every requested URL; the test fails if the page
    logged an error."""
    view = browser.new_page(viewport={"width": 1400, "height": 900})
    view.errors, view.requests = [], []
    view.on("console", lambda msg: view.errors.append(msg.text) if msg.type == "error" else None)
    view.on("pageerror", lambda exc: view.errors.append(str(exc)))
    view.on("request", lambda request: view.requests.append(request.url))
    yield view
    view.close()
    assert view.errors == []


@pytest.fixture(scope="module")
def committed_site(tmp_path_factory):
    """The page built from copies of the committed leaderboard files."""
    out = tmp_path_factory.mktemp("committed")
    for path in COMMITTED.glob("*.json"):
        shutil.copy(path, out)
    shutil.copytree(COMMITTED / "figures", out / "figures")
    return build_site(out)


@pytest.fixture(scope="module")
def tiny_site(tmp_path_factory):
    """A real leaderboard on 3 short scenarios: the baselines, a tuned rival and a policy that always fails."""
    tmp = tmp_path_factory.mktemp("tiny")
    suite_file = tmp / "tiny.json"
    suite_file.write_text(suite_text(tiny_suite(n=3, t1=0.3).to_dict()))
    subs = tmp / "subs.json"
    # a group of two seeds, whose episodes are those of pi and bp-pid (evaluated once, under the same key)
    subs.write_text(json.dumps({"submissions": [{"name": "opener", "policy": f"{__name__}:full_open"},
                                                {"name": "tuned", "policy": "baselines.tuned:eso_arise_tuned"},
                                                {"name": "g-s0", "policy": "pi", "group": "g"},
                                                {"name": "g-s1", "policy": "bp-pid", "group": "g"}]}))
    leaderboard([str(suite_file)], out=tmp / "lb", submissions=subs, progress=False)
    return tmp / "lb" / "site" / "index.html"


def open_page(view, site, fragment=""):
    view.goto(site.as_uri() + fragment)
    view.wait_for_selector("#board tbody tr")


def board_cells(view, kind="policy"):
    """{policy: {column key: (text, data-value)}} of the table's policy rows (seeds' rows hidden or not) in their
    order; kind "group": {group: ...} of the learned groups' rows."""
    return view.evaluate("""kind => Object.fromEntries([...document.querySelectorAll(`#board tbody tr[data-${kind}]`)]
        .map(tr => [tr.dataset[kind], Object.fromEntries([...tr.cells].map(td =>
            [td.dataset.key, [td.textContent, td.dataset.value ?? null]]))]))""", kind)


#: the table's rows that are not a group's seeds (sorted among themselves, each group's seeds under it)
TOP = "tr:not([data-parent])"


def top_rows(view):
    """The names of the table's rows that are not a group's seeds (policies and groups), in their order."""
    return view.locator(f"#board tbody {TOP}").evaluate_all(
        "trs => trs.map(tr => tr.dataset.policy ?? tr.dataset.group)")


def assert_seeds_under_their_group(view):
    """Every seed's row comes right below its group's row or a sibling's."""
    rows = view.locator("#board tbody tr").evaluate_all(
        "trs => trs.map(tr => [tr.dataset.group ?? null, tr.dataset.parent ?? null])")
    for (group, parent), (_, seed_of) in zip(rows[:-1], rows[1:], strict=True):
        if seed_of is not None:
            assert seed_of in (group, parent), rows


def page_order(board):
    """The policies in the table's order: the policies of no group and the groups by IQM, each group's seeds
    right below it in the board's order (the page opens so)."""
    groups = board.get("groups") or {}
    seed_of = {seed: name for name, g in groups.items() for seed in g["seeds"]}
    top = [(row["mu_mm"]["iqm"]["value"], [name]) for name, row in board["policies"].items() if name not in seed_of]
    top += [(g["iqm_mm"]["value"], [s for s in board["policies"] if seed_of.get(s) == name])
            for name, g in groups.items()]
    return [name for _, names in sorted(top, key=lambda t: t[0]) for name in names]


def close(shown, expected, percent=False):
    """Whether the numbers in a cell's text are `expected` as the page rounds them (3 significant digits, or
    percentages to 0.1)."""
    numbers = [float(x) for x in NUMBER.findall(shown)]
    if len(numbers) != len(expected):
        return False
    if percent:
        return all(abs(a - 100 * b) <= 0.05 + 1e-9 for a, b in zip(numbers, expected, strict=True))
    return all(abs(a - b) <= 5e-3 * abs(b) + 1e-12 for a, b in zip(numbers, expected, strict=True))


def timings_of(board, out):
    """The timings the page shows for `board`: its entry of out/timings.json, else those a board written before
    that file existed holds."""
    return read_timings(out).get(board["suite"]) or split_timings(board)[1]


def expected_cells(row, timing):
    """column key -> (numbers shown, whether as percentages, the exact sort value) from a JSON row and its
    timings entry; errors are shown in um, their sort values are the JSON's mm."""
    mu, vs, means = row["mu_mm"], row["vs_reference"], row["metric_means"]
    with_ci = {"score": (row["score"], False), "failure": (row["failure_rate"], True),
               "limit_cycle": (row["limit_cycle_rate"], True),
               "ratio": ({"value": vs["ratio"], "ci95": vs["ci95"]}, False)}
    cells = {key: ([d["value"], *d["ci95"]], pct, d["value"]) for key, (d, pct) in with_ci.items()}
    for key in ("iqm", "median"):
        d = mu[key]
        cells[key] = ([1000 * v for v in (d["value"], *d["ci95"])], False, d["value"])
    for key in ("u_tv_per_s", "u_hf_rms"):
        if key in means:
            cells[key] = ([means[key]], False, means[key])
    cells["predict_us"] = ([timing["predict_us"]], False, timing["predict_us"])
    return cells


def assert_rows_match(view, board, out):
    """The table shows every policy of `board` in its order, each cell with the JSON's numbers and timings."""
    cells = board_cells(view)
    assert list(cells) == page_order(board)
    timings = timings_of(board, out)["policies"]
    for name, row in board["policies"].items():
        for key, (numbers, percent, value) in expected_cells(row, timings[name]).items():
            text, shown_value = cells[name][key]
            assert close(text, numbers, percent), (board["suite"], name, key, text, numbers)
            assert float(shown_value) == value, (board["suite"], name, key)
        assert cells[name]["family"][0] == FAMILIES[family(row["policy"])]
        if "u_hf_rms" not in row["metric_means"]:  # files written before the leaderboard recorded it
            assert cells[name]["u_hf_rms"] == ["\u2013", None]
    groups = board.get("groups") or {}
    cells = board_cells(view, "group")
    assert set(cells) == set(groups)
    for name, g in groups.items():
        vs = g["vs_reference"]
        expected = {"iqm": ([1000 * v for v in (g["iqm_mm"]["value"], *g["iqm_mm"]["ci95"])], False,
                            g["iqm_mm"]["value"]),
                    "failure": ([g["failure_rate"]["value"], *g["failure_rate"]["ci95"]], True,
                                g["failure_rate"]["value"]),
                    "limit_cycle": ([g["limit_cycle_rate"]["value"], *g["limit_cycle_rate"]["ci95"]], True,
                                    g["limit_cycle_rate"]["value"]),
                    "ratio": ([vs["ratio"], *vs["ci95"]], False, vs["ratio"]),
                    **{key: ([g["metric_means"][key], g[f"median_{key}"]], False, g["metric_means"][key])
                       for key in ("u_hf_rms", "u_tv_per_s")}}
        for key, (numbers, percent, value) in expected.items():
            text, shown_value = cells[name][key]
            assert close(text, numbers, percent), (board["suite"], name, key, text, numbers)
            assert float(shown_value) == value, (board["suite"], name, key)
        assert cells[name]["policy"][0] == f"\u25b8 {name} ({len(g['seeds'])} seeds)"
        assert cells[name]["score"] == ["\u2013", None]
        assert cells[name]["family"][0] == FAMILIES[family(board["policies"][g["seeds"][0]]["policy"])]


def test_every_suite_and_policy_row_of_the_committed_json_is_on_the_page_with_its_numbers(page, committed_site):
    boards = read_boards(committed_site.parents[1])
    assert [b["suite"] for b in boards] == ["paper", "paper-oracle", "nominal", "robust", "wide", "realistic",
                                            "held-out"]
    open_page(page, committed_site)
    # it opens on robust (the paper suites' 3 scenarios say the least), the nav in the suites' order
    assert page.locator("#suite-name").inner_text() == f"suite {DEFAULT_SUITE}" == "suite robust"
    assert page.locator("#suites button[aria-current='true']").all_text_contents() == ["robust (128)"]
    assert page.locator("#suites button").all_text_contents() == [f"{b['suite']} ({b['n_scenarios']})"
                                                                  for b in boards]
    for board in boards:
        page.locator(f"#suites button[data-suite='{board['suite']}']").click()
        page.wait_for_function(f"document.getElementById('suite-name').textContent === 'suite {board['suite']}'")
        facts = page.locator("#suite-facts").inner_text()
        assert board["suite_hash"] in facts and board["training_env"]["id"] in facts
        assert page.locator("#suite-description").inner_text() == board["description"]
        assert timings_of(board, committed_site.parents[1])["git_commit"] in page.locator(
            "#provenance-facts").inner_text()
        assert_rows_match(page, board, committed_site.parents[1])
        # every column in view at 1400 px: the table fits its box, nothing to scroll to
        assert page.evaluate("() => { const box = document.getElementById('board').parentNode; "
                             "return box.scrollWidth <= box.clientWidth; }"), board["suite"]
        headers = page.locator("#board thead th").all_text_contents()
        assert headers[2:4] == ["IQM mean |e| [\u00b5m]", "median [\u00b5m]"]
        srcs = page.locator("#figures img").evaluate_all("imgs => imgs.map(i => i.getAttribute('src'))")
        assert srcs == [f"figures/{board['suite']}-{kind}.png" for kind in ("bars", "errors", "profile")]
        assert all((committed_site.parent / src).is_file() for src in srcs)
        # loaded at once, never scrolled to (a page saved from the browser keeps the figures it has loaded)
        assert page.locator("#figures img").evaluate_all("imgs => imgs.map(i => i.loading)") == ["auto"] * 3
        page.wait_for_function("[...document.querySelectorAll('#figures img')].every(i => i.complete && "
                               "i.naturalWidth > 0)")
    # the figures are files next to the page; nothing else is requested
    assert page.requests and all(url.startswith("file://") for url in page.requests)


def column_values(view, table, key, rows="tr"):
    return view.locator(f"#{table} tbody {rows} td[data-key='{key}']").evaluate_all(
        "tds => tds.map(td => td.dataset.value === undefined ? null : Number(td.dataset.value))")


def test_sorting_a_column_orders_the_rows_both_ways(page, committed_site):
    open_page(page, committed_site, "#suite=robust")
    board = next(b for b in read_boards(committed_site.parents[1]) if b["suite"] == "robust")
    groups = board.get("groups") or {}
    seeds = {seed for g in groups.values() for seed in g["seeds"]}
    # the groups have no score: last, in the order they were in
    by_score = sorted((n for n in board["policies"] if n not in seeds),
                      key=lambda name: board["policies"][name]["score"]["value"])
    page.locator("#board th[data-key='score']").click()
    assert top_rows(page) == by_score + sorted(groups, key=lambda g: groups[g]["iqm_mm"]["value"])
    assert_seeds_under_their_group(page)
    assert page.locator("#board th[data-key='score']").get_attribute("aria-sort") == "ascending"
    page.locator("#board th[data-key='score']").click()
    scores = [v for v in column_values(page, "board", "score", TOP) if v is not None]
    assert scores == sorted(scores, reverse=True) and len(set(scores)) > 1
    page.locator("#board th[data-key='policy']").click()
    assert top_rows(page) == sorted([*(n for n in board["policies"] if n not in seeds), *groups])
    assert_seeds_under_their_group(page)
    page.locator("#board th[data-key='median']").press("Enter")  # from the keyboard too
    medians = [v for v in column_values(page, "board", "median", TOP) if v is not None]
    assert medians == sorted(medians)


def test_policy_families():
    assert [family(spec) for spec in ("pi", "eso-arise", "baselines.tuned:eso_arise_tuned_wide", "eso-arise-tuned",
                                      "results/agents/x/model.zip", "baselines.tuned:eso_arise_compensated_realistic",
                                      "eso-arise-compensated-realistic", "my_module:make")] == [
        "article", "article", "rival", "rival", "learned", "reference", "reference", "other"]


def test_the_family_filter_hides_and_shows_a_family(page, committed_site):
    open_page(page, committed_site, "#suite=nominal")
    page.locator("#families input[value='article']").uncheck()
    visible = page.locator("#board tbody tr:visible").evaluate_all("trs => trs.map(tr => tr.dataset.policy)")
    assert visible and not {"pi", "bp-pid", "arise", "eso-arise"} & set(visible)
    assert "eso-arise-tuned" in visible
    page.locator("#families input[value='article']").check()
    # all but the seeds' rows of the groups, which are closed
    assert page.locator("#board tbody tr:visible").count() == page.locator("#board tbody tr:not([data-parent])").count()


def test_a_drill_down_shows_that_policys_scenarios_sortable(page, tiny_site):
    board = read_boards(tiny_site.parents[1])[0]
    scenarios = board["scenarios"]
    open_page(page, tiny_site)
    assert set(board["policies"]) == {"eso-arise", "arise", "pi", "bp-pid", "opener", "tuned", "g-s0", "g-s1"}
    assert all("u_hf_rms" in row["metric_means"] for row in board["policies"].values())
    assert "git_commit" not in board and (tiny_site.parents[1] / "timings.json").is_file()
    assert_rows_match(page, board, tiny_site.parents[1])
    assert page.locator("#board tr[data-policy='tuned'] td[data-key='family']").inner_text() == "tuned rivals"
    page.locator("#board tr[data-policy='opener']").click()
    page.wait_for_selector("#scenarios tbody tr")
    assert page.locator("#drill-title").inner_text() == "Per-scenario results: opener on tiny"
    labels = page.locator("#scenarios tbody td[data-key='label']").all_text_contents()
    assert labels == scenarios["label"] == ["wide-000", "wide-001", "wide-002"]
    failures = page.locator("#scenarios tbody td[data-key='failure']").all_text_contents()
    assert failures == scenarios["results"]["opener"]["failure"] and all(failures)
    assert column_values(page, "scenarios", "mu_mm") == scenarios["results"]["opener"]["mu_mm"]
    # the parameters that vary over the suite are columns, with each scenario's value
    assert scenarios["params"] and column_values(page, "scenarios", "param-P_s") == scenarios["params"]["P_s"]

    page.locator("#board tr[data-policy='pi']").click()
    page.wait_for_function("document.getElementById('drill-title').textContent.includes('pi on tiny')")
    errors = scenarios["results"]["pi"]["mu_mm"]
    assert column_values(page, "scenarios", "mu_mm") == errors
    # shown in um, sorted by the JSON's mm
    assert page.locator("#scenarios th[data-key='mu_mm']").inner_text() == "mean |e| [\u00b5m]"
    shown = page.locator("#scenarios tbody td[data-key='mu_mm']").all_text_contents()
    assert all(close(text, [1000 * e]) for text, e in zip(shown, errors, strict=True)), shown
    page.locator("#scenarios th[data-key='mu_mm']").click()
    page.locator("#scenarios th[data-key='mu_mm']").click()
    assert column_values(page, "scenarios", "mu_mm") == sorted(errors, reverse=True)
    order = page.locator("#scenarios tbody td[data-key='label']").all_text_contents()
    assert order == [scenarios["label"][i] for i in np.argsort(errors)[::-1]]
    assert all(url.startswith("file://") for url in page.requests)


def test_a_learned_group_is_one_row_whose_click_shows_its_seeds(page, tiny_site):
    board = read_boards(tiny_site.parents[1])[0]
    assert board["groups"]["g"]["seeds"] == ["g-s0", "g-s1"]
    open_page(page, tiny_site)
    group = page.locator("#board tr[data-group='g']")
    seed = page.locator("#board tr[data-policy='g-s0']")
    assert group.get_attribute("aria-expanded") == "false" and group.locator("td").first.inner_text() == (
        "\u25b8 g (2 seeds)")
    assert seed.is_hidden() and page.locator("#board tr[data-policy='g-s1']").is_hidden()
    group.click()
    assert seed.is_visible() and page.locator("#board tr[data-policy='g-s1']").is_visible()
    assert group.get_attribute("aria-expanded") == "true" and group.locator("td").first.inner_text().startswith(
        "\u25be g")
    assert_seeds_under_their_group(page)
    # a seed's row is a policy's: its click shows its scenarios
    seed.click()
    page.wait_for_function("document.getElementById('drill-title').textContent.includes('g-s0 on tiny')")
    assert column_values(page, "scenarios", "mu_mm") == board["scenarios"]["results"]["g-s0"]["mu_mm"]
    group.press("Enter")
    assert seed.is_hidden()
    # an address naming a seed opens its group
    open_page(page, tiny_site, "#suite=tiny&policy=g-s1")
    assert page.locator("#board tr[data-policy='g-s1']").is_visible()
    assert page.locator("#board tr[data-group='g']").get_attribute("aria-expanded") == "true"


def test_the_page_works_from_a_static_server_and_requests_only_its_own_files(page, tiny_site):
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(tiny_site.parent))
    handler.log_message = lambda *args: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        origin = f"http://127.0.0.1:{server.server_address[1]}/"
        page.goto(origin + "index.html#suite=tiny&policy=opener")
        page.wait_for_selector("#scenarios tbody tr")
        page.locator("#figures img").last.scroll_into_view_if_needed()
        page.wait_for_function("[...document.querySelectorAll('#figures img')].every(i => i.naturalWidth > 0)")
    finally:
        server.shutdown()
        server.server_close()
    assert page.locator("#figures img").count() == 3
    assert page.requests and all(url.startswith(origin) for url in page.requests)
