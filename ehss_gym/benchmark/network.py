"""A loaded policy network's deterministic action, computed in float64 in one fixed order of operations.

torch's float32 kernels are chosen by the CPU's instruction set and by the shape of the product (a batch of 128
observations is blocked differently from a batch of one), so the same zip scored on two machines, or in batches of
two sizes, gave actions that differed in their last bits, and in a closed loop those bits grow into different
episodes: between this project's two machines, one agent's IQM on a suite moved by up to 9 % (docs/benchmark.md).
Here each output of a layer is b_i + x_0 W_0i + x_1 W_1i + ..., summed left to right in float64 with every
product and every sum rounded on its own (numba contracts no multiply-add unless asked to, and reorders no sum),
so an action depends only on the weights and on its own observation, not on the CPU or the batch: a network
policy's episodes reproduce to the bit wherever the plant's own do.

The input is first rounded to float32, as SB3's `predict` rounds what the network saw in training; the float32
weights are exact in float64. The result differs from torch's float32 forward pass by float32 rounding (about
1e-7 relative), the size of the differences between CPUs that this removes.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

#: what a result file of a model's episodes records as its "network_forward" (ehss_gym.benchmark.evaluate): a
#: change to how this module computes an action must change it, so that no earlier episodes are reused
FORWARD = "float64-left-to-right-v1"

#: activation name (torch.nn class) -> code of `_activate`; 0 is the identity
ACTIVATIONS = {"ReLU": 1, "Tanh": 2, "ELU": 3, "LeakyReLU": 4, "GELU": 5, "SiLU": 6, "Sigmoid": 7, "Softplus": 8,
               "Mish": 9, "Hardtanh": 10}


@numba.njit(cache=True)
def _dense(x: np.ndarray, wt: np.ndarray, b: np.ndarray) -> np.ndarray:
    n, k = x.shape
    m = b.shape[0]
    out = np.empty((n, m))
    for r in range(n):
        for i in range(m):
            out[r, i] = b[i]
        # j outside, i inside: each output keeps its own left-to-right sum while the loop over outputs, whose
        # lanes are independent, may run in SIMD registers without changing a bit
        for j in range(k):
            xj = x[r, j]
            for i in range(m):
                out[r, i] += xj * wt[j, i]
    return out


@numba.njit(cache=True)
def _softplus(v: float, beta: float, threshold: float) -> float:
    # torch's Softplus: linear above the threshold, where log1p(exp) would only round to it
    return v if v * beta > threshold else math.log1p(math.exp(v * beta)) / beta


@numba.njit(cache=True)
def _activate(x: np.ndarray, code: int, p: float, q: float) -> None:
    flat = x.reshape(-1)
    for t in range(flat.size):
        v = flat[t]
        if code == 1:
            v = v if v > 0.0 else 0.0
        elif code == 2:
            v = math.tanh(v)
        elif code == 3:
            v = v if v > 0.0 else p * math.expm1(v)
        elif code == 4:
            v = v if v >= 0.0 else p * v
        elif code == 5:
            v = 0.5 * v * (1.0 + math.erf(v / math.sqrt(2.0)))
        elif code == 6:
            v = v / (1.0 + math.exp(-v))
        elif code == 7:
            v = 1.0 / (1.0 + math.exp(-v))
        elif code == 8:
            v = _softplus(v, p, q)
        elif code == 9:
            v = v * math.tanh(_softplus(v, 1.0, 20.0))
        elif code == 10:
            v = min(max(v, p), q)
        flat[t] = v


class NetworkError(ValueError):
    """A torch module this forward pass does not know how to compute."""


def _ops(module: Any) -> list[tuple[Any, ...]]:
    """The operations of a torch module, in order: ("dense", W^T, b) or ("act", code, p, q)."""
    import torch
    from stable_baselines3.common.torch_layers import FlattenExtractor

    nn = torch.nn
    if isinstance(module, nn.Sequential):
        return [op for child in module for op in _ops(child)]
    if isinstance(module, (nn.Flatten, nn.Identity, FlattenExtractor)):
        return []  # the observations are already flat vectors
    if isinstance(module, nn.Linear):
        w = module.weight.detach().to(torch.float64).numpy()
        b = (module.bias.detach().to(torch.float64).numpy() if module.bias is not None
             else np.zeros(w.shape[0]))
        return [("dense", np.ascontiguousarray(w.T), np.ascontiguousarray(b))]
    name = type(module).__name__
    if name not in ACTIVATIONS or type(module) is not getattr(nn, name):
        raise NetworkError(f"module {name} is not one of {list(ACTIVATIONS)}, Linear, Sequential or a flattening")
    if name == "GELU" and module.approximate != "none":
        raise NetworkError(f"GELU(approximate={module.approximate!r}) is not supported, only 'none'")
    params = {"ELU": ("alpha", None), "LeakyReLU": ("negative_slope", None), "Softplus": ("beta", "threshold"),
              "Hardtanh": ("min_val", "max_val")}.get(name, (None, None))
    p, q = (float(getattr(module, attr)) if attr else 0.0 for attr in params)
    return [("act", ACTIVATIONS[name], p, q)]


class Network:
    """The deterministic action of an SB3 policy (SAC, TD3, PPO, TQC) for a batch of observations.

    Attributes: `low`, `high` (the action bounds, float64), `squash` (whether the network's output in [-1, 1] is
    mapped onto the bounds, as SB3 does for squashed policies; otherwise the action is clipped to them).
    """

    def __init__(self, ops: list[tuple[Any, ...]], low: np.ndarray, high: np.ndarray, squash: bool) -> None:
        if not any(op[0] == "dense" for op in ops):
            raise NetworkError("a network needs at least one Linear layer")
        self.ops = ops
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)
        self.squash = squash

    @classmethod
    def from_sb3(cls, algo: str, policy: Any) -> Network:
        """The network of SB3 policy module `policy` of algorithm `algo` (its weights copied, frozen)."""
        if algo == "PPO":
            ops = [*_ops(policy.pi_features_extractor), *_ops(policy.mlp_extractor.policy_net),
                   *_ops(policy.action_net)]
            # a squashed PPO (gSDE with squash_output) takes its distribution's mode through tanh
            squash = bool(policy.squash_output)
            if squash:
                ops.append(("act", ACTIVATIONS["Tanh"], 0.0, 0.0))
        elif algo in ("SAC", "TQC"):
            actor = policy.actor
            ops = [*_ops(actor.features_extractor), *_ops(actor.latent_pi), *_ops(actor.mu),
                   ("act", ACTIVATIONS["Tanh"], 0.0, 0.0)]
            squash = True
        elif algo == "TD3":
            ops = [*_ops(policy.actor.features_extractor), *_ops(policy.actor.mu)]  # mu ends in its own Tanh
            squash = True
        else:
            raise NetworkError(f"algorithm {algo!r} is not one of PPO, SAC, TD3, TQC")
        space = policy.action_space
        return cls(ops, space.low, space.high, squash)

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        """Actions (N, n_act) float64 for observations (N, n_obs)."""
        x = np.ascontiguousarray(np.asarray(observations, dtype=np.float32), dtype=np.float64)
        for op in self.ops:
            if op[0] == "dense":
                x = _dense(x, op[1], op[2])
            else:
                _activate(x, op[1], op[2], op[3])
        if self.squash:
            return self.low + 0.5 * (x + 1.0) * (self.high - self.low)
        return np.clip(x, self.low, self.high)
