"""A loaded policy network's deterministic action, computed in float64 in one fixed order of operations.

torch's float32 kernels are chosen by the CPU's instruction set and by the shape of the product (a batch of 128
observations is blocked differently from a batch of one), so the same zip scored on two machines, or in batches of
two sizes, gave actions that differed in their last bits, and in a closed loop those bits grow into different
episodes: between this project's two machines, one agent's IQM on a suite moved by up to 9 % (docs/benchmark.md).
Here each output of a layer is b_i + x_0 W_0i + x_1 W_1i + ..., summed left to right in float64 with every
product and every sum rounded on its own (numba contracts no multiply-add unless asked to, and reorders no sum),
so an action depends only on the weights and on its own observation, not on the CPU or the batch: a network
policy's episodes reproduce to the bit wherever the plant's own do.

tanh and exp are this module's own (`_tanh`, `_exp`), made of +, -, *, /, comparisons and exact scalings by powers
of two, so that they give the same bits wherever IEEE doubles do, where libm's differ between C libraries: exp is
within 1 ulp of glibc's, tanh within 1 ulp of the true value (glibc's is up to 2 ulp off in 0.1 < |x| < 1). The
whole pass is one compiled call (`_forward`), whose loops the compiler turns into SIMD code without changing a
bit: the lanes are independent outputs of one sum order, or independent elements.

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
#: change to how this module computes an action must change it, so that no earlier episodes are reused. v1 took
#: tanh and exp from libm; v2 computes them itself (`_tanh`, `_exp`), so its actions differ from v1's in last bits
FORWARD = "float64-left-to-right-v2"

#: activation name (torch.nn class) -> code of `_activate`; 0 is the identity
ACTIVATIONS = {"ReLU": 1, "Tanh": 2, "ELU": 3, "LeakyReLU": 4, "GELU": 5, "SiLU": 6, "Sigmoid": 7, "Softplus": 8,
               "Mish": 9, "Hardtanh": 10}
#: `_forward`'s code of a Linear layer, beside the activations'
_DENSE = -1

# exp's range reduction x = k ln2 + r (Cody-Waite; FreeBSD's e_exp.c): LN2_HI has 32 significant bits, so k * LN2_HI
# is exact for the |k| <= 1076 that occur, and x - k * LN2_HI too; LN2_LO carries the rest of ln 2
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e+00
# adding and subtracting 1.5 * 2^52 rounds a float of magnitude < 2^51 to the nearest integer
_ROUND = 6755399441055744.0
# e_exp.c's coefficients of R(r^2) ~ r (e^r + 1) / (e^r - 1), minimax on [0, 0.347^2]
_P1 = 1.66666666666666019037e-01
_P2 = -2.77777777770155933842e-03
_P3 = 6.61375632143793436117e-05
_P4 = -1.65339022054652515390e-06
_P5 = 4.13813679705723846039e-08
# beyond these exp(x) rounds to inf or to 0, and the scaling by 2^k stays within its exact range
_EXP_MAX = 710.0
_EXP_MIN = -746.0
# Cephes' tanh.c: tanh(x) = x + x^3 P(x^2) / Q(x^2) for |x| < 0.625, where 1 - 2 / (e^2|x| + 1) would lose bits
_TANH_SMALL = 0.625
_TP0, _TP1, _TP2 = -1.61468768441708447952e3, -9.92877231001918586564e1, -9.64399179425052238628e-1
_TQ0, _TQ1, _TQ2 = 4.84406305325125486048e3, 2.23548839060100448583e3, 1.12811678491632931402e2
# tanh(x) rounds to +-1 for |x| >= 19.1
_TANH_ONE = 20.0

# error_model="numpy" throughout: a float division by zero gives inf instead of raising, whose check would keep the
# loops from SIMD; inline="always": a call per element would too


@numba.njit(cache=True, error_model="numpy", inline="always")
def _pow2(k: int) -> float:
    """2^k for -1022 <= k <= 1023, built from its bits."""
    return np.int64((k + 1023) << 52).view(np.float64)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _exp_parts(x: float) -> tuple[float, float, int]:
    """(y, y_lo, k) with e^x = (y + y_lo) 2^k, y_lo what rounding y = 1 + p dropped, for finite x in
    [_EXP_MIN, _EXP_MAX] (e_exp.c's scheme, without branches so that a loop of it is SIMD)."""
    shifted = x * _INV_LN2 + _ROUND
    kf = shifted - _ROUND
    hi = x - kf * _LN2_HI
    lo = kf * _LN2_LO
    r = hi - lo
    rr = r * r
    c = r - rr * (_P1 + rr * (_P2 + rr * (_P3 + rr * (_P4 + rr * _P5))))
    p = (r * c / (2.0 - c) - lo) + hi
    y = 1.0 + p
    # k is in the low bits of `shifted`: read there, where a float-to-integer conversion has no SIMD form on AVX2
    k = np.float64(shifted).view(np.int64) - np.float64(_ROUND).view(np.int64)
    return y, p - (y - 1.0), k


@numba.njit(cache=True, error_model="numpy", inline="always")
def _exp_reduced(x: float) -> float:
    """e^x for finite x in [_EXP_MIN, _EXP_MAX]."""
    y, _, k = _exp_parts(x)
    # y 2^k in two exact steps: 2^k alone leaves the range of normal doubles at both ends of exp's, and the
    # second product rounds once, into the subnormals or to inf
    k1 = k >> 1
    return y * _pow2(k1) * _pow2(k - k1)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _exp(x: float) -> float:
    """e^x in plain float64 arithmetic: within 1 ulp of libm's, and the same bits on every CPU."""
    inside = _EXP_MAX if x > _EXP_MAX else (_EXP_MIN if x < _EXP_MIN else x)
    e = _exp_reduced(inside if x == x else 0.0)
    return e if x == x else x


@numba.njit(cache=True, error_model="numpy", inline="always")
def _tanh(x: float) -> float:
    """tanh(x) in plain float64 arithmetic, the same bits on every CPU: within 1 ulp of the true value, and so of
    glibc's beyond 0.1 < |x| < 1, where glibc's own is up to 2 ulp off. Both branches are computed and one selected,
    so that a loop of it is SIMD."""
    a = min(abs(x), _TANH_ONE)
    a = a if x == x else 0.0
    s = a * a
    small = a + a * s * ((_TP0 + s * (_TP1 + s * _TP2)) / (_TQ0 + s * (_TQ1 + s * (_TQ2 + s))))
    # large = 1 - 2 / (e^2a + 1), with what rounding e^2a, its sum and the difference drop carried along (the
    # sums' errors are exact: Fast2Sum), where they would cost up to 1.3 ulp at |x| = 0.625
    y, y_lo, k = _exp_parts(2.0 * a)
    scale = _pow2(k)
    e = y * scale
    d = e + 1.0
    d_lo = (1.0 - (d - e)) + y_lo * scale
    z = 2.0 / d
    one_minus_z = 1.0 - z
    large = one_minus_z + (((1.0 - one_minus_z) - z) + z * z * 0.5 * d_lo)
    t = math.copysign(small if a < _TANH_SMALL else large, x)
    return t if x == x else x


@numba.njit(cache=True, error_model="numpy", inline="always")
def _softplus(v: float, beta: float, threshold: float) -> float:
    # torch's Softplus: linear above the threshold, where log1p(exp) would only round to it
    return v if v * beta > threshold else math.log1p(math.exp(v * beta)) / beta


@numba.njit(cache=True, error_model="numpy")
def _activate(flat: np.ndarray, code: int, p: float, q: float) -> None:
    """Activation `code` (of `ACTIVATIONS`, with parameters p, q) of each element of 1-d `flat`, in place. Tanh,
    Sigmoid, SiLU and Mish's tanh are `_tanh` and `_exp`; ELU, GELU, Softplus and Mish's softplus take expm1, erf,
    exp and log1p from libm. One loop per activation, so that each is SIMD."""
    n = flat.size
    if code == 1:
        for t in range(n):
            flat[t] = flat[t] if flat[t] > 0.0 else 0.0
    elif code == 2:
        for t in range(n):
            flat[t] = _tanh(flat[t])
    elif code == 3:
        for t in range(n):
            flat[t] = flat[t] if flat[t] > 0.0 else p * math.expm1(flat[t])
    elif code == 4:
        for t in range(n):
            flat[t] = flat[t] if flat[t] >= 0.0 else p * flat[t]
    elif code == 5:
        for t in range(n):
            flat[t] = 0.5 * flat[t] * (1.0 + math.erf(flat[t] / math.sqrt(2.0)))
    elif code == 6:
        for t in range(n):
            flat[t] = flat[t] / (1.0 + _exp(-flat[t]))
    elif code == 7:
        for t in range(n):
            flat[t] = 1.0 / (1.0 + _exp(-flat[t]))
    elif code == 8:
        for t in range(n):
            flat[t] = _softplus(flat[t], p, q)
    elif code == 9:
        for t in range(n):
            flat[t] = flat[t] * _tanh(_softplus(flat[t], 1.0, 20.0))
    elif code == 10:
        for t in range(n):
            flat[t] = min(max(flat[t], p), q)


@numba.njit(cache=True, error_model="numpy")
def _dense(x: np.ndarray, y: np.ndarray, weights: np.ndarray, w0: int, b0: int, n: int, k: int, m: int) -> None:
    """y[:n m] = the Linear layer of W^T (k, m) at weights[w0:] and b (m) at weights[b0:] of x[:n k], row-major."""
    # the sums run in fresh arrays, which the compiler knows alias neither x nor the weights, indexed by loop
    # counters, which it knows are >= 0 (other indices get a wraparound select): only then is the inner loop SIMD
    wt = weights[w0:w0 + k * m].reshape(k, m)
    b = weights[b0:b0 + m]
    xs = x[:n * k].reshape(n, k)
    ys = y[:n * m].reshape(n, m)
    out0 = np.empty(m)
    out1 = np.empty(m)
    # two rows at a time share each load of the weights and, in a narrow layer, run two chains of sums at once
    for r0 in range(0, n, 2):
        r1 = min(r0 + 1, n - 1)  # an odd last row makes a pair with itself
        for i in range(m):
            out0[i] = b[i]
            out1[i] = b[i]
        # j outside, i inside: each output keeps its own left-to-right sum while the loop over outputs, whose
        # lanes are independent, runs in SIMD registers without changing a bit
        for j in range(k):
            x0 = xs[r0, j]
            x1 = xs[r1, j]
            for i in range(m):
                w = wt[j, i]
                out0[i] += x0 * w
                out1[i] += x1 * w
        for i in range(m):
            ys[r0, i] = out0[i]
            ys[r1, i] = out1[i]


@numba.njit(cache=True, error_model="numpy")
def _forward(obs: np.ndarray, layers: np.ndarray, weights: np.ndarray, params: np.ndarray, bounds: np.ndarray,
             squash: bool) -> np.ndarray:
    """The actions of float32 observations (N, n_obs) through `Network`'s packed layers (see its __init__)."""
    n = obs.shape[0]
    width = max(obs.shape[1], layers[:, 4].max())
    x = np.empty(n * width)
    y = np.empty(n * width)
    k = obs.shape[1]
    for r in range(n):
        for j in range(k):
            x[r * k + j] = obs[r, j]
    for op in range(layers.shape[0]):
        code = layers[op, 0]
        if code != _DENSE:
            _activate(x[:n * k], code, params[op, 0], params[op, 1])
            continue
        m = layers[op, 4]
        _dense(x, y, weights, layers[op, 1], layers[op, 2], n, k, m)
        x, y, k = y, x, m
    actions = np.empty((n, k))
    low, high = bounds[0], bounds[1]
    for r in range(n):
        for i in range(k):
            v = x[r * k + i]
            if squash:
                actions[r, i] = low[i] + 0.5 * (v + 1.0) * (high[i] - low[i])
            else:
                actions[r, i] = low[i] if v < low[i] else (high[i] if v > high[i] else v)
    return actions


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
        # packed once for `_forward`: a row of `_layers` per op, (code, offset of W^T, offset of b, k, m) for a
        # Linear layer (W^T (k, m) row-major, then b, in `_weights`), (code, 0, 0, 0, 0) with (p, q) in `_params`
        # for an activation
        layers, params, chunks, offset = [], [], [], 0
        for op in ops:
            if op[0] == "dense":
                wt, b = op[1], op[2]
                layers.append((_DENSE, offset, offset + wt.size, *wt.shape))
                params.append((0.0, 0.0))
                chunks += [wt.ravel(), b]
                offset += wt.size + b.size
            else:
                layers.append((op[1], 0, 0, 0, 0))
                params.append((op[2], op[3]))
        self._layers = np.array(layers, dtype=np.int64)
        self._params = np.array(params, dtype=np.float64)
        self._weights = np.concatenate(chunks)
        self._bounds = np.ascontiguousarray(np.broadcast_arrays(self.low, self.high), dtype=np.float64)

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
        obs = np.ascontiguousarray(observations, dtype=np.float32)
        return _forward(obs, self._layers, self._weights, self._params, self._bounds, self.squash)
