"""The tuned rival: the grid picks the lowest mean log10 error, the gains file round-trips, and the registered
eso-arise-tuned policies use the committed gains."""

import json

import gymnasium as gym
import pytest

from agents.rivals import grid as U
from baselines import list_rivals, make_policy
from baselines.tuned import GAINS_FILE, tuned_gains
from ehss_gym.benchmark.submissions import load_policy

TASK = "ehss_gym/EHSS-Robust-v0"


def test_grid_picks_the_lowest_mean_log10_error(monkeypatch, tmp_path):
    article = {"omega0": 100.0, "k3": 0.08, "kr": 0.012}
    # a bandwidth of 5 rad/s: the observer lags far behind, so the article's gains must win
    monkeypatch.setattr(U, "grid", lambda: [{"omega0": 5.0, "k3": 0.08, "kr": 0.012}, article])
    result = U.tune(TASK, n=2, progress=False)
    assert result["gains"] == article
    assert result["grid"][0]["mean_log10"] > result["grid"][1]["mean_log10"] == result["mean_log10"]
    path = U.write_tuned(TASK, result, tmp_path / "gains.json")
    U.write_tuned("other", {**result, "gains": {"omega0": 5.0}}, path)
    table = json.loads(path.read_text())
    assert table[TASK]["gains"] == article and table["other"]["gains"] == {"omega0": 5.0}
    with pytest.raises(ValueError, match="not EsoArise gains"):
        U.write_tuned(TASK, {**result, "gains": {"omega": 5.0}}, path)


@pytest.mark.parametrize("name, env_id", [("eso-arise-tuned", "ehss_gym/EHSS-Robust-v0"),
                                          ("eso-arise-tuned-realistic", "ehss_gym/EHSS-Realistic-v0"),
                                          ("eso-arise-tuned-wide", "ehss_gym/EHSS-v0")])
def test_tuned_policies_use_the_committed_gains(name, env_id):
    assert name in list_rivals()
    gains = json.loads(GAINS_FILE.read_text())[env_id]["gains"]
    assert gains == tuned_gains(env_id)
    env = gym.make(env_id)
    policy = make_policy(name, env)
    assert (policy.eso.omega0, policy.k3, policy.kr) == (gains["omega0"], gains["k3"], gains["kr"])
    assert make_policy(name, env, omega0=77.0).eso.omega0 == 77.0
    # the evaluator's route: the entry point, loaded as a submission
    vec = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    loaded = load_policy(type(policy).entry_point, vec)
    assert type(loaded) is type(policy) and loaded.num_envs == 2 and loaded.eso.omega0 == gains["omega0"]
