"""Scoring on training scenarios (agents.episodes) flags a chattering command as the evaluator does, and the
ablation's plan file is checked and applied (agents.studies.ablation)."""

import numpy as np
import pytest
import yaml

import ehss_gym
from agents.episodes import run_scenarios
from agents.studies import ablation
from baselines import make_policy

TASK = "ehss_gym/EHSS-Paper-Normal-v0"


class _Chatter:
    """The base's command plus a +-0.05 square wave at 250 Hz: a limit cycle's command."""

    def __init__(self, plant):
        self.base, self.k = make_policy("eso-arise", plant), 0

    def predict(self, obs, episode_start=None, deterministic=True):
        u, _ = self.base.predict(obs, episode_start=episode_start)
        self.k += 1
        return u + (0.05 if self.k % 4 < 2 else -0.05), None


def test_run_scenarios_scores_the_command_as_the_evaluator():
    kw = {"duration": 1.5}
    smooth = run_scenarios(lambda plant: make_policy("eso-arise", plant), TASK, 2, 0, kw)
    chatter = run_scenarios(_Chatter, TASK, 2, 0, kw)
    assert smooth["limit_cycle"] == [False, False] and smooth["median_u_hf_rms"] < 0.01
    assert chatter["limit_cycle"] == [True, True] and chatter["limit_cycle_rate"] == 1.0
    # the wave alone: 0.05 RMS and 0.1 every 2 ms (50 per second); the base's reaction to it adds more
    assert chatter["median_u_hf_rms"] > 0.05 and chatter["median_u_tv_per_s"] > 50.0
    assert smooth["median_u_tv_per_s"] < 5.0


def test_plan_overrides_reach_the_hyperparameters(tmp_path):
    variant = {"algo": "ppo", "hyperparams": "ppo-many.yml",
               "set": {"n_envs": 8, "ehss_gym.residual.tau": 0.02, "ehss_gym.caps": {"lambda_t": 1.0}}}
    entry = ablation.variant_hyperparams(variant)[ehss_gym.RESIDUAL_ENV_ID]
    assert entry["n_envs"] == 8 and entry["ehss_gym"]["residual"]["tau"] == 0.02
    assert entry["ehss_gym"]["residual"]["scale"] == 0.1  # untouched keys stay
    assert entry["ehss_gym"]["caps"] == {"lambda_t": 1.0}
    plan = yaml.safe_load(open("agents/studies/plans/residual.yml"))
    del plan["seeds"]
    bad = tmp_path / "plan.yml"
    bad.write_text(yaml.safe_dump(plan))
    with pytest.raises(ValueError, match="seeds"):
        ablation.load_plan(bad)
    assert ablation.load_plan("agents/studies/plans/residual.yml")["variants"]
    # a variant of trained runs is scored from its folder, never trained
    plan = ablation.load_plan("agents/studies/plans/final-realistic.yml")
    plan["variants"]["residual-ppo-realistic"]["runs"] = str(tmp_path / "nothing")
    with pytest.raises(FileNotFoundError, match="no model.zip"):
        ablation.run_variant(plan, "residual-ppo-realistic", 0, tmp_path)


def test_summary_pools_seeds_and_scenarios():
    rows = [{"mean_abs_error": [1e-6, 2e-6], "failed": [False, False], "u_hf_rms": [0.001, 0.003],
             "u_tv_per_s": [1.0, 3.0], "limit_cycle": [False, True], "decisions_per_s": 10.0, "wall_s": 5.0},
            {"mean_abs_error": [3e-6, 0.05], "failed": [False, True], "u_hf_rms": [0.002, 0.004],
             "u_tv_per_s": [2.0, 4.0], "limit_cycle": [False, False], "decisions_per_s": 20.0, "wall_s": 7.0}]
    s = ablation.summarize(rows)
    assert s["iqm"] == pytest.approx(2.5e-6) and s["limit_cycle_rate"] == 0.25 and s["failures"] == 0.25
    assert s["median_u_hf_rms"] == pytest.approx(0.0025) and s["decisions_per_s"] == 15.0
    assert np.isfinite(s["wall_s"])


def test_a_larger_e0_flattens_the_observed_noise():
    jitter = ablation.observation_jitter(TASK, "eso-arise", [1e-6, 1e-5], 2, 0, duration=1.3)
    for entry in ablation.E0_ENTRIES:
        assert 0 < jitter["1e-05"][entry] < jitter["1e-06"][entry], entry


def test_a_plan_without_a_base_to_score_alone_or_an_unknown_variant_is_refused(tmp_path):
    plan = yaml.safe_load(open("agents/studies/plans/round3-pure.yml"))
    plan["base"] = "none"
    bad = tmp_path / "plan.yml"
    bad.write_text(yaml.safe_dump(plan))
    with pytest.raises(ValueError, match=r"base must be a base controller .* got 'none'"):
        ablation.load_plan(bad)
    with pytest.raises(ValueError, match=r"--only: no variant \['nope'\] in .*round3-pure.yml"):
        ablation.ablate("agents/studies/plans/round3-pure.yml", tmp_path / "out", only=["nope"])
    assert not (tmp_path / "out.json").exists()  # refused before anything ran


def test_the_cli_refuses_a_bad_plan_in_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        ablation.main(["agents/studies/plans/round3-pure.yml", "--out", str(tmp_path / "out"), "--only", "nope"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("ehss-gym study ablation: error: --only: no variant ['nope']") and err.count("\n") == 1


def test_processes_sharing_an_out_keep_each_others_runs(tmp_path):
    """Two processes run different variants (`--only`) into one --out: what either writes keeps the other's runs."""
    import json
    from pathlib import Path

    committed = json.loads((Path(__file__).parents[1] / "results" / "agents" / "ablations"
                            / "round12-realistic.json").read_text())
    by_variant = {}
    for run in committed["runs"]:
        by_variant.setdefault(run["variant"], []).append(run)
    (first, first_runs), (second, second_runs) = by_variant.items()
    out = tmp_path / "ablation"
    ablation._write({**committed, "runs": list(first_runs)}, out)
    # the second process read the file before the first wrote: it knows only its own runs
    ablation._write({**committed, "runs": list(second_runs)}, out)
    written = json.loads(out.with_suffix(".json").read_text())
    assert sorted((r["variant"], r["seed"]) for r in written["runs"]) == sorted(
        (r["variant"], r["seed"]) for r in committed["runs"])
    assert set(written["summary"]) == {first, second}
    text = out.with_suffix(".md").read_text()
    assert f"| {first} |" in text and f"| {second} |" in text
    # writing again adds nothing twice
    ablation._write({**committed, "runs": list(second_runs)}, out)
    assert len(json.loads(out.with_suffix(".json").read_text())["runs"]) == len(committed["runs"])


def test_scores_are_clipped_to_the_benchmarks_floor_and_failure_error():
    from agents.episodes import FAIL_ERROR, FLOOR_ERROR, scored_errors

    np.testing.assert_array_equal(scored_errors([0.0, 1e-5, 10.0]), [FLOOR_ERROR, 1e-5, FAIL_ERROR])
    rows = [{"mean_abs_error": [0.0, 0.0, 0.0, 10.0], "failed": [False] * 4, "u_hf_rms": [0.0] * 4,
             "u_tv_per_s": [0.0] * 4, "limit_cycle": [False] * 4, "decisions_per_s": 1.0, "wall_s": 1.0}]
    assert ablation.summarize(rows)["iqm"] == FLOOR_ERROR
