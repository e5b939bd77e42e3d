"""Controller IV of the article ("bp-pid"): a PID whose gains a 3-5-3 back-propagation network tunes online.

The classic BP-PID (e.g. Liu Jinkun's textbook form), batched over N envs:

- inputs (3): x_d / x_scale, x / x_scale, eps / error_scale, with eps = x_d - x = -e the tracking error in the
  sign convention of the textbook (u > 0 increases x);
- hidden layer (5): tanh, no biases; output layer (3): g(n) = (1 + tanh n) / 2 in (0, 1), no biases;
- gains K = center + span (2 O - 1) for (Kp [V/m], Ki [V/(m s)], Kd [V s/m]);
- incremental PID: u_k = u_{k-1} + Kp (eps_k - eps_{k-1}) + Ki Ts eps_k + Kd (eps_k - 2 eps_{k-1} + eps_{k-2}) / Ts,
  with u_{k-1} the previous command after saturation (so the integral cannot wind up);
- after computing u_k, one gradient step on J = 0.5 (eps_k / error_scale)^2 with learning rate `lr` and momentum
  `momentum`; the plant Jacobian dy/du is replaced by sign((y_k - y_{k-1}) (u_{k-1} - u_{k-2})) and the command
  is normalised by u_max, so that the step is dimensionless.

Scaling (why not gains in (0, 1)): the plant needs about 400 V/m of proportional gain (docs/model.md, "PI and
BP-PID"), so sigmoid outputs used directly as gains in V/m cannot control it. As a practitioner would, the network tunes
around a working PI: by default center = (410, 10, 0.05) and span = (10, 10, 0.05), i.e. Kp in (400, 420),
Ki in (0, 20) and Kd in (0, 0.1), a box inside the closed loop's stability region (kP = 410 V/m is already
close to the limit of about 425 V/m at Ps = 7.43 MPa and 1 kHz). With these defaults the weights barely move
within an episode: the gradient is proportional to eps_k times the one-sample change of the error, both
small at 1 kHz, so controller IV behaves as the PID at the box centre, close to controller III: the largest
relative difference of an index is 0.7 % on the article's normal case and 6 % on the fast one (measured in
tests/test_baselines.py; the article lists IV within 0.1 % of III). The initial weights are uniform in
[-init_scale, init_scale] from `seed`, identical for every env of the batch.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .base import BatchPolicy, Signals, as_vector, check_gain


class BPPID(BatchPolicy):
    """Controller IV: BP-neural-network PID (module docstring).

    Args:
        obs_index, sensors, dt, u_max, num_envs: see `baselines.base.BatchPolicy`.
        lr: learning rate eta (0.28).
        momentum: momentum ("inertia") coefficient (0.3).
        center: gains (Kp [V/m], Ki [V/(m s)], Kd [V s/m]) at network output 0.5.
        span: half-width of each gain's range around `center` (same units), >= 0.
        x_scale: normalisation of the position inputs [m] (0.01, the article's amplitude).
        error_scale: normalisation of the error input and of the loss [m] (1e-3).
        init_scale: half-width of the uniform initial weights (0.5).
        seed: seed of the initial weights.

    Attributes:
        gains: (N, 3) gains (Kp, Ki, Kd) of the last call.
    """

    name = "bp-pid"
    n_hidden = 5

    def __init__(self, obs_index: dict[str, int], sensors: str, dt: float, u_max: float, num_envs: int = 1, *,
                 lr: float = 0.28, momentum: float = 0.3, center: Sequence[float] = (410.0, 10.0, 0.05),
                 span: Sequence[float] = (10.0, 10.0, 0.05), x_scale: float = 0.01, error_scale: float = 1e-3,
                 init_scale: float = 0.5, seed: int = 0) -> None:
        super().__init__(obs_index, sensors, dt, u_max, num_envs)
        self.lr, self.momentum = check_gain(lr, "lr"), check_gain(momentum, "momentum")
        if self.momentum >= 1.0:
            raise ValueError(f"momentum must be < 1, got {momentum!r}")
        self.center = as_vector(center, 3, "center")
        self.span = as_vector(span, 3, "span")
        if np.any(self.span < 0):
            raise ValueError(f"span must be >= 0, got {span!r}")
        self.x_scale = check_gain(x_scale, "x_scale", positive=True)
        self.error_scale = check_gain(error_scale, "error_scale", positive=True)
        self.init_scale = check_gain(init_scale, "init_scale")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed must be an integer, got {seed!r}")
        rng = np.random.default_rng(int(seed))
        self._w_hidden0 = rng.uniform(-self.init_scale, self.init_scale, (self.n_hidden, 3))
        self._w_out0 = rng.uniform(-self.init_scale, self.init_scale, (3, self.n_hidden))
        n = self.num_envs
        self.w_hidden = np.tile(self._w_hidden0, (n, 1, 1))
        self.w_out = np.tile(self._w_out0, (n, 1, 1))
        self._dw_hidden = np.zeros_like(self.w_hidden)
        self._dw_out = np.zeros_like(self.w_out)
        self._eps = np.zeros((n, 3))  # eps_k, eps_{k-1}, eps_{k-2} (shifted at each call)
        self._u = np.zeros((n, 2))  # u_{k-1}, u_{k-2} after saturation
        self._y_prev = np.zeros(n)
        self.gains = np.tile(self.center, (n, 1))

    def _start(self, mask: np.ndarray, s: Signals) -> None:
        self.w_hidden[mask] = self._w_hidden0
        self.w_out[mask] = self._w_out0
        self._dw_hidden[mask] = 0.0
        self._dw_out[mask] = 0.0
        self._eps[mask] = 0.0
        self._u[mask] = 0.0
        self._y_prev[mask] = s.x[mask]

    def _actions(self, obs: np.ndarray, start: np.ndarray) -> np.ndarray:
        s = self._signals(obs)
        eps = -s.e
        self._eps = np.stack([eps, self._eps[:, 0], self._eps[:, 1]], axis=1)
        e0, e1, e2 = self._eps[:, 0], self._eps[:, 1], self._eps[:, 2]
        inputs = np.stack([s.xd[0] / self.x_scale, s.x / self.x_scale, eps / self.error_scale], axis=1)
        # elementwise sums rather than matmul, so that every env's arithmetic is independent of the batch size
        net_h = (self.w_hidden * inputs[:, None, :]).sum(axis=2)
        hidden = np.tanh(net_h)
        net_o = (self.w_out * hidden[:, None, :]).sum(axis=2)
        out = 0.5 * (1.0 + np.tanh(net_o))
        self.gains = self.center + self.span * (2.0 * out - 1.0)
        # partial derivatives of the increment with respect to (Kp, Ki, Kd)
        du_dk = np.stack([e0 - e1, self.dt * e0, (e0 - 2.0 * e1 + e2) / self.dt], axis=1)
        u = self._u[:, 0] + (self.gains * du_dk).sum(axis=1)
        u_applied = np.clip(u, -self.u_max, self.u_max)

        jac_sign = np.sign(s.x - self._y_prev) * np.sign(self._u[:, 0] - self._u[:, 1])
        d_out = ((eps / self.error_scale) * jac_sign)[:, None] * (2.0 * self.span * du_dk / self.u_max) \
            * (2.0 * out * (1.0 - out))
        d_hidden = (1.0 - hidden**2) * (self.w_out * d_out[:, :, None]).sum(axis=1)
        learn = (~start)[:, None, None]
        dw_out = np.where(learn, self.lr * d_out[:, :, None] * hidden[:, None, :] + self.momentum * self._dw_out, 0.0)
        dw_hidden = np.where(learn, self.lr * d_hidden[:, :, None] * inputs[:, None, :]
                             + self.momentum * self._dw_hidden, 0.0)
        self.w_out = self.w_out + dw_out
        self.w_hidden = self.w_hidden + dw_hidden
        self._dw_out, self._dw_hidden = dw_out, dw_hidden
        self._u = np.stack([u_applied, self._u[:, 0]], axis=1)
        self._y_prev = s.x
        return self._to_actions(u)
