"""The cold/warm start benchmark (`ehss_gym.coldstart`): its arguments, its table and one warm run (no timings)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from ehss_gym import coldstart


def test_arguments_default_to_every_case_and_refuse_unknown_ones():
    args = coldstart.build_parser().parse_args([])
    assert args.cases == ["single", "vector", "threads"] and args.warm_runs == 2 and not args.warm_only
    with pytest.raises(SystemExit):
        coldstart.build_parser().parse_args(["--cases", "gpu"])
    with pytest.raises(SystemExit, match="--warm-runs must be at least 1"):
        coldstart.main(["--warm-only", "--warm-runs", "0"])


def test_table_gives_ranges_over_the_runs():
    run = {"import": 0.5, "make": 1.0, "reset": 2.0, "step": 0.001, "total": 3.5, "cpu": 4.0, "rss_mb": 300.0}
    faster = {**run, "make": 0.5, "cpu": 3.0}
    table = coldstart.format_markdown({"single": {"cold": [run], "warm": [run, faster]}}).splitlines()
    assert len(table) == 4 and table[0].startswith("| case | start |")
    cells = [cell.strip() for cell in table[2].split("|")[1:-1]]
    assert cells == ["single: `gym.make('ehss_gym/EHSS-v0')`", "cold", "1", "3.00", "1.00", "2.00", "0.0010",
                     "0.50", "4.0", "300"]
    assert [cell.strip() for cell in table[3].split("|")[3:10]] == ["2", "2.50-3.00", "0.50-1.00", "2.00",
                                                                    "0.0010", "0.50", "3.0-4.0"]


def test_a_warm_run_times_each_phase_of_a_fresh_process():
    env = gym.make("ehss_gym/EHSS-v0")  # fills numba's cache, if need be, so that the child loads from it
    env.reset(seed=0)
    env.step(np.zeros(1, dtype=np.float32))
    result = coldstart.measure(["single"], warm_runs=1, cold=False)
    (run,) = result["single"]["warm"]
    assert result["single"]["cold"] == []
    assert set(run) == {"import", "make", "reset", "step", "total", "cpu", "rss_mb"}
    assert all(run[key] > 0 for key in run)
    assert run["total"] >= run["make"] + run["reset"] + run["step"]


def test_the_written_page_says_what_wrote_it_and_holds_the_table():
    text = coldstart.page("| case | start |\n")
    assert text.startswith("# Cold and warm start") and "`ehss-gym coldstart --markdown results/coldstart.md`" in text
    assert text.endswith("| case | start |\n")
