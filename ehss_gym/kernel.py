"""The batched EHSS simulation core on the CPU: one compiled call that resets and steps N environments.

Everything of an env lives in one column of `buf` (N_ROWS, N) (rows named in `ehss_gym.layout`): its evolving
state, its parameters (written at reset), its outputs (reward, flags, info) and its inputs (action, reset flag);
its reference trajectory and external force are the packed signals `sig[0, i]`, `sig[1, i]` (see
`ehss_gym.signals`). One call of `run` advances every env by one control period (or resets the flagged ones) and
writes outputs and the float32 observation `obs[i]`. The single env is the batch of one, so single and vector
envs run the same machine code and give bit-identical results. The per-env physics is `ehss_gym.physics`,
compiled here with numba.njit and by `ehss_gym.cuda` for GPUs from the same source.

Why numba: the plant is 4 states with sqrt/sign nonlinearities and a time-varying force evaluated at every
RK4 stage; in numpy, per-step dispatch of small arrays costs ~20x CartPole's step, while a compiled loop over
envs (env-outer, substeps inner, each env in registers) costs about a microsecond per env-step on the article's
task, Python side included (results/throughput.md). Each env is integrated independently, with its own number
of substeps, so a batch result never depends on the others, nor on how many threads share the batch.

The kernels and the physics they call are compiled without numba's reference counting (`targets.NRT_OFF`): they
allocate nothing (the caller hands in the scratch, `scratch`), and the counting of every array view they take
(a signal, a scratch row) cost an atomic increment and decrement each, about a quarter of a single env's kernel
call on 2 shared cores (a perf profile: 23 % of its samples in NRT_incref/NRT_decref).
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable

import numba
import numpy as np
from numba.core import event
from numba.np.unsafe.ndarray import to_fixed_tuple

from . import physics, signals
from .layout import N_OUT, In, Out
from .targets import NRT_OFF, compile_for, cpu_jit, keyed_cache

# numba's own choice would be OpenMP where libgomp is found, whose threads spin while they wait: on a busy machine
# (measured on 2 shared cores) that made 2 threads 5x slower than one, where workqueue's gave 1.4x faster. Only if
# the user has not chosen a layer; workqueue's one limit is that two Python threads must not call the threaded
# kernel at once (set NUMBA_THREADING_LAYER=omp or tbb for that).
if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"

_run_env = compile_for(physics.SOURCE, cpu_jit(), signals.CPU)["_run_env"]

_N_INFO = N_OUT - Out.t
#: where the info rows start in `step_one`'s output tuple
STEP_INFO = 5

#: envs per block of the threaded driver: enough to amortise a block's scheduling
BLOCK = 64


@numba.njit(cache=True, **NRT_OFF)
def run(buf, sig, obs, mode, scr):
    """Reset the envs with buf[In.reset, i] != 0; if mode == 0 also step every other env by one control period
    with the normalised valve command buf[In.action, i] (finite; outside [-1, 1] it is clipped and counted).

    Writes the outputs rows of buf and obs[i] (float32) of every env it touched; mode == 1 resets the flagged
    envs and leaves the others alone; `scr` is scratch (`scratch`). One thread; `run_threads` is the same on
    numba's threads.
    """
    for i in range(buf.shape[1]):
        _run_env(buf, sig, obs, mode, i, scr[0, 3, :5], scr[0, :3])


@numba.njit(cache=True, parallel=True, **NRT_OFF)
def run_threads(buf, sig, obs, mode, scr):
    """`run` with blocks of BLOCK envs spread over numba's threads (`numba.set_num_threads`); bit for bit the
    same per env."""
    n = buf.shape[1]
    for block in numba.prange((n + BLOCK - 1) // BLOCK):
        for i in range(block * BLOCK, min(n, (block + 1) * BLOCK)):
            _run_env(buf, sig, obs, mode, i, scr[block, 3, :5], scr[block, :3])


@numba.njit(cache=True, **NRT_OFF)
def step_one(buf, sig, scr, obs, action):
    """Step env 0 with the normalised valve command `action` (or reset it, if its reset flag is set: `run` with
    mode 0 on a batch of one), writing its observation into the 1-D float32 array `obs`; returns its outputs as
    one flat tuple: reward, terminated, truncated, failure code, clipped, then the info rows buf[Out.t:N_OUT, 0],
    flags as bools. The single env's step, and its reset (so that it compiles one kernel): the action as an
    argument and the outputs as Python objects spare it writing the one and reading and converting the others
    itself; the observation into an array of the caller's, so that it hands out a fresh array without copying
    one; one flat tuple, since each tuple boxed costs about 30 ns."""
    buf[In.action, 0] = action
    _run_env(buf, sig, obs[None, :], 0, 0, scr[0, 3, :5], scr[0, :3])
    return (buf[Out.reward, 0], buf[Out.terminated, 0] != 0.0, buf[Out.truncated, 0] != 0.0,
            int(buf[Out.failure, 0]), buf[Out.clipped, 0] != 0.0) + to_fixed_tuple(buf[Out.t:N_OUT, 0], _N_INFO)


@numba.njit(cache=True, **NRT_OFF)
def all_finite(x):
    """Whether every entry of the 1-D array `x` is finite (numpy's isfinite().all() costs 20x this call)."""
    for value in x:
        if not math.isfinite(value):
            return False
    return True


# the drivers hold the physics' machine code: their cached code is keyed on its source files too
keyed_cache(run)
keyed_cache(run_threads)
keyed_cache(step_one)


class _CompileNotice(event.Listener):
    """A line on stderr when numba starts compiling one of the drivers, not when it loads one from its cache:
    the first use of a kernel (per cache: ehss_gym/__pycache__, or NUMBA_CACHE_DIR) waits that long in
    silence otherwise."""

    def on_start(self, ev: event.Event) -> None:
        dispatcher = ev.data["dispatcher"]
        if COMPILE_NOTICE and dispatcher in (run, run_threads, step_one):
            print(f"ehss_gym: compiling the plant kernel {dispatcher.__name__} (numba, {COMPILE_SECONDS} on "
                  "first use; cached afterwards)...", file=sys.stderr, flush=True)

    def on_end(self, ev: event.Event) -> None:
        pass


#: whether the notice is printed (`ehss_gym.cli` turns it off with --quiet)
COMPILE_NOTICE = True
#: how long a driver compiles on an idle 2-core machine, as the notice says
COMPILE_SECONDS = "about 10 s"
event.register("numba:compile", _CompileNotice())


def scratch(n: int) -> np.ndarray:
    """The kernels' scratch for a batch of `n` envs: per block of BLOCK envs, the work rows of the signal jets
    (rows 0-2) and the reference jet (row 3)."""
    return np.empty(((n + BLOCK - 1) // BLOCK, 4, 6))


def compiled_for(dispatcher: numba.core.registry.CPUDispatcher, *args: object) -> Callable[..., None]:
    """`dispatcher`'s machine code for exactly these arguments' types (compiled, or loaded from numba's cache, if
    need be), to be called with arguments of those types only: it skips numba's type dispatch, which costs about
    0.2 us a call, an eighth of a single env's step."""
    return dispatcher.compile(tuple(numba.typeof(a) for a in args))

