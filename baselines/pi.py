"""Controller III of the article ("pi"): a PI controller on the position error, batched over N envs.

u = -(kP e + kI integral_0^t e dt) [V], e = x - x_d [m] (the observation's measured error), the integral by
the right-rectangle rule (it includes the current sample). Article: kP = 410 V/m, kI = 10 V/(m s). On this
plant kP = 410 V/m sits close to the stability limit (about 425 V/m with a 1 kHz zero-order hold at
Ps = 7.43 MPa), so PI is the baseline most sensitive to the plant (docs/model.md, "PI and BP-PID").
"""

from __future__ import annotations

import numpy as np

from .base import BatchPolicy, Signals, check_gain


class PI(BatchPolicy):
    """Controller III: u = -(kP e + kI integral e), action = clip(u / u_max, -1, 1).

    Args:
        obs_index, sensors, dt, u_max, num_envs: see `baselines.base.BatchPolicy`.
        kP: proportional gain [V/m] (410).
        kI: integral gain [V/(m s)] (10).

    Attributes:
        integral: (N,) integral of the error [m s].
    """

    name = "pi"

    def __init__(self, obs_index: dict[str, int], sensors: str, dt: float, u_max: float, num_envs: int = 1, *,
                 kP: float = 410.0, kI: float = 10.0) -> None:
        super().__init__(obs_index, sensors, dt, u_max, num_envs)
        self.kP, self.kI = check_gain(kP, "kP"), check_gain(kI, "kI")
        self.integral = np.zeros(self.num_envs)

    def _start(self, mask: np.ndarray, s: Signals) -> None:
        self.integral[mask] = 0.0

    def _actions(self, obs: np.ndarray, start: np.ndarray) -> np.ndarray:
        e = obs[:, self._cols[0]] * self._scale[0]
        self.integral = self.integral + e * self.dt
        return self._to_actions(-(self.kP * e + self.kI * self.integral))
