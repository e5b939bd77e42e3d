"""`EHSSEnv`: position tracking with a valve-controlled symmetric hydraulic cylinder, as a Gymnasium `Env`."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from . import kernel as K
from . import layout as L
from .task import Batch, TaskConfig

_isfinite, _ndarray = math.isfinite, np.ndarray  # module globals: a step looks them up once each

class _StepInfo:
    """A step's info as the attributes of an instance, whose __dict__ is the info dict handed out (`_step_info`)."""


def _info_builder() -> Callable[[tuple], dict[str, Any]]:
    """The function making a step's info from the kernel's flat output tuple (`kernel.step_one`: reward,
    terminated, truncated, failure code, clipped, then the info rows in INFO_KEYS' order), generated from layout's
    names: it sets the attributes of a fresh `_StepInfo` in one order and hands out its __dict__. Instance dicts of
    a class share one key table (CPython's key-sharing dicts), so building one stores 12 values where a dict
    display inserts 12 keys into a table of its own: ~0.3 us against ~0.4 us, a tenth of the step's Python work
    (a dict built in a loop costs twice as long)."""
    lines = [f"    info.{key} = out[{K.STEP_INFO + j}]\n" for j, key in enumerate(L.INFO_KEYS)]
    source = ("def step_info(out):\n    info = _StepInfo()\n" + "".join(lines)
              + "    info.failure = _FAILURES[out[3]]\n    info.failure_code = out[3]\n    info.clipped = out[4]\n"
              + "    return info.__dict__\n")
    namespace = {"_StepInfo": _StepInfo, "_FAILURES": L.FAILURES}
    exec(source, namespace)  # noqa: S102
    return namespace["step_info"]


_step_info = _info_builder()

#: observations per block the single env allocates: a step's observation is a row of a block, written by the
#: kernel and never again, so a step returns a fresh array without copying one (~0.1 us less); an observation kept
#: keeps its block (a few kB) alive
OBS_BLOCK = 256


def check_action(action: Any) -> float:
    """The single env's action as a float; a non-finite or misshapen action raises `ValueError`."""
    if type(action) is np.ndarray and action.shape == (1,):  # the usual case, first and cheapest
        a = float(action[0])
    elif isinstance(action, np.ndarray):
        if action.size != 1:
            raise ValueError(f"action must have shape (1,), got shape {action.shape}")
        a = float(action.reshape(-1)[0])
    elif isinstance(action, (list, tuple)):
        if len(action) != 1:
            raise ValueError(f"action must have one entry, got {action!r}")
        a = float(action[0])
    else:
        a = float(action)
    if not math.isfinite(a):
        raise ValueError(f"action must be finite, got {action!r}")
    return a


class EHSSEnv(gym.Env[np.ndarray, np.ndarray]):
    """Track a reference position with a servo-valve-controlled symmetric double-rod cylinder.

    The plant (`ehss_gym.params`, `ehss_gym.kernel`) is that of "RISE-based adaptive control of electro-
    hydraulic servo system with uncertain compensation": a servo valve with sign-switched square-root flow
    feeds the two chambers of a double-rod cylinder that drives a mass on a spring and damper, pushed by an
    external force f(t). States x [m], v [m/s], P1, P2 [Pa] (plus spool states when spool dynamics are on).

    ## Action space
    `Box(-1, 1, (1,), float32)`: the normalised valve command; the valve voltage is u = u_max * a [V]
    (u_max = 10 V by default). Out-of-range actions are clipped (and counted in `info["n_clipped"]`);
    non-finite actions raise `ValueError`.

    ## Observation space
    A flat `Box` of float32 with finite bounds (values are clipped to them). Entries, by `sensors`:

    | name     | unit     | bound  | position | pressure | full | meaning                                      |
    |----------|----------|--------|----------|----------|------|----------------------------------------------|
    | error    | um       | 1e6    | 0        | 0        | 0    | measured position minus reference            |
    | x        | mm       | 1e3    | 1        | 1        | 1    | measured position                            |
    | v        | mm/s     | 1e5    |          |          | 2    | true velocity (oracle)                       |
    | a        | mm/s^2   | 1e7    |          |          | 3    | true acceleration (oracle)                   |
    | P1       | MPa      | 1e3    |          | 2        | 4    | measured chamber 1 pressure                  |
    | P2       | MPa      | 1e3    |          | 3        | 5    | measured chamber 2 pressure                  |
    | x_ref    | mm       | 1e3    | 2        | 4        | 6    | reference x_d(t)                             |
    | dx_ref   | mm/s     | 1e5    | 3        | 5        | 7    | x_d'(t)                                      |
    | d2x_ref  | mm/s^2   | 1e7    | 4        | 6        | 8    | x_d''(t)                                     |
    | d3x_ref  | mm/s^3   | 1e9    | 5        | 7        | 9    | x_d'''(t)                                    |
    | d4x_ref  | mm/s^4   | 1e11   | 6        | 8        | 10   | x_d''''(t)                                   |
    | u_prev   | u/u_max  | 1      | 7        | 9        | 11   | valve voltage applied over the last period   |

    `sensors="pressure"` (default, realistic): x, P1, P2 with the plant's sensor noise and quantisation.
    `"position"`: x only. `"full"`: exact x, v, a, P1, P2 (the oracle setting the article's simulations
    appear to use; no noise). `env.unwrapped.obs_index` maps names to indices. `u_prev` is the command that
    actually reached the valve (after delay and saturation), which observers need.

    ## Rewards
    r = 1 - min(1, ln(1 + |e|/e0) / ln(1 + e_max/e0)) - c_u a^2 with e = x - x_d the true tracking error,
    e0 = `reward_e0` (1 um), e_max = `reward_emax` (10 mm), c_u = `reward_effort` (0.01). So r lies in
    [-c_u, 1]; each decade of error from 1 um to 10 mm costs about a quarter (e.g. 0.92 at 1 um, 0.74 at
    10 um, 0.50 at 100 um, 0.25 at 1 mm). Positive, so that ending an episode early never pays.

    ## Starting state
    x = 0, v = 0, P1 = P2 = (P_s + P_r)/2, spool at rest, t = 0: the plant's equilibrium without force
    (every built-in reference and force starts at zero with a ramp).

    ## Episode end
    Terminated on physical failure, with `info["failure"]`: "stroke_end" (|x| >= x_stroke) or "non_finite"
    (the integration produced a non-finite state; the state is kept at its last finite value). Truncated
    after `duration` seconds (`duration * control_rate` steps).

    ## Arguments
    | kwarg          | default    | meaning                                                                  |
    |----------------|------------|--------------------------------------------------------------------------|
    | trajectory     | "mixed"    | reference class name (`ehss_gym.trajectories.TRAJECTORY_CLASSES`), a     |
    |                |            | signal dict, or a `Signal`                                               |
    | force          | "mixed"    | external force class (`ehss_gym.disturbances.FORCE_CLASSES`), dict,      |
    |                |            | or `Signal`                                                              |
    | randomize      | True       | sample plant parameters over `ranges` at every reset                     |
    | ranges         | None       | name -> (low, high[, "uniform"/"log"]); None: `scenario.DEFAULT_RANGES`  |
    | params         | None       | base `PlantParams` (or dict of its fields); None: the article's plant    |
    | sensors        | "pressure" | "position", "pressure" or "full"                                         |
    | control_rate   | 1000       | control (and observation) rate [Hz]                                      |
    | duration       | 5          | episode length [s]                                                       |
    | u_max          | 10         | valve voltage at a = 1 [V]                                               |
    | reward_e0      | 1e-6       | error scale of the reward [m]                                            |
    | reward_emax    | 1e-2       | error at which the tracking reward reaches 0 [m]                         |
    | reward_effort  | 0.01       | weight of a^2                                                            |
    | render_mode    | None       | None or "rgb_array" (reference vs position, error, valve command)        |

    ## Info
    `reset` and `step`: "t" [s], "x" [m], "v" [m/s], "P1", "P2" [Pa], "x_ref" [m], "error" = x - x_ref [m]
    (true, not measured), "u" (valve voltage applied [V]), "n_clipped" (clipped actions so far); `step` also
    "failure" ("" when none), "failure_code" (its index in `ehss_gym.FAILURES`: 0 none, 1 "stroke_end", 2
    "non_finite") and "clipped" (this action was clipped); `reset` also "params" (the true
    m_p, A_p, k, f_v, V_01, V_02, beta_e, C_t, k_t, P_s, P_r, q_1, q_2) and "scenario" (a dict that
    `reset(options={"scenario": ...})` accepts back to replay the episode's plant, reference and force).
    `ehss_gym.EHSSVectorEnv` gives the numeric entries as arrays with Gymnasium's masks, and the others through
    its `scenarios`, `reset_info(i)` and `true_params()`.

    ## Copies
    `copy.deepcopy` and pickle (of the env or of `gym.make`'s wrapped env) give an env that continues exactly as
    this one would: its arrays, scenario and generator copied, the compiled kernel bound again to the copy's own.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1000}  # an instance's: its control rate

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, "
                             f"got {render_mode!r}")
        self.render_mode = render_mode
        self.config = TaskConfig(**kwargs)
        self.observation_space = self.config.observation_space()
        self.action_space = self.config.action_space()
        self.obs_index = {name: j for j, (name, _, _) in enumerate(self.config.obs_layout())}
        self._batch = Batch(self.config, 1)
        self._bind()
        from .render import render_fps, trace_for

        # one frame per step plays in real time at the control rate (`ehss_gym.render`)
        self.metadata = {**type(self).metadata, "render_fps": render_fps(self.config.control_rate)}
        self._trace = trace_for(self.config, 1, render_mode)

    def _bind(self) -> None:
        """The views of the batch and the kernel bound to its arrays (at construction, and again in a copy)."""
        b = self._batch
        # the kernel's machine code for the batch's arrays, an observation row and a float action, so that a step
        # skips numba's type dispatch, bound to the arrays that stay (a partial: one C call, where a Python call
        # with *args builds its argument tuple in bytecode)
        self._out = b.buf[:L.N_OUT, 0]
        self._obs_rows = iter(())
        kernel = K.compiled_for(K.step_one, b.buf, b.sig, b.scratch, b.obs[0], 0.0)
        self._step_kernel = functools.partial(kernel, b.buf, b.sig, b.scratch)

    def __getstate__(self) -> dict[str, Any]:
        """The env's state for `copy.deepcopy` and pickle (`gym.make`'s wrappers included): everything but the
        views of the batch's buffer and the compiled kernel bound to it, which `__setstate__` makes again for the
        copy's own arrays, so that the copy runs on exactly as the original would."""
        state = self.__dict__.copy()
        for name in ("_out", "_obs_rows", "_step_kernel"):
            del state[name]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind()

    @property
    def scenario(self):
        """The scenario of the current episode (`ehss_gym.scenario.Scenario`)."""
        return self._batch.scenarios[0]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
        unknown = set(options or {}) - {"scenario"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; valid: ['scenario']")
        b = self._batch
        b.rngs[0] = self.np_random
        b.load(0, options)
        # the reset through the step's machine code (its env has the reset flag set), not the batch's kernel: the
        # single env compiles (or loads) one kernel, not two of the same physics
        b.reset_flags[0] = 1.0
        self._step_kernel(b.obs[0], 0.0)
        b.reset_flags[0] = 0.0
        out = self._out.tolist()
        info = {key: out[row] for key, row in L.INFO_ROWS}
        info.update(b.reset_info(0))
        if self._trace is not None:
            self._trace.restart()
            self._record(info)
        return b.obs[0].copy(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        if type(action) is _ndarray:  # the usual case, checked here to save a call
            try:
                a = action.item()
            except ValueError:  # not of one entry: check_action says so
                a = check_action(action)
            if not _isfinite(a):
                raise ValueError(f"action must be finite, got {action!r}")
        else:
            a = check_action(action)
        obs = next(self._obs_rows, None)
        if obs is None:
            self._obs_rows = iter(np.empty((OBS_BLOCK, self._batch.n_obs), dtype=np.float32))
            obs = next(self._obs_rows)
        out = self._step_kernel(obs, a)
        info = _step_info(out)
        if self._trace is not None:
            self._record(info)
        return obs, out[0], out[1], out[2], info

    def _record(self, info: dict[str, Any]) -> None:
        self._trace.add_one(info["t"], info["x"], info["x_ref"], info["error"], info["u"])

    def render(self) -> np.ndarray | None:
        """The episode so far as an (H, W, 3) uint8 picture (`ehss_gym.render`, numpy only; redrawn after every
        1 / `ehss_gym.render.REFRESH_HZ` s of the episode, the same array in between); None (with a warning)
        without a render_mode."""
        if self._trace is None:
            gym.logger.warn("render() called without a render_mode; make the env with render_mode='rgb_array'")
            return None
        return self._trace.frame(0)
