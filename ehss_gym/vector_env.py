"""`EHSSVectorEnv`: the EHSS tracking task on N environments in one kernel call per step."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import logger
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import kernel as K
from . import layout as L
from .render import RENDER_MODES, check_render_mode, render_fps, trace_for
from .scenario import Scenario
from .task import Batch, TaskConfig

#: a step's info keys: the single env's numeric ones (its "failure" name is its "failure_code", an index in
#: `layout.FAILURES`), each with its mask "_<key>"; a reset's are INFO_KEYS
STEP_KEYS = (*L.INFO_KEYS, "failure_code", "clipped")
_MASKS = tuple(f"_{key}" for key in STEP_KEYS)
_N_INFO = len(L.INFO_KEYS)
_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))
# output rows as plain ints (an IntEnum member costs a lookup each time), terminated to clipped consecutive
_REWARD, _TERMINATED, _FAILURE, _CLIPPED, _T = (int(L.Out.reward), int(L.Out.terminated), int(L.Out.failure),
                                                int(L.Out.clipped), int(L.Out.t))
assert (L.Out.truncated, L.Out.failure) == (_TERMINATED + 1, _TERMINATED + 2) and _CLIPPED == _TERMINATED + 3
#: the output rows a rendered frame shows (`ehss_gym.render.Trace`)
_TRACE_ROWS = [int(L.Out.t), int(L.Out.x), int(L.Out.x_ref), int(L.Out.error), int(L.Out.u)]


#: the autoreset modes, by their names
AUTORESET_MODES = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP,
                   "disabled": AutoresetMode.DISABLED}


def autoreset_mode_of(value: str | AutoresetMode, allowed: tuple[str, ...] = tuple(AUTORESET_MODES),
                      owner: str = "") -> AutoresetMode:
    """`value` (one of the names `allowed`, any case, or its `AutoresetMode`) as an `AutoresetMode`; anything else
    raises `ValueError` naming the valid names (after `owner`, if given)."""
    modes = {name: AUTORESET_MODES[name] for name in allowed}
    if isinstance(value, str) and value.lower() in modes:
        return modes[value.lower()]
    if isinstance(value, AutoresetMode) and value in modes.values():
        return value
    raise ValueError(f"{owner}autoreset_mode must be one of {list(modes)}, got {value!r}")


class EHSSVectorEnv(VectorEnv):
    """N independent copies of `ehss_gym.EHSSEnv` (same task, spaces, reward and info; see its docstring),
    stepped together by the compiled kernel. Env i seeded with s + i (`reset(seed=s)`) gives bit for bit
    the episode of the single env seeded with s + i.

    Autoreset (`autoreset_mode`, also `metadata["autoreset_mode"]`, a `gymnasium.vector.AutoresetMode`):
    "next_step" (default, Gymnasium's convention: the step after an episode ends resets that env, returns its
    first observation with reward 0, and ignores its action), "same_step" (the ending step already returns the
    new episode's first observation; the last one is in `info["final_obs"]`, the last info in
    `info["final_info"]`, with masks `info["_final_obs"]`, `info["_final_info"]`) or "disabled" (no autoreset:
    reset the envs that ended with `reset(options={"reset_mask": mask})` before the next step, which raises
    `ValueError` otherwise).

    Info: numbers only, as Gymnasium's `SyncVectorEnv` of single envs gives them (every entry an array over envs
    with its boolean mask "_<key>", True where the entry is env i's), so that array and tensor libraries (TorchRL,
    Gymnasium's vector wrappers) take it as it is. `reset`: the INFO_KEYS entries of the single env ("t", "x", ...,
    "n_clipped"), masked to the envs reset. `step`: those, "failure_code" (int, the failure's index in
    `ehss_gym.FAILURES`: 0 none, 1 "stroke_end", 2 "non_finite"; the single env's "failure" is its name) and
    "clipped"; an env reset in this step reports its new episode's reset info, so its "failure_code" and
    "clipped" are masked out. The descriptions of the episodes, which the single env's reset info carries, are
    the env's: `scenarios` (every env's current `Scenario`), `reset_info(i)` (env i's "params" and "scenario" as
    the single env's reset info has them) and `true_params()` (name -> array over envs).
    `reset(options=...)` accepts "scenario" (one scenario for all envs, or a list of N) and "reset_mask"
    (bool array: reset only those envs).

    Copies: `copy.deepcopy` and pickle give an env that continues exactly as this one would (its arrays, scenarios
    and generators copied, the compiled kernel looked up again).

    Rendering: `render_mode="rgb_array"` makes `render()` return a tuple of N frames, env i's episode so far as
    `ehss_gym.EHSSEnv` draws it (`ehss_gym.render`); `metadata["render_fps"]` is the control rate.

    Threads: `num_threads` (1 .. NUMBA_NUM_THREADS) runs this env's kernel calls on that many threads, in blocks
    of `kernel.BLOCK` envs; None (default) on numba's current count, all cores unless `ehss_gym.set_num_threads`
    said otherwise. Results are bit-identical whatever the count.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": list(RENDER_MODES),
                "render_fps": 1000}  # an instance's: its control rate

    def __init__(self, num_envs: int = 1, autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
                 num_threads: int | None = None, render_mode: str | None = None, **kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        autoreset_mode = autoreset_mode_of(autoreset_mode)
        check_render_mode(render_mode)
        self.metadata = {"autoreset_mode": autoreset_mode, "render_modes": list(RENDER_MODES)}
        # read by Gymnasium's wrappers from the metadata, by TorchRL as an attribute
        self.autoreset_mode = autoreset_mode
        self._same_step = autoreset_mode == AutoresetMode.SAME_STEP
        self._disabled = autoreset_mode == AutoresetMode.DISABLED
        self.render_mode = render_mode
        self.num_envs = int(num_envs)
        self.config = TaskConfig(**kwargs)
        self.single_observation_space = self.config.observation_space()
        self.single_action_space = self.config.action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.obs_index = {name: j for j, (name, _, _) in enumerate(self.config.obs_layout())}
        self._batch = Batch(self.config, self.num_envs, num_threads)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self.metadata["render_fps"] = render_fps(self.config.control_rate)
        self._trace = trace_for(self.config, self.num_envs, render_mode)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        n, b = self.num_envs, self._batch
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        elif isinstance(seed, (list, tuple)) and len(seed) == n:
            seeds = list(seed)
        else:
            raise ValueError(f"seed must be None, an int or a list of {n} ints/None, got {seed!r}")
        options = dict(options or {})
        unknown = set(options) - {"scenario", "reset_mask"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; valid: ['reset_mask', 'scenario']")
        mask = np.ones(n, dtype=bool)
        if options.get("reset_mask") is not None:
            mask = np.asarray(options["reset_mask"])
            if mask.shape != (n,) or mask.dtype != bool:
                raise ValueError(f"reset_mask must be a bool array of shape ({n},), got {options['reset_mask']!r}")
        scenario = options.get("scenario")
        per_env = scenario if isinstance(scenario, (list, tuple)) else [scenario] * n
        if len(per_env) != n:
            raise ValueError(f"options['scenario'] must be one scenario or a list of {n}, got {len(per_env)}")
        for i in np.flatnonzero(mask):
            if seeds[i] is not None or b.rngs[i] is None:
                b.seed(i, seeds[i])
            b.load(i, {"scenario": per_env[i]})
        b.run(1, reset=mask)
        self._autoreset[mask] = False
        info = dict(zip(L.INFO_KEYS, b.buf[_T:L.N_OUT].copy(), strict=True))
        masks = np.empty((_N_INFO, n), dtype=bool)
        masks[:] = mask
        info.update(zip(_MASKS[:_N_INFO], masks, strict=True))
        if self._trace is not None:
            self._record(mask, only=True)
        return b.obs.copy(), info

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        n, b = self.num_envs, self._batch
        # every numpy call on these small arrays costs ~0.3-1.5 us, which is what a step of few envs costs: hence
        # count_nonzero for any(), one comparison for all four flags, a compiled finiteness check
        a = actions if type(actions) is np.ndarray and actions.dtype in _FLOATS else np.asarray(actions, np.float64)
        if a.shape != (n, 1) and a.shape != (n,):
            raise ValueError(f"actions must have shape ({n}, 1), got {a.shape}")
        b.act[:] = a.reshape(n)
        if not K.all_finite(b.act):
            bad = np.flatnonzero(~np.isfinite(b.act))
            raise ValueError(f"actions must be finite; env(s) {bad.tolist()} got {b.act[bad].tolist()}")
        resets = np.flatnonzero(self._autoreset) if np.count_nonzero(self._autoreset) else ()
        if self._disabled and len(resets):
            raise ValueError(f"env(s) {resets.tolist()} ended and autoreset_mode is 'disabled': reset them first, "
                             f"with reset(options={{'reset_mask': mask}})")
        for i in resets:
            b.load(i)
        b.run(0, reset=resets if len(resets) else None)
        out = b.buf[:L.N_OUT].copy()
        terminated, truncated, _, clipped = out[_TERMINATED:_CLIPPED + 1] != 0.0
        ended = terminated | truncated
        # the envs whose step this was not (reset in it): their info is their reset info, without the step entries
        info = self._step_info(out, clipped, resets)
        if self._same_step and np.count_nonzero(ended):
            ended_idx = np.flatnonzero(ended)
            final_obs = np.full(n, None, dtype=object)
            last_obs = b.obs.copy()
            for i in ended_idx:
                final_obs[i] = last_obs[i]
            final_info = {key: info[key] for key in STEP_KEYS}
            masks = np.empty((len(STEP_KEYS), n), dtype=bool)
            masks[:] = ended
            final_info.update(zip(_MASKS, masks, strict=True))
            for i in ended_idx:
                b.load(i)
            b.run(1, reset=ended_idx)
            now = b.buf[:L.N_OUT].copy()
            info = self._step_info(now, now[_CLIPPED] != 0.0, ended_idx)
            info.update(final_obs=final_obs, _final_obs=ended.copy(), final_info=final_info,
                        _final_info=ended.copy())
            self._autoreset[:] = False
        else:
            self._autoreset = ended
        if self._trace is not None:
            self._record(ended if self._same_step else np.asarray(resets, dtype=np.intp),
                         out[_TRACE_ROWS].T if self._same_step else None)
        return b.obs.copy(), out[_REWARD], terminated, truncated, info

    @property
    def scenarios(self) -> list[Scenario | None]:
        """The scenario each env currently runs (None before its first reset): `Scenario.to_dict()` is what the
        single env's reset info["scenario"] holds, and `reset(options={"scenario": env.scenarios})` replays them."""
        return list(self._batch.scenarios)

    def reset_info(self, i: int) -> dict[str, Any]:
        """The entries that the single env's reset info has beyond this env's, for env i's current episode:
        "params" (its true parameters, floats) and "scenario" (its `Scenario.to_dict()`)."""
        if self._batch.scenarios[i] is None:
            raise RuntimeError(f"env {i} has not been reset yet")
        return self._batch.reset_info(i)

    def true_params(self) -> dict[str, np.ndarray]:
        """The true parameters of every env's current episode ("params" of the single env's reset info): name ->
        array over envs."""
        if any(sc is None for sc in self._batch.scenarios):
            raise RuntimeError("call reset() first")
        params = [sc.params.physical() for sc in self._batch.scenarios]
        return {key: np.array([p[key] for p in params]) for key in params[0]}

    def _step_info(self, out: np.ndarray, clipped: np.ndarray, not_stepped: np.ndarray | tuple) -> dict[str, Any]:
        """A step's info from `out` (a copy of the output rows, which the info entries are views of) and `clipped`,
        the step entries masked out for the envs `not_stepped` (and left out if that is all of them, as a vector
        info has no entry that no env has). Each mask a row of one array: its own, at one allocation (np.ones
        costs 4x np.empty and fill)."""
        info = dict(zip(L.INFO_KEYS, out[_T:], strict=True))
        if len(not_stepped) == self.num_envs:
            masks = np.empty((_N_INFO, self.num_envs), dtype=bool)
            masks.fill(True)
            info.update(zip(_MASKS[:_N_INFO], masks, strict=True))
            return info
        info["failure_code"] = out[_FAILURE].astype(np.int64)
        info["clipped"] = clipped
        masks = np.empty((len(STEP_KEYS), self.num_envs), dtype=bool)
        masks.fill(True)
        if len(not_stepped):
            masks[_N_INFO:, not_stepped] = False
        info.update(zip(_MASKS, masks, strict=True))
        return info

    def _record(self, restarted: np.ndarray, last: np.ndarray | None = None, only: bool = False) -> None:
        """Add the envs' state now to the render trace (`render_trace`), the envs in `restarted` (a mask or
        indices: reset in this call) on a new episode, after the rows `last` (N, 5) that ended their episode (if
        given: same-step); `only`: add only theirs."""
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[restarted] = True
        if last is not None and mask.any():
            self._trace.add(last, mask)
        self._trace.restart(mask)
        self._trace.add(self._batch.buf[_TRACE_ROWS].T, mask if only else None)

    @property
    def render_trace(self):
        """The rows and frames `render()` draws from (an `ehss_gym.render.Trace`; None without a render_mode):
        `render_trace.frame(i, previous=True)` is the last frame of env i's previous episode."""
        return self._trace

    def render(self) -> tuple[np.ndarray, ...] | None:
        """Each env's episode so far as a picture (`ehss_gym.render`, numpy only): a tuple of N (H, W, 3) uint8
        frames, as Gymnasium's `SyncVectorEnv` returns them; None (with a warning) without a render_mode."""
        if self._trace is None:
            logger.warn("render() called without a render_mode; make the env with render_mode='rgb_array'")
            return None
        return tuple(self._trace.frame(i) for i in range(self.num_envs))
