"""The gain-scheduling task: an RL agent chooses, at a low decision rate, multipliers on ESO-ARISE's gains.

The base controller (`baselines.make_policy(base, ...)`, ESO-ARISE or one of its tuned rivals; by default the
rival tuned on the plant task, else the article's gains) runs inside the env at the plant rate, batched over all
envs, and alone writes the valve command. Every `hold` plant steps the agent picks a in [-1, 1]^2, held until its
next decision, which sets

    omega0 = omega0_base m_w,   k3 = k3_base m_k,   kr = kr_base m_k,
    log m = a log(m_max) for a >= 0,   log m = -a log(m_min) for a < 0   (a = 0: the base's gains)

with (m_min, m_max) = `GainScheduleConfig.omega0_range` for m_w and `k_range` for m_k. The controller reaches
new gains bumplessly over `ramp_steps` plant steps (`baselines.eso_arise`, "Gains scheduled during an
episode"): a decision never steps the command. The command stays ESO-ARISE's, so the policy can only trade the
gains off, never inject a high-frequency signal of its own.

## Action space
`Box(-1, 1, (2,), float32)`: (a_w, a_k), the log-multipliers of omega0 and of k3 and kr together, scaled as above.

## Observation space
`Box` of float32, entries clipped to the bound, built by `GainObservation` from the plant's raw observation
(measured signals only), the base controller's state and the statistics of the last decision's plant steps
(measured error e [m] and command u in action units, u / u_max):

| name       | scaling                                                        | bound | when                  |
|------------|----------------------------------------------------------------|-------|-----------------------|
| error      | symlog(e / e0), measured e now                                 | 10    | always                |
| x          | measured x / x_stroke                                          | 2     | always                |
| P1, P2     | measured pressure / nominal P_s                                | 2     | sensors with pressure |
| P_L        | (P1 - P2) / nominal P_s                                        | 2     | sensors with pressure |
| ref_0..3   | x_d^(k) / (A w^k), A = 10 mm, w = 4 pi rad/s                   | 10    | always                |
| u          | the base's command for this step                               | 1     | always                |
| z3         | symlog(z3 / (k1 k2 e0))                                        | 10    | always                |
| de_hat     | symlog((v_hat - x_d') / (e0 w0))                               | 10    | always                |
| dde_hat    | symlog((a_hat - x_d'') / (e0 w0^2))                            | 10    | always                |
| dist       | alpha1_hat x4_hat / u_max (the ESO's disturbance estimate)     | 10    | always                |
| alpha_1..4 | alpha_hat mapped from [alpha_min, alpha_max] to [-1, 1]        | 1     | always                |
| e_mean     | log10(1 + mean abs(e) / e0) over the last decision's steps     | 10    | always                |
| e_rms      | log10(1 + RMS(e) / e0) over them                               | 10    | always                |
| e_max      | log10(1 + max abs(e) / e0) over them                           | 10    | always                |
| u_mean     | mean of u over them                                            | 1     | always                |
| u_rms      | RMS of u over them                                             | 1     | always                |
| du_rms     | log10(1 + RMS(u_k - u_{k-1}) / du0) over them                  | 10    | always                |
| hf_rms     | log10(1 + RMS(u_hf) / hf0) over them                           | 10    | always                |
| saturated  | share of them with abs(u) >= 1                                 | 1     | always                |
| a_w, a_k   | the action in force (the multipliers the gains head to)        | 1     | always                |

symlog(y) = sign(y) log10(1 + abs(y)); e0 = `GainScheduleConfig.e0`, du0 = `du0`, hf0 = `hf0`; v_hat, a_hat are
the ESO's estimates (the measured rates with sensors "full"), w0 the base's bandwidth (not the scheduled one, so
that the scale does not move with the action). u_hf is the command through a causal 2nd-order Butterworth
high-pass at 10 Hz (`ehss_gym.highpass.CommandHighPass`; the evaluator's limit-cycle band,
`ehss_gym.highpass.LIMIT_CYCLE_HZ`, which the evaluator filters forwards and backwards over the whole episode), run
over the episode from rest at its first command. The
statistics of an episode's first observation are 0 (no steps yet); the first difference of an episode's first
command is 0.

## Rewards
Per decision, over its plant steps k (e the true tracking error, u the command):

    r = mean_k max(0, log10(e_max / sqrt(e_k^2 + eps^2))) - (2 c_hf / p) log10(1 + (RMS_k(u_hf,k) / hf0)^p)
        - c_change |a - a_prev|^2      (p = `hf_power`, 2 by default)

The tracking term is the residual task's (`agents.tasks.base.tracking_reward`: one point per decade of error,
`tracking="mean_log"`), or with `tracking="log_mean"` the same of the decision's mean abs(e),
max(0, log10(e_max / sqrt(mean_k(abs(e_k))^2 + eps^2))): one point per decade of the error the benchmark scores
(an episode's mean abs(e)), where the mean of logarithms also pays for time spent near zero error. The
penalty is on the command's energy above 10 Hz, what the evaluator flags a limit cycle by (RMS over 0.02): with
the default hf0 = 0.01 it costs 0.3 points at hf0, 0.7 at the limit-cycle threshold 0.02, 2 at 0.1 and about
4 at a saturated bang-bang cycle, i.e. as much as 2 to 4 decades of error, so a gain set that buys a little
error with chatter does not pay, while the noise-driven command of a smooth loop (RMS well below hf0) costs
almost nothing. The logarithm keeps the penalty, like the tracking term, within a few points, which the value
function can learn. Above hf0 every power p costs 2 c_hf points per decade of u_hf; a larger p flattens it
below hf0 (p = 4: 0.01 points at hf0 / 2), so that the noise floor of a smooth loop is not traded for error.

## Starting state
That of the plant task (`reset(seed=...)` draws the scenario); the base's gains start at multipliers 1.

## Episode end
That of the plant task; an episode's length must be a whole number of decisions. An episode that ends (by
failure) inside a decision is reported by that decision, rewarded over its steps up to the end. The last
observation carries the last plant observation with the base controller's signals of the step before. Autoreset
(`agents.tasks.base.TaskVectorEnv`): with "next_step" (the vector env's default) the next step starts the new
episode from the plant's reset state; with "same_step" (training's, and the single env's) the plant restarts
that env at once, the base controller at its base gains drives the new episode's first steps until the next
decision and the last observation is `final_obs`.

## Arguments
`task` (a registered id of an `ehss_gym` plant task, default "ehss_gym/EHSS-v0"; its registered kwargs are used,
overridden by any plant kwargs given here), `gains` (a `GainScheduleConfig` or a dict of its fields),
`render_mode` (None or "rgb_array": the plant's picture, `ehss_gym.render`); the vector env also `num_envs` and
`autoreset_mode` ("next_step", default, or "same_step").
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from baselines import EsoArise, make_policy
from baselines.tuned import RIVALS, tuned_gains
from ehss_gym.highpass import CommandHighPass
from ehss_gym.layout import OBS_TO_SI
from ehss_gym.targets import NRT_OFF

from .base import (
    DEFAULT_TASK,
    DecisionClock,
    PlantObservation,
    SingleEnv,
    TaskVectorEnv,
    check_network_spaces,
    check_number,
    config_from_dict,
    decision_hold,
    merge_final_info,
    refuse_partial_reset,
    tracking_reward,
)

#: (a_w, a_k)
ACTION_SPACE = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

#: the tracking terms of the reward (`GainScheduleConfig.tracking`)
TRACKING = ("mean_log", "log_mean")

def default_base(task: str) -> str:
    """The tuned rival of the plant task `task` (`baselines.tuned`), or "eso-arise" (the article's gains)."""
    for name, cls in RIVALS.items():
        if cls.distribution == task:
            return name
    return "eso-arise"


@dataclass(frozen=True)
class GainScheduleConfig:
    """Settings of the gain-scheduling task (module docstring).

    Args:
        base: ESO-ARISE or one of its tuned rivals (`baselines.list_rivals()`); None: `default_base(task)`.
        base_kwargs: gains passed to `baselines.make_policy` (the base values the multipliers scale).
        decision_rate: agent decisions per second [Hz]; must divide the plant's control rate.
        omega0_range: (m_min, m_max) of the omega0 multiplier, m_min <= 1 <= m_max.
        k_range: (m_min, m_max) of the common k3, kr multiplier, m_min <= 1 <= m_max.
        ramp_steps: plant steps over which the controller moves to new gains (`EsoArise.ramp_steps`).
        e0: error scale of the observation [m].
        du0: scale of the command's first difference in the observation (action units per plant step).
        hf0: scale of the command's RMS above 10 Hz in the observation and the penalty (action units).
        eps: error floor of the reward [m].
        e_max: error at which the tracking reward reaches 0 [m].
        c_hf: weight of (2 / hf_power) log10(1 + (RMS of the command above 10 Hz / hf0)^hf_power).
        hf_power: the power p of that penalty (> 0).
        c_change: weight of |a - a_prev|^2.
        tracking: "mean_log" (the mean over the decision's steps of the per-step tracking reward) or
            "log_mean" (the tracking reward of the decision's mean abs(e)).
    """

    base: str | None = None
    base_kwargs: dict[str, Any] = field(default_factory=dict)
    decision_rate: float = 50.0
    omega0_range: tuple[float, float] = (0.5, 8.0)
    k_range: tuple[float, float] = (0.25, 4.0)
    ramp_steps: int = 10
    e0: float = 1e-6
    du0: float = 1e-3
    hf0: float = 1e-2
    eps: float = 1e-7
    e_max: float = 1e-2
    c_hf: float = 1.0
    c_change: float = 0.0
    hf_power: float = 2.0
    tracking: str = "mean_log"

    def __post_init__(self) -> None:
        if self.base is not None and self.base not in ["eso-arise", *RIVALS]:
            raise ValueError(f"GainScheduleConfig.base must be None, 'eso-arise' or a tuned rival {list(RIVALS)}, "
                             f"got {self.base!r}")
        if not isinstance(self.base_kwargs, dict):
            raise TypeError(f"base_kwargs must be a dict of gains, got {self.base_kwargs!r}")
        if self.tracking not in TRACKING:
            raise ValueError(f"GainScheduleConfig.tracking must be one of {TRACKING}, got {self.tracking!r}")
        for name in ("decision_rate", "e0", "du0", "hf0", "eps", "e_max", "hf_power"):
            check_number(self, name, positive=True)
        for name in ("c_hf", "c_change"):
            check_number(self, name, positive=False)
        for name in ("omega0_range", "k_range"):
            value = getattr(self, name)
            ok = (isinstance(value, (tuple, list)) and len(value) == 2
                  and all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in value))
            if not ok or not 0 < value[0] <= 1 <= value[1]:
                raise ValueError(f"GainScheduleConfig.{name} must be (m_min, m_max) with 0 < m_min <= 1 <= m_max, "
                                 f"got {value!r}")
            object.__setattr__(self, name, (float(value[0]), float(value[1])))
        if isinstance(self.ramp_steps, bool) or not isinstance(self.ramp_steps, int) or self.ramp_steps < 1:
            raise ValueError(f"GainScheduleConfig.ramp_steps must be an integer >= 1, got {self.ramp_steps!r}")
        if self.e_max <= self.eps:
            raise ValueError(f"GainScheduleConfig.e_max must exceed eps, got e_max={self.e_max!r}, eps={self.eps!r}")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["omega0_range"], d["k_range"] = list(self.omega0_range), list(self.k_range)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any] | GainScheduleConfig) -> GainScheduleConfig:
        return config_from_dict(cls, d)

    def resolved(self, task: str) -> GainScheduleConfig:
        """This config with `base` filled in for the plant task `task` and, for a tuned rival, its gains written
        into `base_kwargs` (explicit ones kept), so that a trained scheduler keeps the base it was trained on
        when `baselines/tuned_gains.json` is retuned."""
        base = default_base(task) if self.base is None else self.base
        kwargs = {**tuned_gains(RIVALS[base].distribution), **self.base_kwargs} if base in RIVALS else self.base_kwargs
        return dataclasses.replace(self, base=base, base_kwargs=kwargs)

    def hold(self, control_rate: float) -> int:
        """Plant steps per decision at the plant's `control_rate` [Hz]."""
        return decision_hold(control_rate, self.decision_rate)

    def multipliers(self, action: np.ndarray) -> np.ndarray:
        """(N, 3) multipliers of (omega0, k3, kr) (`EsoArise.set_multipliers`) for actions (N, 2) in [-1, 1]."""
        a = np.asarray(action, dtype=np.float64)
        lo = np.log([self.omega0_range[0], self.k_range[0]])
        hi = np.log([self.omega0_range[1], self.k_range[1]])
        log_m = np.where(a >= 0, a * hi, -a * lo)
        return np.exp(log_m[:, [0, 1, 1]])


def make_base(config: GainScheduleConfig, env: Any) -> EsoArise:
    """The base controller of `config` (resolved) for `env` (a plant env or vector env)."""
    return make_policy(config.base, env, ramp_steps=config.ramp_steps, **config.base_kwargs)


def measured_error(raw: np.ndarray, column: int) -> np.ndarray:
    """(N,) measured error [m] from raw plant observations (column `column`, in um: `OBS_TO_SI`), in float64."""
    return raw[:, column].astype(np.float64) * OBS_TO_SI["error"]


def check_action(action: np.ndarray, n: int) -> np.ndarray:
    """Actions (N, 2) as float64 clipped to [-1, 1]; misshapen or non-finite ones raise `ValueError`."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape not in ((n, 2), (2,) if n == 1 else (n, 2)) or not np.isfinite(a).all():
        raise ValueError(f"actions must be finite log-multipliers (a_w, a_k) with shape ({n}, 2), got {action!r}")
    return np.clip(a.reshape(n, 2), -1.0, 1.0)


class DecisionWindow:
    """Running statistics of the measured error and of the command over the plant steps of each env's current
    decision (module docstring's e_mean ... saturated), shared by the env and `GainSchedulePolicy` so that both
    compute bit for bit the same numbers."""

    def __init__(self, num_envs: int, dt: float) -> None:
        n = num_envs
        self.n_e, self.abs_e, self.sq_e, self.max_e = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
        self.n_u, self.sum_u, self.sq_u, self.sq_du, self.sq_hf, self.n_sat = (np.zeros(n) for _ in range(6))
        # the last command, NaN at an episode's start (its first difference counts as 0)
        self.u_last = np.full(n, np.nan)
        self.high_pass = CommandHighPass(dt, n)

    def add_error(self, e: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Count the measured errors e [m] (N,) of the envs in `mask` (default all)."""
        ae = np.abs(e)
        if mask is None:  # the weight 1.0 of every env, whose products are ae itself
            self.n_e += 1.0
            self.abs_e += ae
            self.sq_e += ae * ae
            self.max_e = np.maximum(self.max_e, ae)
            return
        w = mask.astype(np.float64)
        self.n_e += w
        self.abs_e += w * ae
        self.sq_e += w * ae * ae
        self.max_e = np.maximum(self.max_e, w * ae)

    def add_command(self, u: np.ndarray) -> None:
        """Count the commands u (N,) float64 (action units) applied over the next plant step."""
        hf = self.high_pass.step(u)
        _count_command(u, hf, self.u_last, self.n_u, self.sum_u, self.sq_u, self.sq_du, self.sq_hf, self.n_sat)

    def du_rms(self) -> np.ndarray:
        """(N,) RMS of the command's first difference over the decision (0 before any command)."""
        return np.sqrt(self.sq_du / np.maximum(self.n_u, 1.0))

    def hf_rms(self) -> np.ndarray:
        """(N,) RMS of the command's high-pass part u_hf over the decision (0 before any command)."""
        return np.sqrt(self.sq_hf / np.maximum(self.n_u, 1.0))

    def features_into(self, out: np.ndarray, e0: float, du0: float, hf0: float) -> None:
        """e_mean, e_rms, e_max, u_mean, u_rms, du_rms, hf_rms, saturated (module docstring) into the columns of
        `out` (N, 8)."""
        ne, nu = np.maximum(self.n_e, 1.0), np.maximum(self.n_u, 1.0)
        for j, value in enumerate((np.log10(1.0 + self.abs_e / ne / e0), np.log10(1.0 + np.sqrt(self.sq_e / ne) / e0),
                                   np.log10(1.0 + self.max_e / e0), self.sum_u / nu, np.sqrt(self.sq_u / nu),
                                   np.log10(1.0 + self.du_rms() / du0), np.log10(1.0 + self.hf_rms() / hf0),
                                   self.n_sat / nu)):
            out[:, j] = value

    def new_decision(self, mask: np.ndarray | None = None) -> None:
        """Start a new decision for the envs in `mask` (default all; the last command is kept for the first
        difference)."""
        envs = slice(None) if mask is None else mask
        for arr in (self.n_e, self.abs_e, self.sq_e, self.max_e, self.n_u, self.sum_u, self.sq_u, self.sq_du,
                    self.sq_hf, self.n_sat):
            arr[envs] = 0.0

    def new_episode(self, mask: np.ndarray) -> None:
        """Start a new episode for the envs in `mask`."""
        self.new_decision(mask)
        self.u_last[mask] = np.nan
        self.high_pass.restart(mask)


@numba.njit(cache=True, **NRT_OFF)
def _count_command(u, hf, u_last, n_u, sum_u, sq_u, sq_du, sq_hf, n_sat):
    """`DecisionWindow.add_command`'s sums for every env, in place, with the operations of its numpy calls before
    (a step of few envs paid ~1 us for each): du = 0 after a NaN u_last (an episode's start), else u - u_last; a
    saturated command adds 1.0, another 0.0; u_last = u."""
    for j in range(u.shape[0]):
        du = 0.0 if u_last[j] != u_last[j] else u[j] - u_last[j]
        n_u[j] += 1.0
        sum_u[j] += u[j]
        sq_u[j] += u[j] * u[j]
        sq_du[j] += du * du
        sq_hf[j] += hf[j] * hf[j]
        n_sat[j] += 1.0 if abs(u[j]) >= 1.0 else 0.0
        u_last[j] = u[j]


class GainObservation(PlantObservation):
    """Builds the gain scheduler's observation (module docstring's table) from the plant's raw observation,
    the base controller's state, its command, a `DecisionWindow` and the action in force; shared by the env and
    by `GainSchedulePolicy`, so that both see bit for bit the same numbers."""

    def __init__(self, plant: Any, base: EsoArise, config: GainScheduleConfig) -> None:
        super().__init__(plant, base, config.e0)
        self.du0, self.hf0 = config.du0, config.hf0
        names, bounds = self._plant_names()
        internal, internal_bounds = self._internal_names()
        names += ["u", *internal, "e_mean", "e_rms", "e_max", "u_mean", "u_rms", "du_rms", "hf_rms", "saturated",
                  "a_w", "a_k"]
        bounds += [1.0, *internal_bounds] + [10.0] * 3 + [1.0] * 2 + [10.0] * 2 + [1.0] * 3
        self._layout(names, bounds)
        self._finish(names, bounds)
        first = names.index("e_mean")
        self._features = self.buf[:, first:first + 8]

    def build(self, raw: np.ndarray, u: np.ndarray, window: DecisionWindow, action: np.ndarray) -> np.ndarray:
        """(N, n) float32 observation from raw plant observations (N, n_raw), the base's commands (N,), the
        decision's statistics and the actions in force (N, 2)."""
        col = self._col
        self._fill_plant(raw)
        np.copyto(col["u"], u)
        self._fill_internal(raw)
        window.features_into(self._features, self.e0, self.du0, self.hf0)
        np.copyto(col["a_w"], action[:, 0])
        np.copyto(col["a_k"], action[:, 1])
        self._fill_logs()
        return self._clipped_buf()


class GainScheduleVectorEnv(TaskVectorEnv):
    """The gain-scheduling task (module docstring) on N envs: one `ehss_gym.EHSSVectorEnv` of the plant task,
    the base controller batched over it, Gymnasium's NEXT_STEP (default) or SAME_STEP autoreset
    (`agents.tasks.base.TaskVectorEnv`).

    Info: the plant's step info after the decision's last plant step (arrays over envs), plus "multipliers"
    ((N, 3): omega0, k3, kr multipliers the action set), "hf_rms" (RMS of the command's high-pass part u_hf
    over the decision) and "tracking" (the reward's tracking term).
    """

    metadata = {**TaskVectorEnv.metadata, "render_fps": int(GainScheduleConfig.decision_rate)}

    def __init__(self, num_envs: int = 1, task: str = DEFAULT_TASK, gains: GainScheduleConfig | dict | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP, render_mode: str | None = None,
                 **plant_kw: Any) -> None:
        config = GainScheduleConfig() if gains is None else GainScheduleConfig.from_dict(gains)
        self.gains = config.resolved(task)
        self._open(num_envs, task, autoreset_mode, plant_kw, self.gains.decision_rate, render_mode)
        self.base = make_base(self.gains, self.plant)
        self.observer = GainObservation(self.plant, self.base, self.gains)
        self.window = DecisionWindow(self.num_envs, self.config.dt)
        self._spaces(self.observer.space, ACTION_SPACE)
        n = self.num_envs
        self._error_col = self.plant.obs_index["error"]
        self._raw = np.zeros((n, self.plant.single_observation_space.shape[0]), dtype=np.float32)
        self._u = np.zeros(n)
        self._a = np.zeros((n, 2))

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        refuse_partial_reset(self, options)
        raw, info = self.plant.reset(seed=seed, options=options)
        start = np.ones(self.num_envs, dtype=bool)
        self._raw = raw
        self.window.new_episode(start)
        self._u = self._base_command(raw, start)
        self._a[:] = 0.0
        self._restart_all()
        return self.observer.build(raw, self._u, self.window, self._a), info

    def _base_command(self, raw: np.ndarray, start: np.ndarray) -> np.ndarray:
        action, _ = self.base.predict(raw, episode_start=start)
        return np.asarray(action, dtype=np.float64).reshape(self.num_envs)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        n, c = self.num_envs, self.gains
        a = check_action(actions, n)
        # next-step: the envs that ended in the last step, restarted by this one (their actions ignored)
        waiting = self._waiting
        restarting = bool(waiting.any())
        if restarting:
            a = np.where(waiting[:, None], 0.0, a)
        multipliers = c.multipliers(a)
        self.base.set_multipliers(multipliers)
        active = ~waiting
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        tracking = np.zeros(n)
        per_step = c.tracking == "mean_log"
        steps = np.zeros(n)
        hf_rms = np.zeros(n)
        final_obs = np.full(n, None, dtype=object)
        final_info: dict[str, Any] = {}
        reset_info = None
        u = self._u
        for k in range(self.hold):
            self.window.add_command(u)
            # float32, as a policy's action reaching the plant env would be
            raw, _, term, trunc, info = self.plant.step(u.astype(np.float32).reshape(n, 1))
            err = info["error"]
            tracking += np.where(active, tracking_reward(err, c) if per_step else np.abs(err), 0.0)
            steps += active
            done = term | trunc
            last_raw = raw
            if done.any():
                last_raw = raw.copy()
                last_raw[done] = np.stack(list(info["final_obs"][done]))
            self.window.add_error(measured_error(last_raw, self._error_col))
            ended = done & active
            if ended.any():
                terminated |= term & active
                truncated |= trunc & active
                hf_rms = np.where(ended, self.window.hf_rms(), hf_rms)
                final = self.observer.build(last_raw, u, self.window, a)
                for i in np.flatnonzero(ended):
                    final_obs[i] = final[i]
                final_info = merge_final_info(final_info, info["final_info"], ended, n)
                self._note_next_scenarios(ended)
                active &= ~ended
            if done.any():
                self.window.new_episode(done)
            start = done
            if restarting and k == self.hold - 1:
                raw, reset_info = self._restart_waiting(raw)
                self.window.new_episode(waiting)
                start = done | waiting
            u = self._base_command(raw, start)
        self._raw, self._u = raw, u
        hf_rms = np.where(active, self.window.hf_rms(), hf_rms)
        if restarting:
            steps[waiting] = 1.0
        tracking = tracking / steps if per_step else tracking_reward(tracking / steps, c)
        reward = (tracking - (2.0 * c.c_hf / c.hf_power) * np.log10(1.0 + (hf_rms / c.hf0) ** c.hf_power)
                  - c.c_change * np.sum((a - self._a) ** 2, axis=1))
        if restarting:
            reward[waiting] = tracking[waiting] = 0.0
        ended = terminated | truncated
        self._a = np.where(ended[:, None], 0.0, a)
        obs = self.observer.build(raw, u, self.window, self._a)
        self.window.new_decision()
        obs, reward, terminated, truncated, info = self._finish(obs, reward, terminated, truncated, info, final_obs,
                                                                final_info, reset_info)
        info["multipliers"] = multipliers
        info["hf_rms"] = hf_rms
        info["tracking"] = tracking
        return obs, reward, terminated, truncated, info


class GainScheduleEnv(SingleEnv):
    """The gain-scheduling task (module docstring) as a single Gymnasium env: `GainScheduleVectorEnv` with one
    env. Info: as `GainScheduleVectorEnv`'s, with scalars instead of arrays of one."""

    metadata = {**SingleEnv.metadata, "render_fps": int(GainScheduleConfig.decision_rate)}
    step_info_keys = ("multipliers", "hf_rms", "tracking")

    def __init__(self, task: str = DEFAULT_TASK, gains: GainScheduleConfig | dict | None = None,
                 render_mode: str | None = None, **plant_kw: Any) -> None:
        super().__init__(GainScheduleVectorEnv(1, task, gains, autoreset_mode="same_step", render_mode=render_mode,
                                               **plant_kw))
        self.gains = self.vector.gains


class GainSchedulePolicy:
    """A trained gain scheduler on the raw plant task, with SB3's `predict`: the base controller, the hold, the
    decision statistics, the observation and the action mapping of `GainScheduleVectorEnv`, so that the
    evaluator scores it with the code it scores the baselines with.

    Args:
        actor: any object with SB3's `predict(observation, deterministic=...)` over the gain observation.
        config: the task the actor was trained on (its `base` resolved).
        env: the plant env or vector env (raw observations) the policy will act on.
    """

    def __init__(self, actor: Any, config: GainScheduleConfig, env: Any) -> None:
        if config.base is None:
            raise ValueError("GainSchedulePolicy needs a config with its base resolved (GainScheduleConfig.resolved)")
        self.actor = actor
        self.gains = config
        unwrapped = env.unwrapped
        self.num_envs = int(getattr(env, "num_envs", getattr(unwrapped, "num_envs", 1)))
        self.hold = config.hold(unwrapped.config.control_rate)
        self.base = make_base(config, env)
        self.observer = GainObservation(env, self.base, config)
        self.window = DecisionWindow(self.num_envs, unwrapped.config.dt)
        self._error_col = unwrapped.obs_index["error"]
        n = self.num_envs
        self.clock = DecisionClock(n, self.hold)
        self._a = np.zeros((n, 2))
        self._started = np.zeros(n, dtype=bool)
        self._all_started = False

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Restart all envs (or those in `mask`) at their next `predict` call."""
        mask = np.ones(self.num_envs, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        self.base.reset(mask)
        self._started[mask] = False
        self._all_started = False

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Actions (N, 1) (or (1,) for one observation of shape (n_obs,)) for raw plant observations."""
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        raw = obs.reshape(1, -1) if single else obs
        n = self.num_envs
        start = np.zeros(n, dtype=bool) if self._all_started else ~self._started
        if episode_start is not None:
            start = start | np.asarray(episode_start, bool).reshape(n)
        self._started[:] = True
        self._all_started = True
        restart = bool(np.count_nonzero(start))  # any(), without its Python wrapper
        if restart:
            self._restart(start)
        # with no env restarted every weight is 1
        self.window.add_error(measured_error(raw, self._error_col), ~start if restart else None)
        action, _ = self.base.predict(raw, episode_start=start)
        u = np.asarray(action, dtype=np.float64).reshape(n)
        decide = self.clock.tick()
        if decide is not False:
            self._decide(raw, u, decide, deterministic)
        self.window.add_command(u)
        return (action.reshape(1) if single else action.reshape(n, 1)), state

    def _restart(self, mask: np.ndarray) -> None:
        self.clock.restart(mask)
        self._a[mask] = 0.0
        self.window.new_episode(mask)

    def _decide(self, raw: np.ndarray, u: np.ndarray, decide: np.ndarray | None, deterministic: bool) -> None:
        """New gains for the envs in `decide` (None: all)."""
        gobs = self.observer.build(raw, u, self.window, self._a)
        a, _ = self.actor.predict(gobs, deterministic=deterministic)
        a = check_action(a, self.num_envs)
        self.base.set_multipliers(self.gains.multipliers(a), decide)
        self._a = a if decide is None else np.where(decide[:, None], a, self._a)
        self.window.new_decision(decide)


def policy_from_submission(sb3_policy: Any, env: Any, metadata: dict[str, Any]) -> GainSchedulePolicy:
    """The policy of a gain-schedule submission for the raw plant `env`, as `ehss_gym.benchmark.submissions` calls
    its wrapper "gains": `sb3_policy` (the trained actor, with SB3's `predict` and the network's `observation_space`,
    `action_space`) choosing the gains of the base controller of `metadata["wrapper_kwargs"]` (a
    `GainScheduleConfig` dict with its base resolved, as `agents.train` writes it)."""
    if not isinstance(metadata, dict) or not isinstance(metadata.get("wrapper_kwargs"), dict):
        raise ValueError("a gain-schedule submission's metadata needs 'wrapper_kwargs': the GainScheduleConfig dict")
    policy = GainSchedulePolicy(sb3_policy, GainScheduleConfig.from_dict(metadata["wrapper_kwargs"]), env)
    check_network_spaces(sb3_policy, "gain-schedule", policy.observer, ACTION_SPACE, ["a_w", "a_k"])
    return policy
