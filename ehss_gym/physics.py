"""The per-env physics of the kernel: plant right-hand side, RK4, sensors, observation and reward of one env.

Plain Python functions, the one source of the simulation: `ehss_gym.kernel` compiles them with numba.njit for
the CPU and `ehss_gym.cuda` as numba-cuda device functions (`ehss_gym.targets.compile_for`), so they use only
what both targets compile (the math module, scalar arithmetic, array indexing; scratch arrays come from the
caller). numba's on-disk cache keys a compiled function on its own source file only, while the kernel's drivers
hold these functions' code: `targets.keyed_cache` keys them on this file, signals.py and layout.py too, so that
an edit here compiles them anew rather than loading the old physics. What follows describes the model.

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

import math

import numpy as np

from .layout import B_A, B_ERROR, B_P, B_REF, B_V, B_X, N_STATE, SI_TO_OBS, In, Out, Plant, State, Task
from .signals import signal_jet, signal_value

_TWO_OVER_PI = 2.0 / math.pi
#: SI -> observation units of the entries `_observe` writes (`layout.SI_TO_OBS`), as module-level floats: the
#: compiled kernel freezes them as constants
_OBS_ERROR, _OBS_X, _OBS_V, _OBS_A, _OBS_P1, _OBS_P2 = (SI_TO_OBS[k] for k in ("error", "x", "v", "a", "P1", "P2"))
_OBS_REF = tuple(SI_TO_OBS[k] for k in ("x_ref", "dx_ref", "d2x_ref", "d3x_ref", "d4x_ref"))


def _rhs(x, v, P1, P2, sp, spv, u, f, buf, i):
    """Time derivatives of (x, v, P1, P2, spool, spool rate) for valve input u [V] and force f [N], with the plant
    parameters of env i."""
    A = buf[Plant.A_p, i]
    Ps = buf[Plant.P_s, i]
    Pr = buf[Plant.P_r, i]
    kt = buf[Plant.k_t, i]
    Ct = buf[Plant.C_t, i]
    vord = int(buf[Plant.valve_order, i])
    udead = buf[Plant.u_dead, i]
    Fc = buf[Plant.F_c, i]
    Fs = buf[Plant.F_s, i]
    opening = u if vord == 0 else sp
    if udead > 0.0:
        mag = abs(opening) - udead
        opening = math.copysign(mag, opening) if mag > 0.0 else 0.0
    if buf[Plant.valve_sign, i] == 0.0:
        s = 1.0 if opening > 0.0 else (-1.0 if opening < 0.0 else 0.0)
    else:
        s = _TWO_OVER_PI * math.atan(buf[Plant.valve_K, i] * opening)
    g1 = math.sqrt(max(0.0, 0.5 * (Ps - Pr + (Ps - 2.0 * P1 + Pr) * s)))
    g2 = math.sqrt(max(0.0, 0.5 * (Ps - Pr - (Ps - 2.0 * P2 + Pr) * s)))
    PL = P1 - P2
    beta = buf[Plant.beta_e, i]
    dP1 = beta / (buf[Plant.V_01, i] + A * x) * (kt * g1 * opening - A * v - Ct * PL + buf[Plant.q_1, i])
    dP2 = beta / (buf[Plant.V_02, i] - A * x) * (A * v + Ct * PL - kt * g2 * opening - buf[Plant.q_2, i])
    force = A * PL - buf[Plant.k, i] * x - buf[Plant.f_v, i] * v + f
    if Fs > 0.0 or Fc > 0.0:
        force -= (Fc + (Fs - Fc) * math.exp(-(v / buf[Plant.v_s, i]) ** 2)) * math.tanh(v / buf[Plant.v_eps, i])
    dv = force / buf[Plant.m_p, i]
    if vord == 1:
        dsp = (u - sp) / buf[Plant.valve_tau, i]
        dspv = 0.0
    elif vord == 2:
        dsp = spv
        vom = buf[Plant.valve_omega, i]
        dspv = vom * vom * (u - sp) - 2.0 * buf[Plant.valve_zeta, i] * vom * spv
    else:
        dsp = 0.0
        dspv = 0.0
    return v, dv, dP1, dP2, dsp, dspv


def _gauss(buf, i):
    """A standard normal draw (Box-Muller over splitmix64 of a per-env counter: the stream never depends on the
    batch it runs in). Not inlined: kept out of the noise-free hot path, where it cost ~60 ns per env-step."""
    seed = np.uint64(buf[State.rng_seed, i])
    count = buf[State.rng_count, i]
    buf[State.rng_count, i] = count + 2.0
    u1 = _splitmix(seed, np.uint64(count + 1.0))
    u2 = _splitmix(seed, np.uint64(count + 2.0))
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


def _splitmix(seed, count):
    """Uniform in (0, 1) from draw number `count` of stream `seed` (splitmix64 finaliser)."""
    z = seed + count * np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return (float(z >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


def _measure(value, noise, quant, buf, i):
    if noise > 0.0:
        value += noise * _gauss(buf, i)
    if quant > 0.0:
        # round half to even, keeping the sign of a zero as np.round does (round() alone gives +0 for -0.3)
        q = value / quant
        value = quant * math.copysign(round(q), q)
    return value


def _put(obs, i, j, value, bound):
    """Observations stay finite and inside the space's bounds whatever the state does."""
    if not math.isfinite(value):
        value = 0.0
    obs[i, j] = min(max(value, -bound), bound)


def _observe(buf, sig, obs, i, ref, w):
    """Sensors, reference and info of env i at its current state (after a step or a reset)."""
    x = buf[State.x, i]
    v = buf[State.v, i]
    P1 = buf[State.P1, i]
    P2 = buf[State.P2, i]
    t = buf[State.t, i]
    signal_jet(sig[0, i], t, ref, 5, w)
    mode = int(buf[Task.sensors, i])
    if mode == 2:
        xm, P1m, P2m = x, P1, P2
    else:
        xm = _measure(x, buf[Plant.noise_x, i], buf[Plant.quant_x, i], buf, i)
        P1m = _measure(P1, buf[Plant.noise_P, i], buf[Plant.quant_P, i], buf, i)
        P2m = _measure(P2, buf[Plant.noise_P, i], buf[Plant.quant_P, i], buf, i)
    _put(obs, i, 0, (xm - ref[0]) * _OBS_ERROR, B_ERROR)
    _put(obs, i, 1, xm * _OBS_X, B_X)
    j = 2
    if mode == 2:
        _, a, _, _, _, _ = _rhs(x, v, P1, P2, buf[State.spool, i], buf[State.spool_v, i], buf[State.u, i],
                                signal_value(sig[1, i], t), buf, i)
        _put(obs, i, 2, v * _OBS_V, B_V)
        _put(obs, i, 3, a * _OBS_A, B_A)
        j = 4
    if mode >= 1:
        _put(obs, i, j, P1m * _OBS_P1, B_P)
        _put(obs, i, j + 1, P2m * _OBS_P2, B_P)
        j += 2
    for r in range(5):
        _put(obs, i, j + r, ref[r] * _OBS_REF[r], B_REF[r])
    _put(obs, i, j + 5, buf[State.u, i] / buf[Task.u_max, i], 1.0)
    buf[Out.t, i] = t
    buf[Out.x, i] = x
    buf[Out.v, i] = v
    buf[Out.P1, i] = P1
    buf[Out.P2, i] = P2
    buf[Out.x_ref, i] = ref[0]
    buf[Out.error, i] = x - ref[0]
    buf[Out.u, i] = buf[State.u, i]
    buf[Out.n_clipped, i] = buf[State.n_clipped, i]


def _reset_env(buf, sig, i):
    seed = buf[State.rng_seed, i]
    for r in range(State.x, N_STATE):
        buf[r, i] = 0.0
    buf[State.rng_seed, i] = seed
    buf[State.P1, i] = 0.5 * (buf[Plant.P_s, i] + buf[Plant.P_r, i])
    buf[State.P2, i] = buf[State.P1, i]
    buf[State.f, i] = signal_value(sig[1, i], 0.0)


def _run_env(buf, sig, obs, mode, i, ref, w):
    """Reset env i if buf[In.reset, i] != 0, else if mode == 0 step it by one control period (see `kernel.run`);
    `ref` (5) and `w` (3, 6) are scratch. The one body every driver calls, CPU or CUDA, so an env's result
    never depends on the driver, its batch or its thread."""
    if buf[In.reset, i] != 0.0:
        _reset_env(buf, sig, i)
        _observe(buf, sig, obs, i, ref, w)
        buf[Out.reward, i] = 0.0
        buf[Out.terminated, i] = 0.0
        buf[Out.truncated, i] = 0.0
        buf[Out.failure, i] = 0.0
        buf[Out.clipped, i] = 0.0
        return
    if mode != 0:
        return
    a = buf[In.action, i]
    clipped = 0.0
    if a > 1.0:
        a = 1.0
        clipped = 1.0
    elif a < -1.0:
        a = -1.0
        clipped = 1.0
    buf[State.n_clipped, i] += clipped
    u_cmd = buf[Task.u_max, i] * a
    delay = int(buf[Plant.delay_steps, i])
    if delay == 0:
        u = u_cmd
    else:
        u = buf[State.delay_line + delay - 1, i]
        for j in range(delay - 1, 0, -1):
            buf[State.delay_line + j, i] = buf[State.delay_line + j - 1, i]
        buf[State.delay_line, i] = u_cmd
    usat = buf[Plant.u_sat, i]
    u = min(max(u, -usat), usat)

    fsig = sig[1, i]
    x = buf[State.x, i]
    v = buf[State.v, i]
    P1 = buf[State.P1, i]
    P2 = buf[State.P2, i]
    sp = buf[State.spool, i]
    spv = buf[State.spool_v, i]
    k_step = buf[State.k, i]
    dt = buf[Task.dt, i]
    t0 = k_step * dt
    n_sub = int(buf[Plant.substeps, i])
    h = dt / n_sub
    Pmin = buf[Plant.P_min, i]
    # the force at the end of the last step is the force at the start of this one (saves a third of the
    # force evaluations)
    f0 = buf[State.f, i]
    for n in range(n_sub):
        t = t0 + n * h
        f_mid = signal_value(fsig, t + 0.5 * h)
        f1 = signal_value(fsig, t0 + (n + 1) * h)
        k1 = _rhs(x, v, P1, P2, sp, spv, u, f0, buf, i)
        k2 = _rhs(x + 0.5 * h * k1[0], v + 0.5 * h * k1[1], P1 + 0.5 * h * k1[2], P2 + 0.5 * h * k1[3],
                  sp + 0.5 * h * k1[4], spv + 0.5 * h * k1[5], u, f_mid, buf, i)
        k3 = _rhs(x + 0.5 * h * k2[0], v + 0.5 * h * k2[1], P1 + 0.5 * h * k2[2], P2 + 0.5 * h * k2[3],
                  sp + 0.5 * h * k2[4], spv + 0.5 * h * k2[5], u, f_mid, buf, i)
        k4 = _rhs(x + h * k3[0], v + h * k3[1], P1 + h * k3[2], P2 + h * k3[3],
                  sp + h * k3[4], spv + h * k3[5], u, f1, buf, i)
        c = h / 6.0
        x += c * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        v += c * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        P1 = max(P1 + c * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]), Pmin)
        P2 = max(P2 + c * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]), Pmin)
        sp += c * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
        spv += c * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5])
        f0 = f1

    fail = 0.0
    if math.isfinite(x) and math.isfinite(v) and math.isfinite(P1) and math.isfinite(P2) \
            and math.isfinite(sp) and math.isfinite(spv):
        buf[State.x, i] = x
        buf[State.v, i] = v
        buf[State.P1, i] = P1
        buf[State.P2, i] = P2
        buf[State.spool, i] = sp
        buf[State.spool_v, i] = spv
        if abs(x) >= buf[Plant.x_stroke, i]:
            fail = 1.0
    else:
        fail = 2.0
    buf[State.u, i] = u
    buf[State.f, i] = f0
    k_step += 1.0
    buf[State.k, i] = k_step
    # t from the step count, not by accumulation, so that t stays exactly k * dt over long episodes
    buf[State.t, i] = k_step * dt
    _observe(buf, sig, obs, i, ref, w)

    track = math.log1p(abs(buf[Out.error, i]) / buf[Task.reward_e0, i]) * buf[Task.reward_scale, i]
    buf[Out.reward, i] = 1.0 - min(track, 1.0) - buf[Task.reward_effort, i] * a * a
    buf[Out.terminated, i] = 1.0 if fail > 0.0 else 0.0
    buf[Out.truncated, i] = 1.0 if (fail == 0.0 and k_step >= buf[Task.max_steps, i]) else 0.0
    buf[Out.failure, i] = fail
    buf[Out.clipped, i] = clipped


#: the shared source, in call order
SOURCE = (_rhs, _gauss, _splitmix, _measure, _put, _observe, _reset_env, _run_env)
