"""`ehss-gym bench`: runs end to end and writes what it prints (timings themselves are never asserted)."""

from __future__ import annotations

import json

import pytest

from ehss_gym.cli import main
from ehss_gym.task import max_threads


def test_bench_cli_writes_json_and_markdown(tmp_path, capsys):
    json_path, md_path = tmp_path / "bench.json", tmp_path / "bench.md"
    assert main(["bench", "--seconds", "0.05", "--sizes", "1", "4", "--quiet", "--json", str(json_path),
                 "--markdown", str(md_path)]) == 0
    result = json.loads(json_path.read_text())
    rates = result["steps_per_second"]
    top = max_threads()
    threads = sorted({1, top})
    assert set(rates) == {"ehss_single", "cartpole_single", f"ehss_paper_vector_1024_threads_{top}",
                          "cartpole_vector_1024"} | {f"ehss_vector_{n}_threads_{t}" for n in (1, 4) for t in threads}
    assert all(rate > 0 for rate in rates.values())
    assert set(result["ratios"]) == {"single_vs_cartpole"} and result["ratios"]["single_vs_cartpole"] > 0
    markdown = md_path.read_text()
    assert "| CartPole-v1 via gym.make | 1 |" in markdown and "single_vs_cartpole" in markdown
    assert f"| EHSSVectorEnv of EHSS-v0, 4 envs | {top} |" in markdown
    # the target column is explained where it is printed
    assert "target: the project's speed goal for that ratio (met when measured >= target)" in markdown
    assert markdown.strip() in capsys.readouterr().out


@pytest.mark.parametrize(("argv", "message"), [
    (["bench", "--seconds", "0"], "argument --seconds: expected a finite number > 0, got '0'"),
    (["bench", "--sizes", "0"], "argument --sizes: expected an integer >= 1, got '0'"),
])
def test_bench_rejects_bad_arguments(argv, message, capsys):
    with pytest.raises(SystemExit):
        main(argv)
    assert message in capsys.readouterr().err
