"""The batched EHSS simulation core: one compiled function that resets and steps N environments.

Everything that evolves lives in `state` (N_STATE, N), one column per environment; everything that does not
lives in `par` (N_PAR, N) and `sig` (2, N, SIG_LEN) (reference trajectory and external force of each env).
One call of `run` advances every env by one control period (or resets the masked ones) and writes the
observation, reward, termination and info of each env into `out` (N_OUT, N). The single env is the batch of
one, so single and vector envs run the same machine code and give bit-identical results.

Why numba: the plant is 4 states with sqrt/sign nonlinearities and a time-varying force evaluated at every
RK4 stage; in numpy, per-step dispatch of small arrays costs ~20x CartPole's step, while a compiled loop over
envs (env-outer, substeps inner, each env in registers) costs well under a microsecond per env-step. Each env
is integrated independently, with its own number of substeps, so a batch result never depends on the others.

Integration: fixed-step RK4, `n_sub` substeps per control period, so step edges coincide with control
sample edges and the zero-order-held valve command is smooth inside every step. The external force is a
continuous function of time, evaluated at the stage times t, t + h/2, t + h. After each substep chamber
pressures are held at or above the cavitation floor P_min (no negative absolute pressure); the valve flow's
sqrt argument is clamped at zero, i.e. a chamber above supply (or below return) pressure gets no flow from
that valve edge rather than reverse flow. The stroke ends are not modelled as contacts: reaching
|x| >= x_stroke ends the episode (terminated, failure "stroke_end"). A substep that produces a non-finite
state discards the whole control step (the state stays at its last finite value; failure "non_finite").
"""

from __future__ import annotations

import numba
import numpy as np

from .params import MAX_DELAY
from .signals import signal_derivs, signal_value

# state rows
S_X, S_V, S_P1, S_P2, S_SPOOL, S_SPOOL_V, S_T, S_K, S_U, S_NCLIP, S_BUF = range(11)
N_STATE = S_BUF + MAX_DELAY

# parameter rows: plant (PlantParams), then task settings
(P_M, P_A, P_K, P_FV, P_V01, P_V02, P_BETA, P_CT, P_KT, P_PS, P_PR, P_Q1, P_Q2, P_XS, P_PMIN,
 P_VORD, P_VTAU, P_VOM, P_VZ, P_VSIGN, P_VK, P_USAT, P_UDEAD, P_FC, P_FS, P_VS, P_VEPS,
 P_NX, P_QX, P_NP, P_QP, P_DELAY, P_NSUB,
 P_DT, P_UMAX, P_SENSORS, P_KMAX, P_E0, P_EMAX, P_CU, N_PAR) = range(41)

# out rows: info first (fixed), then the observation (its length depends on the sensor set)
(O_REWARD, O_TERM, O_TRUNC, O_FAIL, O_T, O_X, O_V, O_P1, O_P2, O_XREF, O_ERR, O_U, O_NCLIP,
 O_CLIPPED, O_OBS) = range(15)

SENSORS = ("position", "pressure", "full")
FAILURES = ("", "stroke_end", "non_finite")

# observation layout per sensor set: (name, unit, bound); kinematic entries in mm-based units so that float32
# keeps nanometre resolution over the stroke, the error in micrometres so that it keeps 1e-7 relative
# precision however small it gets.
_REF = [("x_ref", "mm", 1e3), ("dx_ref", "mm/s", 1e5), ("d2x_ref", "mm/s^2", 1e7),
        ("d3x_ref", "mm/s^3", 1e9), ("d4x_ref", "mm/s^4", 1e11)]
_U = [("u_prev", "u/u_max", 1.0)]
OBS_LAYOUT = {
    "position": [("error", "um", 1e6), ("x", "mm", 1e3)] + _REF + _U,
    "pressure": [("error", "um", 1e6), ("x", "mm", 1e3), ("P1", "MPa", 1e3), ("P2", "MPa", 1e3)] + _REF + _U,
    "full": [("error", "um", 1e6), ("x", "mm", 1e3), ("v", "mm/s", 1e5), ("a", "mm/s^2", 1e7),
             ("P1", "MPa", 1e3), ("P2", "MPa", 1e3)] + _REF + _U,
}
MAX_OBS = max(len(v) for v in OBS_LAYOUT.values())
N_OUT = O_OBS + MAX_OBS

_TWO_OVER_PI = 2.0 / np.pi


@numba.njit(cache=True, inline="always")
def _rhs(x, v, P1, P2, sp, spv, u, f, p):
    """Time derivatives of (x, v, P1, P2, spool, spool rate) for valve input u [V] and force f [N]."""
    (m, A, k, fv, V01, V02, beta, Ct, kt, Ps, Pr, q1, q2, vord, vtau, vom, vz, vsign, vK, udead,
     Fc, Fs, vs, veps) = p
    opening = u if vord == 0 else sp
    if udead > 0.0:
        mag = abs(opening) - udead
        opening = np.copysign(mag, opening) if mag > 0.0 else 0.0
    if vsign == 0:
        s = 1.0 if opening > 0.0 else (-1.0 if opening < 0.0 else 0.0)
    else:
        s = _TWO_OVER_PI * np.arctan(vK * opening)
    g1 = np.sqrt(max(0.0, 0.5 * (Ps - Pr + (Ps - 2.0 * P1 + Pr) * s)))
    g2 = np.sqrt(max(0.0, 0.5 * (Ps - Pr - (Ps - 2.0 * P2 + Pr) * s)))
    PL = P1 - P2
    dP1 = beta / (V01 + A * x) * (kt * g1 * opening - A * v - Ct * PL + q1)
    dP2 = beta / (V02 - A * x) * (A * v + Ct * PL - kt * g2 * opening - q2)
    force = A * PL - k * x - fv * v + f
    if Fs > 0.0 or Fc > 0.0:
        force -= (Fc + (Fs - Fc) * np.exp(-(v / vs) ** 2)) * np.tanh(v / veps)
    dv = force / m
    if vord == 1:
        dsp = (u - sp) / vtau
        dspv = 0.0
    elif vord == 2:
        dsp = spv
        dspv = vom * vom * (u - sp) - 2.0 * vz * vom * spv
    else:
        dsp = 0.0
        dspv = 0.0
    return v, dv, dP1, dP2, dsp, dspv


@numba.njit(cache=True, inline="always")
def _uniform(rng, i):
    """splitmix64: a counter-based stream per env, so noise never depends on the batch it runs in."""
    z = rng[i] + np.uint64(0x9E3779B97F4A7C15)
    rng[i] = z
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return (float(z >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@numba.njit(cache=True, inline="always")
def _normal(rng, i):
    return np.sqrt(-2.0 * np.log(_uniform(rng, i))) * np.cos(2.0 * np.pi * _uniform(rng, i))


@numba.njit(cache=True, inline="always")
def _measure(value, noise, quant, rng, i):
    if noise > 0.0:
        value += noise * _normal(rng, i)
    if quant > 0.0:
        value = quant * np.round(value / quant)
    return value


@numba.njit(cache=True, inline="always")
def _plant_tuple(par, i):
    return (par[P_M, i], par[P_A, i], par[P_K, i], par[P_FV, i], par[P_V01, i], par[P_V02, i],
            par[P_BETA, i], par[P_CT, i], par[P_KT, i], par[P_PS, i], par[P_PR, i], par[P_Q1, i],
            par[P_Q2, i], int(par[P_VORD, i]), par[P_VTAU, i], par[P_VOM, i], par[P_VZ, i],
            int(par[P_VSIGN, i]), par[P_VK, i], par[P_UDEAD, i], par[P_FC, i], par[P_FS, i],
            par[P_VS, i], par[P_VEPS, i])


@numba.njit(cache=True, inline="always")
def _observe(state, par, sig, rng, out, i, ref):
    """Sensors, reference and info of env i at its current state (after a step or a reset)."""
    x = state[S_X, i]
    v = state[S_V, i]
    P1 = state[S_P1, i]
    P2 = state[S_P2, i]
    t = state[S_T, i]
    signal_derivs(sig[0, i], t, ref)
    mode = int(par[P_SENSORS, i])
    if mode == 2:
        xm, P1m, P2m = x, P1, P2
    else:
        xm = _measure(x, par[P_NX, i], par[P_QX, i], rng, i)
        P1m = _measure(P1, par[P_NP, i], par[P_QP, i], rng, i)
        P2m = _measure(P2, par[P_NP, i], par[P_QP, i], rng, i)
    o = O_OBS
    out[o, i] = (xm - ref[0]) * 1e6
    out[o + 1, i] = xm * 1e3
    o += 2
    if mode == 2:
        p = _plant_tuple(par, i)
        _, a, _, _, _, _ = _rhs(x, v, P1, P2, state[S_SPOOL, i], state[S_SPOOL_V, i], state[S_U, i],
                                signal_value(sig[1, i], t), p)
        out[o, i] = v * 1e3
        out[o + 1, i] = a * 1e3
        o += 2
    if mode >= 1:
        out[o, i] = P1m * 1e-6
        out[o + 1, i] = P2m * 1e-6
        o += 2
    for j in range(5):
        out[o + j, i] = ref[j] * 1e3
    out[o + 5, i] = state[S_U, i] / par[P_UMAX, i]
    n_obs = o + 6
    bounds = (1e6, 1e3, 1e5, 1e7, 1e3, 1e3) if mode == 2 else ((1e6, 1e3, 1e3, 1e3, 0.0, 0.0) if mode == 1
                                                               else (1e6, 1e3, 0.0, 0.0, 0.0, 0.0))
    for j in range(O_OBS, n_obs):
        r = j - O_OBS
        if j >= o:
            b = (1e3, 1e5, 1e7, 1e9, 1e11, 1.0)[j - o]
        else:
            b = bounds[r]
        val = out[j, i]
        if not np.isfinite(val):
            val = 0.0
        out[j, i] = min(max(val, -b), b)
    out[O_T, i] = t
    out[O_X, i] = x
    out[O_V, i] = v
    out[O_P1, i] = P1
    out[O_P2, i] = P2
    out[O_XREF, i] = ref[0]
    out[O_ERR, i] = x - ref[0]
    out[O_U, i] = state[S_U, i]
    out[O_NCLIP, i] = state[S_NCLIP, i]


@numba.njit(cache=True, inline="always")
def _reset_env(state, par, i):
    for r in range(N_STATE):
        state[r, i] = 0.0
    state[S_P1, i] = 0.5 * (par[P_PS, i] + par[P_PR, i])
    state[S_P2, i] = state[S_P1, i]


@numba.njit(cache=True)
def run(state, par, sig, rng, act, reset, mode, out):
    """Reset the envs with reset[i] != 0; if mode == 0 also step every other env with action act[i].

    act: normalised valve commands in [-1, 1] (finite; out-of-range values are clipped and counted).
    Writes out[:, i] for every env it touched. mode == 1 resets the masked envs and leaves the rest alone.
    """
    ref = np.empty(5)
    for i in range(state.shape[1]):
        if reset[i] != 0:
            _reset_env(state, par, i)
            _observe(state, par, sig, rng, out, i, ref)
            out[O_REWARD, i] = 0.0
            out[O_TERM, i] = 0.0
            out[O_TRUNC, i] = 0.0
            out[O_FAIL, i] = 0.0
            out[O_CLIPPED, i] = 0.0
            continue
        if mode != 0:
            continue
        a = act[i]
        clipped = 0.0
        if a > 1.0:
            a = 1.0
            clipped = 1.0
        elif a < -1.0:
            a = -1.0
            clipped = 1.0
        state[S_NCLIP, i] += clipped
        u_cmd = par[P_UMAX, i] * a
        delay = int(par[P_DELAY, i])
        u = u_cmd if delay == 0 else state[S_BUF + delay - 1, i]
        for j in range(MAX_DELAY - 1, 0, -1):
            state[S_BUF + j, i] = state[S_BUF + j - 1, i]
        state[S_BUF, i] = u_cmd
        usat = par[P_USAT, i]
        u = min(max(u, -usat), usat)

        p = _plant_tuple(par, i)
        fsig = sig[1, i]
        x = state[S_X, i]
        v = state[S_V, i]
        P1 = state[S_P1, i]
        P2 = state[S_P2, i]
        sp = state[S_SPOOL, i]
        spv = state[S_SPOOL_V, i]
        t0 = state[S_T, i]
        dt = par[P_DT, i]
        n_sub = int(par[P_NSUB, i])
        h = dt / n_sub
        Pmin = par[P_PMIN, i]
        f0 = signal_value(fsig, t0)
        for n in range(n_sub):
            t = t0 + n * h
            f_mid = signal_value(fsig, t + 0.5 * h)
            f1 = signal_value(fsig, t0 + (n + 1) * h)
            k1 = _rhs(x, v, P1, P2, sp, spv, u, f0, p)
            k2 = _rhs(x + 0.5 * h * k1[0], v + 0.5 * h * k1[1], P1 + 0.5 * h * k1[2], P2 + 0.5 * h * k1[3],
                      sp + 0.5 * h * k1[4], spv + 0.5 * h * k1[5], u, f_mid, p)
            k3 = _rhs(x + 0.5 * h * k2[0], v + 0.5 * h * k2[1], P1 + 0.5 * h * k2[2], P2 + 0.5 * h * k2[3],
                      sp + 0.5 * h * k2[4], spv + 0.5 * h * k2[5], u, f_mid, p)
            k4 = _rhs(x + h * k3[0], v + h * k3[1], P1 + h * k3[2], P2 + h * k3[3],
                      sp + h * k3[4], spv + h * k3[5], u, f1, p)
            c = h / 6.0
            x += c * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
            v += c * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
            P1 = max(P1 + c * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]), Pmin)
            P2 = max(P2 + c * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]), Pmin)
            sp += c * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
            spv += c * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5])
            f0 = f1

        fail = 0.0
        if np.isfinite(x) and np.isfinite(v) and np.isfinite(P1) and np.isfinite(P2) \
                and np.isfinite(sp) and np.isfinite(spv):
            state[S_X, i] = x
            state[S_V, i] = v
            state[S_P1, i] = P1
            state[S_P2, i] = P2
            state[S_SPOOL, i] = sp
            state[S_SPOOL_V, i] = spv
            if abs(x) >= par[P_XS, i]:
                fail = 1.0
        else:
            fail = 2.0
        state[S_U, i] = u
        k_step = state[S_K, i] + 1.0
        state[S_K, i] = k_step
        # t from the step count, not by accumulation, so that t stays exactly k * dt over long episodes
        state[S_T, i] = k_step * dt
        _observe(state, par, sig, rng, out, i, ref)

        err = abs(state[S_X, i] - ref[0])
        e0 = par[P_E0, i]
        track = np.log1p(err / e0) / np.log1p(par[P_EMAX, i] / e0)
        out[O_REWARD, i] = 1.0 - min(track, 1.0) - par[P_CU, i] * a * a
        out[O_TERM, i] = 1.0 if fail > 0.0 else 0.0
        out[O_TRUNC, i] = 1.0 if (fail == 0.0 and k_step >= par[P_KMAX, i]) else 0.0
        out[O_FAIL, i] = fail
        out[O_CLIPPED, i] = clipped
