"""The GPU path: the kernel's physics compiled as numba-cuda device functions, one CUDA thread per env.

`CudaVectorEnv` runs the task of `ehss_gym.EHSSVectorEnv` on a GPU from the same physics source
(`ehss_gym.physics` and the signal functions of `ehss_gym.signals`, compiled by `ehss_gym.targets.compile_for`):
no second copy of the plant, RK4, sensors or reward. Scenarios are drawn on the host by the same `Batch.load` as
on the CPU, so env i reset with seed s + i runs the scenario of the CPU env seeded s + i, and agrees with it to
rounding (the CUDA math library's last bits; on numba's CUDA simulator, which runs the device code as Python on
the CPU, exactly).

The per-step arrays stay on the device: `reset` and `step` return numba device arrays, which torch (or CuPy, JAX)
takes without a copy through their `__cuda_array_interface__`: `torch.as_tensor(obs, device="cuda")`. Needs the
`cuda` extra (numba-cuda) and, on a machine without a CUDA toolkit, the toolkit's wheels (`pip install
'numba-cuda[cu12]'` or `[cu13]`, matching the driver).
"""

from __future__ import annotations

import importlib.util
from typing import Any

import numpy as np

from . import layout as L
from . import physics, signals
from .extras import MissingExtraError
from .targets import compile_for
from .task import Batch, TaskConfig

try:  # a module global, which numba's CUDA simulator replaces by its own inside kernels
    from numba import cuda
except ImportError:
    cuda = None

#: threads per CUDA block
THREADS_PER_BLOCK = 128

_kernels: dict[str, Any] = {}


def _cuda() -> Any:
    """numba's CUDA target as numba-cuda provides it (numba's own, deprecated, is not used), or
    `MissingExtraError` naming the extra."""
    if cuda is None or importlib.util.find_spec("numba_cuda") is None:
        raise MissingExtraError("the GPU path (ehss_gym.cuda) needs numba-cuda, which is not installed: "
                                "pip install 'ehss-gym[cuda]'")
    return cuda


def gpu_available() -> str | None:
    """None if a CUDA GPU can run the kernel here, else the reason in one line (the simulator is not a GPU)."""
    try:
        _cuda()
    except ImportError as exc:
        return str(exc)
    import numba

    if numba.config.ENABLE_CUDASIM:
        return "no GPU: NUMBA_ENABLE_CUDASIM=1 selects numba's CUDA simulator, which runs on the CPU"
    if not cuda.is_available():
        return "no CUDA GPU found (numba.cuda.is_available() is False)"
    return None


def _compiled() -> dict[str, Any]:
    """The CUDA kernels, compiled at first use (device code is compiled when a kernel is first launched)."""
    if _kernels:
        return _kernels
    _cuda()
    from numba import float64

    def device(f: Any) -> Any:
        return cuda.jit(device=True)(f)

    run_env = compile_for(physics.SOURCE, device, compile_for(signals.SOURCE, device))["_run_env"]

    @cuda.jit
    def run(buf, sig, obs, mode):
        i = cuda.grid(1)
        if i < buf.shape[1]:
            ref = cuda.local.array(5, float64)
            w = cuda.local.array((3, 6), float64)
            run_env(buf, sig, obs, mode, i, ref, w)

    @cuda.jit
    def scatter(buf, sig, cols, sigs, idx):
        """Columns `cols` (N_ROWS, k) and signals `sigs` (2, k, SIG_LEN) into envs idx (k) of buf and sig."""
        j = cuda.grid(1)
        if j < idx.shape[0]:
            i = idx[j]
            for r in range(buf.shape[0]):
                buf[r, i] = cols[r, j]
            for s in range(2):
                for k in range(sig.shape[2]):
                    sig[s, i, k] = sigs[s, j, k]

    @cuda.jit
    def set_actions(buf, actions):
        """The step's actions in, every reset flag cleared (`CudaVectorEnv._load` sets those it wants after)."""
        i = cuda.grid(1)
        if i < buf.shape[1]:
            buf[L.In.action, i] = actions[i]
            buf[L.In.reset, i] = 0.0

    _kernels.update(run=run, scatter=scatter, set_actions=set_actions)
    return _kernels


class CudaVectorEnv:
    """N envs of one task on the GPU, one CUDA thread each; the task kwargs of `EHSSEnv` (see its docstring).

    `reset(seed=s)` seeds env i with s + i as `EHSSVectorEnv` does and returns the first observation;
    `step(actions)` takes N normalised valve commands (a device array such as a CUDA torch tensor, or a host
    array; shape (N,) or (N, 1)) and returns (obs, reward, terminated, truncated): device arrays of shapes
    (N, n_obs) float32 and (N,) float64 (flags 1.0 or 0.0). Autoreset as `EHSSVectorEnv`'s default: the step
    after an env's episode ended resets it (a new scenario drawn on the host), returns its first observation
    with reward 0 and ignores its action. `info()` gives the info entries of `layout.INFO_KEYS` as device rows.

    Copies (`copy.deepcopy`, pickle) continue exactly as the original would, on the device of the process that
    makes or loads them.

    Actions are not checked on the device (that would cost a copy to the host every step): a non-finite one
    ends that env's episode as "non_finite" one step later, as the kernel defines. The arrays returned are
    views of the env's own buffers, overwritten by the next step: copy what must be kept.
    """

    def __init__(self, num_envs: int, **kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self._k = _compiled()
        self.cuda = _cuda()
        self.num_envs = int(num_envs)
        self.config = TaskConfig(**kwargs)
        self._host = Batch(self.config, self.num_envs)
        # rows contiguous over envs (C order), so that neighbouring threads read neighbouring addresses
        self.buf = self.cuda.to_device(np.ascontiguousarray(self._host.buf))
        self.sig = self.cuda.to_device(self._host.sig)
        self.obs = self.cuda.device_array((self.num_envs, self._host.n_obs), dtype=np.float32)
        self._ended = np.zeros(self.num_envs, dtype=bool)

    def __getstate__(self) -> dict[str, Any]:
        """The env's state for `copy.deepcopy` and pickle: the device arrays as host arrays, without the kernels and
        the CUDA module, which `__setstate__` takes again (and sends the arrays back to the device); a copy continues
        exactly as the original would."""
        state = self.__dict__.copy()
        del state["_k"], state["cuda"]
        for name in ("buf", "sig", "obs"):
            state[name] = state[name].copy_to_host()
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._k = _compiled()
        self.cuda = _cuda()
        for name in ("buf", "sig", "obs"):
            setattr(self, name, self.cuda.to_device(state[name]))

    def reset(self, *, seed: int | None = None) -> Any:
        """Reset every env (env i with seed `seed + i`); returns the first observations (device, (N, n_obs))."""
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
            raise ValueError(f"seed must be None or an int, got {seed!r}")
        for i in range(self.num_envs):
            if seed is not None or self._host.rngs[i] is None:
                self._host.seed(i, None if seed is None else int(seed) + i)
        self._load(np.arange(self.num_envs))
        self._launch(1)
        self._ended[:] = False
        return self.obs

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any]:
        """One control period of every env (see the class docstring); returns (obs, reward, terminated,
        truncated) as device arrays."""
        n = self.num_envs
        if hasattr(actions, "__cuda_array_interface__"):  # a torch CUDA tensor, CuPy or numba device array
            actions = self.cuda.as_cuda_array(actions)
        elif not hasattr(actions, "copy_to_host"):  # a host array (a simulator's device array is taken as is)
            actions = np.ascontiguousarray(actions, dtype=np.float64)
        shape = tuple(actions.shape)
        if shape not in ((n,), (n, 1)):
            raise ValueError(f"actions must have shape ({n},) or ({n}, 1), got {shape}")
        if isinstance(actions, np.ndarray):
            actions = self.cuda.to_device(actions)
        self._k["set_actions"][self._grid(n)](self.buf, actions.reshape(n))
        resets = np.flatnonzero(self._ended)
        if len(resets):
            self._load(resets)
        self._launch(0)
        flags = self.buf[L.Out.terminated:L.Out.truncated + 1].copy_to_host()
        self._ended = (flags[0] != 0.0) | (flags[1] != 0.0)
        return self.obs, self.buf[L.Out.reward], self.buf[L.Out.terminated], self.buf[L.Out.truncated]

    def info(self) -> dict[str, Any]:
        """The info entries of `layout.INFO_KEYS` (true state, reference, error, applied voltage...) as device
        rows (N,), views overwritten by the next step."""
        return {key: self.buf[row] for key, row in L.INFO_ROWS}

    def _load(self, idx: np.ndarray) -> None:
        """New scenarios for envs `idx`, drawn on the host and sent to the device with their reset flags set."""
        host = self._host
        for i in idx:
            host.load(int(i))
        cols = np.ascontiguousarray(host.buf[:, idx])
        cols[L.In.reset] = 1.0
        sigs = np.ascontiguousarray(host.sig[:, idx])
        self._k["scatter"][self._grid(len(idx))](self.buf, self.sig, self.cuda.to_device(cols),
                                                       self.cuda.to_device(sigs),
                                                       self.cuda.to_device(idx.astype(np.int64)))

    def _launch(self, mode: int) -> None:
        self._k["run"][self._grid(self.num_envs)](self.buf, self.sig, self.obs, mode)

    @staticmethod
    def _grid(n: int) -> tuple[int, int]:
        """(blocks, threads per block) covering n threads; small batches get one block of n (the simulator
        runs every thread of a block, idle or not, as a Python thread)."""
        threads = min(THREADS_PER_BLOCK, n)
        return (n + threads - 1) // threads, threads
