"""The layout of the kernel's buffer: which row of `buf` (N_ROWS, N) holds what of an env, named once.

Also the observation layouts per sensor set and the codes the kernel uses for sensor sets and failures.
"""

from __future__ import annotations

from enum import IntEnum, auto

from .params import MAX_DELAY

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
#: the failures that end an episode, by code (`info["failure_code"]`, the kernel's Out.failure row): "" none, then
#: the names the single env reports in `info["failure"]`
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
#: the SI value of one observation unit of each entry (its unit in `OBS_LAYOUT`): error 1e-6 m per um, x 1e-3 m
#: per mm, v 1e-3 m/s per mm/s, ..., P1 1e6 Pa per MPa. An entry times its factor is the signal in SI: how every
#: reader of the observation converts it (`baselines.base`, `agents.tasks`), each factor this one literal,
#: multiplied (never a division by its reciprocal, which differs in the last bit). u_prev is in u / u_max.
OBS_TO_SI = {"error": 1e-6, "x": 1e-3, "v": 1e-3, "a": 1e-3, "P1": 1e6, "P2": 1e6, "x_ref": 1e-3, "dx_ref": 1e-3,
             "d2x_ref": 1e-3, "d3x_ref": 1e-3, "d4x_ref": 1e-3}
#: the kernel's scaling SI -> observation units (`ehss_gym.physics`, multiplied): the reciprocals of `OBS_TO_SI`,
#: which are exactly the literals 1e6, 1e3 and 1e-6 the kernel always multiplied by (the reciprocal of each of these
#: powers of ten rounds to the other; tests/test_baselines.py checks it)
SI_TO_OBS = {name: 1.0 / unit for name, unit in OBS_TO_SI.items()}
