"""The committed agents' wrappers, as the evaluator scores them, send bit for bit the commands and feed their
networks bit for bit the observations that the code they were trained and scored with did.

The reference (tests/data/scored_steps.npz) was written by this module's `main` at 4b74415, before the wrappers'
per-step path was rewritten for speed. It holds each agent's network actions, so that the test replays them
instead of running the network: the network's forward pass is versioned on its own (its float64 order may change
its actions' last bits), and what is checked here is the wrappers' arithmetic, i.e. the observations the network
is fed and the base plus residual (or gains) composition of the actions it gives.

    PYTHONPATH=. python tests/test_scored_steps.py   # rewrites the reference: only from a checkout to trust
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

REFERENCE = Path(__file__).parent / "data" / "scored_steps.npz"
RUNS = Path(__file__).parent.parent / "results" / "agents" / "runs"

#: one agent of each kind: residual at 1 kHz with c_du, 250 Hz low-passed, gain scheduler, pure PPO, and the
#: chatter guard and c_hf observations
AGENTS = ("residual-ppo-robust", "residual-ppo-250hz-wide", "gains-ppo-robust", "pure-ppo-realistic",
          "residual-ppo-guard-realistic", "residual-ppo-hf-realistic")
SCENARIOS = (0, 5, 17)
STEPS = 600
#: env 1 is restarted by the policy (not the plant) there: mid-hold for the 250 Hz and 200 Hz agents
RESTART_STEP = 301


class _Recorder:
    """The network behind a wrapper: records the observations it is fed and gives the network's actions, or
    replays `actions` instead."""

    def __init__(self, net: Any, actions: np.ndarray | None = None) -> None:
        self.net, self.replay = net, actions
        self.observations: list[np.ndarray] = []
        self.actions: list[np.ndarray] = []

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        self.observations.append(np.array(observation))
        if self.replay is None:
            action = np.array(self.net.predict(observation, deterministic=deterministic)[0])
        else:
            action = self.replay[len(self.actions)]
        self.actions.append(action)
        return action, None


def _rollout(agent: str, actions: np.ndarray | None) -> tuple[_Recorder, np.ndarray]:
    """The agent's wrapper on the robust suite's `SCENARIOS` for `STEPS` steps: its network's recorder and the
    commands (STEPS, N) it sent."""
    from ehss_gym.benchmark.submissions import load_policy
    from ehss_gym.benchmark.suite import load_suite
    from ehss_gym.vector_env import EHSSVectorEnv

    suite = load_suite("robust")
    env = EHSSVectorEnv(num_envs=len(SCENARIOS), **suite.env_kwargs)
    policy = load_policy(str(RUNS / agent / "s1" / "model.zip"), env)
    policy.actor = _Recorder(policy.actor, actions)
    obs, _ = env.reset(options={"scenario": [suite.entries[i]["scenario"] for i in SCENARIOS]})
    start = np.ones(len(SCENARIOS), dtype=bool)
    commands = []
    for k in range(STEPS):
        if k == RESTART_STEP:
            start[1] = True
        action, _ = policy.predict(obs, episode_start=start, deterministic=True)
        start[:] = False
        commands.append(np.array(action).reshape(-1))
        obs = env.step(action)[0]
    env.close()
    return policy.actor, np.array(commands)


def _digest(arrays: list[np.ndarray]) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(str((a.dtype, a.shape)).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("agent", AGENTS)
def test_wrappers_feed_and_send_the_reference_bits(agent):
    pytest.importorskip("stable_baselines3")
    ref = np.load(REFERENCE)
    recorder, commands = _rollout(agent, ref[f"{agent}/actions"])
    assert len(recorder.observations) == len(ref[f"{agent}/actions"])
    assert _digest(recorder.observations) == str(ref[f"{agent}/observations_sha256"])
    assert commands.dtype == ref[f"{agent}/commands"].dtype
    np.testing.assert_array_equal(commands, ref[f"{agent}/commands"])


def main() -> None:
    out = {}
    for agent in AGENTS:
        recorder, commands = _rollout(agent, None)
        out[f"{agent}/actions"] = np.array(recorder.actions)
        out[f"{agent}/observations_sha256"] = np.array(_digest(recorder.observations))
        out[f"{agent}/commands"] = commands
        print(agent, len(recorder.actions), "decisions", flush=True)
    REFERENCE.parent.mkdir(exist_ok=True)
    np.savez_compressed(REFERENCE, **out)


if __name__ == "__main__":
    main()
