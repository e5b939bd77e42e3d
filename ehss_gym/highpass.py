"""The command's high-frequency part, causally: the 10 Hz high-pass of the benchmark's limit-cycle band.

The evaluator flags a limit cycle from a whole episode's command (`ehss_gym.benchmark.runner`, a zero-phase
4th-order filter); what runs during an episode needs a causal one. `CommandHighPass` is that, with a running mean
square, for everything that watches its own command while it runs: the residual task's price and chatter guard
(`agents.tasks.residual`), the gain scheduler's observation (`agents.tasks.gain_schedule`) and ESO-ARISE's dither
governor (`baselines.eso_arise`). Each advances its own with the commands it sends, so they compute bit for bit the same
numbers.
"""

from __future__ import annotations

import numpy as np

#: the benchmark's limit-cycle band [Hz]: the command's content above it is its high-frequency part u_hf, which
#: the evaluator's limit-cycle flag measures over a whole episode (`ehss_gym.benchmark.runner`, zero phase) and
#: `CommandHighPass` follows while an episode runs; the one definition of the band, for both
LIMIT_CYCLE_HZ = 10.0


def high_pass(cutoff: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of the 2nd-order Butterworth high-pass at `cutoff` [Hz] for the period `dt` [s] (bilinear
    transform, prewarped; a[0] = 1): what `scipy.signal.butter(2, cutoff, "highpass", fs=1/dt)` returns."""
    k = np.tan(np.pi * cutoff * dt)
    norm = 1.0 / (1.0 + np.sqrt(2.0) * k + k * k)
    return (np.array([norm, -2.0 * norm, norm]),
            np.array([1.0, 2.0 * (k * k - 1.0) * norm, (1.0 - np.sqrt(2.0) * k + k * k) * norm]))


class CommandHighPass:
    """The command's high-frequency part u_hf over N envs at the plant rate: a causal 2nd-order Butterworth
    high-pass at `LIMIT_CYCLE_HZ`, at rest at each episode's first command (its output 0 there), and the running
    mean square m_k = lam m_(k-1) + (1 - lam) u_hf,k^2, lam = exp(-dt / tau) (m = 0 at an episode's start).

    Args:
        dt: plant period [s].
        num_envs: N.
        tau: time constant of the running mean square [s]; 0: m_k = u_hf,k^2.
    """

    def __init__(self, dt: float, num_envs: int, tau: float = 0.0) -> None:
        self._b, self._a = high_pass(LIMIT_CYCLE_HZ, dt)
        self.lam = float(np.exp(-dt / tau)) if tau > 0 else 0.0
        # the filter's state (transposed direct form II)
        self._s1, self._s2 = np.zeros(num_envs), np.zeros(num_envs)
        self.fresh = np.ones(num_envs, dtype=bool)
        self.mean_square = np.zeros(num_envs)

    def restart(self, mask: np.ndarray) -> None:
        """The envs in `mask` start a new episode at their next command."""
        self.fresh = self.fresh | mask
        self.mean_square = np.where(mask, 0.0, self.mean_square)

    def step(self, u: np.ndarray) -> np.ndarray:
        """u_hf (N,) of the commands u (N,) [action units] applied over the next plant step."""
        (b0, b1, b2), (_, a1, a2) = self._b, self._a
        if self.fresh.any():
            self._s1 = np.where(self.fresh, -b0 * u, self._s1)
            self._s2 = np.where(self.fresh, b2 * u, self._s2)
            self.fresh = np.zeros_like(self.fresh)
        hf = b0 * u + self._s1
        self._s1 = b1 * u - a1 * hf + self._s2
        self._s2 = b2 * u - a2 * hf
        self.mean_square = self.lam * self.mean_square + (1.0 - self.lam) * hf * hf
        return hf

    def authority(self, hf0: float, hf_guard: float) -> np.ndarray:
        """clip((hf_guard - sqrt(m)) / (hf_guard - hf0), 0, 1) (N,): 1 up to a running RMS of hf0, 0 from
        hf_guard [action units]."""
        return np.clip((hf_guard - np.sqrt(self.mean_square)) / (hf_guard - hf0), 0.0, 1.0)
