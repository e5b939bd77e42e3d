"""Every classical controller's numbers stay those of the code the committed results were made with, to the bit.

The committed results (results/leaderboard, results/agents) were computed by `baselines` before its per-step path
was compiled (ehss-gym 4b74415). Each case below drives a controller in closed loop on the plant for some
thousand steps, with an env restarted in the middle of the batch (the start path with a partial mask) and, for
the gain scheduler's path, multipliers set during the run, and hashes the float32 actions of every step and the
float64 internal state at the end. tests/data/baseline_bits.json holds the hashes recorded with that code: a
change of any operation's order or rounding in a controller changes them. They are hashes of transcendental
numpy functions' results too (tanh, sin, exp), which may differ in the last bit on another CPU (SIMD paths):
there the test can fail without a change of the code, and the committed results would not be reproduced either.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import baselines
from baselines.bp_pid import BPPID
from baselines.eso_arise import EsoArise
from baselines.pi import PI
from ehss_gym.benchmark.suite import load_suite
from ehss_gym.vector_env import EHSSVectorEnv

DATA = Path(__file__).parent / "data" / "baseline_bits.json"
#: the step at which env 1 of each batch is restarted from its current observation
RESTART_AT = 700
#: step -> (multipliers of (omega0, k3, kr) per env, mask) set before that step's predict, in the scheduled case
SCHEDULE = {200: ([[1.3, 0.7, 1.5], [0.8, 1.2, 0.9], [2.0, 1.0, 0.5]], None),
            500: ([[0.9, 1.4, 1.1], [1.0, 1.0, 1.0], [1.2, 0.6, 0.8]], [True, False, True])}
#: case name -> (suite or "full" (EHSS-v0 with measured velocity and acceleration), controller, its keyword
#: arguments, steps, gain schedule)
CASES: dict[str, tuple[str, str, dict[str, Any], int, bool]] = {
    **{f"paper/{name}": ("paper", name, {}, 1500, False) for name in baselines.list_controllers()},
    "paper/eso-arise-phi2-dot": ("paper", "eso-arise", {"regressor": "phi2_dot"}, 1500, False),
    "realistic/eso-arise-compensated-realistic": ("realistic", "eso-arise-compensated-realistic", {}, 1500, False),
    "realistic/eso-arise-tpe-wide": ("realistic", "eso-arise-tpe-wide", {}, 1500, False),
    "realistic/eso-arise-dither": ("realistic", "eso-arise", {"dither": 0.2}, 1500, False),
    "realistic/bp-pid": ("realistic", "bp-pid", {}, 1500, False),
    "robust/eso-arise-tpe-scheduled": ("robust", "eso-arise-tpe", {}, 1200, True),
    **{f"full/{name}": ("full", name, {}, 1000, False) for name in baselines.list_policies()},
}


def _state(policy: Any) -> list[np.ndarray]:
    """The float64 internal state a controller exposes."""
    if isinstance(policy, EsoArise):
        return [policy.eso.z, policy.alpha_hat, policy.z3, policy.u_s2, *policy.gains.values()]
    if isinstance(policy, PI):
        return [policy.integral]
    assert isinstance(policy, BPPID)
    return [policy.gains, policy.w_out, policy.w_hidden]


def fingerprint(case: str) -> dict[str, str]:
    """sha256 of the case's actions (every step) and of the controller's state after its last step."""
    where, name, kwargs, steps, scheduled = CASES[case]
    if where == "full":
        env = EHSSVectorEnv(num_envs=3, sensors="full", duration=steps * 1e-3 + 0.1)
        options = None
    else:
        suite = load_suite(where)
        env = EHSSVectorEnv(num_envs=3, **suite.env_kwargs)
        options = {"scenario": [entry["scenario"] for entry in suite.entries[:3]]}
    policy = baselines.make_policy(name, env, **kwargs)
    obs, _ = env.reset(seed=0, options=options)
    start = np.ones(3, dtype=bool)
    actions = hashlib.sha256()
    for k in range(steps):
        if scheduled and k in SCHEDULE:
            multipliers, mask = SCHEDULE[k]
            policy.set_multipliers(np.array(multipliers), None if mask is None else np.array(mask))
        start[1] |= k == RESTART_AT
        action, _ = policy.predict(obs, episode_start=start)
        start[:] = False
        actions.update(np.ascontiguousarray(action).tobytes())
        obs, _, terminated, _, _ = env.step(action)
        assert not terminated.any()
    env.close()
    state = hashlib.sha256(b"".join(np.ascontiguousarray(a, dtype=np.float64).tobytes() for a in _state(policy)))
    return {"actions": actions.hexdigest(), "state": state.hexdigest()}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_controllers_compute_the_committed_numbers_to_the_bit(case):
    expected = json.loads(DATA.read_text())["cases"]
    assert fingerprint(case) == expected[case]


def test_every_classical_entry_is_covered():
    expected = json.loads(DATA.read_text())["cases"]
    assert set(expected) == set(CASES)
    assert {name for _, name, _, _, _ in CASES.values()} == set(baselines.list_controllers())
