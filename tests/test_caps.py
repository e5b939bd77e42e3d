"""CAPS (agents.sb3.caps): with zero weights CapsSAC trains exactly as SB3's SAC; its terms are the distances they
claim to be and change the actor's update (only the actor's)."""

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC

from agents.sb3.caps import CapsSAC, caps_terms
from agents.tasks.residual import ResidualEnv

TASK = "ehss_gym/EHSS-Paper-Normal-v0"


def _model(cls, learning_starts=0, **caps):
    env = ResidualEnv(task=TASK, residual={"decision_rate": 250}, duration=0.2)
    model = cls("MlpPolicy", env, seed=0, device="cpu", batch_size=32, learning_starts=learning_starts,
                policy_kwargs={"net_arch": [16]}, **caps)
    model.learn(64)  # fills the buffer and sets up the logger; SB3 trains on the way after learning_starts
    return model


def _step(model, seed=1):
    th.manual_seed(seed)
    np.random.seed(seed)
    model.train(gradient_steps=2, batch_size=32)
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def test_zero_weights_train_as_sac_bit_for_bit():
    sac, caps = _model(SAC), _model(CapsSAC, lambda_t=0.0, lambda_s=0.0)
    ours, theirs = _step(caps), _step(sac)
    assert ours.keys() == theirs.keys()
    for key in ours:
        assert th.equal(ours[key], theirs[key]), key


def test_caps_terms_are_the_action_distances():
    model = _model(CapsSAC)
    obs = th.randn(8, model.observation_space.shape[0])
    nxt = obs + 0.5
    th.manual_seed(3)
    temporal, spatial = caps_terms(model.actor, obs, nxt, 0.1)
    pi = model.actor(obs, deterministic=True)
    assert temporal.item() == pytest.approx((pi - model.actor(nxt, deterministic=True)).abs().mean().item())
    th.manual_seed(3)
    perturbed = obs + 0.1 * th.randn_like(obs)
    assert spatial.item() == pytest.approx((pi - model.actor(perturbed, deterministic=True)).abs().mean().item())
    assert temporal.item() > 0 and spatial.item() > 0


@pytest.mark.parametrize("weights", [{"lambda_t": 1.0}, {"lambda_s": 1.0}])
def test_each_term_changes_the_actor_update_only(weights):
    # no update before: the same weights, optimizer states and buffer, so that one step shows what the terms do
    plain, smooth = _model(CapsSAC, 100), _model(CapsSAC, 100, **weights, caps_sigma=0.5)
    with th.no_grad():  # a non-zero actor output (agents.train zeroes it; CAPS then starts at zero gradient)
        for model in (plain, smooth):
            model.actor.mu.weight.fill_(0.1)
    before = {k: v.clone() for k, v in plain.policy.state_dict().items()}
    th.manual_seed(1)
    np.random.seed(1)
    plain.train(gradient_steps=1, batch_size=32)
    th.manual_seed(1)
    np.random.seed(1)
    smooth.train(gradient_steps=1, batch_size=32)
    a, b = plain.policy.state_dict(), smooth.policy.state_dict()
    assert any(not th.equal(a[k], before[k]) for k in a if k.startswith("actor."))
    assert any(not th.equal(a[k], b[k]) for k in a if k.startswith("actor."))
    # the critic's update precedes the actor's within a step: untouched by the actor's loss
    assert all(th.equal(a[k], b[k]) for k in a if k.startswith("critic."))


def test_bad_weights_are_rejected():
    with pytest.raises(ValueError, match="lambda_t"):
        CapsSAC("MlpPolicy", ResidualEnv(task=TASK, residual={"decision_rate": 250}, duration=0.2), lambda_t=-1.0)
