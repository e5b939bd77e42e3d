"""`ehss-gym throughput` (alias `bench`): runs end to end and writes what it prints (timings themselves are never
asserted)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ehss_gym import layout as L
from ehss_gym.cli import main
from ehss_gym.signals import KIND_ATAN_SINE, KIND_CONSTANT
from ehss_gym.task import max_threads
from ehss_gym.throughput import BREAKDOWN, breakdown_kwargs
from ehss_gym.vector_env import EHSSVectorEnv


def test_bench_cli_writes_json_and_markdown(tmp_path, capsys):
    json_path, md_path = tmp_path / "bench.json", tmp_path / "bench.md"
    assert main(["throughput", "--seconds", "0.05", "--sizes", "1", "4", "--quiet", "--json", str(json_path),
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
    breakdown = result["breakdown"]
    assert breakdown["envs"] == 1024 and set(breakdown["ns_per_env_step"]) == set(BREAKDOWN)
    assert all(ns > 0 for ns in breakdown["ns_per_env_step"].values())
    assert breakdown["kernel_ns_per_env_step"] > 0 and breakdown["cartpole_ns_per_env_step"] > 0
    assert "## Where the time goes: EHSSVectorEnv at 1024 envs on one thread" in markdown
    assert "| without the external force |" in markdown and "| all four taken away |" in markdown
    rows = {line.split(" | ")[0]: line for line in markdown.splitlines() if line.startswith("| ")}
    # the saving is against the full task: blank on its own row, a number on the others
    assert rows["| EHSS-v0 (the full task)"].endswith("|  |")
    assert not rows["| without the external force"].endswith("|  |")
    assert result["forward_pass_us_per_env_step"] > 0
    assert "Forward pass of a [64, 64] tanh network, 128 envs: " in markdown


def _columns(overrides):
    env = EHSSVectorEnv(8, **breakdown_kwargs(overrides))
    env.reset(seed=3)
    return env._batch


def test_each_breakdown_variant_takes_away_what_it_names():
    full, parts = _columns({}), {label: _columns(o) for label, o in BREAKDOWN.items() if o}
    # sig rows: 0 the reference, 1 the external force
    no_force = parts["without the external force"]
    assert (no_force.sig[1, :, 0] == KIND_CONSTANT).all() and (no_force.sig[1, :, 3] == 0.0).all()
    assert not (full.sig[1, :, 3] == 0.0).all()
    assert (parts["with the article's reference instead of the mixed ones"].sig[0, :, 0] == KIND_ATAN_SINE).all()
    assert (full.sig[0, :, 0] != KIND_ATAN_SINE).any()
    quiet = parts["without sensor noise"]
    assert (quiet.buf[[L.Plant.noise_x, L.Plant.noise_P]] == 0.0).all()
    assert (full.buf[L.Plant.noise_x] == 2e-7).all() and (full.buf[L.Plant.noise_P] == 1e4).all()
    # the quantisation stays: only the noise draws go
    assert (quiet.buf[L.Plant.quant_x] == full.buf[L.Plant.quant_x]).all()
    nominal = parts["with the nominal plant (no randomisation)"]
    assert (nominal.buf[L.Plant.m_p] == nominal.buf[L.Plant.m_p, 0]).all()
    assert len(set(full.buf[L.Plant.m_p])) == 8
    bare = parts["all four taken away"]
    assert (bare.sig[1, :, 3] == 0.0).all() and (bare.sig[0, :, 0] == KIND_ATAN_SINE).all()
    assert (bare.buf[L.Plant.noise_x] == 0.0).all() and (bare.buf[L.Plant.m_p] == nominal.buf[L.Plant.m_p]).all()


@pytest.mark.parametrize(("argv", "message"), [
    (["throughput", "--seconds", "0"], "argument --seconds: expected a finite number > 0, got '0'"),
    (["bench", "--sizes", "0"], "argument --sizes: expected an integer >= 1, got '0'"),
])
def test_bench_rejects_bad_arguments(argv, message, capsys):
    with pytest.raises(SystemExit):
        main(argv)
    assert message in capsys.readouterr().err


def test_the_kernel_round_restarts_ended_episodes():
    """The breakdown's kernel-only measurement keeps its envs in the task: an episode that ends (here at the stroke
    end, the valve held fully open) starts its scenario again instead of running on past the stroke."""
    from ehss_gym.throughput import _kernel_round

    env = EHSSVectorEnv(4, num_threads=1, **breakdown_kwargs({}))
    round_ = _kernel_round(env, np.ones((1, 4, 1)))
    round_(0.3)
    buf = env._batch.buf
    assert buf[L.State.k].max() < 3000  # steps since the last reset
    assert (np.abs(buf[L.State.x]) < 1.05 * buf[L.Plant.x_stroke]).all()
