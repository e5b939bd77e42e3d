"""The gain-identification study (`agents.studies.identify`): out-of-sample selectors that never see a held-out
scenario's outcome, the reachable gain sets, and one small study end to end."""

import json

import numpy as np
import pytest

from agents.rivals.grid import grid
from agents.studies import identify
from agents.tasks.gain_schedule import GainScheduleConfig

REALISTIC = "ehss_gym/EHSS-Realistic-v0"


@pytest.mark.parametrize("predict", [identify.ridge, identify.nearest])
def test_cross_validated_choice_ignores_the_held_out_outcomes(predict):
    rng = np.random.default_rng(1)
    x, objective = rng.normal(size=(40, 5)), rng.normal(size=(40, 6))
    folds = identify.folds_of(40, 4)
    choice = identify.cross_validated(predict, x, objective, folds)
    shuffled = objective.copy()
    shuffled[folds == 0] = rng.normal(size=((folds == 0).sum(), 6)) * 100.0
    again = identify.cross_validated(predict, x, shuffled, folds)
    assert np.array_equal(again[folds == 0], choice[folds == 0])
    assert not np.array_equal(again[folds != 0], choice[folds != 0])


def test_ridge_recovers_a_linear_objective_and_nearest_averages_neighbours():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(60, 3))
    w = rng.normal(size=(3, 4))
    y = x @ w + 0.5
    predicted = identify.ridge(x[:50], y[:50], x[50:], lam=1e-9)
    np.testing.assert_allclose(predicted, y[50:], atol=1e-6)
    # one neighbour: the training scenario at distance 0
    np.testing.assert_array_equal(identify.nearest(x[:50], y[:50], x[:5], k=1), y[:5])


def test_by_class_picks_each_class_its_own_best_from_the_other_folds():
    classes = np.array(["a", "b"] * 10)
    objective = np.where(classes[:, None] == "a", [0.0, 1.0, 2.0], [2.0, 1.0, 0.0])
    choice = identify.by_class(classes, objective, identify.folds_of(20, 2))
    assert choice.tolist() == [0 if c == "a" else 2 for c in classes]


def test_reachable_sets_are_the_grid_points_the_scheduler_reaches_from_its_base():
    sets, rival = identify.reachable_sets(REALISTIC)
    config = GainScheduleConfig().resolved(REALISTIC)
    base = config.base_kwargs
    assert sets[rival] == {key: base[key] for key in ("omega0", "k3", "kr")}
    expected = [g for g in grid() if config.omega0_range[0] <= g["omega0"] / base["omega0"] <= config.omega0_range[1]
                and config.k_range[0] <= g["k3"] / base["k3"] <= config.k_range[1]]
    assert sets == expected and len(sets) < len(grid())


def test_folds_refuse_too_many_folds():
    with pytest.raises(ValueError, match="folds"):
        identify.folds_of(3, 4)


def test_study_end_to_end_on_a_few_scenarios():
    sets = [{"omega0": 35.0, "k3": 0.04, "kr": 0.006}, {"omega0": 70.0, "k3": 0.02, "kr": 0.003}]
    result = identify.study(REALISTIC, n=6, seed=5_000_011, times=(0.2,), folds=2, sets=sets, rival=0,
                            progress=False)
    json.dumps(result)
    rows = result["rows"]
    assert rows["rival (the base's gains)"]["vs_rival"]["ratio"] == 1.0
    assert set(rows) >= {"observation at 0.2 s, ridge", "true parameters, 20-nearest", "BEST GAINS (in hindsight)"}
    assert all(len(row["choice"]) == 6 for row in rows.values())
    # the best gains' choice is per scenario the lowest objective, so no selector's mean objective beats it
    assert rows["BEST GAINS (in hindsight)"]["mean_objective"] == min(row["mean_objective"] for row in rows.values())
    best = rows["BEST GAINS (in hindsight)"]
    line = next(x for x in identify.table(result).splitlines() if x.startswith("| BEST GAINS (in hindsight) |"))
    assert line.count("|") == 7 and f"| {best['mean_objective']:.3f} |" in line
    with pytest.raises(ValueError, match="rival"):
        identify.study(REALISTIC, n=6, sets=sets, rival=None, progress=False)


def test_score_reads_each_scenario_s_chosen_episode():
    errors = np.array([[1.0, 2.0], [4.0, 0.5], [3.0, 3.0], [1.0, 8.0]])  # mm, scenarios x gain sets
    cycles = np.array([[False, True], [False, False], [True, False], [False, False]])
    objective = np.log10(errors * 1e-3) + 2.0 * cycles
    row = identify.score(np.array([0, 1, 1, 0]), errors, cycles, objective, rival=0)
    assert row["limit_cycles"] == 0.0 and row["distinct"] == 2
    assert row["mean_objective"] == pytest.approx(np.mean(np.log10([1e-3, 0.5e-3, 3e-3, 1e-3])))
    assert row["vs_rival"]["ratio"] == pytest.approx((1.0 * 0.125 * 1.0 * 1.0) ** 0.25)
