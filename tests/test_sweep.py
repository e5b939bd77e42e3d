"""The sweep: its file is checked, runs train once and resume, the report aggregates seeds the rliable way."""

import json
import re

import numpy as np
import pytest
import yaml

import ehss_gym
from agents import train as T
from agents.sweep import aggregate as A
from agents.sweep import stages as S
from baselines.tuned import strongest
from ehss_gym.cli import main


@pytest.fixture
def tiny_hp(tmp_path):
    hp = T.load_hyperparams("ppo")
    hp.update(n_envs=2, n_steps=32, batch_size=32, n_epochs=1, env_kwargs={"duration": 0.6})
    hp["ehss_gym"].update(eval_envs=2, checkpoint_freq=64)
    hp["ehss_gym"]["residual"]["decision_rate"] = 100
    path = tmp_path / "ppo.yml"
    path.write_text(yaml.safe_dump({ehss_gym.RESIDUAL_ENV_ID: hp}))
    return path


def _sweep_file(tmp_path, hp, **extra):
    spec = {"out": str(tmp_path / "out"), "seeds": [0, 1], "suites": [],
            "groups": {"tiny": {"algo": "ppo", "env": "ehss_gym/EHSS-Robust-v0", "base": "eso-arise",
                                "hyperparams": str(hp), "timesteps": 64}}}
    spec.update(extra)
    path = tmp_path / "sweep.yml"
    path.write_text(yaml.safe_dump(spec))
    return path


@pytest.mark.parametrize("change, message", [
    ({"groups": {"g": {"algo": "dqn", "env": "x", "base": "eso-arise"}}}, "algo must be one of"),
    ({"groups": {"g": {"algo": "ppo", "env": "x", "base": "lqr"}}}, "base must be one of"),
    ({"groups": {"g": {"algo": "ppo", "env": "x", "base": "none", "hyperparams": "nope.yml"}}}, "does not exist"),
    ({"groups": {"g": {"algo": "ppo", "env": "x", "base": "none", "lr": 1}}}, "unknown key(s) ['lr']"),
    ({"seeds": [0, 0]}, "seeds must be distinct"),
    ({"suites": ["nominal", "moon"]}, "suites must be a list of"),
])
def test_bad_sweep_files_are_refused_with_the_bad_value(tmp_path, tiny_hp, change, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        S.load_sweep(_sweep_file(tmp_path, tiny_hp, **change))


def test_sweep_trains_each_run_once_and_restarts_a_run_that_died_before_its_checkpoint(tmp_path, tiny_hp):
    sweep = S.load_sweep(_sweep_file(tmp_path, tiny_hp))
    said = []
    records = S.train_all(sweep, progress=False, say=said.append)
    assert sorted(r["run"] for r in records) == [str(tmp_path / "out/runs/tiny/s0"), str(tmp_path / "out/runs/tiny/s1")]
    assert all(S.run_state(g.run_dir(sweep.out, s)) == "done" for g, s in sweep.runs())
    config = json.loads((tmp_path / "out/runs/tiny/s1/config.json").read_text())
    assert (config["seed"], config["n_timesteps"], config["algo"]) == (1, 64, "ppo")
    zip0 = (tmp_path / "out/runs/tiny/s0/model.zip").read_bytes()
    # a finished run is never retrained; a folder without a checkpoint is started afresh
    (tmp_path / "out/runs/tiny/s1/model.zip").unlink()
    for path in (tmp_path / "out/runs/tiny/s1/checkpoint").iterdir():
        path.unlink()
    records = S.train_all(sweep, progress=False, say=said.append)
    assert [(r["run"], r["from"]) for r in records] == [(str(tmp_path / "out/runs/tiny/s1"), "new")]
    assert (tmp_path / "out/runs/tiny/s0/model.zip").read_bytes() == zip0
    assert said[0].endswith("0 of 2 runs done, 2 to train on 1 local worker(s)")


def test_runs_trained_in_workers_hold_the_weights_of_runs_trained_here(tmp_path, tiny_hp):
    """The local workers are the evaluator's (`ehss_gym.benchmark.backends.run_tasks`): each run is reported as it
    finishes, and a run's network is bit for bit the one trained in this process."""
    import zipfile

    said = []
    records = S.train_all(S.load_sweep(_sweep_file(tmp_path, tiny_hp)), workers=2, progress=False, say=said.append)
    assert sorted(r["run"] for r in records) == [str(tmp_path / "out/runs/tiny/s0"), str(tmp_path / "out/runs/tiny/s1")]
    assert said[0].endswith("2 to train on 2 local worker(s)") and len(said) == 3
    here = S.load_sweep(_sweep_file(tmp_path, tiny_hp, out=str(tmp_path / "here"), seeds=[1]))
    S.train_all(here, progress=False, say=said.append)
    weights = [zipfile.ZipFile(tmp_path / out / "runs/tiny/s1/model.zip").read("policy.pth") for out in ("out", "here")]
    assert weights[0] == weights[1]


def test_references_are_the_bases_and_the_rivals_of_groups_and_suites(tmp_path, tiny_hp):
    sweep = S.load_sweep(_sweep_file(tmp_path, tiny_hp, suites=["realistic"]))
    # the rivals are the distributions' strongest (TPE's where it beat the grid; tests/test_rival.py)
    rivals = [strongest(env) for env in ("ehss_gym/EHSS-Robust-v0", "ehss_gym/EHSS-Realistic-v0")]
    assert S.references(sweep) == {"eso-arise": "eso-arise", **{cls.name: cls.entry_point for cls in rivals}}


def test_stratified_iqm_resamples_seeds_within_scenarios():
    rng = np.random.default_rng(0)
    x = rng.lognormal(size=(5, 40))
    res = A.stratified_iqm(x)
    assert res["value"] == pytest.approx(A.iqm(x.reshape(-1)))
    assert res["ci95"][0] < res["value"] < res["ci95"][1]
    # one seed all 1s, the other all 2s: drawn per scenario, every resample mixes both about half and half; a
    # bootstrap that drew the seeds once for all scenarios would also give all 1s or all 2s, an interval [1, 2]
    ci = A.stratified_iqm(np.array([[1.0] * 200, [2.0] * 200]))["ci95"]
    assert 1.2 < ci[0] <= ci[1] < 1.8
    # and a bootstrap that did not resample the seeds at all would give exactly 1.5, an interval of no width
    assert ci[1] - ci[0] > 0.02
    # identical seeds: nothing to resample, the interval collapses
    same = A.stratified_iqm(np.tile(x[:1], (5, 1)))
    assert same["ci95"] == pytest.approx([same["value"]] * 2)


def test_probability_of_improvement_counts_wins_and_half_ties():
    y = np.array([1.0, 1.0, 1.0, 1.0])
    x = np.array([[0.5, 2.0, 1.0, 0.1], [0.5, 0.5, 3.0, 1.0]])
    assert A.probability_of_improvement(x, y)["value"] == pytest.approx((1 + 0 + 0.5 + 1 + 1 + 1 + 0 + 0.5) / 8)
    with pytest.raises(ValueError, match="the group has 4 scenarios, the reference 3"):
        A.probability_of_improvement(x, y[:3])


def test_paired_ratio_is_the_geometric_mean_over_seeds_and_scenarios():
    y = np.array([1.0, 2.0, 4.0])
    x = np.array([[0.5, 1.0, 2.0], [2.0, 4.0, 8.0]])
    res = A.paired_ratio_by_seed_and_scenario(x, y)
    assert res["ratio"] == pytest.approx(1.0)
    assert res["ci95"][0] < 1.0 < res["ci95"][1]
    half = A.paired_ratio_by_seed_and_scenario(x[:1], y)
    assert half["ratio"] == pytest.approx(0.5) and half["ci95"] == pytest.approx([0.5, 0.5])


def test_paired_ratio_resamples_scenarios_then_seeds_within_each():
    """Each level of the two-level bootstrap, checked by a case where only that level makes the interval."""
    rng = np.random.default_rng(1)
    y = np.ones(200)
    # the scenarios differ, the seeds do not: the width is the scenarios' alone, and five copies of one seed must
    # give the interval of that seed alone (a bootstrap that drew scenarios anew for each seed would narrow it)
    one = rng.lognormal(sigma=1.0, size=(1, 200))
    alone = A.paired_ratio_by_seed_and_scenario(one, y)["ci95"]
    assert alone[1] / alone[0] > 1.2  # dropping the scenario level would give no width
    assert A.paired_ratio_by_seed_and_scenario(np.tile(one, (5, 1)), y)["ci95"] == pytest.approx(alone, rel=1e-12)
    # the seeds differ, every scenario alike: seed 0 halves every error, seed 1 doubles it. Scenario resampling
    # alone leaves the ratio at 1 (no width); seeds drawn per scenario average out over 200 scenarios (a narrow
    # interval around 1); seeds drawn once for all scenarios would put it at 0.5, 1 or 2 (an interval [0.5, 2])
    both = np.array([[0.5] * 200, [2.0] * 200])
    ci = A.paired_ratio_by_seed_and_scenario(both, y)["ci95"]
    assert 0.8 < ci[0] < 1.0 < ci[1] < 1.25


def _episodes(mu_mm, limit_cycle=False, hf=0.001):
    return [{"index": i, "mu_mm": m, "failure": "", "limit_cycle": limit_cycle, "u_hf_rms": hf, "u_tv_per_s": 1.0}
            for i, m in enumerate(mu_mm)]


def test_goals_flag_chatter_and_harm_against_the_base(tmp_path, tiny_hp):
    sweep = S.load_sweep(_sweep_file(tmp_path, tiny_hp))
    base = _episodes([0.01, 0.02, 0.03, 0.04])
    smooth, chattering = _episodes([0.005, 0.01, 0.02, 0.02]), _episodes([0.05, 0.06, 0.07, 0.08], True, 0.2)
    tables = {"nominal": {"references": {"eso-arise": A.group_stats([base], {})},
                          "groups": {"tiny": A.group_stats([smooth, chattering], {"eso-arise": base})}}}
    checks = {c["goal"]: c for c in A.goals(sweep, tables)}
    assert checks["no chatter: limit cycles"]["value"] == 0.5 and not checks["no chatter: limit cycles"]["ok"]
    assert checks["no chatter: median u_hf_rms"]["ok"] is False
    harm = checks["no harm vs base"]
    assert harm["bound"] == pytest.approx(1.05 * A.iqm(A.scored_error(base))) and not harm["ok"]
    tables["nominal"]["groups"]["tiny"] = A.group_stats([smooth, smooth], {"eso-arise": base})
    assert all(c["ok"] for c in A.goals(sweep, tables))


def test_cli_sweep_refuses_a_bad_file_in_one_line(tmp_path, capsys):
    path = tmp_path / "bad.yml"
    path.write_text("groups: []\n")
    assert main(["sweep", str(path), "--quiet"]) == 1
    expected = f"error: {path}: a sweep file is a mapping with a non-empty 'groups' mapping"
    assert capsys.readouterr().err.strip() == expected


def test_a_resampled_sweep_never_reads_a_suites_own_scenarios(tmp_path, tiny_hp):
    sweep = S.load_sweep(_sweep_file(tmp_path, tiny_hp, suites=["robust"], resample=777001))
    assert sweep.eval_name("robust") == "robust-resample777001"
    with pytest.raises(ValueError, match=re.escape("resample must be an integer seed >= 0 other than the suites' own")):
        S.load_sweep(_sweep_file(tmp_path, tiny_hp, suites=["robust"], resample=20262))
    with pytest.raises(ValueError, match=re.escape("the suites ['paper'] are the article's fixed cases")):
        S.load_sweep(_sweep_file(tmp_path, tiny_hp, suites=["paper"], resample=5))


def test_the_runs_table_shows_the_evaluation_whose_policy_the_zip_holds(tmp_path, tiny_hp):
    sweep = S.load_sweep(_sweep_file(tmp_path, tiny_hp))
    curve = {"base": {"iqm": 2e-6}, "timesteps": [64, 128],
             "results": [{"iqm": 1e-6, "wall_s": 1.0}, {"iqm": 9e-6, "wall_s": 2.0}]}
    row = "| tiny | 1 | 128 | 2 | 64 | {} | 2 |"
    assert row.format(9) in A.format_tables(sweep, {}, [], {"tiny": [{"curve": curve}]})
    assert row.format(1) in A.format_tables(sweep, {}, [], {"tiny": [{"curve": {**curve, "selected": 0}}]})


def test_the_learning_curve_figure_keeps_its_labels_inside_and_names_every_line_style(tmp_path, tiny_hp, monkeypatch):
    """The y label is not clipped, the decisions axis has no offset text ("1e6") to run into its label, and the
    legend names the three kinds of line (median, one seed, the base alone, dotted) beside the groups."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sweep = S.load_sweep(_sweep_file(tmp_path, tiny_hp))

    def run(seed, scale):
        return {"seed": seed, "curve": {"base": {"iqm": 2e-6}, "timesteps": [500_000, 1_000_000, 3_000_000],
                                        "results": [{"iqm": scale * v, "wall_s": w}
                                                    for v, w in ((1e-6, 10.0), (8e-7, 20.0), (7e-7, 60.0))]}}

    figures, close = [], plt.close
    monkeypatch.setattr(plt, "close", figures.append)
    A.plot_curves(sweep, {"tiny": [run(0, 1.0), run(1, 1.2)]}, tmp_path / "curves.png")
    assert (tmp_path / "curves.png").stat().st_size > 1000
    fig = figures[0]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    left, right = fig.axes[0], fig.axes[1]
    assert left.xaxis.get_offset_text().get_text() == ""
    assert {"500k", "1M", "3M"} <= {t.get_text() for t in left.get_xticklabels()}
    for artist in (left.yaxis.label, left.xaxis.label, right.xaxis.label, *fig.legends):
        extent = artist.get_window_extent(renderer)
        assert box.x0 <= extent.x0 and extent.x1 <= box.x1 and box.y0 <= extent.y0 and extent.y1 <= box.y1, artist
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[0] == "tiny (2 seeds)"
    assert labels[-3:] == ["median over the seeds", "one seed", "the group's base controller alone"]
    styles = {line.get_label(): line.get_linestyle() for line in fig.legends[0].get_lines()}
    assert styles["the group's base controller alone"] == ":" and styles["median over the seeds"] == "-"
    close(fig)
