"""The TPE rival and the best-gains bound: batched gain sets score exactly as the evaluator, the TPE study is
reproducible and resumes to the same trials, limit cycles cost the objective, the bound keeps each scenario's
minimum."""

import dataclasses
import json
import shutil
import sys

import gymnasium as gym
import numpy as np
import pytest

from agents.rivals import gainsets as G
from agents.rivals import tpe as R
from agents.studies import gain_bound as O
from baselines import list_rivals, make_policy
from baselines import tuned as T
from ehss_gym import cli
from ehss_gym.benchmark import scoring as S
from ehss_gym.benchmark.runner import METRIC_KEYS, run_episodes
from ehss_gym.benchmark.submissions import load_policy
from ehss_gym.benchmark.suite import load_suite

TASK = "ehss_gym/EHSS-Robust-v0"


def _short_suite(name: str, indices: list[int], t1: float):
    """Scenarios of a committed suite with their windows cut to [1 s, t1] (a fast stand-in, same plants)."""
    suite = load_suite(name)
    entries = tuple({**suite.entries[i], "window": [1.0, t1]} for i in indices)
    return dataclasses.replace(suite, entries=entries, env_kwargs={**suite.env_kwargs, "duration": t1})


def test_gain_sets_in_one_batch_score_as_the_evaluator():
    """Each block of the batch is the episode `ehss_gym.benchmark.run_episodes` gives for that gain set alone
    (the bound's numbers are the leaderboard's); the second block checks the block placement."""
    suite = _short_suite("realistic", [0, 5, 9], 1.6)
    alone = run_episodes(suite, "eso-arise", range(3))
    batched = G.run_gain_sets(suite.env_kwargs, suite.entries, [{"omega0": 30.0, "k3": 0.01}, {}])
    assert batched[0] != batched[1]
    for ours, theirs in zip(batched[1], alone, strict=True):
        assert {k: ours[k] for k in METRIC_KEYS} == {k: theirs[k] for k in METRIC_KEYS}


def _episode(mu_mm, failure="", limit_cycle=False):
    return {"mu_mm": mu_mm, "failure": failure, "limit_cycle": limit_cycle, "u_hf_rms": 0.0}


def test_the_objective_penalises_limit_cycles():
    smooth = [_episode(1e-3), _episode(2e-3), _episode(4e-3), _episode(8e-3)]
    chatter = [_episode(1e-3, limit_cycle=True), *smooth[1:]]
    a, b = G.aggregate(smooth), G.aggregate(chatter)
    assert a["mean_log10"] == b["mean_log10"] and a["objective"] == a["mean_log10"]
    assert b["limit_cycles"] == 0.25
    assert b["objective"] == pytest.approx(a["objective"] + G.LIMIT_CYCLE_DECADES * 0.25)
    failed = G.aggregate([_episode(1e-3, failure="stroke_end"), *smooth[1:]])
    assert failed["failures"] == 0.25 and failed["mean_log10"] > a["mean_log10"]


def test_gains_and_search_points_round_trip():
    point = {"k1": 100.0, "k2": 90.0, "k3": 0.02, "kr": 0.003, "beta": 0.1, "omega0": 50.0, "gamma_scale": 3.0}
    gains = R.gains_of(point)
    assert gains["gamma"] == [3.0 * g for g in R.GAMMA]
    assert R.params_of(gains) == point
    assert R.params_of({}) == {key: article for key, (article, _, _) in R.SPACE.items()}
    with pytest.raises(ValueError, match="unknown search parameters"):
        R.gains_of({"omega": 1.0})
    with pytest.raises(ValueError, match="not a common scale"):
        R.params_of({"gamma": [1e-15, 1.0, 1e-3, 5e-10]})


def _study(out, trials):
    return R.run_study(TASK, out, trials=trials, scenarios=2, seed=7, duration=1.2, progress=False)


def test_tpe_study_is_reproducible_and_resumes_to_the_same_trials(tmp_path):
    whole = _study(tmp_path / "a", 4)
    assert [row["params"] for row in whole[:2]] == [R.params_of(R.grid_gains(TASK)), R.params_of({})]
    assert len({json.dumps(row["params"], sort_keys=True) for row in whole}) == 4
    assert [row["params"] for row in _study(tmp_path / "b", 4)] == [row["params"] for row in whole]
    _study(tmp_path / "c", 3)
    resumed = _study(tmp_path / "c", 4)
    key = ("number", "params", "scores")
    assert [{k: row[k] for k in key} for row in resumed] == [{k: row[k] for k in key} for row in whole]
    assert len(json.loads((tmp_path / "c" / "study.json").read_text())["trials"]) == 4
    with pytest.raises(ValueError, match="use another --out folder"):
        R.run_study(TASK, tmp_path / "c", trials=4, scenarios=3, seed=7, duration=1.2, progress=False)


def test_tune_tpe_without_optuna_names_the_extra(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "optuna", None)  # import optuna now raises ImportError
    assert cli.main(["tune", "--method", "tpe", "--out", str(tmp_path), "--quiet"]) == 2
    assert capsys.readouterr().err.strip() == ("error: ehss-gym tune --method tpe needs optuna, which is not "
                                               "installed: pip install 'ehss-gym[tune]'")
    assert not any(tmp_path.iterdir())


def test_gain_bound_picks_each_scenarios_minimum():
    per_set = [[_episode(3.0), _episode(1.0), _episode(2.0)],
               [_episode(1.0), _episode(0.5, failure="stroke_end"), _episode(2.0)],
               [_episode(2.0), _episode(4.0), _episode(1.5)]]
    # a failure counts as 50 mm whatever its mean |e|; a tie keeps the earlier gain set
    assert O.pick(per_set) == [1, 0, 2]
    per_set[1][0]["limit_cycle"] = per_set[2][2]["limit_cycle"] = True
    per_set[0][2]["limit_cycle"] = per_set[1][2]["limit_cycle"] = True
    # without limit cycles: the next best smooth episode; where all chatter, the best of all
    assert O.pick(per_set, smooth=True) == [2, 0, 2]
    assert O.pick(per_set) == [1, 0, 2]


def test_gain_bound_on_a_suite(monkeypatch):
    suite = _short_suite("robust", [0, 1, 2, 3], 1.5)
    sets = [{"omega0": 560.0, "k3": 0.08, "kr": 0.012}, {"omega0": 25.0, "k3": 0.01, "kr": 0.0015}]
    monkeypatch.setattr(O, "grid", lambda: sets)
    monkeypatch.setattr("ehss_gym.benchmark.suite.load_suite", lambda name: suite)
    monkeypatch.setattr("baselines.tuned.tuned_gains", lambda env_id: sets[0])
    result = O.gain_bound("robust", chunk=1, progress=False)
    each = G.run_gain_sets(suite.env_kwargs, suite.entries, sets)
    for i, row in enumerate(result["scenarios"]):
        assert row["mu_mm"] == min(each[0][i]["mu_mm"], each[1][i]["mu_mm"])
        assert row["smooth"]["mu_mm"] == each[row["smooth"]["grid_index"]][i]["mu_mm"] >= row["mu_mm"]
        assert row["gains"] == sets[row["grid_index"]]
    assert result["rival"]["gains"] == sets[0]
    assert result["bound"]["iqm_mm"]["value"] <= result["rival"]["iqm_mm"]["value"]
    assert result["rival"]["bound_vs_rival"]["ratio"] <= 1.0
    assert "BEST-GAINS BOUND" in result["label"] and "bound" in O.table([result])
    # the bound's statistics are the leaderboard's (`scoring.summarize`'s pieces), under the study's keys
    s = O.stats(each[1])
    assert list(s) == ["n", "iqm_mm", "median_mm", "failure_rate", "limit_cycle_rate", "median_u_hf_rms"]
    e = S.scored_error(each[1])
    assert s["iqm_mm"] == S.with_ci(e, "iqm") and s["median_mm"] == S.with_ci(e, "median")


def test_the_searches_centre_on_the_articles_gains():
    """One definition of the article's gains (`baselines.eso_arise.ARTICLE_GAINS`): EsoArise's defaults, the grid's
    and TPE's centre."""
    from agents.rivals import grid as GR
    from baselines.eso_arise import ARTICLE_GAINS, EsoArise

    assert ARTICLE_GAINS == {"k1": 200.0, "k2": 180.0, "k3": 0.08, "k3r": 0.08, "kr": 0.012, "beta": 0.05,
                             "omega0": 100.0}
    assert {key: EsoArise.__init__.__kwdefaults__[key] for key in ARTICLE_GAINS} == ARTICLE_GAINS
    assert {key: ARTICLE_GAINS[key] for key in ("omega0", "k3", "kr")} in GR.grid()
    assert R.params_of({}) == {**{key: ARTICLE_GAINS[key] for key in R.SPACE if key != "gamma_scale"},
                               "gamma_scale": 1.0}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """A finished 3-trial study's folder."""
    out = tmp_path_factory.mktemp("study")
    _study(out, 3)
    return out


def _scores(objective, cycles):
    return {"objective": objective, "mean_log10": objective, "iqm": 1e-6, "median": 1e-6, "failures": 0.0,
            "limit_cycles": cycles, "median_u_hf_rms": 0.001}


@pytest.mark.parametrize(("tpe", "installed"), [(_scores(-6.2, 0.0), True), (_scores(-6.2, 0.1), False),
                                                (_scores(-5.9, 0.0), False)])
def test_report_installs_the_tpe_rival_only_where_it_beats_the_grid(monkeypatch, tmp_path, tpe, installed, study):
    out = tmp_path / "robust"
    shutil.copytree(study, out)
    rows = _study(out, 3)  # resumed: nothing left to run
    winner = {"number": 2, "gains": rows[2]["gains"], "params": rows[2]["params"], "scores": rows[2]["scores"]}
    monkeypatch.setattr(R, "select", lambda env_id, rows: winner)
    monkeypatch.setattr(R, "compare", lambda env_id, candidates: {"tpe": tpe, "grid": _scores(-6.0, 0.05),
                                                                  "article": _scores(-4.0, 0.3)})
    gains_file = tmp_path / "tpe_gains.json"
    gains_file.write_text(json.dumps({TASK: {"gains": {"omega0": 1.0}}, "other": {"gains": {}}}))
    summary = R.report(TASK, out, rows, gains_file=gains_file)
    table = json.loads(gains_file.read_text())
    assert summary["tpe_better"] is installed and (summary["rival"] == "eso-arise-tpe") is installed
    assert "other" in table and (TASK in table) is installed
    if installed:
        assert table[TASK]["gains"] == rows[2]["gains"] and table[TASK]["study"] == str(out / "study.json")
    assert (out / "objective.png").stat().st_size > 0
    assert "| ehss_gym/EHSS-Robust-v0: TPE (trial 2 of 3;" in (tmp_path / "tables.md").read_text()


def test_tpe_rivals_are_the_distributions_where_tpe_won():
    table = json.loads(T.TPE_GAINS_FILE.read_text())
    assert sorted(cls.distribution for cls in T.TPE_RIVALS) == sorted(table)
    assert set(table) <= set(R.DISTRIBUTIONS)
    for env_id, (_, name) in R.DISTRIBUTIONS.items():
        # the goals' rival: TPE's where it won, else the grid's
        grid = next(cls.name for cls in T.GRID_RIVALS if cls.distribution == env_id)
        assert T.strongest(env_id).name == (name if env_id in table else grid)
    assert T.strongest("ehss_gym/EHSS-Nominal-v0") is None


@pytest.mark.parametrize("cls", T.TPE_RIVALS, ids=lambda cls: cls.name)
def test_tpe_rivals_load_and_act(cls):
    gains = json.loads(T.TPE_GAINS_FILE.read_text())[cls.distribution]["gains"]
    assert cls.name in list_rivals()
    env = gym.make(cls.distribution)
    policy = make_policy(cls.name, env)
    assert (policy.k1, policy.k2, policy.k3, policy.kr, policy.beta, policy.eso.omega0) == tuple(
        gains[key] for key in ("k1", "k2", "k3", "kr", "beta", "omega0"))
    assert policy.gamma.tolist() == gains["gamma"]
    vec = gym.make_vec(cls.distribution, num_envs=3, vectorization_mode="vector_entry_point")
    loaded = load_policy(cls.entry_point, vec)
    assert type(loaded) is cls and loaded.num_envs == 3
    obs, _ = vec.reset(seed=5)
    for _ in range(50):
        action, _ = loaded.predict(obs)
        obs, *_ = vec.step(action)
    assert action.shape == (3, 1) and np.isfinite(action).all() and np.any(action != 0)


def test_the_grid_winner_competes_in_the_rerank(study):
    """Even when its trial score is the worst (here made so), trial 0 is re-scored beside the best trial."""
    rows = _study(study, 3)
    rows = [{**row, "scores": {**row["scores"], "objective": 0.0}} if row["number"] == 0 else row for row in rows]
    winner = R.select(TASK, rows, rerank=1, n=2)
    best = min(rows, key=lambda row: row["scores"]["objective"])["number"]
    assert best != 0 and sorted(number for number, _ in winner["reranked"]) == [0, best]
    assert winner["number"] == min(winner["reranked"], key=lambda pair: pair[1])[0]
