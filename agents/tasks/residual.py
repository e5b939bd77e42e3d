"""The residual task: an RL agent adds a bounded correction to a scripted base controller's valve command.

The base controller (`baselines.make_policy(name, ...)`, default "eso-arise"; "none" for pure RL) runs inside
the env at the plant rate, batched over all envs, and is fed every plant observation; since the plant reports
the command that actually reached the valve (`u_prev`), its observer always sees base command plus residual.
The agent decides every `hold` plant steps and its action is held in between:

    u = clip(u_base + r, -1, 1)   (action units, u / u_max),   a in [-1, 1],   s = `ResidualConfig.scale`

where the applied residual r is s a itself (the default), or s a shaped at the plant rate (period dt) by
`AppliedResidual`: a first-order low-pass of time constant tau, discretised exactly for an input held over
each period, and/or a rate limit R [action units/s] on r:

    r_lp = phi r_(k-1) + (1 - phi) s a,   phi = exp(-dt / tau)     (r_lp = s a without the low-pass)
    r_k  = r_(k-1) + clip(r_lp - r_(k-1), -R dt, R dt)             (r_k = r_lp without the rate limit)

r starts each episode at 0; its value is in the observation ("r"), so the task stays Markov.

With a chatter guard (`ResidualConfig.hf_guard` > 0) the valve sees g_k r_k instead of r_k, where the
authority g_k = clip((hf_guard - sqrt(m_(k-1))) / (hf_guard - hf0), 0, 1) falls from 1 to 0 as the running
RMS of the command's part above 10 Hz (m, see Rewards) rises from hf0 to hf_guard: a supervisor of the kind
an engineer puts beside a learned loop, which hands the valve back to the base controller when the loop starts
to oscillate, the base alone being the fallback. It keeps the running RMS a residual can drive near hf_guard,
not below the evaluator's limit-cycle threshold (0.02 over the whole episode, with a sharper filter): a
guarded 250 Hz residual of round 8 was flagged on up to 25 % of its evaluation scenarios
(results/agents/ablations/round8-realistic-guard.md). m is observed ("hf_rms"), so the task stays Markov.

## Action space
`Box(-1, 1, (1,), float32)`: the residual a; the valve sees s a on top of the base command.

## Observation space
`Box` of float32, entries clipped to the bound, built from the plant's raw observation (measured signals
only) and the base controller's internal signals, by `ResidualObservation`:

| name      | scaling                                          | bound | when                       |
|-----------|--------------------------------------------------|-------|----------------------------|
| error     | sign(e) log10(1 + abs(e)/e0), measured e         | 10    | always                     |
| x         | measured x / x_stroke                            | 2     | always                     |
| P1, P2    | measured pressure / nominal P_s                  | 2     | sensors "pressure", "full" |
| P_L       | (P1 - P2) / nominal P_s                          | 2     | sensors "pressure", "full" |
| ref_0..3  | x_d^(k) / (A w^k), A = 10 mm, w = 4 pi rad/s     | 10    | always                     |
| u_base    | the base's command for this step (action units)  | 1     | always                     |
| a_prev    | the previous residual action                     | 1     | always                     |
| r         | the applied residual r / s (the filter's state)  | 1     | tau > 0 or rate_limit > 0  |
| hf_rms    | log10(1 + sqrt(m) / hf0): the command's running  | 10    | c_hf > 0 or hf_guard > 0   |
|           | RMS above 10 Hz (see Rewards)                    |       |                            |
| z3        | symlog(z3 / (k1 k2 e0))                          | 10    | base eso-arise or arise    |
| de_hat    | symlog((v_hat - x_d') / (e0 w0))                 | 10    | base eso-arise or arise    |
| dde_hat   | symlog((a_hat - x_d'') / (e0 w0^2))              | 10    | base eso-arise or arise    |
| dist      | alpha1_hat x4_hat / u_max (the ESO's disturbance | 10    | base eso-arise or arise    |
|           | estimate in action units)                        |       |                            |
| alpha_1..4| alpha_hat mapped from [alpha_min, alpha_max] to  | 1     | base eso-arise or arise    |
|           | [-1, 1]                                          |       |                            |

With `ResidualConfig.observation` = "feedforward" the agent sees the table without error, x, P1, P2, P_L,
u_base, z3, de_hat and dde_hat (`FEEDBACK_ENTRIES`): the reference, its own state, the base's adaptive
estimates alpha_1..4 and its disturbance estimate dist: a residual meant as a feedforward (e.g. a friction
or dead-zone compensation at the reference's reversals, whose size dist shows just before them), whose only
way back from the plant is the observer's disturbance estimate and the adaptation. That loop can still
oscillate: a 250 Hz feedforward residual on EHSS-Realistic-v0 chattered after 2M decisions
(results/agents/ablations/round8-realistic-ff.md).

symlog(y) = sign(y) log10(1 + abs(y)); e0 = `ResidualConfig.e0` (the error entry's slope at e = 0 is
0.434 / e0: near zero, position noise of 0.2-1 um moves it by 0.1-0.4 with e0 = 1 um and by a tenth of that
with e0 = 10 um; far from zero the slope is 0.434 / abs(e) whatever e0); v_hat, a_hat are the ESO's
estimates (the measured rates with sensors "full"), w0 its bandwidth. A = 10 mm and w = 4 pi rad/s are the
largest reference amplitude and the article's fast case, so the reference entries stay O(1). Other bases
contribute no internal signals.

## Rewards
Per decision, the mean over its plant steps of the tracking term, minus penalties on the command's changes and
on the residual:

    r = mean_k [max(0, log10(e_max / sqrt(e_k^2 + eps^2))) - c_du ((u_k - u_(k-1)) / du_ref)^2
                - c_hf min(hf_cap, max(0, sqrt(m_k) / hf0 - 1)^2)]      (no min when hf_cap = 0)
        - c_a a^2 - c_da (a - a_prev)^2

with e the true tracking error and u the command sent to the valve (u_(k-1) = 0 at an episode's start): the
c_du term prices the command's change per plant step, the quantity a chattering loop makes large (a 0.02 RMS
oscillation at 50 Hz, the evaluator's limit-cycle threshold, changes u by up to 0.009 per 1 ms step), whereas
c_da only sees the decisions' changes, which the low-pass hides and which the default weight 0.01 prices at
a few hundredths of a decade. The c_hf term prices only a loop that starts to oscillate: m_k is the running mean
square (time constant `hf_tau`, 50 ms by default) of u_hf, the command through a causal 2nd-order Butterworth
high-pass at 10 Hz (`ehss_gym.highpass.CommandHighPass`; the evaluator flags a limit cycle when the command's RMS
above 10 Hz exceeds 0.02), and it costs nothing up to hf0 (0.01 by default, half the flag's threshold; a smooth loop's
noise-driven command stays below it) and c_hf at 2 hf0. Uncapped, a saturated limit cycle (u_hf RMS near 0.5) costs
c_hf x 2400 per step, so that the few scenarios where the base itself chatters (5 % of EHSS-Realistic-v0's)
dominate the rewards' spread; hf_cap = 1 prices such a step as one at 2 hf0. Unlike c_du, which prices every change
of the command (the base's tracking and its answer to sensor noise included), it leaves a calm loop's error free to
be traded. The weight in force is the env's attribute `c_hf` (the config's at the start), which training may move
as a Lagrange multiplier that holds the (capped) hinge's mean to a budget (`agents.train`, key `lagrange`).
Tracking: every decade of error between eps and e_max is worth 1 (5 at the floor eps = 0.1 um, 4 at e0 = 1 um, 1 at
1 mm, 0 from e_max = 10 mm). The tracking term is never negative, so that ending an episode early (a failure) never
pays.

## Episode end
That of the plant task (`ehss_gym.EHSSEnv`); an episode's length must be a whole number of decisions.
An episode that ends (by failure) inside a decision is reported by that decision, which is rewarded over its
steps up to the end. The last observation carries the last plant observation with the base controller's
signals of the step before (the base never sees an episode's last observation: the plant has already restarted
it). Autoreset (`agents.tasks.base.TaskVectorEnv`): with "next_step" (the vector env's default) the next step
starts the new episode from the plant's reset state; with "same_step" (training's, and the single env's) the
plant restarts that env at once, the base controller alone drives the new episode's first steps until the next
decision and the last observation is `final_obs`.

## Arguments
`task` (a registered id of an `ehss_gym` plant task, default "ehss_gym/EHSS-v0"; its registered kwargs are
used, overridden by any plant kwargs given here), `residual` (a `ResidualConfig` or a dict of its fields),
`render_mode` (None or "rgb_array": the plant's picture, `ehss_gym.render`); the vector env also `num_envs` and
`autoreset_mode` ("next_step", default, or "same_step").
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from baselines import EsoArise, make_policy
from ehss_gym.highpass import CommandHighPass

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

#: the ufunc np.clip calls for float arrays with both bounds (numpy's `_methods._clip`), called directly: numpy's
#: Python wrappers around it cost more than it does on a few envs
_clip = np._core.umath.clip

#: the residual a
ACTION_SPACE = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)


@dataclass(frozen=True)
class ResidualConfig:
    """Settings of the residual task (module docstring).

    Args:
        base: base controller name (`baselines.list_policies()`), or "none" for pure RL (u_base = 0).
        base_kwargs: gains passed to `baselines.make_policy`.
        scale: residual authority s in action units (u / u_max): a = 1 adds s u_max volts.
        decision_rate: agent decisions per second [Hz]; must divide the plant's control rate.
        e0: error scale of the observation [m].
        eps: error floor of the reward [m].
        e_max: error at which the tracking reward reaches 0 [m].
        c_residual: weight c_a of a^2.
        c_rate: weight c_da of (a - a_prev)^2.
        tau: time constant of the low-pass on the residual [s]; 0: none.
        rate_limit: largest rate of change of the applied residual [action units/s]; 0: none.
        c_du: weight of the command-change penalty ((u_k - u_(k-1)) / du_ref)^2 per plant step.
        du_ref: command change per plant step that costs c_du [action units].
        c_hf: weight of the penalty max(0, RMS(u_hf) / hf0 - 1)^2 per plant step on the command's running
            high-frequency RMS; 0: none (and no "hf_rms" entry in the observation).
        hf0: the command's running RMS above 10 Hz that starts to cost [action units].
        hf_tau: time constant of the running mean square of u_hf [s].
        hf_cap: the largest hinge per plant step: the penalty is c_hf min(hf_cap, max(0, RMS / hf0 - 1)^2); 0: no
            cap.
        hf_guard: the command's running RMS above 10 Hz at which the residual's authority has faded to 0
            (from 1 at hf0) [action units]; 0: no guard. Must exceed hf0.
        observation: "full" (the module docstring's table) or "feedforward" (without `FEEDBACK_ENTRIES`).
    """

    base: str = "eso-arise"
    base_kwargs: dict[str, Any] = field(default_factory=dict)
    scale: float = 0.1
    decision_rate: float = 1000.0
    e0: float = 1e-6
    eps: float = 1e-7
    e_max: float = 1e-2
    c_residual: float = 0.01
    c_rate: float = 0.01
    tau: float = 0.0
    rate_limit: float = 0.0
    c_du: float = 0.0
    du_ref: float = 0.01
    c_hf: float = 0.0
    hf0: float = 1e-2
    hf_tau: float = 0.05
    hf_cap: float = 0.0
    hf_guard: float = 0.0
    observation: str = "full"

    def __post_init__(self) -> None:
        if not isinstance(self.base, str):
            raise TypeError(f"base must be a policy name (str), got {self.base!r}")
        if not isinstance(self.base_kwargs, dict):
            raise TypeError(f"base_kwargs must be a dict of gains, got {self.base_kwargs!r}")
        for name in ("scale", "decision_rate", "e0", "eps", "e_max", "du_ref", "hf0", "hf_tau"):
            check_number(self, name, positive=True)
        for name in ("c_residual", "c_rate", "tau", "rate_limit", "c_du", "c_hf", "hf_cap", "hf_guard"):
            check_number(self, name, positive=False)
        if self.observation not in ("full", "feedforward"):
            raise ValueError(f"ResidualConfig.observation must be 'full' or 'feedforward', got {self.observation!r}")
        if 0 < self.hf_guard <= self.hf0:
            raise ValueError(f"ResidualConfig.hf_guard must exceed hf0 (or be 0: no guard), got "
                             f"hf_guard={self.hf_guard!r}, hf0={self.hf0!r}")
        if self.e_max <= self.eps:
            raise ValueError(f"ResidualConfig.e_max must exceed eps, got e_max={self.e_max!r}, eps={self.eps!r}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @property
    def tracks_hf(self) -> bool:
        """Whether the task needs the command's running high-frequency RMS (c_hf or hf_guard)."""
        return self.c_hf > 0 or self.hf_guard > 0

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ResidualConfig:
        return config_from_dict(cls, d)

    def hold(self, control_rate: float) -> int:
        """Plant steps per decision at the plant's `control_rate` [Hz]."""
        return decision_hold(control_rate, self.decision_rate)


class AppliedResidual:
    """The residual that reaches the valve, r (module docstring), over N envs at the plant rate: the env and
    `ResidualPolicy` both advance it, so that both send bit for bit the same commands.

    Args:
        config: the task's settings (scale, tau, rate_limit).
        dt: plant period [s].
        num_envs: N.
    """

    def __init__(self, config: ResidualConfig, dt: float, num_envs: int) -> None:
        self.shaped = config.tau > 0 or config.rate_limit > 0
        self.phi = float(np.exp(-dt / config.tau)) if config.tau > 0 else 0.0
        self.max_step = config.rate_limit * dt if config.rate_limit > 0 else np.inf
        self.scale = config.scale
        self.value = np.zeros(num_envs)
        self._gain = 1.0 - self.phi
        # clip(x, -inf, inf) is x to the bit: without a rate limit the clip is left out
        self._limited = config.rate_limit > 0

    def restart(self, mask: np.ndarray) -> None:
        """r = 0 for the envs in `mask` (new episodes)."""
        # a new array: the last one may be out as the env's info["residual"], or be the policy's held s a
        self.value = np.where(mask, 0.0, self.value)

    def step(self, a: np.ndarray, active: np.ndarray) -> np.ndarray:
        """r for this plant step, from the held actions `a` (N,); envs not `active` get r = 0 (and restart)."""
        self.value = np.where(active, self._target(self.scale * a), 0.0)
        return self.value

    def step_all(self, scaled: np.ndarray) -> np.ndarray:
        """`step` with every env active, from the held actions already scaled (s a, (N,)), which a caller that
        holds them between decisions computes once per decision."""
        self.value = self._target(scaled)
        return self.value

    def _target(self, scaled: np.ndarray) -> np.ndarray:
        if not self.shaped:
            return scaled
        r = self.phi * self.value + self._gain * scaled
        step = r - self.value
        return self.value + (_clip(step, -self.max_step, self.max_step) if self._limited else step)


def hf_hinge(high_pass: CommandHighPass, hf0: float, cap: float = 0.0) -> np.ndarray:
    """max(0, sqrt(m) / hf0 - 1)^2 (N,) of `high_pass`'s running mean square m: 0 up to a running RMS of hf0
    [action units], 1 at twice it; at most `cap` (0: no cap)."""
    return _capped(np.maximum(0.0, np.sqrt(high_pass.mean_square) / hf0 - 1.0) ** 2, cap)


def observed_hf_cost(hf_rms: np.ndarray, cap: float = 0.0) -> np.ndarray:
    """`hf_hinge` from the observation's "hf_rms" entries log10(1 + sqrt(m) / hf0) (any shape): what
    a learner that sees only its rollouts' observations can count."""
    return _capped(np.maximum(0.0, 10.0 ** np.asarray(hf_rms, dtype=np.float64) - 2.0) ** 2, cap)


def _capped(hinge: np.ndarray, cap: float) -> np.ndarray:
    """The hinge at most `cap` (`ResidualConfig.hf_cap`; 0: no cap)."""
    return np.minimum(hinge, cap) if cap > 0 else hinge


class NoBase:
    """The base of pure RL: u_base = 0, no internal state (an SB3-style `predict`, as the baselines)."""

    name = "none"

    def __init__(self, num_envs: int) -> None:
        self.num_envs = num_envs

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        return np.zeros((self.num_envs, 1), dtype=np.float32), state


def make_base(config: ResidualConfig, env: Any) -> Any:
    """The base controller of `config` for `env` (a plant env or vector env), or `NoBase` for "none"."""
    if config.base == "none":
        return NoBase(int(getattr(env, "num_envs", 1)))
    return make_policy(config.base, env, **config.base_kwargs)


def valve_command(u_base: np.ndarray, r: np.ndarray, high_pass: CommandHighPass, config: ResidualConfig
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The command (N,) sent to the valve for base commands `u_base` and applied residuals `r` (N,), in float32 as
    a policy's action reaching the plant env would be, and the residual it carries (r through the chatter guard
    of `config`); `high_pass` is advanced with the command when the task needs its high frequencies. The env and
    `ResidualPolicy` both send their commands through it, so that both send bit for bit the same."""
    r_sent = r * high_pass.authority(config.hf0, config.hf_guard) if config.hf_guard > 0 else r
    u = _clip(u_base + r_sent, -1.0, 1.0).astype(np.float32)
    if config.tracks_hf:
        high_pass.step(u.astype(np.float64))
    return u, r_sent


#: the entries a "feedforward" residual (`ResidualConfig.observation`) does not see: the measured and estimated
#: tracking state and the base's command, through which a residual closes a fast loop of its own
FEEDBACK_ENTRIES = ("error", "x", "P1", "P2", "P_L", "u_base", "z3", "de_hat", "dde_hat")


class ResidualObservation(PlantObservation):
    """Builds the residual agent's observation (module docstring's table) from the plant's raw observation,
    the base controller's state, its command and the previous residual; shared by the env and by
    `policy_from_submission`, so that both see bit for bit the same numbers."""

    def __init__(self, plant: Any, base: Any, config: ResidualConfig) -> None:
        super().__init__(plant, base, config.e0)
        names, bounds = self._plant_names()
        names += ["u_base", "a_prev"]
        bounds += [1.0, 1.0]
        self.shaped = config.tau > 0 or config.rate_limit > 0
        if self.shaped:
            names.append("r")
            bounds.append(1.0)
        self.tracks_hf = config.tracks_hf
        if self.tracks_hf:
            names.append("hf_rms")
            bounds.append(10.0)
        self.scale, self.hf0 = config.scale, config.hf0
        self.internal = isinstance(base, EsoArise)
        if self.internal:
            more, more_bounds = self._internal_names()
            names += more
            bounds += more_bounds
        self._layout(names, bounds)
        self._keep = None
        if config.observation == "feedforward":
            keep = [i for i, name in enumerate(names) if name not in FEEDBACK_ENTRIES]
            names, bounds = [names[i] for i in keep], [bounds[i] for i in keep]
            self._keep = np.array(keep, dtype=np.int64)
        self._finish(names, bounds)

    def build(self, raw: np.ndarray, u_base: np.ndarray, a_prev: np.ndarray, r: np.ndarray,
              hf_mean_square: np.ndarray) -> np.ndarray:
        """(N, n) float32 observation from raw plant observations (N, n_raw), base commands, previous
        residual actions, applied residuals r and the running mean squares of the command's high-frequency part
        (`CommandHighPass.mean_square`) (N,); the base's internal signals are read from its current state."""
        col = self._col
        self._fill_plant(raw)
        np.copyto(col["u_base"], u_base)
        np.copyto(col["a_prev"], a_prev)
        if self.shaped:
            np.divide(r, self.scale, out=col["r"])
        if self.tracks_hf:
            np.copyto(col["hf_rms"], np.log10(1.0 + np.sqrt(hf_mean_square) / self.hf0))
        if self.internal:
            self._fill_internal(raw)
        self._fill_logs()
        return self._clipped_buf(self._keep)


class ResidualVectorEnv(TaskVectorEnv):
    """The residual task (module docstring) on N envs: one `ehss_gym.EHSSVectorEnv` of the plant task, the
    base controller batched over it, Gymnasium's NEXT_STEP (default) or SAME_STEP autoreset
    (`agents.tasks.base.TaskVectorEnv`).

    Info: the plant's step info after the decision's last plant step (arrays over envs), plus "u_base" (the
    base's command for the next step) and "residual" (the applied residual r of the last step), both in
    action units.
    """

    metadata = {**TaskVectorEnv.metadata, "render_fps": int(ResidualConfig.decision_rate)}

    def __init__(self, num_envs: int = 1, task: str = DEFAULT_TASK, residual: ResidualConfig | dict | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP, render_mode: str | None = None,
                 **plant_kw: Any) -> None:
        self.residual = ResidualConfig() if residual is None else ResidualConfig.from_dict(residual)
        self._open(num_envs, task, autoreset_mode, plant_kw, self.residual.decision_rate, render_mode)
        self.base = make_base(self.residual, self.plant)
        self.observer = ResidualObservation(self.plant, self.base, self.residual)
        self._spaces(self.observer.space, ACTION_SPACE)
        n = self.num_envs
        self._raw = np.zeros((n, self.plant.single_observation_space.shape[0]), dtype=np.float32)
        self._u_base = np.zeros(n)
        self._a_prev = np.zeros(n)
        self.applied = AppliedResidual(self.residual, self.config.dt, n)
        self._u_last = np.zeros(n)  # the command of the previous plant step (c_du)
        self.high_pass = CommandHighPass(self.config.dt, n, self.residual.hf_tau)
        self._c_hf: float | None = None

    @property
    def c_hf(self) -> float:
        """The hinge's weight in the reward: the config's, unless set (training moves it: `agents.train`'s
        `lagrange`)."""
        return self.residual.c_hf if self._c_hf is None else self._c_hf

    @c_hf.setter
    def c_hf(self, value: float) -> None:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0:
            raise ValueError(f"c_hf must be a finite number >= 0, got {value!r}")
        if not self.residual.c_hf > 0:
            raise ValueError("c_hf can be moved only where the config prices the hinge (ResidualConfig.c_hf > 0)")
        self._c_hf = float(value)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        refuse_partial_reset(self, options)
        raw, info = self.plant.reset(seed=seed, options=options)
        start = np.ones(self.num_envs, dtype=bool)
        self._raw = raw
        self._u_base = self._base_command(raw, start)
        self._a_prev[:] = 0.0
        self.applied.restart(start)
        self._u_last[:] = 0.0
        self.high_pass.restart(start)
        self._restart_all()
        return self._observe(), info

    def _base_command(self, raw: np.ndarray, start: np.ndarray) -> np.ndarray:
        action, _ = self.base.predict(raw, episode_start=start)
        return np.asarray(action, dtype=np.float64).reshape(self.num_envs)

    def _observe(self) -> np.ndarray:
        return self.observer.build(self._raw, self._u_base, self._a_prev, self.applied.value,
                                   self.high_pass.mean_square)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        n, c = self.num_envs, self.residual
        a = np.asarray(actions, dtype=np.float64)
        if a.shape not in ((n, 1), (n,)) or not np.isfinite(a).all():
            raise ValueError(f"actions must be finite with shape ({n}, 1), got {a!r}")
        a = np.clip(a.reshape(n), -1.0, 1.0)
        # next-step: the envs that ended in the last step, restarted by this one (their actions ignored)
        waiting = self._waiting
        restarting = bool(waiting.any())
        if restarting:
            a = np.where(waiting, 0.0, a)
        active = ~waiting
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        tracking = np.zeros(n)
        steps = np.zeros(n)
        du_cost = np.zeros(n)
        hf_cost = np.zeros(n)
        final_obs = np.full(n, None, dtype=object)
        final_info: dict[str, Any] = {}
        reset_info = None
        for k in range(self.hold):
            r = self.applied.step(a, active)
            u, r_sent = valve_command(self._u_base, r, self.high_pass, c)
            raw, _, term, trunc, info = self.plant.step(u.reshape(n, 1))
            tracking += np.where(active, tracking_reward(info["error"], c), 0.0)
            if c.c_du > 0:
                u_sent = u.astype(np.float64)
                du_cost += np.where(active, ((u_sent - self._u_last) / c.du_ref) ** 2, 0.0)
                self._u_last = np.where(term | trunc, 0.0, u_sent)
            if c.c_hf > 0:
                hf_cost += np.where(active, hf_hinge(self.high_pass, c.hf0, c.hf_cap), 0.0)
            steps += active
            ended = (term | trunc) & active
            if ended.any():
                terminated |= term & active
                truncated |= trunc & active
                last_raw = raw.copy()
                last_raw[ended] = np.stack(list(info["final_obs"][ended]))
                final = self.observer.build(last_raw, self._u_base, a, r, self.high_pass.mean_square)
                for i in np.flatnonzero(ended):
                    final_obs[i] = final[i]
                final_info = merge_final_info(final_info, info["final_info"], ended, n)
                self._note_next_scenarios(ended)
                active &= ~ended
            self.high_pass.restart(term | trunc)
            start = term | trunc
            if restarting and k == self.hold - 1:
                raw, reset_info = self._restart_waiting(raw)
                start = start | waiting
                self.applied.restart(waiting)
                self.high_pass.restart(waiting)
                self._u_last[waiting] = 0.0
            self._u_base = self._base_command(raw, start)
        self._raw = raw
        if restarting:
            steps[waiting] = 1.0
        reward = ((tracking - c.c_du * du_cost - self.c_hf * hf_cost) / steps
                  - c.c_residual * a * a - c.c_rate * (a - self._a_prev) ** 2)
        if restarting:
            reward[waiting] = 0.0
        ended = terminated | truncated
        self._a_prev = np.where(ended, 0.0, a)
        obs, reward, terminated, truncated, info = self._finish(self._observe(), reward, terminated, truncated, info,
                                                                final_obs, final_info, reset_info)
        info["u_base"] = self._u_base.copy()
        info["residual"] = r_sent
        return obs, reward, terminated, truncated, info


class ResidualEnv(SingleEnv):
    """The residual task (module docstring) as a single Gymnasium env: `ResidualVectorEnv` with one env.

    Info: as `ResidualVectorEnv`'s, with scalars instead of arrays of one.
    """

    metadata = {**SingleEnv.metadata, "render_fps": int(ResidualConfig.decision_rate)}
    step_info_keys = ("u_base", "residual")

    def __init__(self, task: str = DEFAULT_TASK, residual: ResidualConfig | dict | None = None,
                 render_mode: str | None = None, **plant_kw: Any) -> None:
        super().__init__(ResidualVectorEnv(1, task, residual, autoreset_mode="same_step", render_mode=render_mode,
                                           **plant_kw))
        self.residual = self.vector.residual


class ResidualPolicy:
    """A trained residual agent on the raw plant task, with SB3's `predict`: the base controller, the hold,
    the observation and the clipping of `ResidualVectorEnv`, so that the evaluator scores it with the code it
    scores the baselines with.

    Args:
        actor: any object with SB3's `predict(observation, deterministic=...)` over the residual observation.
        config: the residual task the actor was trained on.
        env: the plant env or vector env (raw observations) the policy will act on.
    """

    def __init__(self, actor: Any, config: ResidualConfig, env: Any) -> None:
        self.actor = actor
        self.residual = config
        unwrapped = env.unwrapped
        self.num_envs = int(getattr(env, "num_envs", getattr(unwrapped, "num_envs", 1)))
        self.hold = config.hold(unwrapped.config.control_rate)
        self.base = make_base(config, env)
        self.observer = ResidualObservation(env, self.base, config)
        n = self.num_envs
        self.clock = DecisionClock(n, self.hold)
        self._a = np.zeros(n)
        self._scaled = np.zeros(n)  # s a of the held actions
        self._no_start = np.zeros(n, dtype=bool)
        self.applied = AppliedResidual(config, unwrapped.config.dt, n)
        self.high_pass = CommandHighPass(unwrapped.config.dt, n, config.hf_tau)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Restart all envs (or those in `mask`) at their next `predict` call."""
        if hasattr(self.base, "reset"):
            self.base.reset(mask)
        mask = np.ones(self.num_envs, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        self._restart(mask)

    def _restart(self, mask: np.ndarray) -> None:
        self.clock.restart(mask)
        self._a[mask] = 0.0
        self._scaled = self.applied.scale * self._a
        self.applied.restart(mask)
        self.high_pass.restart(mask)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Actions (N, 1) (or (1,) for one observation of shape (n_obs,)) for raw plant observations."""
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        raw = obs.reshape(1, -1) if single else obs
        n = self.num_envs
        start = self._no_start if episode_start is None else np.asarray(episode_start, bool).reshape(n)
        if np.count_nonzero(start):  # as start.any(), without its Python wrapper
            self._restart(start)
        action, _ = self.base.predict(raw, episode_start=start)
        u_base = np.asarray(action, dtype=np.float64).reshape(n)
        decide = self.clock.tick()
        if decide is not False:
            self._decide(raw, u_base, decide, deterministic)
        r = self.applied.step_all(self._scaled)
        u, _ = valve_command(u_base, r, self.high_pass, self.residual)
        return (u.reshape(1) if single else u.reshape(n, 1)), state

    def _decide(self, raw: np.ndarray, u_base: np.ndarray, decide: np.ndarray | None, deterministic: bool) -> None:
        """New actions for the envs in `decide` (None: all)."""
        robs = self.observer.build(raw, u_base, self._a, self.applied.value, self.high_pass.mean_square)
        a, _ = self.actor.predict(robs, deterministic=deterministic)
        a = _clip(np.asarray(a, dtype=np.float64).reshape(self.num_envs), -1.0, 1.0)
        self._a = a if decide is None else np.where(decide, a, self._a)
        self._scaled = self.applied.scale * self._a


def policy_from_submission(sb3_policy: Any, env: Any, metadata: dict[str, Any]) -> ResidualPolicy:
    """The policy of a residual submission for the raw plant `env`, as `ehss_gym.submissions` calls its wrapper
    "residual": `sb3_policy` (the trained actor, with SB3's `predict` and the network's `observation_space`,
    `action_space`) on top of the base controller of `metadata["wrapper_kwargs"]` (a `ResidualConfig` dict, as
    `agents.train` writes it)."""
    if not isinstance(metadata, dict) or not isinstance(metadata.get("wrapper_kwargs"), dict):
        raise ValueError("a residual submission's metadata needs 'wrapper_kwargs': the ResidualConfig dict")
    policy = ResidualPolicy(sb3_policy, ResidualConfig.from_dict(metadata["wrapper_kwargs"]), env)
    check_network_spaces(sb3_policy, "residual", policy.observer, ACTION_SPACE, ["a"])
    return policy


