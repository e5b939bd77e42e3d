"""The article's 4th-order extended state observer (eq 18), batched over N envs.

Model (eq 17): x1' = x2, x2' = x3, x3' = theta1 u - theta2 x1 - theta3 x2 - theta4 x3 + x4, x4' = delta,
with x1 the position [m], x2 the velocity [m/s], x3 the acceleration [m/s^2] and x4 the lumped disturbance
Delta [m/s^3]. Observer, with the corrections of docs/model.md ("Corrections of the article": theta4_hat
multiplies x3 in the third line):

    x1h' = x2h + 4 w0 (x1 - x1h)
    x2h' = x3h + 6 w0^2 (x1 - x1h)
    x3h' = theta1h u - theta2h x1 - theta3h X2 - theta4h X3 + x4h + 4 w0^3 (x1 - x1h)
    x4h' = w0^4 (x1 - x1h)

where (X2, X3) are the measured (v, a) when `measured_rates` (sensors="full", eq 18 as printed) and the
estimates (x2h, x3h) otherwise (position-only measurement). Without model error, the estimation error has
the quadruple pole -w0 with measured rates; position-only, the model part -theta3h x2h - theta4h x3h moves
the poles: on the nominal plant (theta3 = 4.7e4 1/s^2 > w0^2) they are about -327, -100 +- 287j and -3.3 rad/s,
so the disturbance estimate converges with a time constant of about 0.3 s (measured in tests/test_baselines.py).

Discretisation: one `update` per control period Ts advances the observer from t_{k-1} to t_k by one classical RK4 step.
The command u is the voltage that was actually applied over that period (piecewise constant, so it enters exactly); the
measurements are known at both ends of the period and are interpolated linearly in between (a first-order hold), so the
estimate at t_k already uses the measurement of t_k. For this linear system the RK4 step is a linear map z+ = R z + G0
b0 + G1 b1 (R, G0, G1 polynomials of Ts A), which is what is evaluated, compiled (numba: one loop over envs, the
operations in the order numpy evaluated them before, so the same float64 rounding; tests/test_baselines_bits.py). A
depends on theta3_hat, theta4_hat in the position-only case, so an env's maps are recomputed when either has moved by
more than `refresh_rtol` (1e-6) relative since they were built (with the article's Gamma they move by about 1e-4 over a
whole run). `start` keeps the maps, so an env restarted inside a batch (a new episode) runs on the last episode's maps
while its theta_hat is within refresh_rtol of theirs: its episode can differ in the last bits from the same episode on a
fresh observer. (Rebuilding them at every start would remove that and change every committed training run that restarted
episodes.) With w0 = 100 rad/s and the model modes near 220 rad/s, h |lambda| <= 0.25 at Ts = 1 ms, where RK4's local
error is below 1e-5.

The bandwidth can differ per env and change during an episode (`set_omega0`, used by gain scheduling): the
estimate z is kept and only the envs' one-step maps are rebuilt, so the observer continues from its state with
the new error dynamics.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from ehss_gym.targets import NRT_OFF

from .base import check_gain

#: the article's observer bandwidth [rad/s] (section 6; `baselines.eso_arise.ARTICLE_GAINS`'s omega0)
ARTICLE_OMEGA0 = 100.0


class ExtendedStateObserver:
    """Batched ESO of eq 18 (see the module docstring).

    Args:
        omega0: observer bandwidth w0 [rad/s] (article: 100).
        dt: control period Ts [s] over which each `update` integrates.
        measured_rates: use measured velocity and acceleration in the model part (sensors="full").
        num_envs: batch size N.
        refresh_rtol: relative change of theta3_hat or theta4_hat (position-only case) after which an env's
            one-step maps are recomputed.

    Attributes:
        omega0: the bandwidth given at construction [rad/s]; `omega` holds each env's current one.
        z: (4, N) estimates of position [m], velocity [m/s], acceleration [m/s^2] and Delta [m/s^3], one row
            each (`xhat` is its (N, 4) transpose).
    """

    def __init__(self, omega0: float = ARTICLE_OMEGA0, dt: float = 1e-3, measured_rates: bool = False,
                 num_envs: int = 1, refresh_rtol: float = 1e-6) -> None:
        self.omega0 = check_gain(omega0, "omega0", positive=True)
        self.dt = check_gain(dt, "dt", positive=True)
        self.refresh_rtol = check_gain(refresh_rtol, "refresh_rtol")
        self.measured_rates = bool(measured_rates)
        self.num_envs = int(num_envs)
        n = self.num_envs
        self._gains = np.zeros((4, n))
        self._set_gains(np.ones(n, dtype=bool), np.full(n, self.omega0))
        self.z = np.zeros((4, n))
        # previous measurement (x, v, a) for the first-order hold
        self._prev = np.zeros((3, n))
        # one-step maps z+ = R z + G0 (m0, mod0) + G1 (dm, dmod), per env, and the (theta3, theta4) they are for
        self._R = np.zeros((4, 4, n))
        self._G0 = np.zeros((4, 2, n))
        self._G1 = np.zeros((4, 2, n))
        self._map_theta = np.full((2, n), np.nan)
        # the compiled refresh's matrices X, X^2, X^3, X^4, Q0, Q1, B
        self._work = np.zeros((7, 4, 4))
        if self.measured_rates:
            self._refresh(np.ones(n, dtype=bool), np.zeros(n), np.zeros(n))

    @property
    def omega(self) -> np.ndarray:
        """(N,) current bandwidth of each env [rad/s] (a copy)."""
        return self._gains[0] / 4.0

    def _set_gains(self, mask: np.ndarray, w: np.ndarray) -> None:
        w = w[mask]
        self._gains[:, mask] = np.stack([4.0 * w, 6.0 * w**2, 4.0 * w**3, w**4])

    def set_omega0(self, omega0: np.ndarray, mask: np.ndarray) -> None:
        """Give the envs in `mask` (bool (N,)) the bandwidths `omega0[mask]` [rad/s] (each finite and > 0),
        keeping their estimates: their one-step maps are rebuilt for the new observer gains."""
        omega0 = np.broadcast_to(np.asarray(omega0, dtype=np.float64), (self.num_envs,))
        mask = np.asarray(mask, dtype=bool).reshape(self.num_envs)
        bad = mask & ~(np.isfinite(omega0) & (omega0 > 0))
        if bad.any():
            raise ValueError(f"omega0 must be finite and > 0 [rad/s], got {omega0[bad]!r}")
        if not mask.any():
            return
        self._set_gains(mask, omega0)
        th = self._map_theta
        if self.measured_rates:
            self._refresh(mask, th[0], th[1])
        else:
            # rebuilt at the next update, for the theta_hat of that update
            th[:, mask] = np.nan

    def set_omega0_all(self, omega0: np.ndarray) -> None:
        """`set_omega0` of every env, without its checks, for a caller whose bandwidths (N,) are finite and > 0 by
        construction (a gain ramp, every control period): the gains computed as `_set_gains` does, row by row."""
        g = self._gains
        g[0] = 4.0 * omega0
        g[1] = 6.0 * omega0**2
        g[2] = 4.0 * omega0**3
        g[3] = omega0**4
        th = self._map_theta
        if self.measured_rates:
            self._refresh(np.ones(self.num_envs, dtype=bool), th[0], th[1])
        else:
            th.fill(np.nan)

    @property
    def xhat(self) -> np.ndarray:
        """(N, 4) view of the estimates (x1h, x2h, x3h, x4h) per env."""
        return self.z.T

    def _refresh(self, mask: np.ndarray, th3: np.ndarray, th4: np.ndarray) -> None:
        """Recompute the RK4 one-step maps of the envs in `mask` for their (theta3, theta4)."""
        for j in np.flatnonzero(mask):
            refresh_env(j, th3[j], th4[j], self.measured_rates, self.dt, self._gains, self._R, self._G0, self._G1,
                        self._map_theta, self._work)

    def start(self, mask: np.ndarray, x: np.ndarray, v: np.ndarray | None = None, a: np.ndarray | None = None
              ) -> None:
        """Initialise the envs in `mask` at the measured position (and velocity and acceleration when measured;
        zero otherwise, the state of rest the episodes start from) with zero disturbance estimate."""
        v = np.zeros_like(x) if v is None else v
        a = np.zeros_like(x) if a is None else a
        # in place: the compiled update is bound to these arrays
        self.z[:, mask] = np.stack([x[mask], v[mask], a[mask], np.zeros_like(x[mask])])
        self._prev[:, mask] = np.stack([x[mask], v[mask], a[mask]])

    def update(self, x: np.ndarray, u: np.ndarray, theta: np.ndarray, v: np.ndarray | None = None,
               a: np.ndarray | None = None, mask: np.ndarray | None = None) -> np.ndarray:
        """Advance the envs in `mask` (default: all) over the last control period and return `z`.

        Args:
            x: position measured now, at t_k [m], shape (N,).
            u: valve voltage applied over [t_{k-1}, t_k] [V], shape (N,).
            theta: (4, N) model parameters theta_hat (rows: theta1 [m/(s^3 V)], theta2 [1/s^3],
                theta3 [1/s^2], theta4 [1/s]) held over the period.
            v, a: measured velocity [m/s] and acceleration [m/s^2] now (required when `measured_rates`).
            mask: bool (N,), the envs to advance; the others keep their estimate and previous measurement.
        """
        if self.measured_rates and (v is None or a is None):
            raise ValueError("this ESO uses measured rates: update() needs v and a")
        n = self.num_envs
        advance = np.ones(n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).reshape(n)
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        # unmeasured rates are not read: any (N,) float array will do
        v = x if v is None else v
        a = x if a is None else a
        args = [np.ascontiguousarray(w, dtype=np.float64) for w in (x, u, v, a)]
        update_all(*self.arrays(), *args, theta, advance)
        return self.z

    def arrays(self) -> tuple[Any, ...]:
        """The settings and arrays `advance_env` takes, in its order (for compiled callers)."""
        return (self.measured_rates, self.refresh_rtol, self.dt, self._gains, self.z, self._prev, self._R, self._G0,
                self._G1, self._map_theta, self._work)


_jit = numba.njit(cache=True, **NRT_OFF)


@_jit
def refresh_env(j: int, th3: float, th4: float, measured_rates: bool, dt: float, gains: np.ndarray, R: np.ndarray,
                G0: np.ndarray, G1: np.ndarray, map_theta: np.ndarray, work: np.ndarray) -> None:
    """The RK4 one-step maps of env j for (th3, th4): R = I + X + X^2/2 + X^3/6 + X^4/24, G0 = Ts (I + X/2 + X^2/6
    + X^3/24) B and G1 = Ts (I/2 + X/6 + X^2/24) B with X = Ts A. Each matrix product's entry is summed over its
    4 terms in order, as numpy's reduction of a length-4 axis does, so the maps are those numpy computed, to the
    bit (tests/test_baselines_bits.py)."""
    X, X2, X3, X4, Q0, Q1, B = work[0], work[1], work[2], work[3], work[4], work[5], work[6]
    for r in range(4):
        for c in range(4):
            X[r, c] = 0.0
            B[r, c] = 0.0
        X[r, 0] = dt * -gains[r, j]
        B[r, 0] = gains[r, j]
    X[0, 1] = X[1, 2] = X[2, 3] = dt * 1.0
    if not measured_rates:
        X[2, 1] = dt * -th3
        X[2, 2] = dt * -th4
    B[2, 1] = 1.0
    _matmul(X, X, X2)
    _matmul(X2, X, X3)
    _matmul(X3, X, X4)
    for r in range(4):
        for c in range(4):
            eye = 1.0 if r == c else 0.0
            R[r, c, j] = eye + X[r, c] + X2[r, c] / 2 + X3[r, c] / 6 + X4[r, c] / 24
            Q0[r, c] = dt * (eye + X[r, c] / 2 + X2[r, c] / 6 + X3[r, c] / 24)
            Q1[r, c] = dt * (eye / 2 + X[r, c] / 6 + X2[r, c] / 24)
    for r in range(4):
        for c in range(2):
            G0[r, c, j] = Q0[r, 0] * B[0, c] + Q0[r, 1] * B[1, c] + Q0[r, 2] * B[2, c] + Q0[r, 3] * B[3, c]
            G1[r, c, j] = Q1[r, 0] * B[0, c] + Q1[r, 1] * B[1, c] + Q1[r, 2] * B[2, c] + Q1[r, 3] * B[3, c]
    map_theta[0, j] = th3
    map_theta[1, j] = th4


@_jit
def _matmul(P: np.ndarray, Q: np.ndarray, out: np.ndarray) -> None:
    for r in range(4):
        for c in range(4):
            out[r, c] = P[r, 0] * Q[0, c] + P[r, 1] * Q[1, c] + P[r, 2] * Q[2, c] + P[r, 3] * Q[3, c]


@_jit
def advance_env(measured_rates: bool, refresh_rtol: float, dt: float, gains: np.ndarray, z: np.ndarray,
                prev: np.ndarray, R: np.ndarray, G0: np.ndarray, G1: np.ndarray, map_theta: np.ndarray,
                work: np.ndarray, j: int, x: float, u: float, v: float, a: float, th1: float, th2: float, th3: float,
                th4: float, advance: bool) -> None:
    """One `ExtendedStateObserver.update` of env j: its maps rebuilt if its (th3, th4) moved (whether it advances
    or not), then, if `advance`, z+ = R z + G0 (x0, mod0) + G1 (dx, dmod) and the new previous measurement."""
    if not measured_rates and not (abs(th3 - map_theta[0, j]) <= refresh_rtol * abs(th3)
                                   and abs(th4 - map_theta[1, j]) <= refresh_rtol * abs(th4)):
        refresh_env(j, th3, th4, measured_rates, dt, gains, R, G0, G1, map_theta, work)
    if not advance:
        return
    x0, v0, a0 = prev[0, j], prev[1, j], prev[2, j]
    dx = x - x0
    # model part of the third line at the start of the period and its change over it (first-order hold)
    mod0 = th1 * u - th2 * x0
    dmod = -th2 * dx
    if measured_rates:
        mod0 = mod0 - th3 * v0 - th4 * a0
        dmod = dmod - th3 * (v - v0) - th4 * (a - a0)
        prev[1, j] = v
        prev[2, j] = a
    z0, z1, z2, z3 = z[0, j], z[1, j], z[2, j], z[3, j]
    for i in range(4):
        z[i, j] = (R[i, 0, j] * z0 + R[i, 1, j] * z1 + R[i, 2, j] * z2 + R[i, 3, j] * z3 + G0[i, 0, j] * x0
                   + G0[i, 1, j] * mod0 + G1[i, 0, j] * dx + G1[i, 1, j] * dmod)
    prev[0, j] = x


@_jit
def update_all(measured_rates: bool, refresh_rtol: float, dt: float, gains: np.ndarray, z: np.ndarray,
               prev: np.ndarray, R: np.ndarray, G0: np.ndarray, G1: np.ndarray, map_theta: np.ndarray,
               work: np.ndarray, x: np.ndarray, u: np.ndarray, v: np.ndarray, a: np.ndarray, theta: np.ndarray,
               advance: np.ndarray) -> None:
    for j in range(z.shape[1]):
        advance_env(measured_rates, refresh_rtol, dt, gains, z, prev, R, G0, G1, map_theta, work, j, x[j], u[j],
                    v[j], a[j], theta[0, j], theta[1, j], theta[2, j], theta[3, j], advance[j])


def theta_from_alpha(alpha: np.ndarray) -> np.ndarray:
    """theta = (1/alpha1, alpha2/alpha1, alpha3/alpha1, alpha4/alpha1) for alpha of shape (4, ...) (rows)."""
    theta = np.empty_like(alpha)
    theta[0] = 1.0 / alpha[0]
    theta[1:] = alpha[1:] * theta[0]
    return theta
