"""agents.episodes: the agents' scored runs go through the evaluator's loop and the benchmark's constants."""

from __future__ import annotations

import numpy as np

from agents.episodes import run_scenarios
from baselines import make_policy
from ehss_gym.benchmark.scoring import FAIL_MM, iqm


class _FullCommand:
    """PI, except that the envs in `push` get the full valve command and so run into the stroke end."""

    def __init__(self, plant, push):
        self.pi, self.push = make_policy("pi", plant), list(push)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        action, state = self.pi.predict(obs, state, episode_start, deterministic)
        action = np.array(action, copy=True)
        action[self.push] = 1.0
        return action, state


def _run(push):
    return run_scenarios(lambda plant: _FullCommand(plant, push), "ehss_gym/EHSS-v0", 4, seed=3,
                         env_kwargs={"duration": 1.5})


def test_a_failed_env_is_capped_and_leaves_the_others_as_they_were():
    clean, failed = _run([]), _run([0])
    assert failed["failed"] == [True, False, False, False] and not any(clean["failed"])
    assert failed["mean_abs_error"][0] == failed["max_abs_error"][0] == FAIL_MM * 1e-3
    # the envs are independent: env 0's failure (and its autoreset, whose clock starts again) changes no other
    # env's score; each one is a real error, not the zero a window read off env 0's clock gave
    assert failed["mean_abs_error"][1:] == clean["mean_abs_error"][1:]
    assert failed["max_abs_error"][1:] == clean["max_abs_error"][1:]
    assert min(clean["mean_abs_error"]) > 0
    assert failed["failures"] == 0.25 and failed["iqm"] == float(iqm(np.array(failed["mean_abs_error"])))
