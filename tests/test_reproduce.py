"""`ehss-gym reproduce` on shortened horizons writes complete, valid files."""

from __future__ import annotations

import json
import re
import sys

import numpy as np
import pytest

from ehss_gym import cli
from ehss_gym.benchmark.reproduce import ARTICLE, CASES, INDICES, POLICIES, SENSOR_SETTINGS, reproduce, run_all, run_one


def test_reproduce_writes_valid_files(tmp_path):
    metrics = reproduce(out=tmp_path, duration_scale=0.03, jobs=1, progress=False)
    on_disk = json.loads((tmp_path / "metrics.json").read_text())
    assert on_disk == metrics
    assert list(on_disk) == list(SENSOR_SETTINGS)
    for sensors in SENSOR_SETTINGS:
        assert list(on_disk[sensors]) == list(CASES)
        for case in CASES:
            assert list(on_disk[sensors][case]) == list(POLICIES)
            for policy in POLICIES:
                m = on_disk[sensors][case][policy]
                assert list(m) == list(INDICES)
                # a variable in [0, Me] has 0 < mean <= Me and standard deviation <= Me / 2
                assert 0 < m["mu_mm"] <= m["Me_mm"] and 0 <= m["sigma_mm"] <= m["Me_mm"] / 2
        for case in CASES:
            # measured states: ARISE beats PI by 85-16000x in mu even on these short horizons (30x allowed)
            pi_mu = on_disk["full"][case]["pi"]["mu_mm"]
            assert all(on_disk["full"][case][p]["mu_mm"] < pi_mu / 30 for p in ("eso-arise", "arise")), case
    tables = (tmp_path / "tables.md").read_text()
    for n in (2, 3, 4):
        assert tables.count(f"## Table {n} ") == 2
    readme = (tmp_path / "README.md").read_text()
    assert "What reproduces" in readme and "What does not reproduce" in readme
    pngs = sorted(tmp_path.glob("*.png"))
    assert len(pngs) == 20
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    assert not list(tmp_path.glob(".*.tmp"))


def test_reproduce_s_workers_give_the_in_process_runs_in_the_same_order():
    """The runs finish in any order in the workers (`ehss_gym.benchmark.backends.run_tasks`); they come back in
    the order they were started, every trace bit for bit as in this process."""
    here, workers = run_all(0.02, jobs=1, progress=False), run_all(0.02, jobs=2, progress=False)
    assert list(workers) == list(here) and len(here) == len(SENSOR_SETTINGS) * len(CASES) * len(POLICIES)
    for key, trace in here.items():
        assert trace["metrics"] == workers[key]["metrics"] and set(trace) == set(workers[key]), key
        for name, value in trace.items():
            if name != "metrics":  # NaN equals NaN here (the action before the first step)
                np.testing.assert_array_equal(workers[key][name], value, err_msg=f"{key} {name}", strict=True)


def test_cli_reproduce(tmp_path, capsys):
    assert cli.main(["reproduce", "--out", str(tmp_path), "--duration-scale", "0.02", "--jobs", "1", "--quiet"]) == 0
    assert (tmp_path / "metrics.json").exists()


@pytest.mark.parametrize("argv, message", [
    (["--duration-scale", "0"], "argument --duration-scale: expected a number in (0, 1], got '0'"),
    (["--duration-scale", "x"], "argument --duration-scale: expected a number in (0, 1], got 'x'"),
    (["--duration-scale", "1.5"], "argument --duration-scale: expected a number in (0, 1], got '1.5'"),
    (["--duration-scale", "nan"], "argument --duration-scale: expected a number in (0, 1], got 'nan'"),
    (["--jobs", "0"], "argument --jobs: expected an integer >= 1, got '0'"),
])
def test_cli_rejects_bad_arguments(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit):
        cli.main(["reproduce", "--out", str(tmp_path)] + argv)
    assert message in capsys.readouterr().err


def test_reproduce_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match=re.escape("duration_scale must be in (0, 1], got 2.0")):
        reproduce(out=tmp_path, duration_scale=2.0)
    with pytest.raises(ValueError, match=re.escape("jobs must be an integer >= 1 or None, got 0")):
        reproduce(out=tmp_path, duration_scale=0.02, jobs=0)


@pytest.mark.parametrize("module", ["tqdm", "matplotlib"])
def test_reproduce_without_its_extra_names_the_extra(monkeypatch, tmp_path, capsys, module):
    """Refused before the simulations: matplotlib is only used after them, so a late check would have written
    metrics.json and tables.md first."""
    monkeypatch.setitem(sys.modules, module, None)  # import <module> now raises ImportError
    argv = ["reproduce", "--out", str(tmp_path), "--quiet", "--duration-scale", "0.02", "--jobs", "1"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.strip() == (f"error: ehss-gym reproduce needs {module}, which is not installed: "
                           "pip install 'ehss-gym[tools]'")
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize(("case", "tolerance"), [("low", 0.15), ("fast", 0.10)])
def test_pi_reproduces_the_articles_tables_3_and_4(case, tolerance):
    """The PI rows are the most plant-dependent entries of the article's tables, so the best check of the
    simulator (docs/model.md, "The article's tables"). Over the full horizons ours/article is measured at
    1.04-1.10 (Table 3, low) and 1.02-1.06 (Table 4, fast); Table 2 (normal, 0.52) does not reproduce and is
    not asserted."""
    m = run_one("pressure", case, "pi")["metrics"]
    ratios = [m[k] / article for k, article in zip(INDICES, ARTICLE[case]["pi"], strict=True)]
    print(case, "ours/article", ratios)
    assert all(abs(r - 1) < tolerance for r in ratios), ratios
