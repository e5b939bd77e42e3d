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

import os
from enum import IntEnum, auto

import numba
import numpy as np

from .params import MAX_DELAY
from .signals import signal_jet, signal_value

# numba's own choice would be OpenMP where libgomp is found, whose threads spin while they wait: on a busy machine
# (measured on 2 shared cores) that made 2 threads 5x slower than one, where workqueue's gave 1.4x faster. Only if
# the user has not chosen a layer; workqueue's one limit is that two Python threads must not call the threaded
# kernel at once (set NUMBA_THREADING_LAYER=omp or tbb for that).
if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"

# Everything per env lives in one float64 buffer `buf` (N_ROWS, N), one column per env, in blocks: the outputs
# of a call (reward, flags, info), its inputs, the state (what evolves), and the plant parameters and task
# settings (written at reset). One buffer keeps the kernel's call to four arguments, which is most of what a
# single-env step costs in dispatch. Each block is an IntEnum whose members name its rows: numba folds
# `buf[Plant.beta_e, i]` to a constant row, and the packing (`ehss_gym.task`) and the info dicts are generated
# from the member names, so a row is named in one place only.


class Out(IntEnum):
    """Rows of the outputs of a call, first in `buf` so that a copy of `buf[:N_OUT]` is indexed by these names:
    reward, flags, then the info entries named by their info keys (from `t` on, in INFO_KEYS' order)."""

    reward = 0
    terminated = auto()
    truncated = auto()
    failure = auto()  # index in FAILURES
    clipped = auto()  # this step's action was clipped
    t = auto()
    x = auto()
    v = auto()
    P1 = auto()
    P2 = auto()
    x_ref = auto()
    error = auto()
    u = auto()
    n_clipped = auto()


N_OUT = Out.n_clipped + 1


class In(IntEnum):
    """Rows of the inputs of a call."""

    action = Out.n_clipped + 1
    reset = auto()


class State(IntEnum):
    """Rows of the evolving state; `delay_line` is the first of MAX_DELAY rows of held valve commands."""

    x = In.reset + 1  # position [m]
    v = auto()  # velocity [m/s]
    P1 = auto()  # chamber pressures [Pa]
    P2 = auto()
    spool = auto()  # spool position (in valve-input volts) and its rate, with spool dynamics on
    spool_v = auto()
    t = auto()  # time [s]
    k = auto()  # control steps since the reset
    u = auto()  # valve voltage applied over the last period [V]
    f = auto()  # external force at t [N]
    n_clipped = auto()  # clipped actions so far
    rng_seed = auto()  # the sensor-noise stream and its draw counter
    rng_count = auto()
    delay_line = auto()


N_STATE = State.delay_line + MAX_DELAY


class Plant(IntEnum):
    """Rows of the plant parameters, named by their `PlantParams` fields (valve_sign by its index in
    params.VALVE_SIGNS); `substeps` is `PlantParams.substeps(dt)`."""

    m_p = N_STATE
    A_p = auto()
    k = auto()
    f_v = auto()
    V_01 = auto()
    V_02 = auto()
    beta_e = auto()
    C_t = auto()
    k_t = auto()
    P_s = auto()
    P_r = auto()
    q_1 = auto()
    q_2 = auto()
    x_stroke = auto()
    P_min = auto()
    valve_order = auto()
    valve_tau = auto()
    valve_omega = auto()
    valve_zeta = auto()
    valve_sign = auto()
    valve_K = auto()
    u_sat = auto()
    u_dead = auto()
    F_c = auto()
    F_s = auto()
    v_s = auto()
    v_eps = auto()
    noise_x = auto()
    quant_x = auto()
    noise_P = auto()
    quant_P = auto()
    delay_steps = auto()
    substeps = auto()


class Task(IntEnum):
    """Rows of the task settings, named by their `ehss_gym.task.TaskConfig` attributes (sensors by its index in
    SENSORS)."""

    dt = Plant.substeps + 1
    u_max = auto()
    sensors = auto()
    max_steps = auto()
    reward_e0 = auto()
    reward_scale = auto()
    reward_effort = auto()


N_ROWS = Task.reward_effort + 1
#: the info keys every reset and step reports, in the order of their rows (from Out.t to the end of Out)
INFO_KEYS = tuple(row.name for row in Out if row >= Out.t)
#: (info key, row as a plain int) pairs: the single env builds its info from these, since looking up an IntEnum
#: member costs Python ~0.2 us, a sizeable share of a step
INFO_ROWS = tuple((row.name, int(row)) for row in Out if row >= Out.t)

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
        opening = np.copysign(mag, opening) if mag > 0.0 else 0.0
    if buf[Plant.valve_sign, i] == 0.0:
        s = 1.0 if opening > 0.0 else (-1.0 if opening < 0.0 else 0.0)
    else:
        s = _TWO_OVER_PI * np.arctan(buf[Plant.valve_K, i] * opening)
    g1 = np.sqrt(max(0.0, 0.5 * (Ps - Pr + (Ps - 2.0 * P1 + Pr) * s)))
    g2 = np.sqrt(max(0.0, 0.5 * (Ps - Pr - (Ps - 2.0 * P2 + Pr) * s)))
    PL = P1 - P2
    beta = buf[Plant.beta_e, i]
    dP1 = beta / (buf[Plant.V_01, i] + A * x) * (kt * g1 * opening - A * v - Ct * PL + buf[Plant.q_1, i])
    dP2 = beta / (buf[Plant.V_02, i] - A * x) * (A * v + Ct * PL - kt * g2 * opening - buf[Plant.q_2, i])
    force = A * PL - buf[Plant.k, i] * x - buf[Plant.f_v, i] * v + f
    if Fs > 0.0 or Fc > 0.0:
        force -= (Fc + (Fs - Fc) * np.exp(-(v / buf[Plant.v_s, i]) ** 2)) * np.tanh(v / buf[Plant.v_eps, i])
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


@numba.njit(cache=True)
def _gauss(buf, i):
    """A standard normal draw (Box-Muller over splitmix64 of a per-env counter: the stream never depends on the
    batch it runs in). Not inlined: kept out of the noise-free hot path, where it cost ~60 ns per env-step."""
    seed = np.uint64(buf[State.rng_seed, i])
    count = buf[State.rng_count, i]
    buf[State.rng_count, i] = count + 2.0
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
def _put(obs, i, j, value, bound):
    """Observations stay finite and inside the space's bounds whatever the state does."""
    if not np.isfinite(value):
        value = 0.0
    obs[i, j] = min(max(value, -bound), bound)


@numba.njit(cache=True, inline="always")
def _observe(buf, sig, obs, i, ref):
    """Sensors, reference and info of env i at its current state (after a step or a reset)."""
    x = buf[State.x, i]
    v = buf[State.v, i]
    P1 = buf[State.P1, i]
    P2 = buf[State.P2, i]
    t = buf[State.t, i]
    signal_jet(sig[0, i], t, ref, 5)
    mode = int(buf[Task.sensors, i])
    if mode == 2:
        xm, P1m, P2m = x, P1, P2
    else:
        xm = _measure(x, buf[Plant.noise_x, i], buf[Plant.quant_x, i], buf, i)
        P1m = _measure(P1, buf[Plant.noise_P, i], buf[Plant.quant_P, i], buf, i)
        P2m = _measure(P2, buf[Plant.noise_P, i], buf[Plant.quant_P, i], buf, i)
    _put(obs, i, 0, (xm - ref[0]) * 1e6, B_ERROR)
    _put(obs, i, 1, xm * 1e3, B_X)
    j = 2
    if mode == 2:
        _, a, _, _, _, _ = _rhs(x, v, P1, P2, buf[State.spool, i], buf[State.spool_v, i], buf[State.u, i],
                                signal_value(sig[1, i], t), buf, i)
        _put(obs, i, 2, v * 1e3, B_V)
        _put(obs, i, 3, a * 1e3, B_A)
        j = 4
    if mode >= 1:
        _put(obs, i, j, P1m * 1e-6, B_P)
        _put(obs, i, j + 1, P2m * 1e-6, B_P)
        j += 2
    for r in range(5):
        _put(obs, i, j + r, ref[r] * 1e3, B_REF[r])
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


@numba.njit(cache=True, inline="always")
def _reset_env(buf, sig, i):
    seed = buf[State.rng_seed, i]
    for r in range(State.x, N_STATE):
        buf[r, i] = 0.0
    buf[State.rng_seed, i] = seed
    buf[State.P1, i] = 0.5 * (buf[Plant.P_s, i] + buf[Plant.P_r, i])
    buf[State.P2, i] = buf[State.P1, i]
    buf[State.f, i] = signal_value(sig[1, i], 0.0)


@numba.njit(cache=True, inline="always")
def _run_env(buf, sig, obs, mode, i, ref):
    """`run` for env i alone (`ref`: scratch for its reference jet); the one body every driver calls, so an env's
    result never depends on the driver, its batch or its thread."""
    if buf[In.reset, i] != 0.0:
        _reset_env(buf, sig, i)
        _observe(buf, sig, obs, i, ref)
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
    if np.isfinite(x) and np.isfinite(v) and np.isfinite(P1) and np.isfinite(P2) \
            and np.isfinite(sp) and np.isfinite(spv):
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
    _observe(buf, sig, obs, i, ref)

    track = np.log1p(abs(buf[Out.error, i]) / buf[Task.reward_e0, i]) * buf[Task.reward_scale, i]
    buf[Out.reward, i] = 1.0 - min(track, 1.0) - buf[Task.reward_effort, i] * a * a
    buf[Out.terminated, i] = 1.0 if fail > 0.0 else 0.0
    buf[Out.truncated, i] = 1.0 if (fail == 0.0 and k_step >= buf[Task.max_steps, i]) else 0.0
    buf[Out.failure, i] = fail
    buf[Out.clipped, i] = clipped


#: envs per block of the threaded driver: enough to amortise a block's scratch and scheduling
BLOCK = 64


@numba.njit(cache=True)
def run(buf, sig, obs, mode):
    """Reset the envs with buf[In.reset, i] != 0; if mode == 0 also step every other env by one control period
    with the normalised valve command buf[In.action, i] (finite; outside [-1, 1] it is clipped and counted).

    Writes the outputs rows of buf and obs[i] (float32) of every env it touched; mode == 1 resets the flagged
    envs and leaves the others alone. One thread; `run_threads` is the same on numba's threads.
    """
    ref = np.empty(5)
    for i in range(buf.shape[1]):
        _run_env(buf, sig, obs, mode, i, ref)


@numba.njit(cache=True, parallel=True)
def run_threads(buf, sig, obs, mode):
    """`run` with blocks of BLOCK envs spread over numba's threads (`numba.set_num_threads`); bit for bit the
    same per env."""
    n = buf.shape[1]
    for block in numba.prange((n + BLOCK - 1) // BLOCK):
        ref = np.empty(5)
        for i in range(block * BLOCK, min(n, (block + 1) * BLOCK)):
            _run_env(buf, sig, obs, mode, i, ref)
