"""The loaded network's forward pass: float64 in one fixed order, independent of the batch, each activation as
torch defines it, tanh and exp of its own within an ulp of libm's and the same bits compiled or not, and SB3's
deterministic action for each algorithm."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import gymnasium as gym
import numba
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO, SAC

import ehss_gym  # noqa: F401  (registers the env ids)
from ehss_gym.benchmark.evaluate import _read_done
from ehss_gym.benchmark.network import ACTIVATIONS, FORWARD, Network, NetworkError, _activate, _exp, _ops, _tanh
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
    b_i + x_0 W_i0 + x_1 W_i1 + ... summed left to right, tanh the module's own run by Python: the order and the
    arithmetic the forward pass promises."""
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
            v = [float(_tanh.py_func(a)) for a in v]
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


def test_forward_pass_is_one_compiled_call_of_every_layer() -> None:
    """Several layers of different widths, including a final one of width 1, and a squashed output: each row is
    the plain-Python pass mapped onto the bounds."""
    mlp = _mlp([3, 40, 5, 9, 1], torch.nn.Tanh, seed=4)
    low, high = np.array([-2.0]), np.array([0.5])
    net = Network(_ops(mlp), low=low, high=high, squash=True)
    x = np.random.default_rng(5).normal(size=(33, 3))
    for row, obs in zip(net(x), x, strict=True):
        (v,) = _left_to_right(obs, mlp)
        assert row.tolist() == [-2.0 + 0.5 * (v + 1.0) * 2.5]


def test_a_row_does_not_depend_on_its_batch() -> None:
    net = Network(_ops(_mlp([7, 64, 64, 1], torch.nn.Tanh)), low=-np.ones(1), high=np.ones(1), squash=False)
    x = np.random.default_rng(1).normal(size=(300, 7))
    whole = net(x)
    assert np.array_equal(np.concatenate([net(x[i:i + 1]) for i in range(300)]), whole)
    assert np.array_equal(net(x[17:200]), whole[17:200])
    assert np.all(np.abs(whole) <= 1.0)  # clipped to the bounds without squashing


def _ordered(v: np.ndarray) -> np.ndarray:
    """float64 bits as integers in the order of the floats, so that a difference counts the doubles between."""
    bits = v.view(np.int64)
    return np.where(bits < 0, np.int64(-2**63) - bits, bits)


def _ulps(got: np.ndarray, expected: np.ndarray) -> np.ndarray:
    both_nan = np.isnan(got) & np.isnan(expected)
    return np.where(both_nan, 0, np.abs(_ordered(got) - _ordered(expected)))


def _libm(f, v: float) -> float:
    try:
        return f(v)
    except OverflowError:
        return math.inf


def _compiled_tanh(v: np.ndarray) -> np.ndarray:
    """The forward pass's own loop of tanh."""
    out = v.copy()
    _activate(out, ACTIVATIONS["Tanh"], 0.0, 0.0)
    return out


@numba.njit(error_model="numpy")
def _compiled_exp(v: np.ndarray) -> np.ndarray:
    out = np.empty_like(v)
    for t in range(v.size):
        out[t] = _exp(v[t])
    return out


def _samples(seed: int, *uniform: tuple[float, float]) -> np.ndarray:
    """Both signs of every magnitude from the subnormals to 1e3, uniform samples over `uniform`, and the specials."""
    rng = np.random.default_rng(seed)
    magnitudes = 10.0 ** rng.uniform(-323.5, 3.0, 200_000)
    spans = [rng.uniform(lo, hi, 100_000) for lo, hi in uniform]
    special = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, -1e-310, math.inf, -math.inf, math.nan]
    return np.concatenate([magnitudes * rng.choice([-1.0, 1.0], magnitudes.size), *spans, special])


def test_exp_is_within_1_ulp_of_libm() -> None:
    # up to the overflow at 709.78 and down through the subnormals to 0 at -745.13
    v = _samples(6, (-746.0, 710.0), (-1.0, 1.0), (709.7, 709.8), (-745.2, -708.0))
    got = _compiled_exp(v)
    expected = np.array([_libm(math.exp, a) for a in v])
    assert _ulps(got, expected).max() <= 1
    assert (_ulps(got, expected) == 0).mean() > 0.9
    assert [_exp(a) for a in (0.0, -0.0, math.inf, -math.inf, 709.8, -745.2)] == [1.0, 1.0, math.inf, 0.0, math.inf,
                                                                                 0.0]
    assert math.isnan(_exp(math.nan)) and _exp(-745.1) == 5e-324


def test_tanh_is_within_1_ulp_of_the_true_value_and_2_of_glibc_s() -> None:
    """glibc's tanh is itself up to 2 ulp off in 0.1 < |x| < 1 (expm1(-2x) / (expm1(-2x) + 2)), this one below 1
    ulp everywhere: against glibc it is within 1 ulp beyond that range and within 2 inside it."""
    # the branch switch at 0.625 and where tanh rounds to +-1
    v = _samples(7, (-25.0, 25.0), (-1.0, 1.0), (0.62, 0.63), (-0.63, -0.62), (19.0, 19.2))
    got = _compiled_tanh(v)
    ulps = _ulps(got, np.array([math.tanh(a) for a in v]))
    inside = (np.abs(v) > 0.1) & (np.abs(v) < 1.0)
    assert ulps[~inside].max() <= 1 and ulps[inside].max() <= 2
    assert (ulps[~inside] == 0).mean() > 0.95
    signs = [math.copysign(1.0, _tanh(a)) for a in (0.0, -0.0, 5e-324, -5e-324)]
    assert signs == [1.0, -1.0, 1.0, -1.0] and _tanh(-5e-324) == -5e-324
    assert [_tanh(a) for a in (math.inf, -math.inf, 19.1, -20.0)] == [1.0, -1.0, 1.0, -1.0]
    assert math.isnan(_tanh(math.nan))
    mpmath = pytest.importorskip("mpmath")
    mpmath.mp.prec = 120
    rng = np.random.default_rng(8)
    near = np.concatenate([rng.uniform(0.0, 2.0, 3000), rng.uniform(0.6, 0.65, 1000), 10.0 ** rng.uniform(-8, 1, 1000)])
    for a, t in zip(near, _compiled_tanh(near), strict=True):
        assert abs((mpmath.mpf(t) - mpmath.tanh(mpmath.mpf(a))) / np.spacing(t)) < 1.0


def test_tanh_and_exp_are_the_arithmetic_s_not_the_compiler_s() -> None:
    """The forward pass's compiled loops (SIMD) give the same bits as Python running the same functions, float by
    float: the result is that of IEEE double arithmetic, the same on every CPU."""
    v = _samples(9, (-25.0, 25.0), (-746.0, 710.0))[::20]
    python = {"Tanh": [_tanh.py_func(a) for a in v], "Sigmoid": [1.0 / (1.0 + _exp.py_func(-a)) for a in v],
              "SiLU": [a / (1.0 + _exp.py_func(-a)) for a in v]}
    for name, expected in python.items():
        got = v.copy()
        _activate(got, ACTIVATIONS[name], 0.0, 0.0)
        assert np.array_equal(got, np.array(expected, dtype=np.float64), equal_nan=True), name
    assert np.array_equal(_compiled_exp(v), np.array([_exp.py_func(a) for a in v]), equal_nan=True)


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


def test_episodes_of_an_earlier_forward_pass_are_recomputed(tmp_path) -> None:
    """A result file whose episodes came from v1 (libm's tanh) is not read back: the evaluator recomputes it."""
    suite, path = SimpleNamespace(sha256="abc"), tmp_path / "result.json"
    for forward, expected in (("float64-left-to-right-v1", {}), (FORWARD, {0: {"index": 0}})):
        path.write_text(json.dumps({"suite": {"sha256": "abc"}, "policy_key": "zip", "network_forward": forward,
                                    "episodes": [{"index": 0}], "provenance": {"wall_s": 1.0}}))
        assert _read_done(path, suite, "zip", {"network_forward": FORWARD})[0] == expected
    assert FORWARD != "float64-left-to-right-v1"
