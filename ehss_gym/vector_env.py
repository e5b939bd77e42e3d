"""`EHSSVectorEnv`: the EHSS tracking task on N environments in one kernel call per step."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import kernel as K
from . import layout as L
from .task import Batch, TaskConfig

_FAILURES = np.array(L.FAILURES, dtype=object)
_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))
# output rows as plain ints (an IntEnum member costs a lookup each time), terminated to clipped consecutive
_REWARD, _TERMINATED, _FAILURE, _CLIPPED, _T = (int(L.Out.reward), int(L.Out.terminated), int(L.Out.failure),
                                                int(L.Out.clipped), int(L.Out.t))
assert (L.Out.truncated, L.Out.failure) == (_TERMINATED + 1, _TERMINATED + 2) and _CLIPPED == _TERMINATED + 3


class EHSSVectorEnv(VectorEnv):
    """N independent copies of `ehss_gym.EHSSEnv` (same task, spaces, reward and info; see its docstring),
    stepped together by the compiled kernel. Env i seeded with s + i (`reset(seed=s)`) gives bit for bit
    the episode of the single env seeded with s + i.

    Autoreset: `autoreset_mode` "next_step" (default, Gymnasium's convention: the step after an episode ends
    resets that env, returns its first observation with reward 0, and ignores its action) or "same_step" (the
    ending step already returns the new episode's first observation; the last one is in
    `info["final_obs"]`, the last info in `info["final_info"]`, with masks `info["_final_obs"]`,
    `info["_final_info"]`).

    Info: the keys of the single env, as arrays over envs ("failure" as an array of str). `reset` adds
    "params" (dict of arrays of the true parameters) and "scenario" (object array of scenario dicts); a step
    that autoresets some envs adds "scenario" (None for the others) with mask "_scenario".
    `reset(options=...)` accepts "scenario" (one scenario for all envs, or a list of N) and "reset_mask"
    (bool array: reset only those envs).

    Threads: `num_threads` (1 .. NUMBA_NUM_THREADS) runs this env's kernel calls on that many threads, in blocks
    of `kernel.BLOCK` envs; None (default) on numba's current count, all cores unless `ehss_gym.set_num_threads`
    said otherwise. Results are bit-identical whatever the count.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
                 num_threads: int | None = None, **kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        modes = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}
        if isinstance(autoreset_mode, str):
            if autoreset_mode.lower() not in modes:
                raise ValueError(f"autoreset_mode must be one of {list(modes)}, got {autoreset_mode!r}")
            autoreset_mode = modes[autoreset_mode.lower()]
        if autoreset_mode not in modes.values():
            raise ValueError(f"autoreset_mode must be one of {list(modes)}, got {autoreset_mode!r}")
        self.metadata = {"autoreset_mode": autoreset_mode, "render_modes": []}
        self._same_step = autoreset_mode == AutoresetMode.SAME_STEP
        self.render_mode = None
        self.num_envs = int(num_envs)
        self.config = TaskConfig(**kwargs)
        self.single_observation_space = self.config.observation_space()
        self.single_action_space = self.config.action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.obs_index = {name: j for j, (name, _, _) in enumerate(self.config.obs_layout())}
        self._batch = Batch(self.config, self.num_envs, num_threads)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._no_failure = np.full(self.num_envs, "", dtype=object)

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
        info = self._info()
        params = [b.scenarios[i].params.physical() for i in range(n)]
        info["params"] = {key: np.array([p[key] for p in params]) for key in params[0]}
        info["scenario"] = np.array([b.scenarios[i].to_dict() for i in range(n)], dtype=object)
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
        for i in resets:
            b.load(i)
        b.run(0, reset=self._autoreset if len(resets) else None)
        out = b.buf[:L.N_OUT].copy()
        terminated, truncated, failed, clipped = out[_TERMINATED:_CLIPPED + 1] != 0.0
        info = self._info(out)
        info["failure"] = _FAILURES[out[_FAILURE].astype(np.intp)] if np.count_nonzero(failed) \
            else self._no_failure.copy()
        info["clipped"] = clipped
        if len(resets):
            self._add_scenarios(info, resets)
        ended = terminated | truncated
        if self._same_step and np.count_nonzero(ended):
            final_obs = b.obs.copy()
            info["final_obs"] = np.full(n, None, dtype=object)
            for i in np.flatnonzero(ended):
                info["final_obs"][i] = final_obs[i]
            info["_final_obs"] = ended.copy()
            info["final_info"] = {key: value.copy() for key, value in info.items() if not key.startswith("final")}
            info["_final_info"] = ended.copy()
            ended_idx = np.flatnonzero(ended)
            for i in ended_idx:
                b.load(i)
            b.run(1, reset=ended)
            info.update(self._info())
            self._add_scenarios(info, ended_idx)
            self._autoreset[:] = False
        else:
            self._autoreset = ended
        return b.obs.copy(), out[_REWARD], terminated, truncated, info

    def _add_scenarios(self, info: dict[str, Any], idx: np.ndarray) -> None:
        scen = np.full(self.num_envs, None, dtype=object)
        mask = np.zeros(self.num_envs, dtype=bool)
        for i in idx:
            scen[i] = self._batch.scenarios[i].to_dict()
            mask[i] = True
        info["scenario"], info["_scenario"] = scen, mask

    def _info(self, out: np.ndarray | None = None) -> dict[str, Any]:
        """The layout.INFO_KEYS entries as views into `out` (a copy of the output rows; made here if not given)."""
        if out is None:
            out = self._batch.buf[:L.N_OUT].copy()
        return dict(zip(L.INFO_KEYS, out[_T:], strict=True))
