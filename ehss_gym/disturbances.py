"""External force f(t) in newtons acting on the load: the article's disturbance and random force classes.

This is only the external-force part of the lumped disturbance Delta; leakage flows are plant parameters and
live elsewhere. Every class in :data:`FORCE_CLASSES` is a sampler ``f(rng) -> Signal``; the random classes
draw from :data:`FORCE_RANGES` (magnitudes up to about 40 N, content up to ~5 Hz, smooth start).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .signals import (
    AtanSine,
    Constant,
    MultiSine,
    Signal,
    SmoothSteps,
    random_multisine,
    random_signs,
    signal_from_dict,
    uniform,
)
from .trajectories import smooth_level_steps, uniform_in

#: Sampling ranges of the random classes, as (low, high) for uniform draws (integers inclusive).
#: Units: amplitudes/levels/peaks in N, frequencies and cutoffs in Hz, times in s.
FORCE_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    # Constant load [N] ramped in with time constant ramp_tau [s].
    "constant": {"amplitude": (-40.0, 40.0), "ramp_tau": (0.2, 1.0)},
    # Load steps between levels [N]; first step time and spacing [s], rise time [s].
    "step": {"n_steps": (1, 4), "first_time": (0.5, 2.0), "spacing": (0.5, 3.0), "level": (-40.0, 40.0),
             "rise_time": (0.02, 0.2)},
    # Independent sines: frequency [Hz]; peak = sum of |amplitudes| [N].
    "multisine": {"n_components": (1, 4), "frequency": (0.1, 5.0), "peak": (5.0, 40.0),
                  "ramp_tau": (0.5, 1.0)},
    # Band-limited random multisine: component count, cutoff [Hz], true peak [N], ramp time constant [s].
    "random": {"n_components": (6, 10), "cutoff": (1.0, 5.0), "peak": (5.0, 40.0),
               "ramp_tau": (0.5, 1.0)},
}


def paper_force() -> AtanSine:
    """The article's disturbance f(t) = 20 atan(sin(0.8 pi t)) (1 - e^-t) / 0.7854 N."""
    return AtanSine(amplitude=20.0, omega=0.8 * np.pi, ramp_tau=1.0)


def _sample_constant(rng: np.random.Generator) -> Constant:
    r = FORCE_RANGES["constant"]
    return Constant.of_checked(uniform_in(rng, r["amplitude"]), 0.0, uniform_in(rng, r["ramp_tau"]))


def _sample_step(rng: np.random.Generator) -> SmoothSteps:
    return smooth_level_steps(rng, FORCE_RANGES["step"])


def _sample_multisine(rng: np.random.Generator) -> MultiSine:
    r = FORCE_RANGES["multisine"]
    n = int(rng.integers(int(r["n_components"][0]), int(r["n_components"][1]), endpoint=True))
    amps = uniform(rng, 0.2, 1.0, n) * random_signs(rng, n)
    # Scaling the sum of |amplitudes| bounds |f| by the peak whatever the phases.
    amps *= uniform_in(rng, r["peak"]) / np.sum(np.abs(amps))
    omegas = 2.0 * np.pi * uniform(rng, *r["frequency"], n)
    phases = uniform(rng, 0.0, 2.0 * np.pi, n)
    return MultiSine.of_checked(tuple(amps.tolist()), tuple(omegas.tolist()), tuple(phases.tolist()), 0.0,
                                uniform_in(rng, r["ramp_tau"]))


def _sample_random(rng: np.random.Generator) -> MultiSine:
    r = FORCE_RANGES["random"]
    n = int(rng.integers(int(r["n_components"][0]), int(r["n_components"][1]), endpoint=True))
    return random_multisine(rng, n, uniform_in(rng, r["cutoff"]), uniform_in(rng, r["peak"]),
                            ramp_tau=uniform_in(rng, r["ramp_tau"]))


_MIXED = ("paper", "none", "constant", "step", "multisine", "random")


def _sample_mixed(rng: np.random.Generator) -> Signal:
    return FORCE_CLASSES[_MIXED[int(rng.integers(len(_MIXED)))]](rng)


#: Force class name -> sampler ``f(rng) -> Signal`` (f in N). paper and none ignore rng.
FORCE_CLASSES: dict[str, Callable[[np.random.Generator], Signal]] = {
    "paper": lambda rng: paper_force(),
    "none": lambda rng: Constant(0.0),
    "constant": _sample_constant,
    "step": _sample_step,
    "multisine": _sample_multisine,
    "random": _sample_random,
    "mixed": _sample_mixed,
}


def make_force(spec: str | dict | Signal, rng: np.random.Generator | None = None) -> Signal:
    """External force (N) from a class name (sampled with ``rng``), a signal dict, or a Signal.

    ``rng=None`` uses a fresh, unseeded generator (only matters for random classes).
    """
    if isinstance(spec, Signal):
        return spec
    if isinstance(spec, dict):
        return signal_from_dict(spec)
    if isinstance(spec, str):
        if spec not in FORCE_CLASSES:
            raise ValueError(f"unknown force class {spec!r}; valid names: {sorted(FORCE_CLASSES)}")
        return FORCE_CLASSES[spec](np.random.default_rng() if rng is None else rng)
    raise TypeError(f"force spec must be a class name, a dict or a Signal, got {type(spec).__name__}")
