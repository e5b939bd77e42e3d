"""Reference position trajectories x_d(t) in metres: the article's presets and random trajectory classes.

Every class in :data:`TRAJECTORY_CLASSES` is a sampler ``f(rng) -> Signal``. The random classes draw their
parameters from :data:`TRAJECTORY_RANGES`, chosen so that references stay within about +-12 mm, have
fundamental frequencies of roughly 0.1-2 Hz and content below ~3 Hz (well under the ~35 Hz hydraulic mode),
and start smoothly: x_d(0) ~ 0 with small initial derivatives, through a ``1 - exp(-t / ramp_tau)`` ramp or
steps that begin after 0.5 s.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np

from .signals import (
    AtanSine,
    Chirp,
    MultiSine,
    Signal,
    SmoothSteps,
    random_multisine,
    random_signs,
    signal_from_dict,
    uniform,
)

#: Angular frequencies (rad/s) of the article's three reference cases.
PAPER_CASES: dict[str, float] = {"normal": np.pi, "low": 0.2 * np.pi, "fast": 4.0 * np.pi}

#: Sampling ranges of the random classes, as (low, high) for uniform draws (integers inclusive).
#: Units: amplitudes/levels/peaks in m, frequencies and cutoffs in Hz, times in s.
TRAJECTORY_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    # One sine: amplitude [m], frequency [Hz], ramp time constant [s].
    "sine": {"amplitude": (0.002, 0.010), "frequency": (0.1, 2.0), "ramp_tau": (0.5, 1.0)},
    # A few harmonics of a fundamental [Hz], none above max_frequency [Hz]; peak = sum of |amplitudes| [m].
    "multisine": {"n_components": (2, 4), "fundamental": (0.1, 0.5), "max_frequency": (2.0, 2.0),
                  "peak": (0.004, 0.010), "ramp_tau": (0.5, 1.0)},
    # Linear sweep f0 -> f1 [Hz] over duration [s] (episodes longer than the duration see f > f1).
    "chirp": {"amplitude": (0.003, 0.008), "f0": (0.1, 0.1), "f1": (1.0, 2.0), "duration": (5.0, 10.0),
              "ramp_tau": (0.5, 1.0)},
    # Piecewise-constant levels [m] joined by tanh steps; first step time and spacing [s], rise time [s].
    "steps": {"n_steps": (2, 6), "first_time": (0.5, 1.5), "spacing": (0.8, 3.0), "level": (-0.010, 0.010),
              "rise_time": (0.05, 0.3)},
    # Band-limited random multisine: component count, cutoff [Hz], true peak [m], ramp time constant [s].
    "random": {"n_components": (6, 10), "cutoff": (0.5, 3.0), "peak": (0.004, 0.010),
               "ramp_tau": (0.5, 1.0)},
}


def paper_trajectory(case: str) -> AtanSine:
    """The article's reference 10 atan(sin(omega t)) (1 - e^-t) / 0.7854 mm for case normal, low or fast."""
    if case not in PAPER_CASES:
        raise ValueError(f"unknown paper case {case!r}; valid cases: {sorted(PAPER_CASES)}")
    return AtanSine(amplitude=0.01, omega=PAPER_CASES[case], ramp_tau=1.0)


def uniform_in(rng: np.random.Generator, r: tuple[float, float]) -> float:
    """A uniform draw over the range r = (low, high)."""
    return uniform(rng, r[0], r[1])


def _integer(rng: np.random.Generator, r: tuple[float, float]) -> int:
    return int(rng.integers(int(r[0]), int(r[1]), endpoint=True))


def smooth_level_steps(rng: np.random.Generator, ranges: dict[str, tuple[float, float]]) -> SmoothSteps:
    """Steps between random levels (unit of ``ranges["level"]``) drawn from ``ranges`` (see "steps" above).

    Heights are level differences, so the signal settles on the drawn levels. The first step is delayed to at
    least 4 rise times, which makes the value at t = 0 smaller than 0.04 % of the first level.
    """
    rise = uniform_in(rng, ranges["rise_time"])
    n = _integer(rng, ranges["n_steps"])
    first = max(uniform_in(rng, ranges["first_time"]), 4.0 * rise)
    # in floats, as numpy's first + concatenate(([0.0], cumsum(spacings))) and np.diff(levels, prepend=0.0) compute
    # them (cumsum adds in order), at a fifth of the cost of their five numpy calls
    spacings = uniform(rng, *ranges["spacing"], n - 1).tolist()
    times = (first, *(first + t for t in itertools.accumulate(spacings)))
    levels = uniform(rng, *ranges["level"], n).tolist()
    heights = (levels[0], *(b - a for a, b in itertools.pairwise(levels)))
    return SmoothSteps.of_checked(times, heights, rise, 0.0, 0.0)


def _sample_sine(rng: np.random.Generator) -> MultiSine:
    r = TRAJECTORY_RANGES["sine"]
    amplitude, omega = uniform_in(rng, r["amplitude"]), 2.0 * np.pi * uniform_in(rng, r["frequency"])
    phase = uniform_in(rng, (0.0, 2.0 * np.pi))
    return MultiSine.of_checked((amplitude,), (omega,), (phase,), 0.0, uniform_in(rng, r["ramp_tau"]))


def _sample_multisine(rng: np.random.Generator) -> MultiSine:
    r = TRAJECTORY_RANGES["multisine"]
    f1 = uniform_in(rng, r["fundamental"])
    n_max = max(1, int(uniform_in(rng, r["max_frequency"]) // f1))
    n = min(_integer(rng, r["n_components"]), n_max)
    harmonics = np.sort(rng.choice(np.arange(1, n_max + 1), size=n, replace=False))
    amps = uniform(rng, 0.2, 1.0, n) * random_signs(rng, n)
    # Scaling the sum of |amplitudes| bounds |x_d| by the peak whatever the phases.
    amps *= uniform_in(rng, r["peak"]) / np.sum(np.abs(amps))
    phases = uniform(rng, 0.0, 2.0 * np.pi, n)
    return MultiSine.of_checked(tuple(amps.tolist()), tuple((2.0 * np.pi * f1 * harmonics).tolist()),
                                tuple(phases.tolist()), 0.0, uniform_in(rng, r["ramp_tau"]))


def _sample_chirp(rng: np.random.Generator) -> Chirp:
    r = TRAJECTORY_RANGES["chirp"]
    return Chirp.of_checked(uniform_in(rng, r["amplitude"]), uniform_in(rng, r["f0"]), uniform_in(rng, r["f1"]),
                            uniform_in(rng, r["duration"]), 0.0, uniform_in(rng, r["ramp_tau"]))


def _sample_steps(rng: np.random.Generator) -> SmoothSteps:
    return smooth_level_steps(rng, TRAJECTORY_RANGES["steps"])


def _sample_random(rng: np.random.Generator) -> MultiSine:
    r = TRAJECTORY_RANGES["random"]
    return random_multisine(rng, _integer(rng, r["n_components"]), uniform_in(rng, r["cutoff"]),
                            uniform_in(rng, r["peak"]), ramp_tau=uniform_in(rng, r["ramp_tau"]))


_PAPER_CASE_NAMES = tuple(sorted(PAPER_CASES))


def _sample_paper(rng: np.random.Generator) -> AtanSine:
    # rng.choice(sorted(PAPER_CASES)) bit for bit (a choice among k is rng.integers(0, k)), without its ~30 us
    # of making an array of the names
    return paper_trajectory(_PAPER_CASE_NAMES[int(rng.integers(0, len(_PAPER_CASE_NAMES)))])


_MIXED = ("sine", "multisine", "chirp", "steps", "random", "paper")


def _sample_mixed(rng: np.random.Generator) -> Signal:
    return TRAJECTORY_CLASSES[_MIXED[int(rng.integers(len(_MIXED)))]](rng)


#: Trajectory class name -> sampler ``f(rng) -> Signal`` (x_d in m). normal/low/fast ignore rng.
TRAJECTORY_CLASSES: dict[str, Callable[[np.random.Generator], Signal]] = {
    "normal": lambda rng: paper_trajectory("normal"),
    "low": lambda rng: paper_trajectory("low"),
    "fast": lambda rng: paper_trajectory("fast"),
    "paper": _sample_paper,
    "sine": _sample_sine,
    "multisine": _sample_multisine,
    "chirp": _sample_chirp,
    "steps": _sample_steps,
    "random": _sample_random,
    "mixed": _sample_mixed,
}


def make_trajectory(spec: str | dict | Signal, rng: np.random.Generator | None = None) -> Signal:
    """Reference trajectory (m) from a class name (sampled with ``rng``), a signal dict, or a Signal.

    ``rng=None`` uses a fresh, unseeded generator (only matters for random classes).
    """
    if isinstance(spec, Signal):
        return spec
    if isinstance(spec, dict):
        return signal_from_dict(spec)
    if isinstance(spec, str):
        if spec not in TRAJECTORY_CLASSES:
            raise ValueError(f"unknown trajectory class {spec!r}; valid names: {sorted(TRAJECTORY_CLASSES)}")
        return TRAJECTORY_CLASSES[spec](np.random.default_rng() if rng is None else rng)
    raise TypeError(f"trajectory spec must be a class name, a dict or a Signal, got {type(spec).__name__}")
