"""What every scripted controller shares: the SB3-style `predict` over a batch of N envs, per-env reset on
`episode_start`, and the conversion of the observation into SI signals.

A controller subclasses `BatchPolicy` and implements `_start(mask, s)` (initialise the internal state of the
envs in `mask` from the signals `s` of their first observation) and `_actions(obs, start)` (the float32 actions
of all N envs for the observations `obs`, (N, n_obs) float64 C-contiguous; `start` marks the envs that have just
been started from this observation, whose dynamic states must not be advanced on this call). `_signals` converts
observations to SI signals; the columns it reads and their scales are `_cols` and `_scale` for compiled code.
Everything is elementwise over the batch axis (no reductions or matrix products across envs), so env i of a batch
gets bit for bit the actions of a single env fed the same observations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ehss_gym.layout import OBS_TO_SI

#: the observation entries every controller reads (`OBS_TO_SI` of the core converts each to SI, u_prev times u_max)
_COLUMNS = ("error", "x", "x_ref", "dx_ref", "d2x_ref", "d3x_ref", "d4x_ref", "u_prev")


@dataclass
class Signals:
    """One observation of N envs in SI units, arrays of shape (N,). v and a are None unless measured."""

    e: np.ndarray  # measured position minus reference [m]
    x: np.ndarray  # measured position [m]
    xd: np.ndarray  # (5, N): x_d and its derivatives 1..4 [m/s^k]
    u_prev: np.ndarray  # valve voltage applied over the last control period [V]
    v: np.ndarray | None = None  # measured velocity [m/s]
    a: np.ndarray | None = None  # measured acceleration [m/s^2]
    P1: np.ndarray | None = None  # measured chamber pressures [Pa], where the env has pressure sensors
    P2: np.ndarray | None = None


class BatchPolicy:
    """Base of the scripted controllers: N independent controllers fed by the env's observation.

    Args:
        obs_index: observation entry name -> column (`env.unwrapped.obs_index`).
        sensors: the env's sensor set, "position", "pressure" or "full" (`env.unwrapped.config.sensors`);
            with "full" the measured velocity and acceleration are used where a controller needs them.
        dt: control period Ts [s].
        u_max: valve voltage of action 1 [V]; actions are u / u_max clipped to [-1, 1].
        num_envs: batch size N.
    """

    name = ""

    def __init__(self, obs_index: dict[str, int], sensors: str, dt: float, u_max: float, num_envs: int = 1) -> None:
        missing = [k for k in _COLUMNS if k not in obs_index]
        if missing:
            raise ValueError(f"obs_index lacks the entries {missing}")
        if sensors not in ("position", "pressure", "full"):
            raise ValueError(f"sensors must be 'position', 'pressure' or 'full', got {sensors!r}")
        if sensors == "full" and not ("v" in obs_index and "a" in obs_index):
            raise ValueError("sensors='full' needs 'v' and 'a' in obs_index")
        for label, value in (("dt", dt), ("u_max", u_max)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{label} must be a finite number > 0, got {value!r}")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.obs_index = dict(obs_index)
        self.sensors = sensors
        self.measured_rates = sensors == "full"
        self.measured_pressures = "P1" in obs_index and "P2" in obs_index
        self.dt = float(dt)
        self.u_max = float(u_max)
        self.num_envs = int(num_envs)
        self.n_obs = max(obs_index.values()) + 1
        names = (list(_COLUMNS) + (["v", "a"] if self.measured_rates else [])
                 + (["P1", "P2"] if self.measured_pressures else []))
        self._cols = np.array([obs_index[k] for k in names], dtype=np.int64)
        self._scale = np.array([OBS_TO_SI.get(k, self.u_max) for k in names])
        self._started = np.zeros(self.num_envs, dtype=bool)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Forget the internal state of all envs (or of those where `mask` is True): their next `predict` call
        is treated as an episode start."""
        if mask is None:
            self._started[:] = False
        else:
            self._started[np.asarray(mask, dtype=bool).reshape(self.num_envs)] = False

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Actions for one observation of every env, as SB3's `predict`.

        Args:
            observation: shape (n_obs,) (single env, N = 1) or (N, n_obs).
            state: ignored (passed through; the internal state lives in the policy, per env).
            episode_start: bool per env; True restarts that env's controller from this observation, which must
                be the first of an episode (under Gymnasium's NEXT_STEP autoreset: the observation returned by
                the autoreset step). An env whose controller has not started yet (after construction or
                `reset`) starts anyway.
            deterministic: ignored (the controllers are deterministic).

        Returns:
            (actions, state): float32 actions of shape (1,) or (N, 1), and `state` unchanged.
        """
        obs = np.ascontiguousarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        obs2 = obs.reshape(1, -1) if single else obs
        if obs2.shape != (self.num_envs, self.n_obs):
            raise ValueError(f"observation must have shape ({self.n_obs},) or ({self.num_envs}, {self.n_obs}) "
                             f"for this {self.name} policy of num_envs={self.num_envs}, got {obs.shape}")
        start = ~self._started
        if episode_start is not None:
            start |= np.asarray(episode_start, dtype=bool).reshape(self.num_envs)
        if np.count_nonzero(start):  # as start.any(), without its Python wrapper (a step of few envs costs a few us)
            self._start(start, self._signals(obs2))
            self._started[start] = True
        actions = self._actions(obs2, start)
        return (actions.reshape(1) if single else actions.reshape(self.num_envs, 1)), state

    def _signals(self, obs: np.ndarray) -> Signals:
        rows = obs[:, self._cols].T * self._scale[:, None]
        s = Signals(e=rows[0], x=rows[1], xd=rows[2:7], u_prev=rows[7])
        if self.measured_rates:
            s.v, s.a = rows[8], rows[9]
        if self.measured_pressures:
            s.P1, s.P2 = rows[-2], rows[-1]
        return s

    def _start(self, mask: np.ndarray, s: Signals) -> None:
        raise NotImplementedError

    def _actions(self, obs: np.ndarray, start: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _to_actions(self, u: np.ndarray) -> np.ndarray:
        """float32 actions clip(u / u_max, -1, 1) of the commands u [V]."""
        return np.minimum(np.maximum(u / self.u_max, -1.0), 1.0).astype(np.float32)


def as_vector(value: Any, n: int, label: str) -> np.ndarray:
    """A gain given as a scalar or a sequence of n numbers, as a float array of shape (n,); misshapen or
    non-finite values raise `ValueError` naming `label`."""
    arr = np.array(value, dtype=np.float64).reshape(-1)
    if arr.size == 1 and n > 1:
        arr = np.full(n, arr[0])
    if arr.shape != (n,) or not np.isfinite(arr).all():
        raise ValueError(f"{label} must be {n} finite number(s), got {value!r}")
    return arr


def check_gain(value: float, label: str, positive: bool = False) -> float:
    """A finite non-negative (or positive) scalar gain as float; anything else raises `ValueError` naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{label} must be a real number, got {value!r}")
    value = float(value)
    if not np.isfinite(value) or value < 0 or (positive and value == 0):
        raise ValueError(f"{label} must be a finite number {'> 0' if positive else '>= 0'}, got {value!r}")
    return value
