"""A scenario is everything one episode is run with: plant parameters, reference trajectory, external force
and the seed of the sensor-noise stream.

Domain randomisation is sampling a scenario from a `numpy.random.Generator`: the plant parameters theta
(through ranges over the physical parameters), the lumped disturbance Delta (the external force class and the
leakage flows q_1, q_2) and the trajectory class. Scenarios round-trip through plain dicts, which is what
`info["scenario"]` carries and what `reset(options={"scenario": ...})` accepts back.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .disturbances import make_force
from .params import PlantParams, real_bounds_checked
from .signals import Signal, signal_from_dict
from .trajectories import make_trajectory

#: Default randomisation ranges: name -> (low, high, "uniform" | "log"), over PlantParams fields, in SI units.
#: The article's alpha bounds (alpha_max/alpha_min = 1.4 on alpha1) imply about +-15 % on theta1; mass, spring,
#: damping, valve gain and leakage get about that, supply pressure stays in the band where the article's PI
#: gain is still stable (docs/model.md, "Modelling choices"), and the bulk modulus spans entrained air (2e8 Pa)
#: to clean oil (1.5e9 Pa), log-uniformly because it scales the hydraulic stiffness.
DEFAULT_RANGES: dict[str, tuple[float, float, str]] = {
    "m_p": (0.65, 0.88, "uniform"),
    "k": (9000.0, 13000.0, "uniform"),
    "f_v": (85.0, 120.0, "uniform"),
    "beta_e": (2e8, 1.5e9, "log"),
    "C_t": (5e-14, 2e-13, "log"),
    "k_t": (0.85 * 5.656e-8, 1.15 * 5.656e-8, "uniform"),
    "P_s": (7.0e6, 7.9e6, "uniform"),
    "q_1": (0.0, 5e-12, "uniform"),
    "q_2": (0.0, 5e-12, "uniform"),
}


def validate_ranges(ranges: dict[str, tuple[float, float, str]]) -> dict[str, tuple[float, float, str]]:
    """Check a randomisation-range table; returns it as a plain dict of (float, float, str) tuples."""
    if not isinstance(ranges, dict):
        raise TypeError(f"ranges must be a dict name -> (low, high, 'uniform'|'log'), got {type(ranges).__name__}")
    fields = {f.name: f for f in dataclasses.fields(PlantParams)}
    checked = {}
    for name, spec in ranges.items():
        if name not in fields or fields[name].type not in ("float", float):
            valid = [n for n, f in fields.items() if f.type in ("float", float)]
            raise ValueError(f"cannot randomise {name!r}: not a real-valued PlantParams field; valid: {valid}")
        if not isinstance(spec, (tuple, list)) or len(spec) not in (2, 3):
            raise ValueError(f"range of {name!r} must be (low, high) or (low, high, 'uniform'|'log'), got {spec!r}")
        low, high = float(spec[0]), float(spec[1])
        dist = spec[2] if len(spec) == 3 else "uniform"
        if not (math.isfinite(low) and math.isfinite(high) and low <= high):
            raise ValueError(f"range of {name!r} must have finite low <= high, got {spec!r}")
        if dist not in ("uniform", "log"):
            raise ValueError(f"range of {name!r}: distribution must be 'uniform' or 'log', got {dist!r}")
        if dist == "log" and low <= 0:
            raise ValueError(f"range of {name!r}: a log-uniform range needs low > 0, got {low!r}")
        checked[name] = (low, high, dist)
    return checked


@dataclass(frozen=True)
class Scenario:
    """Plant parameters, reference trajectory x_d(t) [m] and external force f(t) [N] of one episode, and the
    seed of its sensor-noise stream (None: drawn from the env's generator at reset)."""

    params: PlantParams
    trajectory: Signal
    force: Signal
    noise_seed: int | None = None

    def __post_init__(self) -> None:
        for name, kind in (("params", PlantParams), ("trajectory", Signal), ("force", Signal)):
            if not isinstance(getattr(self, name), kind):
                raise TypeError(f"Scenario.{name} must be a {kind.__name__}, got {type(getattr(self, name)).__name__}")
        seed = self.noise_seed
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                                 or not 0 <= seed < 2**53):
            raise ValueError(f"Scenario.noise_seed must be None or an integer in [0, 2**53), got {seed!r}")

    def to_dict(self) -> dict[str, Any]:
        return {"params": self.params.to_dict(), "trajectory": self.trajectory.to_dict(),
                "force": self.force.to_dict(), "noise_seed": self.noise_seed}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Scenario:
        """Inverse of `to_dict`; a malformed description raises an error that names what is wrong."""
        if isinstance(d, Scenario):
            return d
        if not isinstance(d, dict):
            raise TypeError(f"a scenario must be a Scenario or a dict with keys params, trajectory, force; "
                            f"got {type(d).__name__}")
        keys = {"params", "trajectory", "force"}
        if not keys <= set(d) <= keys | {"noise_seed"}:
            raise ValueError(f"a scenario dict needs the keys {sorted(keys)} (and optionally 'noise_seed'); "
                             f"missing {sorted(keys - set(d))}, unknown {sorted(set(d) - keys - {'noise_seed'})}")
        params = d["params"] if isinstance(d["params"], PlantParams) else PlantParams.from_dict(d["params"])
        traj = d["trajectory"] if isinstance(d["trajectory"], Signal) else signal_from_dict(d["trajectory"])
        force = d["force"] if isinstance(d["force"], Signal) else signal_from_dict(d["force"])
        return cls(params, traj, force, d.get("noise_seed"))


@dataclass(frozen=True)
class ScenarioSampler:
    """Draws scenarios: base plant parameters, optionally randomised over `ranges`, a trajectory class and a
    force class (names, dicts or fixed signals; see `ehss_gym.trajectories` and `ehss_gym.disturbances`)."""

    base: PlantParams
    trajectory: str | dict | Signal
    force: str | dict | Signal
    randomize: bool
    ranges: dict[str, tuple[float, float, str]]

    def __post_init__(self) -> None:
        object.__setattr__(self, "ranges", validate_ranges(self.ranges))
        # (name, low, high - low, log-uniform?) per range, a log range's bounds as logs: what each draw needs
        plan = []
        for name, (low, high, dist) in self.ranges.items():
            if dist == "log":
                low, high = math.log(low), math.log(high)
            plan.append((name, low, high - low, dist == "log"))
        object.__setattr__(self, "_plan", tuple(plan))
        # a draw lies between its range's bounds (a log range's exp too), so bounds that pass the field's checks
        # spare checking every draw, a third of the cost of drawing the plant
        object.__setattr__(self, "_draws_checked", all(real_bounds_checked(name, low, high)
                                                       for name, (low, high, _) in self.ranges.items()))
        # resolve once so that a bad class name fails at construction, not at the first reset
        rng = np.random.default_rng(0)
        make_trajectory(self.trajectory, rng)
        make_force(self.force, rng)

    def sample(self, rng: np.random.Generator, draw_noise_seed: bool = False) -> Scenario:
        """A scenario drawn from `rng`: plant parameters, trajectory, force, and with `draw_noise_seed` its noise
        seed last (else None)."""
        params = self.base
        if self.randomize:
            # one draw per range, as uniform(rng, low, high) per range draws them bit for bit (a Generator's
            # random(n) is n random() in a row), at one call's cost instead of one per range
            changes = {}
            for (name, low, width, log), u in zip(self._plan, rng.random(len(self._plan)).tolist(), strict=True):
                changes[name] = math.exp(low + width * u) if log else low + width * u
            params = params.with_checked_reals(changes) if self._draws_checked else params.replace(**changes)
        trajectory, force = make_trajectory(self.trajectory, rng), make_force(self.force, rng)
        return Scenario(params, trajectory, force, int(rng.integers(0, 2**53)) if draw_noise_seed else None)
