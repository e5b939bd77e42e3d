"""The tracking task on top of the plant: settings, spaces, and the batch both envs run on.

`TaskConfig` is the plain data of a task (what the env kwargs set); `Batch` holds the kernel's arrays for N
environments, loads a scenario into a column, and calls the kernel once per step for the whole batch. The
reward, observation and termination themselves are computed inside the kernel (`ehss_gym.kernel`), next to
the state, so that a step costs one compiled call; their definitions are documented in `ehss_gym.env`.
"""

from __future__ import annotations

import dataclasses
import math
import operator
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from . import kernel as K
from . import layout as L
from .params import VALVE_SIGNS, PlantParams
from .scenario import DEFAULT_RANGES, Scenario, ScenarioSampler
from .signals import SIG_LEN, Signal


@dataclass(frozen=True)
class TaskConfig:
    """Settings of a tracking task; every field is an env kwarg (see `ehss_gym.env.EHSSEnv`)."""

    trajectory: str | dict | Signal = "mixed"
    force: str | dict | Signal = "mixed"
    randomize: bool = True
    ranges: dict[str, tuple] | None = None
    params: PlantParams | dict | None = None
    sensors: str = "pressure"
    control_rate: float = 1000.0
    duration: float = 5.0
    u_max: float = 10.0
    reward_e0: float = 1e-6
    reward_emax: float = 1e-2
    reward_effort: float = 0.01
    sampler: ScenarioSampler = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.sensors not in L.SENSORS:
            raise ValueError(f"sensors must be one of {L.SENSORS}, got {self.sensors!r}")
        for name in ("control_rate", "duration", "u_max", "reward_e0", "reward_emax"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if isinstance(self.reward_effort, bool) or not isinstance(self.reward_effort, (int, float)) \
                or not math.isfinite(self.reward_effort) or self.reward_effort < 0:
            raise ValueError(f"reward_effort must be a finite number >= 0, got {self.reward_effort!r}")
        if not isinstance(self.randomize, bool):
            raise TypeError(f"randomize must be True or False, got {self.randomize!r}")
        steps = self.duration * self.control_rate
        if steps < 1 or abs(steps - round(steps)) > 1e-6 * steps:
            raise ValueError(f"duration * control_rate must be a whole number of steps >= 1, got "
                             f"{self.duration!r} s * {self.control_rate!r} Hz = {steps!r}")
        params = self.params
        if params is None:
            params = PlantParams()
        elif isinstance(params, dict):
            params = PlantParams.from_dict(params)
        elif not isinstance(params, PlantParams):
            raise TypeError(f"params must be a PlantParams, a dict of its fields or None, got "
                            f"{type(params).__name__}")
        object.__setattr__(self, "params", params)
        ranges = DEFAULT_RANGES if self.ranges is None else self.ranges
        object.__setattr__(self, "sampler", ScenarioSampler(params, self.trajectory, self.force,
                                                            self.randomize, ranges))
        object.__setattr__(self, "ranges", self.sampler.ranges)

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return 1.0 / self.control_rate

    @property
    def reward_scale(self) -> float:
        """1 / ln(1 + e_max / e0): the tracking reward's slope in ln(1 + |e| / e0) [-]."""
        return 1.0 / math.log1p(self.reward_emax / self.reward_e0)

    @property
    def max_steps(self) -> int:
        """Steps per episode before truncation."""
        return int(round(self.duration * self.control_rate))

    def obs_layout(self) -> list[tuple[str, str, float]]:
        """(name, unit, bound) of every observation entry, in order."""
        return L.OBS_LAYOUT[self.sensors]

    def observation_space(self) -> spaces.Box:
        bound = np.array([b for _, _, b in self.obs_layout()], dtype=np.float32)
        return spaces.Box(-bound, bound, dtype=np.float32)

    def action_space(self) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)


def max_threads() -> int:
    """The most threads the kernel can run on: numba's NUMBA_NUM_THREADS (all cores unless set lower)."""
    return numba.config.NUMBA_NUM_THREADS


def check_threads(num_threads: int) -> int:
    """`num_threads` if it is a thread count the kernel can run on, else `ValueError`."""
    top = max_threads()
    if isinstance(num_threads, bool) or not isinstance(num_threads, (int, np.integer)) \
            or not 1 <= num_threads <= top:
        raise ValueError(f"num_threads must be an integer in 1..{top} (NUMBA_NUM_THREADS), got {num_threads!r}")
    return int(num_threads)


def set_num_threads(num_threads: int) -> None:
    """Threads of every batch kernel call in this thread that names no count of its own (default: all cores).

    Results are bit-identical whatever the count: each env is integrated alone, by the same machine code."""
    numba.set_num_threads(check_threads(num_threads))


class Batch:
    """The kernel's arrays for `n` envs of one task, and the scenario each column currently runs.

    `num_threads`: threads of this batch's kernel calls (None: numba's current count, see `set_num_threads`).
    A batch of at most `kernel.BLOCK` envs, or one thread, runs on the calling thread alone."""

    def __init__(self, config: TaskConfig, n: int, num_threads: int | None = None) -> None:
        self.config = config
        self.n = n
        self.num_threads = None if num_threads is None else check_threads(num_threads)
        self._kernel = K.run if n <= K.BLOCK or self.num_threads == 1 else K.run_threads
        # the count set around each call of the threaded kernel (None: numba's current one)
        self._threads = self.num_threads if self._kernel is K.run_threads else None
        self.n_obs = len(config.obs_layout())
        self.buf = np.zeros((L.N_ROWS, n), order="F")
        self.sig = np.zeros((2, n, SIG_LEN))
        self.obs = np.zeros((n, self.n_obs), dtype=np.float32)
        self.scratch = K.scratch(n)
        self.act = self.buf[L.In.action]
        # set only inside `run`, so that a step never resets an env by accident
        self.reset_flags = self.buf[L.In.reset]
        self._task_rows = [_task_row(config, row) for row in L.Task]
        self._dt = config.dt
        self.scenarios: list[Scenario | None] = [None] * n
        self.rngs: list[np.random.Generator | None] = [None] * n

    def __getstate__(self) -> dict[str, Any]:
        """The batch's state for `copy.deepcopy` and pickle: its arrays, scenarios and generators, without the
        views into `buf` (a copy would make them arrays of their own, which the kernel never writes) and without
        the compiled kernel (named instead, and looked up again by `__setstate__`)."""
        state = self.__dict__.copy()
        del state["act"], state["reset_flags"]
        state["_kernel"] = "run_threads" if self._kernel is K.run_threads else "run"
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        state["_kernel"] = getattr(K, state["_kernel"])
        # the kernels' arrays as they were made (a column per env, contiguous): what their machine code is typed for
        state["buf"] = np.asfortranarray(state["buf"])
        self.__dict__.update(state)
        self.act = self.buf[L.In.action]
        self.reset_flags = self.buf[L.In.reset]

    def seed(self, i: int, seed: int | None) -> None:
        """Give env i a fresh generator, as `gymnasium.Env.reset(seed=...)` does."""
        self.rngs[i], _ = seeding.np_random(seed)

    def load(self, i: int, options: dict[str, Any] | None = None) -> Scenario:
        """Draw (or take from options["scenario"]) env i's next scenario and write it into column i."""
        rng = self.rngs[i]
        if rng is None:
            self.seed(i, None)
            rng = self.rngs[i]
        if options and options.get("scenario") is not None:
            scenario = Scenario.from_dict(options["scenario"])
        else:
            scenario = self.config.sampler.sample(rng, draw_noise_seed=True)
        if scenario.noise_seed is None:
            # drawn from the env's generator, so one seed fixes the whole episode, noise included
            scenario = dataclasses.replace(scenario, noise_seed=int(rng.integers(0, 2**53)))
        self.buf[L.State.rng_seed, i] = float(scenario.noise_seed)
        self._pack(i, scenario)
        self.scenarios[i] = scenario
        return scenario

    def _pack(self, i: int, sc: Scenario) -> None:
        col = self.buf[:, i]
        col[L.Plant.m_p:L.Task.dt] = _plant_rows(sc.params, self._dt)
        col[L.Task.dt:] = self._task_rows
        # straight into the signal rows, zeroed first: a signal packs only its own entries
        rows = self.sig[:, i]
        rows.fill(0.0)
        sc.trajectory.pack_into(rows[0])
        sc.force.pack_into(rows[1])

    def run(self, mode: int, reset: np.ndarray | float | None = None) -> None:
        """One kernel call: reset the envs `reset` (a bool mask, their indices, or a nonzero scalar for all), and
        if mode == 0 step the others; with mode == 1 only the resets happen."""
        if reset is None and self._threads is None:  # a step that leaves the thread count alone: the fast path
            self._kernel(self.buf, self.sig, self.obs, mode, self.scratch)
            return
        # the flags of the envs reset only, as the others' are clear: each flag is a cache line of its own (a row
        # of the column-major buf), so writing all of them cost more than the few autoresets of a step
        where = slice(None) if np.ndim(reset) == 0 else reset
        if reset is not None:
            self.reset_flags[where] = 1.0
        # the thread count only where this batch sets its own: reading and setting it costs ~2-5 us a reset
        before = None if self._threads is None else numba.get_num_threads()
        try:
            if before is not None:
                numba.set_num_threads(self._threads)
            self._kernel(self.buf, self.sig, self.obs, mode, self.scratch)
        finally:
            if before is not None:
                numba.set_num_threads(before)
            if reset is not None:
                self.reset_flags[where] = 0.0

    def reset_info(self, i: int) -> dict[str, Any]:
        sc = self.scenarios[i]
        return {"params": sc.params.physical(), "scenario": sc.to_dict()}


#: the `layout.Plant` rows but substeps, in row order, as one getter of the PlantParams fields of their
#: names: one C call, where a Python function per row cost ~10 us a load (a vector env under random actions loads
#: dozens of scenarios per step)
_PLANT_FIELDS = operator.attrgetter(*(row.name for row in L.Plant if row != L.Plant.substeps))
_VALVE_SIGN, _SUBSTEPS = L.Plant.valve_sign - L.Plant.m_p, L.Plant.substeps - L.Plant.m_p


def _plant_rows(p: PlantParams, dt: float) -> list[float]:
    """The `layout.Plant` rows of plant `p` at control period `dt` [s]: the PlantParams field of each row's name,
    valve_sign as its index in VALVE_SIGNS, and substeps = `p.substeps(dt)`."""
    values = list(_PLANT_FIELDS(p))
    values[_VALVE_SIGN] = VALVE_SIGNS.index(values[_VALVE_SIGN])
    values.insert(_SUBSTEPS, p.substeps(dt))
    return values


def _task_row(c: TaskConfig, row: L.Task) -> float:
    """The value of a `layout.Task` row for task `c`."""
    if row == L.Task.sensors:
        return L.SENSORS.index(c.sensors)
    return getattr(c, row.name)
