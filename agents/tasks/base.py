"""What the residual task (`agents.tasks.residual`) and the gain-scheduling task (`agents.tasks.gain_schedule`)
share: both compose a plant vector env (`ehss_gym.EHSSVectorEnv`) with a baseline controller (`baselines`) that
runs inside the env at the plant rate while an agent decides every `hold` plant steps.

- the plant: `plant_kwargs` (a registered plant task's kwargs), `decision_hold` (plant steps per decision);
- `TaskVectorEnv`, the base class of both tasks' vector envs: the plant batch a task steps, its spaces, Gymnasium's
  two autoreset modes (next-step, Gymnasium's default, and same-step, which training uses) and rendering (the
  plant's pictures);
- the plant observation: `PlantObservation`, the measured signals and the ESO-ARISE base's internal signals,
  scaled as the residual task's docstring table says;
- Gymnasium's contract: `SingleEnv` (a task's vector env with one env as a single env), `step_info`,
  `next_step_info`, `merge_final_info`, `refuse_partial_reset`;
- checks: `check_number`, `config_from_dict` (a task config from a dict, with errors naming the bad field),
  `check_network_spaces` (a submitted network against the task's spaces);
- `tracking_reward`, the tracking term both rewards are built on.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numba
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ehss_gym.layout import OBS_TO_SI
from ehss_gym.render import RENDER_MODES, render_fps
from ehss_gym.targets import NRT_OFF
from ehss_gym.vector_env import autoreset_mode_of

DEFAULT_TASK = "ehss_gym/EHSS-v0"


#: reference amplitude [m] and angular frequency [rad/s] that scale x_d and its derivatives
_REF_AMPLITUDE, _REF_OMEGA = 0.01, 4.0 * np.pi


def check_number(config: Any, name: str, positive: bool) -> None:
    """Raise `ValueError` naming `config`'s field `name` unless it is a finite real number >= 0 (> 0 if
    `positive`)."""
    value = getattr(config, name)
    if (isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value)
            or value < 0 or (positive and value == 0)):
        raise ValueError(f"{type(config).__name__}.{name} must be a finite number {'> 0' if positive else '>= 0'}, "
                         f"got {value!r}")


def config_from_dict(cls: type, d: Any) -> Any:
    """The dataclass `cls` from `d` (an instance of it, returned as is, or a dict of its fields); anything else,
    or unknown fields, raise an error naming them."""
    if isinstance(d, cls):
        return d
    if not isinstance(d, dict):
        raise TypeError(f"a {cls.__name__} must be given as one or as a dict, got {type(d).__name__}")
    unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
    if unknown:
        raise ValueError(f"unknown {cls.__name__} field(s) {sorted(unknown)}")
    return cls(**d)


def decision_hold(control_rate: float, decision_rate: float) -> int:
    """Plant steps per decision at the plant's `control_rate` [Hz] for `decision_rate` decisions/s."""
    ratio = control_rate / decision_rate
    hold = int(round(ratio))
    if hold < 1 or abs(ratio - hold) > 1e-9 * ratio:
        raise ValueError(f"decision_rate {decision_rate!r} Hz must divide the control rate {control_rate!r} Hz")
    return hold


class DecisionClock:
    """When a scored policy decides: every `hold` control steps per env, counted from each env's restart. While
    all envs share one phase (the evaluator starts them together) it is one int, and holding a decision costs no
    numpy call; a restart of some envs only splits it into per-env phases."""

    def __init__(self, n: int, hold: int) -> None:
        self.hold = hold
        self._phase = np.zeros(n, dtype=np.int64)
        self._sync: int | None = 0

    def restart(self, mask: np.ndarray) -> None:
        """The envs in `mask` decide at their next `tick`."""
        if mask.all():
            self._sync = 0
        else:
            if self._sync is not None:
                self._phase[:] = self._sync
                self._sync = None
            self._phase[mask] = 0

    def tick(self) -> np.ndarray | None | bool:
        """Advance one control step; returns which envs decide now: a mask, None for all of them, or False for
        none."""
        if self._sync is None:
            decide = self._phase == 0
            self._phase = (self._phase + 1) % self.hold
            return decide if decide.any() else False
        now = self._sync == 0
        self._sync = (self._sync + 1) % self.hold
        return None if now else False


def tracking_reward(error: np.ndarray, config: Any) -> np.ndarray:
    """max(0, log10(e_max / sqrt(e^2 + eps^2))) for the true tracking error `error` [m]: 1 per decade."""
    e = np.asarray(error, dtype=np.float64)
    return np.maximum(0.0, np.log10(config.e_max) - 0.5 * np.log10(e * e + config.eps * config.eps))


class PlantObservation:
    """What the residual and gain-scheduling observations share: the plant's measured signals and the ESO-ARISE
    base's internal signals, scaled as the residual module docstring's table says (error ... ref_3, z3 ...
    alpha_4). A subclass lists its `names` and `bound` (`_plant_names()`, `_internal_names()` and its own), calls
    `_layout()` with them and `_finish()` with the entries it keeps; its `build` writes its own entries into
    `buf` (views `_col[name]`) and calls `_fill_plant`, `_fill_internal` (with the base's entries), `_fill_logs`
    and `_clipped_buf`."""

    def __init__(self, plant: Any, base: Any, e0: float) -> None:
        unwrapped = plant.unwrapped
        self.num_envs = int(getattr(plant, "num_envs", getattr(unwrapped, "num_envs", 1)))
        self.index = unwrapped.obs_index
        self.sensors = unwrapped.config.sensors
        p = unwrapped.config.params
        self.P_s, self.x_stroke, self.u_max = p.P_s, p.x_stroke, unwrapped.config.u_max
        self.e0 = e0
        self.base = base
        refs = ("x_ref", "dx_ref", "d2x_ref", "d3x_ref")
        # raw units mm, mm/s, ... -> SI (`OBS_TO_SI`), divided by A w^k
        self._ref_scale = np.array([OBS_TO_SI[name] / (_REF_AMPLITUDE * _REF_OMEGA**k) for k, name in enumerate(refs)])

    def _plant_names(self) -> tuple[list[str], list[float]]:
        names, bounds = ["error", "x"], [10.0, 2.0]
        if self.sensors != "position":
            names += ["P1", "P2", "P_L"]
            bounds += [2.0, 2.0, 2.0]
        return names + ["ref_0", "ref_1", "ref_2", "ref_3"], bounds + [10.0] * 4

    @staticmethod
    def _internal_names() -> tuple[list[str], list[float]]:
        return (["z3", "de_hat", "dde_hat", "dist", "alpha_1", "alpha_2", "alpha_3", "alpha_4"],
                [10.0] * 4 + [1.0] * 4)

    def _finish(self, names: list[str], bounds: list[float]) -> None:
        self.names = names
        self.bound = np.array(bounds)
        self.space = spaces.Box(-self.bound.astype(np.float32), self.bound.astype(np.float32), dtype=np.float32)

    def _layout(self, names: list[str], bounds: list[float]) -> None:
        """Preallocate what the `_fill_*` methods write, for the full (not yet subset) entries `names`: an
        observation is built in place in `buf` (N, len(names)) float64 and copied out as float32 once, so that each
        step costs a few compiled calls (and numpy's log10) instead of a numpy call or more per entry. `buf` is only
        ever read through the copy, so reusing it across steps (and between a decision's observation and an
        episode's last one) is safe."""
        n = self.num_envs
        ix, si = self.index, OBS_TO_SI
        # the linear plant entries (error in SI, x, P1, P2, a placeholder for P_L, ref_0..3) are raw * mul / div;
        # dividing by 1.0 is exact, so each keeps the arithmetic of its formula (class docstring)
        raws, muls, divs = ["error", "x"], [si["error"], si["x"]], [1.0, self.x_stroke]
        if self.sensors != "position":
            raws += ["P1", "P2", "P1"]
            muls += [si["P1"], si["P2"], 0.0]
            divs += [self.P_s, self.P_s, 1.0]
        raws += ["x_ref", "dx_ref", "d2x_ref", "d3x_ref"]
        muls += list(self._ref_scale)
        divs += [1.0] * 4
        self._lin_cols = np.array([ix[k] for k in raws])
        self._lin_mul, self._lin_div = np.array(muls), np.array(divs)
        self.buf = np.zeros((n, len(names)))
        self._high = np.array(bounds)
        self._low = -self._high
        self._col = {name: self.buf[:, j] for j, name in enumerate(names)}
        # the symlog entries (error, and the base's z3, de_hat, dde_hat) in one contiguous block, so that their
        # log10 is one call on contiguous data, as each entry's own call was
        self._log_names = ["error"] + (["z3", "de_hat", "dde_hat"] if "z3" in self._col else [])
        self._log_dst = np.array([names.index(k) for k in self._log_names])
        self._y = np.zeros((n, len(self._log_names)))
        self._y1 = np.zeros((n, len(self._log_names)))  # 1 + abs(y), then its log10
        self._all_cols = np.arange(len(names), dtype=np.int64)
        if "z3" in self._col:
            b = self.base
            self._rate_cols = np.array([ix[k] for k in ("dx_ref", "d2x_ref")
                                        + (("v", "a") if b.measured_rates else ())])
            self._rate_mul = np.array([si[k] for k in ("dx_ref", "d2x_ref") + (("v", "a") if b.measured_rates
                                                                                else ())])
            w0 = b.eso.omega0
            # the divisors of the formulas, each computed as in them (the base's gains and bounds are fixed)
            self._z3_scale, self._de_scale, self._dde_scale = b.k1 * b.k2 * self.e0, self.e0 * w0, self.e0 * w0**2
            self._alpha_min = b.alpha_min
            self._alpha_span = np.where(b.alpha_max > b.alpha_min, b.alpha_max - b.alpha_min, 1.0)
            self._dist_col, self._alpha_col = names.index("dist"), names.index("alpha_1")

    def _fill_plant(self, raw: np.ndarray) -> None:
        """Write error (still in SI, its symlog comes in `_fill_logs`), x, (P1, P2, P_L), ref_0..3 of raw plant
        observations (N, n_raw) into `buf`, and error / e0 into the log block; float32 raw values meet float64
        factors, which computes in float64."""
        _plant_kernel(raw, self._lin_cols, self._lin_mul, self._lin_div, self.e0, self.sensors != "position",
                      self.buf, self._y, self._y1)

    def _fill_internal(self, raw: np.ndarray) -> None:
        """Write dist and alpha_1..4 into `buf` and the arguments of z3, de_hat, dde_hat's symlog into the log
        block, from the ESO-ARISE base's current state (its arrays read in place: they are not written here)."""
        b = self.base
        _internal_kernel(raw, self._rate_cols, self._rate_mul, b.measured_rates, b._z3_prev, b.eso.z, b._alpha,
                         self._z3_scale, self._de_scale, self._dde_scale, self.u_max, self._alpha_min,
                         self._alpha_span, self._dist_col, self._alpha_col, self.buf, self._y, self._y1)

    def _fill_logs(self) -> None:
        """symlog(y) = sign(y) log10(1 + abs(y)) of the log block into its entries: error = symlog(e / e0), which is
        sign(e) log10(1 + abs(e) / e0) to the bit (abs(e) / e0 == abs(e / e0), and e / e0 is never 0 for e != 0).
        The `_fill_*` kernels left 1 + abs(y) in `_y1`: numpy's log10 of it, one call on contiguous data as
        before (a compiled log10 could round differently); `_clipped_buf` multiplies by the signs."""
        np.log10(self._y1, out=self._y1)

    def _clipped_buf(self, keep: np.ndarray | None = None) -> np.ndarray:
        """`buf` (its entries `keep`, int64 indices, if given) with the symlog entries completed, clipped to the
        bounds, as a new float32 array."""
        cols = self._all_cols if keep is None else keep
        out = np.empty((self.num_envs, len(cols)), dtype=np.float32)
        _finish_kernel(self._y, self._y1, self._log_dst, self.buf, self._low, self._high, cols, out)
        return out


_jit = numba.njit(cache=True, **NRT_OFF)


@_jit
def _plant_kernel(raw, cols, mul, div, e0, pressures, buf, y, y1):
    """`PlantObservation._fill_plant` for every env: the operations of numpy's calls before, elementwise (buf[:, i]
    = raw[:, cols[i]] * mul[i] / div[i], y[:, 0] = error / e0, P_L = P1 - P2), and y1[:, 0] = 1 + abs(y[:, 0])."""
    for j in range(buf.shape[0]):
        for i in range(cols.shape[0]):
            buf[j, i] = (np.float64(raw[j, cols[i]]) * mul[i]) / div[i]
        if pressures:  # P_L after P1, P2 (columns 2, 3, 4: `_layout`)
            buf[j, 4] = buf[j, 2] - buf[j, 3]
        y[j, 0] = buf[j, 0] / e0
        y1[j, 0] = 1.0 + abs(y[j, 0])


@_jit
def _internal_kernel(raw, rate_cols, rate_mul, measured_rates, z3, z, alpha, z3_scale, de_scale, dde_scale, u_max,
                     alpha_min, alpha_span, dist_col, alpha_col, buf, y, y1):
    """`PlantObservation._fill_internal` for every env, elementwise with the operations of numpy's calls before,
    and y1[:, 1:4] = 1 + abs(y[:, 1:4])."""
    for j in range(buf.shape[0]):
        r0 = np.float64(raw[j, rate_cols[0]]) * rate_mul[0]
        r1 = np.float64(raw[j, rate_cols[1]]) * rate_mul[1]
        if measured_rates:
            v_hat = np.float64(raw[j, rate_cols[2]]) * rate_mul[2]
            a_hat = np.float64(raw[j, rate_cols[3]]) * rate_mul[3]
        else:
            v_hat, a_hat = z[1, j], z[2, j]
        y[j, 1] = z3[j] / z3_scale
        y[j, 2] = (v_hat - r0) / de_scale
        y[j, 3] = (a_hat - r1) / dde_scale
        for i in range(1, 4):
            y1[j, i] = 1.0 + abs(y[j, i])
        buf[j, dist_col] = (alpha[0, j] * z[3, j]) / u_max
        for i in range(4):
            buf[j, alpha_col + i] = 2.0 * (alpha[i, j] - alpha_min[i]) / alpha_span[i] - 1.0


@_jit
def _finish_kernel(y, log_y1, log_dst, buf, low, high, cols, out):
    """sign(y) log10(1 + abs(y)) into the symlog entries of `buf` (np.sign: 0 for both zeros, NaN for NaN), `buf`
    clipped in place as np.clip does (NaN stays NaN, a value inside the bounds, -0.0 included, is kept), and its
    columns `cols` as float32 into `out`."""
    for j in range(buf.shape[0]):
        for i in range(log_dst.shape[0]):
            v = y[j, i]
            sign = 1.0 if v > 0 else (-1.0 if v < 0 else (0.0 if v == 0 else v))
            buf[j, log_dst[i]] = sign * log_y1[j, i]
        for c in range(buf.shape[1]):
            v = buf[j, c]
            # numpy's clip loop: min(max(x, low), high), each keeping a NaN x
            if v == v:
                v = v if v > low[c] else low[c]
                v = v if v < high[c] else high[c]
            buf[j, c] = v
        for k in range(cols.shape[0]):
            out[j, k] = np.float32(buf[j, cols[k]])


#: the autoreset modes the task vector envs take (`ehss_gym.vector_env.AUTORESET_MODES`)
TASK_AUTORESET_MODES = ("next_step", "same_step")
_FINAL_KEYS = ("final_obs", "_final_obs", "final_info", "_final_info")


class TaskVectorEnv(VectorEnv):
    """What the residual and gain-scheduling vector envs share: the plant, `plant` (an `ehss_gym.EHSSVectorEnv` of
    the plant task `task`, with SAME_STEP autoreset: an env that ends is restarted at once and the base controller
    drives it), `num_envs`, `config` (the plant's), `hold` (plant steps per decision), the spaces, the autoreset
    bookkeeping and rendering.

    Autoreset (`autoreset_mode`, `metadata["autoreset_mode"]`):

    - "next_step" (Gymnasium's default): the step that ends an episode returns its last observation and info
      (no "final_obs" / "final_info"); the next step restarts that env, ignores its action and returns the new
      episode's first observation, reward 0, terminated and truncated False and the plant's reset info (its step
      entries masked out, as the plant's own next-step autoreset reports them). The new episode is the scenario
      the plant drew when the last one ended, started from the plant's reset state as after `reset()` (the plant
      steps the waiting env along with the others, then puts it back to that start), so with episodes that end
      at a decision's end (truncation) it is the episode same-step mode runs, one call later (for episodes of two
      decisions or more: the waiting env's plant must not end before it is put back, or it would draw one more
      scenario).
    - "same_step" (what `agents.train` asks for, through `agents.sb3.vecenv`): the ending step already returns
      the next episode's first observation; the last one is in `info["final_obs"]`, its info in
      `info["final_info"]` (masks "_final_obs", "_final_info"). An episode that ends inside a decision has the
      base controller alone drive the new episode's first steps until the next decision.

    Rendering: `render_mode="rgb_array"` renders the plant (`ehss_gym.render`): `render()` returns a tuple of N
    frames; `metadata["render_fps"]` is the decision rate, so that one frame per step plays in real time.

    A subclass calls `_open` and `_spaces` in its constructor; its `step` ignores the actions of the envs in
    `_waiting` (next-step: ended in the last call) and leaves them out of its reward (which is 0 for them), calls
    `_note_next_scenarios` with the envs that end, `_restart_waiting` after its last plant step (before its base
    controller's last call) and returns through `_finish`; its `reset` calls `_restart_all`.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": list(RENDER_MODES)}

    def _open(self, num_envs: int, task: str, autoreset_mode: str | AutoresetMode, plant_kw: dict[str, Any],
              decision_rate: float, render_mode: str | None) -> None:
        """Open the plant batch (class docstring) for `decision_rate` decisions/s (which must divide the
        episode)."""
        from ehss_gym import EHSSVectorEnv

        mode = autoreset_mode_of(autoreset_mode, TASK_AUTORESET_MODES,
                                 f"{type(self).__name__} autoresets in the next step or in the same step: ")
        self.task = task
        self.plant = EHSSVectorEnv(num_envs, autoreset_mode="same_step", render_mode=render_mode,
                                   **plant_kwargs(task, plant_kw))
        self.num_envs = self.plant.num_envs
        self.config = self.plant.config
        self.hold = decision_hold(self.config.control_rate, decision_rate)
        if self.config.max_steps % self.hold:
            raise ValueError(f"the episode ({self.config.max_steps} plant steps) must be a whole number of "
                             f"decisions of {self.hold} steps")
        self.render_mode = render_mode
        self.metadata = {"autoreset_mode": mode, "render_modes": list(RENDER_MODES),
                         "render_fps": render_fps(self.config.control_rate / self.hold)}
        self.autoreset_mode = mode  # as the plant's: Gymnasium's wrappers read the metadata, TorchRL the attribute
        self._same_step = mode == AutoresetMode.SAME_STEP
        self._waiting = np.zeros(self.num_envs, dtype=bool)
        self._next_scenario = np.full(self.num_envs, None, dtype=object)

    def _spaces(self, observation_space: spaces.Box, action_space: spaces.Box) -> None:
        self.single_observation_space = observation_space
        self.single_action_space = action_space
        self.observation_space = batch_space(observation_space, self.num_envs)
        self.action_space = batch_space(action_space, self.num_envs)

    def _restart_all(self) -> None:
        """`reset`: no env waits for a restart."""
        self._waiting[:] = False

    def _note_next_scenarios(self, ended: np.ndarray) -> None:
        """Next-step: keep the scenario the plant drew for the envs in `ended`, which it has just restarted."""
        if not self._same_step:
            scenarios = self.plant.scenarios
            for i in np.flatnonzero(ended):
                self._next_scenario[i] = scenarios[i]

    def _restart_waiting(self, raw: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        """Next-step: put the waiting envs' plants back at the start of their new episodes (the scenarios
        `_note_next_scenarios` kept); `raw` with their first observations, and the plant's reset info."""
        w = self._waiting
        first, info = self.plant.reset(options={"reset_mask": w.copy(), "scenario": list(self._next_scenario)})
        raw = raw.copy()
        raw[w] = first[w]
        self._next_scenario[w] = None
        return raw, info

    def _finish(self, obs: np.ndarray, reward: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
                info: dict[str, Any], final_obs: np.ndarray, final_info: dict[str, Any],
                reset_info: dict[str, Any] | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                            dict[str, Any]]:
        """A step's return in the env's autoreset mode, from the observation after it (`obs`), the plant's info of
        its last plant step, the ended envs' last observations and infos and (next-step, if any env waited) the
        plant's reset info."""
        ended = terminated | truncated
        if self._same_step:
            return obs, reward, terminated, truncated, step_info(info, ended, final_obs, final_info)
        info = next_step_info(info, ended, final_info, self._waiting, reset_info)
        if ended.any():
            obs = obs.copy()
            obs[ended] = np.stack(list(final_obs[ended]))
        self._waiting = ended
        return obs, reward, terminated, truncated, info

    def render(self) -> tuple[np.ndarray, ...] | None:
        """Each env's plant episode so far as a picture (`ehss_gym.EHSSVectorEnv.render`): a tuple of N frames
        (next-step: of an env whose episode ended in the last step, that episode as it ended); None (with a
        warning) without a render_mode."""
        trace = self.plant.render_trace
        if trace is None:
            return self.plant.render()
        return tuple(trace.frame(i, previous=bool(self._waiting[i])) for i in range(self.num_envs))


def refuse_partial_reset(env: VectorEnv, options: dict[str, Any] | None) -> None:
    """A partial reset would advance the other envs' base controllers by one extra call: refuse it."""
    if options is not None and "reset_mask" in options:
        raise ValueError(f"{type(env).__name__}.reset does not take 'reset_mask'; valid options: ['scenario']")


def step_info(info: dict[str, Any], ended: np.ndarray, final_obs: np.ndarray, final_info: dict[str, Any]
              ) -> dict[str, Any]:
    """The plant's last step info without its own final entries, with the decision's `final_obs` and
    `final_info` of the envs that `ended` during it."""
    info = {key: value for key, value in info.items() if key not in _FINAL_KEYS}
    if ended.any():
        info["final_obs"], info["_final_obs"] = final_obs, ended.copy()
        info["final_info"], info["_final_info"] = final_info, ended.copy()
    return info


def next_step_info(info: dict[str, Any], ended: np.ndarray, final_info: dict[str, Any], restarted: np.ndarray,
                   reset_info: dict[str, Any] | None) -> dict[str, Any]:
    """Next-step: the plant's last step info without its final entries, with the entries (and masks) of the envs
    that `ended` from their episode's last step (`final_info`), and for the envs `restarted` the plant's
    `reset_info` (their new episode's first), the entries it lacks masked out."""
    n = len(ended)
    info = {key: value for key, value in info.items() if key not in _FINAL_KEYS}
    if ended.any():
        for key, value in final_info.items():
            if not isinstance(value, np.ndarray) or value.shape[:1] != (n,):
                continue
            if key not in info:  # an entry the plant masked out for every env (all restarted)
                info[key], info[f"_{key}"] = value.copy(), ended.copy()
                continue
            info[key] = np.where(ended.reshape((n,) + (1,) * (value.ndim - 1)), value, info[key])
            if isinstance(info.get(f"_{key}"), np.ndarray):
                info[f"_{key}"] = info[f"_{key}"] | ended
    if restarted.any():
        for key in [key for key in info if not key.startswith("_")]:
            value, mask = info[key], info.get(f"_{key}")
            if not isinstance(value, np.ndarray) or value.shape[:1] != (n,):
                continue
            if key in reset_info:
                value = value.copy()
                value[restarted] = reset_info[key][restarted]
                info[key] = value
            if isinstance(mask, np.ndarray):
                mask = mask.copy()
                mask[restarted] = reset_info.get(f"_{key}", np.full(n, key in reset_info))[restarted]
                info[f"_{key}"] = mask
    return info


def plant_kwargs(task: str, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The registered kwargs of the plant task `task`, updated with `overrides`."""
    import ehss_gym  # noqa: F401  (registers the plant tasks)

    try:
        spec = gym.spec(task)
    except gym.error.Error as err:
        raise ValueError(f"task must be a registered ehss_gym plant task id, got {task!r}") from err
    if spec.vector_entry_point != "ehss_gym.vector_env:EHSSVectorEnv":
        raise ValueError(f"task {task!r} is not an ehss_gym plant task (its vector entry point is "
                         f"{spec.vector_entry_point!r})")
    return {**spec.kwargs, **(overrides or {})}


def merge_final_info(acc: dict[str, Any], new: dict[str, Any], ended: np.ndarray, n: int) -> dict[str, Any]:
    """`acc` with the plant's final info of the envs in `ended` (envs may end at different plant steps)."""
    for key, value in new.items():
        if key.startswith("_") or not isinstance(value, np.ndarray) or value.shape[:1] != (n,):
            continue
        if key not in acc:
            acc[key] = value.copy()
        else:
            acc[key][ended] = value[ended]
    return acc


class SingleEnv(gym.Env[np.ndarray, np.ndarray]):
    """A task's vector env with one env and same-step autoreset as a single Gymnasium env (`vector`); info as the
    vector env's, with scalars instead of arrays of one. A subclass sets `step_info_keys`: the vector env's own
    info entries, kept beside the plant's final info when an episode ends. Rendering: the plant's picture of the
    episode (of the one that ended, after its last step)."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 1000}  # an instance's: its decision rate
    step_info_keys: tuple[str, ...] = ()

    def __init__(self, vector: TaskVectorEnv) -> None:
        self.vector = vector
        self.config, self.hold = vector.config, vector.hold
        self.observation_space = vector.single_observation_space
        self.action_space = vector.single_action_space
        self.render_mode = vector.render_mode
        self.metadata = {"render_modes": list(RENDER_MODES), "render_fps": vector.metadata["render_fps"]}
        self._ended = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        obs, info = self.vector.reset(seed=seed, options=options)
        self._ended = False
        return obs[0], _first(info)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.vector.step(np.asarray(action).reshape(1, -1))
        self._ended = bool(terminated[0] or truncated[0])
        if self._ended:
            obs = info["final_obs"]
            info = {**info["final_info"], **{key: info[key] for key in self.step_info_keys}}
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), _first(info)

    def render(self) -> np.ndarray | None:
        """The plant's picture of the episode (`ehss_gym.render`); after its last step, of the episode as it ended
        (the vector env has already restarted it)."""
        trace = self.vector.plant.render_trace
        if trace is None:
            return self.vector.render()  # warns, None
        return trace.frame(0, previous=self._ended)


def _first(info: dict[str, Any]) -> dict[str, Any]:
    """The entries of env 0 of a vector info (scalars), nested dicts included; masks dropped."""
    out = {}
    for key, value in info.items():
        if key.startswith("_"):
            continue
        if isinstance(value, dict):
            out[key] = _first(value)
        elif isinstance(value, np.ndarray) and value.ndim >= 1:
            item = value[0]
            out[key] = item.item() if isinstance(item, np.generic) else item
        else:
            out[key] = value
    return out


def check_network_spaces(sb3_policy: Any, task: str, observer: PlantObservation, action_space: spaces.Box,
                         action_names: list[str]) -> None:
    """Raise `ValueError` unless the network's declared observation and action spaces (if any) are the task's."""
    for label, ours, names in (("observation", observer.space, observer.names), ("action", action_space,
                                                                                 action_names)):
        theirs = getattr(sb3_policy, f"{label}_space", None)
        if theirs is not None and (theirs.shape != ours.shape or not np.array_equal(theirs.low, ours.low)
                                   or not np.array_equal(theirs.high, ours.high)):
            raise ValueError(f"the network's {label} space {theirs} is not the {task} task's {ours} "
                             f"(entries: {names})")


