"""The batched EHSS simulation core: one compiled function that resets and steps N environments.

Everything of an env lives in one column of `buf` (N_ROWS, N): its evolving state, its parameters (written at
reset), its outputs (reward, flags, info) and its inputs (action, reset flag); its reference trajectory and
external force are the packed signals `sig[0, i]`, `sig[1, i]` (see `ehss_gym.signals`). One call of `run`
advances every env by one control period (or resets the flagged ones) and writes outputs and the float32
observation `obs[i]`. The single env is the batch of one, so single and vector envs run the same machine
code and give bit-identical results.

Why numba: the plant is 4 states with sqrt/sign nonlinearities and a time-varying force evaluated at every
RK4 stage; in numpy, per-step dispatch of small arrays costs ~20x CartPole's step, while a compiled loop over
envs (env-outer, substeps inner, each env in registers) costs about a microsecond per env-step on the article's
task, Python side included (results/benchmarks.md). Each env is integrated independently, with its own number
of substeps, so a batch result never depends on the others.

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
from .signals import signal_jet, signal_value

# Everything per env lives in one float64 buffer `buf` (N_ROWS, N), one column per env, in blocks:
# state (what evolves), parameters (plant and task settings, written at reset), outputs (info, reward, flags),
# and the inputs of a call (action, reset flag). One buffer keeps the kernel's call to four arguments, which is
# most of what a single-env step costs in dispatch.
S_X, S_V, S_P1, S_P2, S_SPOOL, S_SPOOL_V, S_T, S_K, S_U, S_F, S_NCLIP, S_RNG_SEED, S_RNG_COUNT, S_BUF = range(14)
N_STATE = S_BUF + MAX_DELAY

(P_M, P_A, P_K, P_FV, P_V01, P_V02, P_BETA, P_CT, P_KT, P_PS, P_PR, P_Q1, P_Q2, P_XS, P_PMIN,
 P_VORD, P_VTAU, P_VOM, P_VZ, P_VSIGN, P_VK, P_USAT, P_UDEAD, P_FC, P_FS, P_VS, P_VEPS,
 P_NX, P_QX, P_NP, P_QP, P_DELAY, P_NSUB,
 P_DT, P_UMAX, P_SENSORS, P_KMAX, P_E0, P_RSCALE, P_CU, P_END) = range(N_STATE, N_STATE + 41)

(O_REWARD, O_TERM, O_TRUNC, O_FAIL, O_T, O_X, O_V, O_P1, O_P2, O_XREF, O_ERR, O_U, O_NCLIP,
 O_CLIPPED, O_END) = range(P_END, P_END + 15)
I_ACT, I_RESET = O_END, O_END + 1
N_ROWS = I_RESET + 1

SENSORS = ("position", "pressure", "full")
FAILURES = ("", "stroke_end", "non_finite")

# observation layout per sensor set: (name, unit, bound); kinematic entries in mm-based units so that float32
# keeps nanometre resolution over the stroke, the error in micrometres so that it keeps 1e-7 relative
# precision however small it gets.
# bounds of the observation entries, in their observation units; the kernel clips to them
B_ERROR, B_X, B_V, B_A, B_P = 1e6, 1e3, 1e5, 1e7, 1e3
B_REF = (1e3, 1e5, 1e7, 1e9, 1e11)
_REF = [("x_ref", "mm", B_REF[0]), ("dx_ref", "mm/s", B_REF[1]), ("d2x_ref", "mm/s^2", B_REF[2]),
        ("d3x_ref", "mm/s^3", B_REF[3]), ("d4x_ref", "mm/s^4", B_REF[4])]
_HEAD = [("error", "um", B_ERROR), ("x", "mm", B_X)]
_PRESSURES = [("P1", "MPa", B_P), ("P2", "MPa", B_P)]
_U = [("u_prev", "u/u_max", 1.0)]
OBS_LAYOUT = {
    "position": _HEAD + _REF + _U,
    "pressure": _HEAD + _PRESSURES + _REF + _U,
    "full": _HEAD + [("v", "mm/s", B_V), ("a", "mm/s^2", B_A)] + _PRESSURES + _REF + _U,
}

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


@numba.njit(cache=True)
def _gauss(buf, i):
    """A standard normal draw (Box-Muller over splitmix64 of a per-env counter: the stream never depends on the
    batch it runs in). Not inlined: kept out of the noise-free hot path, where it cost ~60 ns per env-step."""
    seed = np.uint64(buf[S_RNG_SEED, i])
    count = buf[S_RNG_COUNT, i]
    buf[S_RNG_COUNT, i] = count + 2.0
    u1 = _splitmix(seed, np.uint64(count + 1.0))
    u2 = _splitmix(seed, np.uint64(count + 2.0))
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)


@numba.njit(cache=True)
def _splitmix(seed, count):
    """Uniform in (0, 1) from draw number `count` of stream `seed` (splitmix64 finaliser)."""
    z = seed + count * np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return (float(z >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@numba.njit(cache=True, inline="always")
def _measure(value, noise, quant, buf, i):
    if noise > 0.0:
        value += noise * _gauss(buf, i)
    if quant > 0.0:
        value = quant * np.round(value / quant)
    return value


@numba.njit(cache=True, inline="always")
def _plant_tuple(buf, i):
    return (buf[P_M, i], buf[P_A, i], buf[P_K, i], buf[P_FV, i], buf[P_V01, i], buf[P_V02, i],
            buf[P_BETA, i], buf[P_CT, i], buf[P_KT, i], buf[P_PS, i], buf[P_PR, i], buf[P_Q1, i],
            buf[P_Q2, i], int(buf[P_VORD, i]), buf[P_VTAU, i], buf[P_VOM, i], buf[P_VZ, i],
            int(buf[P_VSIGN, i]), buf[P_VK, i], buf[P_UDEAD, i], buf[P_FC, i], buf[P_FS, i],
            buf[P_VS, i], buf[P_VEPS, i])


@numba.njit(cache=True, inline="always")
def _put(obs, i, j, value, bound):
    """Observations stay finite and inside the space's bounds whatever the state does."""
    if not np.isfinite(value):
        value = 0.0
    obs[i, j] = min(max(value, -bound), bound)


@numba.njit(cache=True, inline="always")
def _observe(buf, sig, obs, i, ref):
    """Sensors, reference and info of env i at its current state (after a step or a reset)."""
    x = buf[S_X, i]
    v = buf[S_V, i]
    P1 = buf[S_P1, i]
    P2 = buf[S_P2, i]
    t = buf[S_T, i]
    signal_jet(sig[0, i], t, ref, 5)
    mode = int(buf[P_SENSORS, i])
    if mode == 2:
        xm, P1m, P2m = x, P1, P2
    else:
        xm = _measure(x, buf[P_NX, i], buf[P_QX, i], buf, i)
        P1m = _measure(P1, buf[P_NP, i], buf[P_QP, i], buf, i)
        P2m = _measure(P2, buf[P_NP, i], buf[P_QP, i], buf, i)
    _put(obs, i, 0, (xm - ref[0]) * 1e6, B_ERROR)
    _put(obs, i, 1, xm * 1e3, B_X)
    j = 2
    if mode == 2:
        _, a, _, _, _, _ = _rhs(x, v, P1, P2, buf[S_SPOOL, i], buf[S_SPOOL_V, i], buf[S_U, i],
                                signal_value(sig[1, i], t), _plant_tuple(buf, i))
        _put(obs, i, 2, v * 1e3, B_V)
        _put(obs, i, 3, a * 1e3, B_A)
        j = 4
    if mode >= 1:
        _put(obs, i, j, P1m * 1e-6, B_P)
        _put(obs, i, j + 1, P2m * 1e-6, B_P)
        j += 2
    for r in range(5):
        _put(obs, i, j + r, ref[r] * 1e3, B_REF[r])
    _put(obs, i, j + 5, buf[S_U, i] / buf[P_UMAX, i], 1.0)
    buf[O_T, i] = t
    buf[O_X, i] = x
    buf[O_V, i] = v
    buf[O_P1, i] = P1
    buf[O_P2, i] = P2
    buf[O_XREF, i] = ref[0]
    buf[O_ERR, i] = x - ref[0]
    buf[O_U, i] = buf[S_U, i]
    buf[O_NCLIP, i] = buf[S_NCLIP, i]


@numba.njit(cache=True, inline="always")
def _reset_env(buf, sig, i):
    seed = buf[S_RNG_SEED, i]
    for r in range(N_STATE):
        buf[r, i] = 0.0
    buf[S_RNG_SEED, i] = seed
    buf[S_P1, i] = 0.5 * (buf[P_PS, i] + buf[P_PR, i])
    buf[S_P2, i] = buf[S_P1, i]
    buf[S_F, i] = signal_value(sig[1, i], 0.0)


@numba.njit(cache=True)
def run(buf, sig, obs, mode):
    """Reset the envs with buf[I_RESET, i] != 0; if mode == 0 also step every other env by one control period
    with the normalised valve command buf[I_ACT, i] (finite; outside [-1, 1] it is clipped and counted).

    Writes the outputs rows of buf and obs[i] (float32) of every env it touched; mode == 1 resets the flagged
    envs and leaves the others alone.
    """
    ref = np.empty(5)
    for i in range(buf.shape[1]):
        if buf[I_RESET, i] != 0.0:
            _reset_env(buf, sig, i)
            _observe(buf, sig, obs, i, ref)
            buf[O_REWARD, i] = 0.0
            buf[O_TERM, i] = 0.0
            buf[O_TRUNC, i] = 0.0
            buf[O_FAIL, i] = 0.0
            buf[O_CLIPPED, i] = 0.0
            continue
        if mode != 0:
            continue
        a = buf[I_ACT, i]
        clipped = 0.0
        if a > 1.0:
            a = 1.0
            clipped = 1.0
        elif a < -1.0:
            a = -1.0
            clipped = 1.0
        buf[S_NCLIP, i] += clipped
        u_cmd = buf[P_UMAX, i] * a
        delay = int(buf[P_DELAY, i])
        if delay == 0:
            u = u_cmd
        else:
            u = buf[S_BUF + delay - 1, i]
            for j in range(delay - 1, 0, -1):
                buf[S_BUF + j, i] = buf[S_BUF + j - 1, i]
            buf[S_BUF, i] = u_cmd
        usat = buf[P_USAT, i]
        u = min(max(u, -usat), usat)

        p = _plant_tuple(buf, i)
        fsig = sig[1, i]
        x = buf[S_X, i]
        v = buf[S_V, i]
        P1 = buf[S_P1, i]
        P2 = buf[S_P2, i]
        sp = buf[S_SPOOL, i]
        spv = buf[S_SPOOL_V, i]
        k_step = buf[S_K, i]
        dt = buf[P_DT, i]
        t0 = k_step * dt
        n_sub = int(buf[P_NSUB, i])
        h = dt / n_sub
        Pmin = buf[P_PMIN, i]
        # the force at the end of the last step is the force at the start of this one (saves a third of the
        # force evaluations)
        f0 = buf[S_F, i]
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
            buf[S_X, i] = x
            buf[S_V, i] = v
            buf[S_P1, i] = P1
            buf[S_P2, i] = P2
            buf[S_SPOOL, i] = sp
            buf[S_SPOOL_V, i] = spv
            if abs(x) >= buf[P_XS, i]:
                fail = 1.0
        else:
            fail = 2.0
        buf[S_U, i] = u
        buf[S_F, i] = f0
        k_step += 1.0
        buf[S_K, i] = k_step
        # t from the step count, not by accumulation, so that t stays exactly k * dt over long episodes
        buf[S_T, i] = k_step * dt
        _observe(buf, sig, obs, i, ref)

        track = np.log1p(abs(buf[O_ERR, i]) / buf[P_E0, i]) * buf[P_RSCALE, i]
        buf[O_REWARD, i] = 1.0 - min(track, 1.0) - buf[P_CU, i] * a * a
        buf[O_TERM, i] = 1.0 if fail > 0.0 else 0.0
        buf[O_TRUNC, i] = 1.0 if (fail == 0.0 and k_step >= buf[P_KMAX, i]) else 0.0
        buf[O_FAIL, i] = fail
        buf[O_CLIPPED, i] = clipped
