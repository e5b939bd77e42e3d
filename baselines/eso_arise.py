"""Controller I of the article ("eso-arise"): adaptive RISE with ESO compensation (eqs 18, 24-31 with the
corrections of docs/model.md, "Corrections of the article"), batched over N envs.

Error signals (eq 28), with e = x - x_d [m]:

    z1 = e,  z2 = z1' + k1 z1,  z3 = z2' + k2 z2 = e'' + (k1 + k2) e' + k1 k2 e      [m/s^2]

where e' = v - x_d' and e'' = a - x_d'' use the measured v, a with sensors="full" and the ESO's estimates
x2_hat, x3_hat otherwise. Control law (eq 31):

    u = alpha_hat . Phi2 - alpha1_hat x4_hat - k3 z3 + u_s2                               [V]
    u_s2 = -kr (z3 - z3(0)) - integral_0^t (kr k3r z3 + beta sign(z3)) dt
    Phi2 = [x_d''', x_d, x_d', x_d'']

with x4_hat the ESO's estimate of the lumped disturbance. k3 (of u_s1, V/(m/s^2)) and k3r (of
r = z3' + k3r z3, 1/s) are different gains that the article both sets to 0.08.

Adaptation (eq 25, tau = -r R): r contains the jerk and is not measurable, but r dt = dz3 + k3r z3 dt, so over
one control period Ts the update is realised as

    alpha_hat[k] = clip(alpha_hat[k-1] - Gamma R[k-1] (z3[k] - z3[k-1] + k3r z3[k-1] Ts), alpha_min, alpha_max)

i.e. the discontinuous projection of eq 24 in discrete time (a step that would cross a bound stops on it).
R is `regressor`: "phi2" (default) is Phi2 as printed in Theorem 1 and the one that appears multiplied by
alpha_tilde in the closed-loop error equation (eq 32), so -Gamma Phi2 r is the gradient step on the
parametric error the controller actually sees; "phi2_dot" is Phi2' = [x_d'''', x_d', x_d'', x_d'''], which
the printed proof (eq 33, appendix) needs. The RISE integral uses the same left-rectangle rule. The ESO uses
theta_hat = (1, alpha2, alpha3, alpha4) / alpha1 of the current estimate and is fed the command that was
actually applied (the observation's u_prev, after saturation), never this controller's unsaturated output.

The output is saturated to the valve range: action = clip(u / u_max, -1, 1).

## Gains scheduled during an episode
`set_multipliers(multipliers, mask)` scales omega0, k3 and kr of some envs by factors of the constructor's
gains (a gain scheduler's action, `agents.tasks.gain_schedule`), bumplessly:
- kr: the RISE term is carried as its increments, d u_s2 = -kr dz3 - (kr k3r z3 + beta sign z3) dt, so that a
  new kr acts on the error's changes from now on and never steps the command. It is realised on the closed form
  above by moving the integral by (kr_old - kr_new)(z3 - z3(0)) when kr changes, which keeps
  -kr (z3 - z3(0)) - integral continuous: with constant gains the arithmetic is exactly the closed form's.
- k3 and omega0: moved geometrically (linearly in log) from the current value to the new one over
  `ramp_steps` control periods, so that -k3 z3 changes by at most (k_new/k_old)^(1/ramp_steps) - 1 of itself
  per period; the ESO keeps its state (`ExtendedStateObserver.set_omega0`). kr follows the same ramp.
An episode start puts the env's multipliers back to 1 at once.

## Dither
With `dither` > 0 the command gets a sine, u + dither sin(2 pi f_d k Ts) (k control periods since the episode's
start), before the saturation: the small periodic signal hydraulics engineers add to a valve command against a
dead zone and sticking friction, which the realistic task's plants have and the article's have not. Default 0
(none: the command is the law above, to the bit). The ESO is fed the applied command (u_prev), dither included,
as always. The law's feedback answers the motion the dither causes, so the command carries what the closed loop
leaves of the dither: in a scenario of EHSS-v0 with eso-arise-tpe-wide's gains (ESO-ARISE and ARISE alike),
2 % of a 50 Hz dither's amplitude, 30 % at 100 Hz and 170 % at 250 Hz. The benchmark's limit-cycle flag reads
the command (its RMS above 10 Hz over 0.02 u_max), so whether a dither trips it depends on the loop as much as
on A. What a dither buys: results/agents/ablations/dither-realistic.md (and dither-wide.md, a plant without dead
zone or friction, where it only harms).

With `dither_limit` > 0 a governor scales the dither by g in [0, 1] (1 at an episode's start): each period, g
falls by Ts / `dither_backoff` while the running RMS of the command above 10 Hz (`ehss_gym.highpass`, the causal
filter of the limit-cycle band, 50 ms mean square) is above `dither_limit` [action units, u / u_max], and rises
by Ts / `dither_recovery` otherwise. It takes the dither back where the loop amplifies it towards the flag and
leaves it where it is not.

## Dead-zone feedforward and dynamic pressure feedback
Two more of a hydraulics engineer's standard compensations, both off by default (the command is the law above,
to the bit):

    u += deadzone_ff tanh(x_d' / deadzone_ff_velocity)                                   [V]
    u -= pressure_feedback y,   y_k = a (y_{k-1} + P_L,k - P_L,k-1),   a = tau_p / (tau_p + Ts)

- `deadzone_ff` adds the width of a valve dead zone in the direction the reference moves. It reads the reference
  only, no measured signal, so it adds no loop gain, where an inverse of the dead zone on the law's own command
  (u + d sign u) would put a relay around u = 0 into the loop.
- `pressure_feedback` is dynamic pressure feedback: the measured load pressure P_L = P1 - P2 through a
  first-order high-pass of time constant tau_p (`pressure_feedback_tau`), so that it damps the load's resonance
  without fighting a steady load. It needs the env's pressure sensors. The one-sample delay and the spool's
  dynamics are in its loop, which bounds the gain.
The ESO is fed the applied command, compensations included. What they buy on EHSS-Realistic-v0, alone and with
the dither and its governor: results/agents/ablations/compensation-realistic*.md.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import numba
import numpy as np

from ehss_gym.highpass import CommandHighPass
from ehss_gym.kernel import compiled_for
from ehss_gym.targets import NRT_OFF

from .base import BatchPolicy, Signals, as_vector, check_gain
from .eso import ARTICLE_OMEGA0, ExtendedStateObserver, advance_env

#: The article's bounds, initial estimate and adaptation rates (section 6). alpha1 [V s^3/m], alpha2 [V/m],
#: alpha3 [V s/m], alpha4 [V s^2/m]; Gamma in [alpha unit / (regressor unit * m/s)].
ALPHA_MIN = (5e-5, 0.03, 2.5, 8e-3)
ALPHA_MAX = (7e-5, 0.07, 3.5, 20.2e-3)
ALPHA_0 = (6.5e-5, 0.04, 3.0, 8.2e-3)
GAMMA = (1e-15, 2e-2, 1e-3, 5e-10)
#: The article's gains of controller I (section 6): `EsoArise`'s defaults, the centre of the rivals' searches
#: (`agents.rivals.grid`, `agents.rivals.tpe`). k1, k2 [1/s], k3 [V/(m/s^2)], k3r [1/s], kr [V/(m/s^2)], beta [V/s],
#: omega0 [rad/s] (the observer's, `baselines.eso.ARTICLE_OMEGA0`).
ARTICLE_GAINS = {"k1": 200.0, "k2": 180.0, "k3": 0.08, "k3r": 0.08, "kr": 0.012, "beta": 0.05,
                 "omega0": ARTICLE_OMEGA0}

REGRESSORS = ("phi2", "phi2_dot")
#: rows of `Signals.xd` (x_d and its derivatives 0..4) forming Phi2 = [x_d''', x_d, x_d', x_d''] and
#: Phi2' = [x_d'''', x_d', x_d'', x_d''']
_PHI2_ROWS = [3, 0, 1, 2]
_PHI2_DOT_ROWS = [4, 1, 2, 3]
#: time constant of the running mean square the dither governor reads [s] (the residual task's `hf_tau`)
DITHER_RMS_TAU = 0.05
#: the gains `EsoArise.set_multipliers` schedules, in the order of its multipliers
SCHEDULED = ("omega0", "k3", "kr")


class EsoArise(BatchPolicy):
    """Controller I: ARISE with ESO compensation (module docstring). Gains default to the article's.

    Args:
        obs_index, sensors, dt, u_max, num_envs: see `baselines.base.BatchPolicy`.
        k1: gain of z2 = z1' + k1 z1 [1/s] (200).
        k2: gain of z3 = z2' + k2 z2 [1/s] (180).
        k3: linear feedback u_s1 = -k3 z3 [V/(m/s^2)] (0.08).
        k3r: gain of r = z3' + k3r z3 [1/s], in the RISE integral and the adaptation (0.08).
        kr: RISE gain [V/(m/s^2)] (0.012).
        beta: robust gain of the sign term [V/s] (0.05).
        omega0: ESO bandwidth [rad/s] (100).
        alpha_min, alpha_max: projection bounds of alpha_hat (see `ALPHA_MIN`, `ALPHA_MAX` for units).
        alpha0: initial estimate alpha_hat(0), inside the bounds.
        gamma: diagonal of the adaptation rate Gamma.
        regressor: "phi2" (as printed, default) or "phi2_dot" (as the proof needs).
        ramp_steps: control periods over which a `set_multipliers` change of k3, kr or omega0 is spread (>= 1).
        dither: amplitude of the dither added to the command [V] (0: none; module docstring).
        dither_frequency: its frequency f_d [Hz], below the Nyquist frequency 1 / (2 Ts) (250).
        dither_limit: RMS of the command above 10 Hz [u / u_max] above which the governor backs the dither off
            (0: no governor).
        dither_backoff, dither_recovery: the governor's times from full dither to none and back [s] (0.05, 1).
        deadzone_ff: dead-zone feedforward d on the reference's direction of motion [V] (0: none).
        deadzone_ff_velocity: reference velocity over which it turns on, as tanh(x_d' / v0) [m/s] (0.003).
        pressure_feedback: gain of the dynamic pressure feedback [V/Pa] (0: none); needs pressure sensors.
        pressure_feedback_tau: time constant tau_p of its high-pass [s] (0.005).

    The gain arguments are the base values; each env's current k3, kr and omega0 are these times its
    multipliers (`multipliers`, `set_multipliers`; module docstring).

    Attributes:
        alpha_hat: (N, 4) current parameter estimates.
        z3: (N,) the error signal z3 of the last call.
        eso: the `ExtendedStateObserver` (its `z` holds the state and disturbance estimates).
    """

    name = "eso-arise"
    compensate = True

    def __init__(self, obs_index: dict[str, int], sensors: str, dt: float, u_max: float, num_envs: int = 1, *,
                 k1: float = ARTICLE_GAINS["k1"], k2: float = ARTICLE_GAINS["k2"],
                 k3: float = ARTICLE_GAINS["k3"], k3r: float = ARTICLE_GAINS["k3r"], kr: float = ARTICLE_GAINS["kr"],
                 beta: float = ARTICLE_GAINS["beta"], omega0: float = ARTICLE_GAINS["omega0"],
                 alpha_min: Sequence[float] = ALPHA_MIN, alpha_max: Sequence[float] = ALPHA_MAX,
                 alpha0: Sequence[float] = ALPHA_0,
                 gamma: Sequence[float] = GAMMA, regressor: str = "phi2", ramp_steps: int = 10,
                 dither: float = 0.0, dither_frequency: float = 250.0, dither_limit: float = 0.0,
                 dither_backoff: float = 0.05, dither_recovery: float = 1.0, deadzone_ff: float = 0.0,
                 deadzone_ff_velocity: float = 0.003, pressure_feedback: float = 0.0,
                 pressure_feedback_tau: float = 0.005) -> None:
        super().__init__(obs_index, sensors, dt, u_max, num_envs)
        self.k1, self.k2 = check_gain(k1, "k1"), check_gain(k2, "k2")
        self.k3, self.k3r = check_gain(k3, "k3"), check_gain(k3r, "k3r")
        self.kr, self.beta = check_gain(kr, "kr"), check_gain(beta, "beta")
        self.alpha_min = as_vector(alpha_min, 4, "alpha_min")
        self.alpha_max = as_vector(alpha_max, 4, "alpha_max")
        self.alpha0 = as_vector(alpha0, 4, "alpha0")
        self.gamma = as_vector(gamma, 4, "gamma")
        if not (self.alpha_min[0] > 0 and np.all(self.alpha_min <= self.alpha_max)):
            raise ValueError(f"alpha_min must be <= alpha_max with alpha_min[0] > 0, got alpha_min={alpha_min!r}, "
                             f"alpha_max={alpha_max!r}")
        if not np.all((self.alpha_min <= self.alpha0) & (self.alpha0 <= self.alpha_max)):
            raise ValueError(f"alpha0 must lie inside [alpha_min, alpha_max], got alpha0={alpha0!r}")
        if np.any(self.gamma < 0):
            raise ValueError(f"gamma must be >= 0, got {gamma!r}")
        if regressor not in REGRESSORS:
            raise ValueError(f"regressor must be one of {REGRESSORS}, got {regressor!r}")
        self.regressor = regressor
        if isinstance(ramp_steps, bool) or not isinstance(ramp_steps, (int, np.integer)) or ramp_steps < 1:
            raise ValueError(f"ramp_steps must be an integer >= 1, got {ramp_steps!r}")
        self.ramp_steps = int(ramp_steps)
        self.dither = check_gain(dither, "dither")
        self.dither_frequency = check_gain(dither_frequency, "dither_frequency")
        if not 0 < self.dither_frequency < 0.5 / dt:
            # at the Nyquist frequency the samples of the sine are all 0: the dither would silently be none
            raise ValueError(f"dither_frequency must lie in (0, {0.5 / dt:g}) Hz (below the Nyquist frequency of "
                             f"the control period {dt:g} s), got {dither_frequency!r}")
        self.dither_limit = check_gain(dither_limit, "dither_limit")
        self.dither_backoff = check_gain(dither_backoff, "dither_backoff", positive=True)
        self.dither_recovery = check_gain(dither_recovery, "dither_recovery", positive=True)
        self.deadzone_ff = check_gain(deadzone_ff, "deadzone_ff")
        self.deadzone_ff_velocity = check_gain(deadzone_ff_velocity, "deadzone_ff_velocity", positive=True)
        self.pressure_feedback = check_gain(pressure_feedback, "pressure_feedback")
        self.pressure_feedback_tau = check_gain(pressure_feedback_tau, "pressure_feedback_tau", positive=True)
        if self.pressure_feedback > 0 and not self.measured_pressures:
            raise ValueError(f"pressure_feedback={pressure_feedback!r} needs the chamber pressures P1, P2 in the "
                             f"observation (sensors 'pressure' or 'full'), got sensors={sensors!r}")
        self._hp_a = self.pressure_feedback_tau / (self.pressure_feedback_tau + dt)
        self._dither_step = 2.0 * np.pi * self.dither_frequency * self.dt
        self.eso = ExtendedStateObserver(omega0, dt, self.measured_rates, self.num_envs)
        n = self.num_envs
        # internal arrays are (4, N): one row per parameter keeps the per-step numpy calls few
        self._alpha = np.tile(self.alpha0[:, None], (1, n))
        self._z3_0 = np.zeros(n)
        self._z3_prev = np.zeros(n)
        self._integral = np.zeros(n)
        self._reg_prev = np.zeros((4, n))
        # per env: current gains, and log multipliers (rows: SCHEDULED) now, targeted, per ramp step, steps left
        self._k3 = np.full(n, self.k3)
        self._kr = np.full(n, self.kr)
        self._log_m = np.zeros((len(SCHEDULED), n))
        self._log_target = np.zeros((len(SCHEDULED), n))
        self._log_step = np.zeros((len(SCHEDULED), n))
        self._ramp_left = np.zeros(n, dtype=np.int64)
        self._dither_k = np.zeros(n)
        self._pl_hp = np.zeros(n)
        self._pl_prev = np.zeros(n)
        self._dither_gain = np.ones(n)
        # the governor's filter runs only where there is a dither to govern
        governed = self.dither > 0 and self.dither_limit > 0
        self._command_hf = CommandHighPass(dt, n, DITHER_RMS_TAU) if governed else None
        # the dither's and the dead-zone feedforward's terms of this step (numpy's sin and tanh), and the command
        # clip(u / u_max, -1, 1) the compiled step returns with the actions
        self._dither_term = np.zeros(n)
        self._ff_term = np.zeros(n)
        self._command = np.zeros(n)
        self._bind()

    def _bind(self) -> None:
        """The compiled step for this policy's settings and arrays (which every update changes in place), so that
        a step is one call, without numba's type dispatch."""
        eso = self.eso
        args = (self.measured_rates, self.measured_pressures, self.compensate, self.regressor == "phi2_dot",
                self.dither > 0, self.deadzone_ff > 0, self.pressure_feedback > 0, self._cols, self._scale,
                self.k1 + self.k2, self.k1 * self.k2, self.k3r * self.dt, self.k3r, self.dt, self.beta * self.dt,
                self.u_max, self._hp_a, self.pressure_feedback, self.gamma, self.alpha_min, self.alpha_max,
                self._alpha, self._z3_0, self._z3_prev, self._integral, self._reg_prev, self._k3, self._kr,
                self._pl_hp, self._pl_prev, self._dither_term, self._ff_term, self._command, *eso.arrays())
        kernel = compiled_for(_step, *args, np.zeros((self.num_envs, self.n_obs)), self._started,
                              np.zeros(self.num_envs, dtype=np.float32))
        self._kernel = functools.partial(kernel, *args)

    def __getstate__(self) -> dict[str, Any]:
        """The state for `copy.deepcopy` and pickle: everything but the compiled step bound to the arrays, which
        `__setstate__` binds again to the copy's own."""
        state = self.__dict__.copy()
        del state["_kernel"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind()

    @property
    def u_s2(self) -> np.ndarray:
        """(N,) the RISE term -kr (z3 - z3(0)) - integral of the last `predict` call [V] (a copy)."""
        return -self._kr * (self._z3_prev - self._z3_0) - self._integral

    @property
    def multipliers(self) -> np.ndarray:
        """(N, 3) multipliers of (omega0, k3, kr) each env is heading to (set by `set_multipliers`; a copy)."""
        return np.exp(self._log_target.T)

    @property
    def gains(self) -> dict[str, np.ndarray]:
        """Each env's current omega0 [rad/s], k3 and kr [V/(m/s^2)], arrays of shape (N,) (copies)."""
        return {"omega0": self.eso.omega, "k3": self._k3.copy(), "kr": self._kr.copy()}

    def set_multipliers(self, multipliers: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Head the gains (omega0, k3, kr) of the envs in `mask` (bool (N,), default all) for their base values
        times `multipliers` ((N, 3) or (3,), finite and > 0), reached over `ramp_steps` control periods from the
        next `predict` call on (module docstring); an env restarted by `predict` goes back to multipliers 1."""
        n = self.num_envs
        m = np.asarray(multipliers, dtype=np.float64)
        if m.shape == (len(SCHEDULED),):
            m = np.broadcast_to(m, (n, len(SCHEDULED)))
        if m.shape != (n, len(SCHEDULED)) or not (np.isfinite(m).all() and (m > 0).all()):
            raise ValueError(f"multipliers of {SCHEDULED} must be finite numbers > 0 of shape ({len(SCHEDULED)},) "
                             f"or ({n}, {len(SCHEDULED)}), got {multipliers!r}")
        mask = np.ones(n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).reshape(n)
        target = np.log(m.T)
        changed = mask & (target != self._log_target).any(axis=0)
        if not changed.any():
            return
        self._log_target[:, changed] = target[:, changed]
        self._log_step[:, changed] = (target[:, changed] - self._log_m[:, changed]) / self.ramp_steps
        self._ramp_left[changed] = self.ramp_steps

    def _advance_gains(self) -> None:
        """One control period of the ramps: the envs still ramping move their log multipliers by one step
        (the last step lands exactly on the target), kr changes re-anchor the RISE integral."""
        moving = self._ramp_left > 0
        if np.count_nonzero(moving) == self.num_envs:  # all(), without its Python wrapper
            self._advance_all_gains()
            return
        self._ramp_left[moving] -= 1
        done = moving & (self._ramp_left == 0)
        log_m = np.where(moving, self._log_m + self._log_step, self._log_m)
        log_m[:, done] = self._log_target[:, done]
        self._log_m = log_m
        m = np.exp(log_m[:, moving])
        self.eso.set_omega0(np.where(moving, self.eso.omega0 * np.exp(log_m[0]), 0.0), moving)
        self._k3[moving] = self.k3 * m[1]
        kr_new = self.kr * m[2]
        # -kr (z3 - z3(0)) - integral stays what it was at the last z3
        self._integral[moving] += (self._kr[moving] - kr_new) * (self._z3_prev[moving] - self._z3_0[moving])
        self._kr[moving] = kr_new

    def _advance_all_gains(self) -> None:
        """`_advance_gains` when every env is ramping (a scheduler deciding for all envs at once keeps them so): the
        same operations on whole rows, without the masks' gathers and scatters; numpy's exp of the same arrays."""
        self._ramp_left -= 1
        done = self._ramp_left == 0
        log_m = self._log_m + self._log_step
        if np.count_nonzero(done):
            log_m[:, done] = self._log_target[:, done]
        self._log_m = log_m
        m = np.exp(log_m)
        self.eso.set_omega0_all(self.eso.omega0 * np.exp(log_m[0]))
        self._k3[:] = self.k3 * m[1]
        kr_new = self.kr * m[2]
        # -kr (z3 - z3(0)) - integral stays what it was at the last z3
        self._integral += (self._kr - kr_new) * (self._z3_prev - self._z3_0)
        self._kr[:] = kr_new

    @property
    def alpha_hat(self) -> np.ndarray:
        """(N, 4) current estimates of (alpha1, ..., alpha4) (a copy)."""
        return self._alpha.T.copy()

    @property
    def z3(self) -> np.ndarray:
        """(N,) z3 of the last `predict` call [m/s^2] (a copy)."""
        return self._z3_prev.copy()

    def _rates(self, s: Signals) -> tuple[np.ndarray, np.ndarray]:
        if self.measured_rates:
            return s.v, s.a
        return self.eso.z[1], self.eso.z[2]

    def _z3(self, s: Signals) -> np.ndarray:
        v, a = self._rates(s)
        xd = s.xd
        return (a - xd[2]) + (self.k1 + self.k2) * (v - xd[1]) + (self.k1 * self.k2) * s.e

    def _regressor(self, s: Signals) -> np.ndarray:
        return s.xd[_PHI2_ROWS if self.regressor == "phi2" else _PHI2_DOT_ROWS]

    def _start(self, mask: np.ndarray, s: Signals) -> None:
        self.eso.start(mask, s.x, s.v, s.a)
        self._alpha[:, mask] = self.alpha0[:, None]
        z3 = self._z3(s)
        self._z3_0[mask] = z3[mask]
        self._z3_prev[mask] = z3[mask]
        self._integral[mask] = 0.0
        self._reg_prev[:, mask] = self._regressor(s)[:, mask]
        self._log_m[:, mask] = self._log_target[:, mask] = self._log_step[:, mask] = 0.0
        self._ramp_left[mask] = 0
        self._k3[mask], self._kr[mask] = self.k3, self.kr
        self._dither_k[mask] = 0.0
        if self._command_hf is not None:
            self._dither_gain[mask] = 1.0
            self._command_hf.restart(mask)
        if self.pressure_feedback > 0:
            self._pl_hp[mask] = 0.0
            self._pl_prev[mask] = (s.P1 - s.P2)[mask]
        if (self.eso.omega[mask] != self.eso.omega0).any():
            self.eso.set_omega0(np.full(self.num_envs, self.eso.omega0), mask)

    def _actions(self, obs: np.ndarray, start: np.ndarray) -> np.ndarray:
        if np.count_nonzero(self._ramp_left):  # as any(), without its Python wrapper
            self._advance_gains()
        if self.dither > 0:
            amplitude = self.dither
            if self._command_hf is not None:
                loud = np.sqrt(self._command_hf.mean_square) > self.dither_limit
                self._dither_gain = np.clip(self._dither_gain + np.where(loud, -self.dt / self.dither_backoff,
                                                                         self.dt / self.dither_recovery), 0.0, 1.0)
                amplitude = self.dither * self._dither_gain
            np.multiply(amplitude, np.sin(self._dither_step * self._dither_k), out=self._dither_term)
            self._dither_k += 1.0
        if self.deadzone_ff > 0:
            # x_d' (row 3 of the signals) as a contiguous (N,) array, on which numpy's tanh takes the path it did
            xd1 = obs[:, self._cols[3]] * self._scale[3]
            np.multiply(self.deadzone_ff, np.tanh(xd1 / self.deadzone_ff_velocity), out=self._ff_term)
        actions = np.empty(self.num_envs, dtype=np.float32)
        self._kernel(obs, start, actions)
        if self._command_hf is not None:
            # the governor watches the command the valve gets: the action predict returns
            self._command_hf.step(self._command)
        return actions


_jit = numba.njit(cache=True, **NRT_OFF)


@_jit
def _maximum(x: float, bound: float) -> float:
    """np.maximum(x, bound) for a bound that is not NaN: NaN stays NaN."""
    return x if x >= bound or x != x else bound


@_jit
def _minimum(x: float, bound: float) -> float:
    """np.minimum(x, bound) for a bound that is not NaN."""
    return x if x <= bound or x != x else bound


@_jit
def _sign(x: float) -> float:
    """np.sign: 0.0 for both zeros, NaN for NaN."""
    return 1.0 if x > 0 else (-1.0 if x < 0 else (0.0 if x == 0 else x))


@_jit
def _step(measured_rates, measured_pressures, compensate, phi2_dot, dithered, feedforward, pressure_fb, cols, scale,
          k12_sum, k12_product, k3r_dt, k3r, dt, beta_dt, u_max, hp_a, pf, gamma, alpha_min, alpha_max, alpha, z3_0,
          z3_prev, integral, reg_prev, k3, kr, pl_hp, pl_prev, dither_term, ff_term, command, eso_measured_rates,
          refresh_rtol, eso_dt, gains, z, prev, R, G0, G1, map_theta, work, obs, start, actions):
    """One `EsoArise` step of every env: the ESO update, z3, the adaptation and the RISE integral, the law and the
    compensations, elementwise with the operations of the module docstring's laws in the order numpy evaluated
    them before they were compiled (the same float64 rounding: tests/test_baselines_bits.py). The dither's and the
    feedforward's terms come in computed (numpy's sin and tanh); `command` gets clip(u / u_max, -1, 1) and
    `actions` its float32 value."""
    for j in range(obs.shape[0]):
        e = obs[j, cols[0]] * scale[0]
        x = obs[j, cols[1]] * scale[1]
        xd0, xd1, xd2 = obs[j, cols[2]] * scale[2], obs[j, cols[3]] * scale[3], obs[j, cols[4]] * scale[4]
        xd3, xd4 = obs[j, cols[5]] * scale[5], obs[j, cols[6]] * scale[6]
        u_prev = obs[j, cols[7]] * scale[7]
        v = a = 0.0
        if measured_rates:
            v, a = obs[j, cols[8]] * scale[8], obs[j, cols[9]] * scale[9]
        # theta_hat of the current alpha_hat (`baselines.eso.theta_from_alpha`)
        th1 = 1.0 / alpha[0, j]
        advance_env(eso_measured_rates, refresh_rtol, eso_dt, gains, z, prev, R, G0, G1, map_theta, work, j, x,
                    u_prev, v, a, th1, alpha[1, j] * th1, alpha[2, j] * th1, alpha[3, j] * th1, not start[j])
        if not measured_rates:
            v, a = z[1, j], z[2, j]
        z3 = (a - xd2) + k12_sum * (v - xd1) + k12_product * e
        z3p = z3_prev[j]
        # r Ts = dz3 + k3r z3 Ts: the realisable form of tau = -r R
        r_ts = z3 - z3p + k3r_dt * z3p
        d_integral = (kr[j] * k3r * dt) * z3p + beta_dt * _sign(z3p)
        if start[j]:
            d_integral = d_integral * 0.0
        for i in range(4):
            d_alpha = gamma[i] * reg_prev[i, j] * r_ts
            if start[j]:
                d_alpha = d_alpha * 0.0
            alpha[i, j] = _minimum(_maximum(alpha[i, j] - d_alpha, alpha_min[i]), alpha_max[i])
        integral[j] = integral[j] + d_integral
        u = (alpha[0, j] * xd3 + alpha[1, j] * xd0 + alpha[2, j] * xd1 + alpha[3, j] * xd2
             - k3[j] * z3 - kr[j] * (z3 - z3_0[j]) - integral[j])
        if compensate:
            u = u - alpha[0, j] * z[3, j]
        z3_prev[j] = z3
        if phi2_dot:
            reg_prev[0, j], reg_prev[1, j], reg_prev[2, j], reg_prev[3, j] = xd4, xd1, xd2, xd3
        else:
            reg_prev[0, j], reg_prev[1, j], reg_prev[2, j], reg_prev[3, j] = xd3, xd0, xd1, xd2
        if dithered:
            u = u + dither_term[j]
        if feedforward:
            u = u + ff_term[j]
        if pressure_fb:
            n_cols = cols.shape[0]
            p_l = obs[j, cols[n_cols - 2]] * scale[n_cols - 2] - obs[j, cols[n_cols - 1]] * scale[n_cols - 1]
            # an env started on this call has its filter at rest (set by _start): the first difference is 0
            pl_hp[j] = hp_a * (pl_hp[j] + p_l - pl_prev[j])
            pl_prev[j] = p_l
            u = u - pf * pl_hp[j]
        command[j] = _minimum(_maximum(u / u_max, -1.0), 1.0)
        actions[j] = np.float32(command[j])
