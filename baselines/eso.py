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

Discretisation: one `update` per control period Ts advances the observer from t_{k-1} to t_k by one classical
RK4 step. The command u is the voltage that was actually applied over that period (piecewise constant, so it
enters exactly); the measurements are known at both ends of the period and are interpolated linearly in
between (a first-order hold), so the estimate at t_k already uses the measurement of t_k. For this linear
system the RK4 step is a linear map z+ = R z + G0 b0 + G1 b1 (R, G0, G1 polynomials of Ts A), which is what
is evaluated: with few numpy calls per step. A depends on theta3_hat, theta4_hat in the position-only case,
so an env's maps are recomputed when either has moved by more than `refresh_rtol` (1e-6) relative since they
were built (with the article's Gamma they move by about 1e-4 over a whole run). `start` keeps the maps, so an
env restarted inside a batch (a new episode) runs on the last episode's maps while its theta_hat is within
refresh_rtol of theirs: its episode can differ in the last bits from the same episode on a fresh observer.
(Rebuilding them at every start would remove that and change every committed training run that restarted
episodes.) With w0 = 100 rad/s and the
model modes near 220 rad/s, h |lambda| <= 0.25 at Ts = 1 ms, where RK4's local error is below 1e-5.

The bandwidth can differ per env and change during an episode (`set_omega0`, used by gain scheduling): the
estimate z is kept and only the envs' one-step maps are rebuilt, so the observer continues from its state with
the new error dynamics.
"""

from __future__ import annotations

import numpy as np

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

    @property
    def xhat(self) -> np.ndarray:
        """(N, 4) view of the estimates (x1h, x2h, x3h, x4h) per env."""
        return self.z.T

    def _refresh(self, mask: np.ndarray, th3: np.ndarray, th4: np.ndarray) -> None:
        """Recompute the RK4 one-step maps of the envs in `mask` for their (theta3, theta4)."""
        k = int(mask.sum())
        gains = self._gains[:, mask].T
        A = np.zeros((k, 4, 4))
        A[:, :, 0] = -gains
        A[:, 0, 1] = A[:, 1, 2] = A[:, 2, 3] = 1.0
        if not self.measured_rates:
            A[:, 2, 1], A[:, 2, 2] = -th3[mask], -th4[mask]
        eye = np.eye(4)[None]
        X = self.dt * A

        # elementwise products summed over a length-4 axis: the same arithmetic for every env, whatever k is
        def mul(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
            return (P[:, :, :, None] * Q[:, None, :, :]).sum(axis=2)

        X2 = mul(X, X)
        X3 = mul(X2, X)
        X4 = mul(X3, X)
        # RK4 applied to z' = A z + b0 + (t/h) b1 over one step h is exactly this linear map
        R = eye + X + X2 / 2 + X3 / 6 + X4 / 24
        Q0 = self.dt * (eye + X / 2 + X2 / 6 + X3 / 24)
        Q1 = self.dt * (eye / 2 + X / 6 + X2 / 24)
        B = np.zeros((k, 4, 2))
        B[:, :, 0] = gains
        B[:, 2, 1] = 1.0
        self._R[:, :, mask] = R.transpose(1, 2, 0)
        self._G0[:, :, mask] = mul(Q0, B).transpose(1, 2, 0)
        self._G1[:, :, mask] = mul(Q1, B).transpose(1, 2, 0)
        self._map_theta[:, mask] = np.stack([th3[mask], th4[mask]])

    def start(self, mask: np.ndarray, x: np.ndarray, v: np.ndarray | None = None, a: np.ndarray | None = None
              ) -> None:
        """Initialise the envs in `mask` at the measured position (and velocity and acceleration when measured;
        zero otherwise, the state of rest the episodes start from) with zero disturbance estimate."""
        v = np.zeros_like(x) if v is None else v
        a = np.zeros_like(x) if a is None else a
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
        th1, th2, th3, th4 = theta
        if not self.measured_rates:
            cached = self._map_theta
            stale = ~((np.abs(th3 - cached[0]) <= self.refresh_rtol * np.abs(th3))
                      & (np.abs(th4 - cached[1]) <= self.refresh_rtol * np.abs(th4)))
            if stale.any():
                self._refresh(stale, th3, th4)
        x0, v0, a0 = self._prev
        dx = x - x0
        # model part of the third line at the start of the period and its change over it (first-order hold)
        mod0 = th1 * u - th2 * x0
        dmod = -th2 * dx
        if self.measured_rates:
            dv, da = v - v0, a - a0
            mod0 = mod0 - th3 * v0 - th4 * a0
            dmod = dmod - th3 * dv - th4 * da
        R, G0, G1, z = self._R, self._G0, self._G1, self.z
        z_new = (R[:, 0] * z[0] + R[:, 1] * z[1] + R[:, 2] * z[2] + R[:, 3] * z[3]
                 + G0[:, 0] * x0 + G0[:, 1] * mod0 + G1[:, 0] * dx + G1[:, 1] * dmod)
        if mask is None:
            self.z = z_new
            self._prev = np.stack([x, v, a]) if self.measured_rates else np.stack([x, v0, a0])
        else:
            self.z = np.where(mask, z_new, z)
            if self.measured_rates:
                self._prev = np.where(mask, np.stack([x, v, a]), self._prev)
            else:
                self._prev[0] = np.where(mask, x, x0)
        return self.z


def theta_from_alpha(alpha: np.ndarray) -> np.ndarray:
    """theta = (1/alpha1, alpha2/alpha1, alpha3/alpha1, alpha4/alpha1) for alpha of shape (4, ...) (rows)."""
    theta = np.empty_like(alpha)
    theta[0] = 1.0 / alpha[0]
    theta[1:] = alpha[1:] * theta[0]
    return theta
