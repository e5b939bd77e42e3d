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
task, Python side included (results/benchmarks.md). Each env is integrated independently, with its own number
of substeps, so a batch result never depends on the others, nor on how many threads share the batch.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numba
import numpy as np

from . import physics, signals
from .targets import compile_for, cpu_jit

# numba's own choice would be OpenMP where libgomp is found, whose threads spin while they wait: on a busy machine
# (measured on 2 shared cores) that made 2 threads 5x slower than one, where workqueue's gave 1.4x faster. Only if
# the user has not chosen a layer; workqueue's one limit is that two Python threads must not call the threaded
# kernel at once (set NUMBA_THREADING_LAYER=omp or tbb for that).
if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"

_run_env = compile_for(physics.SOURCE, cpu_jit(physics.INLINE), signals.CPU)["_run_env"]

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
    w = np.empty((3, 6))
    for i in range(buf.shape[1]):
        _run_env(buf, sig, obs, mode, i, ref, w)


@numba.njit(cache=True, parallel=True)
def run_threads(buf, sig, obs, mode):
    """`run` with blocks of BLOCK envs spread over numba's threads (`numba.set_num_threads`); bit for bit the
    same per env."""
    n = buf.shape[1]
    for block in numba.prange((n + BLOCK - 1) // BLOCK):
        ref = np.empty(5)
        w = np.empty((3, 6))
        for i in range(block * BLOCK, min(n, (block + 1) * BLOCK)):
            _run_env(buf, sig, obs, mode, i, ref, w)


def compiled_for(dispatcher: numba.core.registry.CPUDispatcher, *args: object) -> Callable[..., None]:
    """`dispatcher`'s machine code for exactly these arguments' types (compiled, or loaded from numba's cache, if
    need be), to be called with arguments of those types only: it skips numba's type dispatch, which costs about
    0.2 us a call, an eighth of a single env's step."""
    return dispatcher.compile(tuple(numba.typeof(a) for a in args))

