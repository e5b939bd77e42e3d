"""The loaded network's forward pass: float64 in one fixed order, independent of the batch, each activation as
torch defines it, and SB3's deterministic action for each algorithm."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO, SAC

import ehss_gym  # noqa: F401  (registers the env ids)
from ehss_gym.benchmark.network import ACTIVATIONS, Network, NetworkError, _activate, _ops
from ehss_gym.benchmark.submissions import SubmittedPolicy

ENV_ID = "ehss_gym/EHSS-Paper-Normal-v0"


def _mlp(sizes: list[int], activation: type[torch.nn.Module], seed: int = 0) -> torch.nn.Sequential:
    torch.manual_seed(seed)
    layers: list[torch.nn.Module] = []
    for i, (k, m) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(torch.nn.Linear(k, m))
        if i < len(sizes) - 2:
            layers.append(activation())
    return torch.nn.Sequential(*layers)


def _left_to_right(x: np.ndarray, mlp: torch.nn.Sequential) -> list[float]:
    """One observation through `mlp` in plain Python floats (IEEE doubles, no fused multiply-add), each output
    b_i + x_0 W_i0 + x_1 W_i1 + ... summed left to right: the order the forward pass promises."""
    v = [float(np.float32(a)) for a in x]
    for layer in mlp:
        if isinstance(layer, torch.nn.Linear):
            w, b = layer.weight.detach().double().tolist(), layer.bias.detach().double().tolist()
            out = []
            for i in range(len(b)):
                s = b[i]
                for j in range(len(v)):
                    s = s + v[j] * w[i][j]
                out.append(s)
            v = out
        else:
            v = [math.tanh(a) for a in v]
    return v


def test_forward_pass_sums_left_to_right_in_float64() -> None:
    mlp = _mlp([7, 16, 16, 2], torch.nn.Tanh)
    net = Network(_ops(mlp), low=-np.full(2, np.inf), high=np.full(2, np.inf), squash=False)
    x = np.random.default_rng(0).normal(size=(5, 7)) * 3.0
    got = net(x)
    assert got.dtype == np.float64
    for row, obs in zip(got, x, strict=True):
        assert row.tolist() == _left_to_right(obs, mlp)  # to the bit
    # torch in float32 differs from it by float32 rounding only
    expected = mlp(torch.as_tensor(x, dtype=torch.float32)).detach().numpy()
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-5)
    assert not np.array_equal(got, expected.astype(np.float64))


def test_a_row_does_not_depend_on_its_batch() -> None:
    net = Network(_ops(_mlp([7, 64, 64, 1], torch.nn.Tanh)), low=-np.ones(1), high=np.ones(1), squash=False)
    x = np.random.default_rng(1).normal(size=(300, 7))
    whole = net(x)
    assert np.array_equal(np.concatenate([net(x[i:i + 1]) for i in range(300)]), whole)
    assert np.array_equal(net(x[17:200]), whole[17:200])
    assert np.all(np.abs(whole) <= 1.0)  # clipped to the bounds without squashing


WITH_PARAMETERS = [torch.nn.ELU(alpha=0.5), torch.nn.LeakyReLU(0.2), torch.nn.Softplus(beta=2.0, threshold=5.0)]


@pytest.mark.parametrize("module", [getattr(torch.nn, n)() for n in ACTIVATIONS if n != "Hardtanh"] + WITH_PARAMETERS,
                         ids=repr)
def test_activations_are_torch_s(module: torch.nn.Module) -> None:
    v = np.concatenate([np.linspace(-30.0, 30.0, 601), [-1e-3, 0.0, 1e-3, 19.99, 20.01]])
    (op,) = _ops(module)
    got = v.copy()
    _activate(got, op[1], op[2], op[3])
    expected = module(torch.as_tensor(v, dtype=torch.float64)).numpy()
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-300)


def test_hardtanh_and_unknown_modules() -> None:
    (op,) = _ops(torch.nn.Hardtanh(-0.5, 2.0))
    v = np.array([-3.0, -0.5, 0.1, 2.5])
    _activate(v, op[1], op[2], op[3])
    assert v.tolist() == [-0.5, -0.5, 0.1, 2.0]
    with pytest.raises(NetworkError, match="Conv1d is not one of"):
        _ops(torch.nn.Sequential(torch.nn.Conv1d(1, 1, 1)))
    with pytest.raises(NetworkError, match="approximate='tanh'"):
        _ops(torch.nn.GELU(approximate="tanh"))
    with pytest.raises(NetworkError, match="at least one Linear"):
        Network(_ops(torch.nn.Tanh()), np.zeros(1), np.ones(1), squash=False)


@pytest.mark.parametrize("case", ["ppo", "ppo-gsde-squashed", "sac-gsde-clip-mean"])
def test_deterministic_action_as_sb3(case: str) -> None:
    env = gym.make(ENV_ID)
    if case.startswith("ppo"):
        kwargs = {"net_arch": [16, 8]}
        if case == "ppo-gsde-squashed":
            kwargs.update(squash_output=True)
        model = PPO("MlpPolicy", env, use_sde=case != "ppo", seed=0, device="cpu", n_steps=32, batch_size=16,
                    n_epochs=1, policy_kwargs=kwargs).learn(32)
        algo = "PPO"
    else:
        model = SAC("MlpPolicy", env, use_sde=True, seed=0, device="cpu", learning_starts=16, batch_size=16,
                    buffer_size=1000, policy_kwargs={"net_arch": [16], "clip_mean": 0.5}).learn(48)
        algo = "SAC"
    # a fresh head's outputs are near 0, where tanh or a clip would go unnoticed: widen them to order 1
    head = model.policy.action_net if algo == "PPO" else model.policy.actor.mu[0]
    with torch.no_grad():
        head.weight.mul_(100.0)
    net = Network.from_sb3(algo, model.policy)
    obs = np.random.default_rng(2).normal(size=(32,) + env.observation_space.shape).astype(np.float32) * 3.0
    expected, _ = model.predict(obs, deterministic=True)
    got = net(obs)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-6)
    assert np.ptp(got) > 0.5
    policy = SubmittedPolicy(algo, model.policy, {}, network=net)
    assert policy.predict(obs)[0].dtype == expected.dtype
    with pytest.raises(ValueError, match="deterministic=False"):
        policy.predict(obs, deterministic=False)


@pytest.mark.parametrize("algo", ["PPO", "SAC"])
def test_actions_mapped_onto_bounds_other_than_one(algo: str) -> None:
    """Pendulum's torque is in [-2, 2]: SAC's tanh output is mapped onto the bounds, PPO's mean is clipped to
    them, as SB3 does (on the EHSS envs' [-1, 1] both are the identity)."""
    env = gym.make("Pendulum-v1")
    if algo == "PPO":
        model = PPO("MlpPolicy", env, seed=0, device="cpu", n_steps=32, batch_size=16, n_epochs=1,
                    policy_kwargs={"net_arch": [16]}).learn(32)
        head, widen = model.policy.action_net, 300.0  # its init gain is 0.01: means beyond the bounds
    else:
        model = SAC("MlpPolicy", env, seed=0, device="cpu", learning_starts=16, batch_size=16, buffer_size=1000,
                    policy_kwargs={"net_arch": [16]}).learn(48)
        head, widen = model.policy.actor.mu, 30.0  # tanh's input of order 1, where it is not saturated
    with torch.no_grad():
        head.weight.mul_(widen)
    obs = np.random.default_rng(3).normal(size=(64, 3)).astype(np.float32)
    expected, _ = model.predict(obs, deterministic=True)
    got = Network.from_sb3(algo, model.policy)(obs)
    np.testing.assert_allclose(got, expected, rtol=0, atol=2e-6)
    assert np.abs(got).max() > 1.2 and np.abs(got).max() <= 2.0  # beyond [-1, 1], inside the bounds
    if algo == "PPO":
        assert np.any(np.abs(got) == 2.0)  # some means beyond the bounds, clipped
