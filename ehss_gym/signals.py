"""Time signals (reference trajectories and external forces) in a packed, numba-friendly format.

A signal is stored as a float64 array ``p`` of length :data:`SIG_LEN` so that a numba kernel can evaluate
many heterogeneous signals without Python objects:

``p[0]``
    kind code (:data:`KIND_CONSTANT`, :data:`KIND_ATAN_SINE`, :data:`KIND_MULTISINE`, :data:`KIND_CHIRP`,
    :data:`KIND_SMOOTH_STEPS`).
``p[1]``
    offset, added as is (not enveloped).
``p[2]``
    ramp time constant ``ramp_tau`` in s. The shape is multiplied by the envelope ``1 - exp(-t / ramp_tau)``;
    ``ramp_tau == 0`` means no envelope.
``p[3:]``
    kind-specific parameters (see the dataclasses below); unused entries are 0.

The value is ``offset + envelope(t) * shape(t)``. Units are those of the quantity the signal describes
(m for reference positions, N for forces); times are in s, angular frequencies in rad/s, frequencies in Hz
and phases in rad.

:func:`signal_value` and :func:`signal_jet` are the numba entry points used by the plant kernel (one source
for the CPU and CUDA, see :data:`SOURCE`);
the :class:`Signal` dataclasses are the user-facing, validated, serialisable description.
"""

from __future__ import annotations

import functools
import math
from abc import ABC, abstractmethod
from collections.abc import Iterable
from dataclasses import MISSING, dataclass, fields
from typing import Any, ClassVar

import numba
import numpy as np

from .targets import compile_for, cpu_jit

SIG_LEN = 64

KIND_CONSTANT = 0
KIND_ATAN_SINE = 1
KIND_MULTISINE = 2
KIND_CHIRP = 3
KIND_SMOOTH_STEPS = 4

MAX_SINE_COMPONENTS = 19  # 4 + 3 * 19 = 61 <= SIG_LEN
MAX_STEPS = 29  # 5 + 2 * 29 = 63 <= SIG_LEN
MAX_DERIV_ORDER = 5

# Normalising constant of the reference article, kept literally (not pi / 4) so the presets reproduce it.
ATAN_SINE_SCALE = 0.7854

_JET = MAX_DERIV_ORDER + 1
_FACT = np.array([float(math.factorial(k)) for k in range(_JET)])
_INV_FACT = 1.0 / _FACT


def _envelope(tau: float, t: float) -> float:
    if tau == 0.0:
        return 1.0
    # expm1 keeps full relative precision for t << tau, where the envelope is tiny.
    return -math.expm1(-t / tau)


def signal_value(p: np.ndarray, t: float) -> float:
    """Value of the packed signal ``p`` at time ``t`` (s), in the signal's unit.

    Unknown kind codes give NaN so that a corrupted buffer is visible instead of silently zero.
    """
    kind = int(p[0])
    if kind == KIND_CONSTANT:
        shape = p[3]
    elif kind == KIND_ATAN_SINE:
        shape = p[3] * math.atan(math.sin(p[4] * t + p[5])) / ATAN_SINE_SCALE
    elif kind == KIND_MULTISINE:
        # Clamping the count keeps a corrupted buffer from reading past the end of p.
        n = min(int(p[3]), MAX_SINE_COMPONENTS)
        shape = 0.0
        for i in range(n):
            j = 4 + 3 * i
            shape += p[j] * math.sin(p[j + 1] * t + p[j + 2])
    elif kind == KIND_CHIRP:
        f0 = p[4]
        theta = 2.0 * math.pi * (f0 * t + (p[5] - f0) * t * t / (2.0 * p[6]))
        shape = p[3] * math.sin(theta)
    elif kind == KIND_SMOOTH_STEPS:
        n = min(int(p[3]), MAX_STEPS)
        rise = p[4]
        shape = 0.0
        for i in range(n):
            j = 5 + 2 * i
            shape += p[j + 1] * 0.5 * (1.0 + math.tanh((t - p[j]) / rise))
    else:
        return math.nan
    return p[1] + shape * _envelope(p[2], t)


def signal_jet(p: np.ndarray, t: float, out: np.ndarray, m: int, w: np.ndarray) -> None:
    """Fill ``out[k]`` with the exact k-th time derivative of signal ``p`` at ``t`` (s), k < m <= 6; ``w`` is
    scratch of shape (3, 6) (a heap array on the CPU, a local array on CUDA: the caller's to allocate).

    Units are the signal's unit per s**k. The derivatives come from truncated Taylor series (jets): the
    shape's normalised Taylor coefficients are built with the usual recurrences (sin/cos, atan through
    y' = u' / (1 + u^2), tanh through y' = u' (1 - y^2)), multiplied by the envelope's series (Cauchy
    product) and finally scaled by k!. ``out[0]`` equals :func:`signal_value` up to rounding.
    """
    if m == 0:
        return
    # Row 0 is the shape jet, rows 1-2 are auxiliary jets; every used entry is written before it is read
    # except the accumulated shape jet, hence the explicit zeroing.
    s = w[0]
    for k in range(m):
        s[k] = 0.0
    a = w[1]
    b = w[2]
    kind = int(p[0])
    if kind == KIND_CONSTANT:
        s[0] = p[3]
    elif kind == KIND_ATAN_SINE:
        omega = p[4]
        theta = omega * t + p[5]
        sn = math.sin(theta)
        cs = math.cos(theta)
        # a: jet of u = sin(theta(t)); b: jet of v = 1 + u^2.
        # d^k/dt^k sin(theta) = omega^k sin(theta + k pi/2): rotate (sin, cos) -> (cos, -sin) per order.
        fac = 1.0
        for k in range(m):
            a[k] = fac * sn * _INV_FACT[k]
            fac *= omega
            sn, cs = cs, -sn
        for k in range(m):
            acc = 0.0
            for j in range(k + 1):
                acc += a[j] * a[k - j]
            b[k] = acc
        b[0] += 1.0
        s[0] = math.atan(a[0])
        for k in range(1, m):
            acc = k * a[k]
            for j in range(1, k):
                acc -= b[j] * (k - j) * s[k - j]
            s[k] = acc / (k * b[0])
        scale = p[3]
        for k in range(m):
            s[k] = scale * s[k] / ATAN_SINE_SCALE
    elif kind == KIND_MULTISINE:
        n = min(int(p[3]), MAX_SINE_COMPONENTS)
        for i in range(n):
            j = 4 + 3 * i
            omega = p[j + 1]
            theta = omega * t + p[j + 2]
            sn = math.sin(theta)
            cs = math.cos(theta)
            fac = p[j]
            for k in range(m):
                s[k] += fac * sn * _INV_FACT[k]
                fac *= omega
                sn, cs = cs, -sn
    elif kind == KIND_CHIRP:
        f0 = p[4]
        rate = (p[5] - f0) / p[6]
        # The phase is quadratic in t, so its jet has exactly three non-zero coefficients.
        th0 = 2.0 * math.pi * (f0 * t + (p[5] - f0) * t * t / (2.0 * p[6]))
        th1 = 2.0 * math.pi * (f0 + rate * t)
        th2 = math.pi * rate
        # s: jet of sin(theta), a: jet of cos(theta).
        s[0] = math.sin(th0)
        a[0] = math.cos(th0)
        for k in range(1, m):
            ds = th1 * a[k - 1]
            dc = th1 * s[k - 1]
            if k >= 2:
                ds += 2.0 * th2 * a[k - 2]
                dc += 2.0 * th2 * s[k - 2]
            s[k] = ds / k
            a[k] = -dc / k
        amp = p[3]
        for k in range(m):
            s[k] = amp * s[k]
    elif kind == KIND_SMOOTH_STEPS:
        n = min(int(p[3]), MAX_STEPS)
        rise = p[4]
        u1 = 1.0 / rise
        for i in range(n):
            j = 5 + 2 * i
            x = (t - p[j]) / rise
            h = p[j + 1]
            if abs(x) > 22.0:
                # libm returns tanh = +-1 exactly here, so every derivative would come out exactly 0.
                if x > 0.0:
                    s[0] += h
                continue
            # a: jet of y = tanh(x(t)); x is linear in t so y_k = u1 (1 - y^2)_{k-1} / k.
            a[0] = math.tanh(x)
            for k in range(1, m):
                z = 1.0 if k == 1 else 0.0
                for q in range(k):
                    z -= a[q] * a[k - 1 - q]
                a[k] = u1 * z / k
            s[0] += h * 0.5 * (1.0 + a[0])
            for k in range(1, m):
                s[k] += h * 0.5 * a[k]
    else:
        for k in range(m):
            out[k] = math.nan
        return

    tau = p[2]
    if tau == 0.0:
        for k in range(m):
            out[k] = s[k] * _FACT[k]
    else:
        # Envelope jet: e_0 = 1 - exp(-t/tau), e_k = -exp(-t/tau) (-1/tau)^k / k! for k >= 1.
        ex = math.exp(-t / tau)
        b[0] = -math.expm1(-t / tau)
        fac = -ex
        for k in range(1, m):
            fac *= -1.0 / tau
            b[k] = fac * _INV_FACT[k]
        for k in range(m):
            acc = 0.0
            for j in range(k + 1):
                acc += s[j] * b[k - j]
            out[k] = acc * _FACT[k]
    out[0] += p[1]


#: the signal functions of the one physics source (`ehss_gym.targets`), compiled here for the CPU and by
#: `ehss_gym.cuda` for CUDA
SOURCE = (_envelope, signal_value, signal_jet)
CPU = compile_for(SOURCE, cpu_jit())
_envelope, signal_value, signal_jet = CPU["_envelope"], CPU["signal_value"], CPU["signal_jet"]


@numba.njit(cache=True)
def signal_derivs(p: np.ndarray, t: float, out: np.ndarray) -> None:
    """`signal_jet` for orders 0 .. len(out) - 1 (len(out) <= 6)."""
    if out.shape[0] > _JET:
        raise ValueError("signal_derivs: len(out) must be <= 6")
    signal_jet(p, t, out, out.shape[0], np.empty((3, _JET)))


@numba.njit(cache=True)
def _values_many(p: np.ndarray, ts: np.ndarray, out: np.ndarray) -> None:
    for i in range(ts.shape[0]):
        out[i] = signal_value(p, ts[i])


@numba.njit(cache=True)
def _derivs_many(p: np.ndarray, ts: np.ndarray, out: np.ndarray) -> None:
    # Row-major (time, order) so that each call writes a contiguous row; one scratch for all.
    w = np.empty((3, _JET))
    for i in range(ts.shape[0]):
        signal_jet(p, ts[i], out[i], out.shape[1], w)


def _as_float(owner: str, name: str, value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} must be a real number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{owner}.{name} must be finite, got {value!r}")
    return x


def _as_float_tuple(owner: str, name: str, values: Any) -> tuple[float, ...]:
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        # ValueError like every other bad field value, so callers handle one exception type.
        raise ValueError(f"{owner}.{name} must be a sequence of real numbers, got {values!r}")  # noqa: TRY004
    values = tuple(values)
    try:
        floats = tuple(map(float, values))
    except (TypeError, ValueError):
        floats = ()
    if len(floats) != len(values) or not all(map(math.isfinite, floats)):
        # only now name each entry: formatting the names of valid ones cost most of drawing a random signal
        return tuple(_as_float(owner, f"{name}[{i}]", v) for i, v in enumerate(values))
    return floats


@functools.cache
def _field_names(cls: type) -> tuple[str, ...]:
    """The field names of a signal dataclass (dataclasses.fields costs a microsecond a call; every reset reports
    two signals)."""
    return tuple(f.name for f in fields(cls))


class Signal(ABC):
    """Common interface of all signals: ``x(t) = offset + (1 - exp(-t / ramp_tau)) * shape(t)``.

    Subclasses are frozen dataclasses whose fields are the SI parameters of the shape plus ``offset``
    (signal unit) and ``ramp_tau`` (s, 0 disables the envelope).
    """

    kind: ClassVar[str]
    kind_code: ClassVar[int]
    offset: float
    ramp_tau: float

    def _validate_common(self) -> None:
        owner = type(self).__name__
        object.__setattr__(self, "offset", _as_float(owner, "offset", self.offset))
        tau = _as_float(owner, "ramp_tau", self.ramp_tau)
        if tau < 0.0:
            raise ValueError(f"{owner}.ramp_tau must be >= 0 s (0 disables the ramp), got {tau!r}")
        object.__setattr__(self, "ramp_tau", tau)

    def _set_float(self, name: str) -> float:
        x = _as_float(type(self).__name__, name, getattr(self, name))
        object.__setattr__(self, name, x)
        return x

    def _set_tuple(self, name: str) -> tuple[float, ...]:
        x = _as_float_tuple(type(self).__name__, name, getattr(self, name))
        object.__setattr__(self, name, x)
        return x

    @abstractmethod
    def _pack_shape(self, p: np.ndarray) -> None:
        """Write the kind-specific parameters into ``p[3:]``."""

    @classmethod
    def of_checked(cls, *values: Any) -> Signal:
        """The signal with the fields `values`, all of them in field order, that are already what the checks
        would make of them (floats, tuples of floats, in range): for the samplers' own draws, at every autoreset,
        where the checks cost as much as the draw."""
        signal = object.__new__(cls)
        signal.__dict__.update(zip(_field_names(cls), values, strict=True))
        return signal

    def pack(self) -> np.ndarray:
        """Packed float64 array of length :data:`SIG_LEN` for :func:`signal_value` / :func:`signal_derivs`."""
        p = np.zeros(SIG_LEN)
        self.pack_into(p)
        return p

    def pack_into(self, p: np.ndarray) -> None:
        """`pack` into the zero-filled row `p` of length :data:`SIG_LEN` (a batch's signal row, without an array
        of its own)."""
        p[0] = self.kind_code
        p[1] = self.offset
        p[2] = self.ramp_tau
        self._pack_shape(p)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable description (plain floats and lists) with a ``"kind"`` key."""
        d: dict[str, Any] = {"kind": self.kind}
        for name in _field_names(type(self)):
            v = getattr(self, name)
            d[name] = list(v) if isinstance(v, tuple) else v
        return d

    def value(self, t: float | np.ndarray) -> float | np.ndarray:
        """Value at time(s) ``t`` (s); a float for scalar ``t``, otherwise an array shaped like ``t``."""
        ts = np.asarray(t, dtype=np.float64)
        out = np.empty(ts.size)
        _values_many(self.pack(), np.ascontiguousarray(ts.ravel()), out)
        if ts.ndim == 0:
            return float(out[0])
        return out.reshape(ts.shape)

    def derivatives(self, t: float | np.ndarray, order: int = MAX_DERIV_ORDER) -> np.ndarray:
        """Exact time derivatives 0..``order`` (``order`` <= 5) at times ``t`` (s), shape (order + 1, len(t)).

        Row k is in the signal's unit per s**k. A scalar ``t`` is treated as a length-1 array.
        """
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not (
            0 <= order <= MAX_DERIV_ORDER
        ):
            raise ValueError(f"order must be an integer in 0..{MAX_DERIV_ORDER}, got {order!r}")
        ts = np.atleast_1d(np.asarray(t, dtype=np.float64))
        if ts.ndim != 1:
            raise ValueError(f"t must be a scalar or 1-D array, got shape {ts.shape}")
        out = np.empty((ts.size, int(order) + 1))
        _derivs_many(self.pack(), np.ascontiguousarray(ts), out)
        return np.ascontiguousarray(out.T)


@dataclass(frozen=True)
class Constant(Signal):
    """Constant ``amplitude`` (signal unit) plus ``offset``; ramps in smoothly if ``ramp_tau`` (s) > 0."""

    amplitude: float
    offset: float = 0.0
    ramp_tau: float = 0.0

    kind: ClassVar[str] = "constant"
    kind_code: ClassVar[int] = KIND_CONSTANT

    def __post_init__(self) -> None:
        self._validate_common()
        self._set_float("amplitude")

    def _pack_shape(self, p: np.ndarray) -> None:
        p[3] = self.amplitude


@dataclass(frozen=True)
class AtanSine(Signal):
    """Shape ``amplitude * atan(sin(omega t + phase)) / 0.7854`` of the reference article.

    ``amplitude`` in the signal unit (the peak of the shape is ``amplitude * (pi/4) / 0.7854``, i.e.
    amplitude to 6 significant digits), ``omega`` >= 0 in rad/s, ``phase`` in rad, ``offset`` in the signal
    unit, ``ramp_tau`` in s (default 1 s as in the article).
    """

    amplitude: float
    omega: float
    phase: float = 0.0
    offset: float = 0.0
    ramp_tau: float = 1.0

    kind: ClassVar[str] = "atan_sine"
    kind_code: ClassVar[int] = KIND_ATAN_SINE

    def __post_init__(self) -> None:
        self._validate_common()
        self._set_float("amplitude")
        omega = self._set_float("omega")
        if omega < 0.0:
            raise ValueError(f"AtanSine.omega must be >= 0 rad/s, got {omega!r}")
        self._set_float("phase")

    def _pack_shape(self, p: np.ndarray) -> None:
        p[3] = self.amplitude
        p[4] = self.omega
        p[5] = self.phase


@dataclass(frozen=True)
class MultiSine(Signal):
    """Sum of sines ``sum_k amplitudes[k] * sin(omegas[k] t + phases[k])``, at most 19 components.

    ``amplitudes`` in the signal unit, ``omegas`` >= 0 in rad/s, ``phases`` in rad (stored as tuples),
    ``offset`` in the signal unit, ``ramp_tau`` in s.
    """

    amplitudes: tuple[float, ...]
    omegas: tuple[float, ...]
    phases: tuple[float, ...]
    offset: float = 0.0
    ramp_tau: float = 0.0

    kind: ClassVar[str] = "multisine"
    kind_code: ClassVar[int] = KIND_MULTISINE

    def __post_init__(self) -> None:
        self._validate_common()
        amps = self._set_tuple("amplitudes")
        omegas = self._set_tuple("omegas")
        phases = self._set_tuple("phases")
        if not len(amps) == len(omegas) == len(phases):
            raise ValueError(
                "MultiSine.amplitudes, omegas and phases must have the same length, got "
                f"{len(amps)}, {len(omegas)} and {len(phases)}"
            )
        if len(amps) > MAX_SINE_COMPONENTS:
            raise ValueError(
                f"MultiSine.amplitudes has {len(amps)} components, at most {MAX_SINE_COMPONENTS} are allowed"
            )
        for i, w in enumerate(omegas):
            if w < 0.0:
                raise ValueError(f"MultiSine.omegas[{i}] must be >= 0 rad/s, got {w!r}")

    def _pack_shape(self, p: np.ndarray) -> None:
        n = len(self.amplitudes)
        p[3] = n
        p[4 : 4 + 3 * n : 3] = self.amplitudes
        p[5 : 5 + 3 * n : 3] = self.omegas
        p[6 : 6 + 3 * n : 3] = self.phases


@dataclass(frozen=True)
class Chirp(Signal):
    """Linear chirp ``amplitude * sin(2 pi (f0 t + (f1 - f0) t^2 / (2 duration)))``.

    The instantaneous frequency goes linearly from ``f0`` (Hz, >= 0) at t = 0 to ``f1`` (Hz, >= 0) at
    t = ``duration`` (s, > 0) and keeps changing at the same rate afterwards (the sweep is not clipped).
    ``amplitude`` and ``offset`` in the signal unit, ``ramp_tau`` in s.
    """

    amplitude: float
    f0: float
    f1: float
    duration: float
    offset: float = 0.0
    ramp_tau: float = 0.0

    kind: ClassVar[str] = "chirp"
    kind_code: ClassVar[int] = KIND_CHIRP

    def __post_init__(self) -> None:
        self._validate_common()
        self._set_float("amplitude")
        for name in ("f0", "f1"):
            f = self._set_float(name)
            if f < 0.0:
                raise ValueError(f"Chirp.{name} must be >= 0 Hz, got {f!r}")
        duration = self._set_float("duration")
        if duration <= 0.0:
            raise ValueError(f"Chirp.duration must be > 0 s, got {duration!r}")

    def _pack_shape(self, p: np.ndarray) -> None:
        p[3] = self.amplitude
        p[4] = self.f0
        p[5] = self.f1
        p[6] = self.duration


@dataclass(frozen=True)
class SmoothSteps(Signal):
    """Sum of smooth steps ``sum_i heights[i] * 0.5 * (1 + tanh((t - times[i]) / rise_time))``, at most 29.

    ``times`` in s, ``heights`` (increments, not levels) in the signal unit, ``rise_time`` > 0 in s (the
    10-90 % rise takes about 2.2 ``rise_time``), ``offset`` in the signal unit, ``ramp_tau`` in s.
    """

    times: tuple[float, ...]
    heights: tuple[float, ...]
    rise_time: float
    offset: float = 0.0
    ramp_tau: float = 0.0

    kind: ClassVar[str] = "smooth_steps"
    kind_code: ClassVar[int] = KIND_SMOOTH_STEPS

    def __post_init__(self) -> None:
        self._validate_common()
        times = self._set_tuple("times")
        heights = self._set_tuple("heights")
        if len(times) != len(heights):
            raise ValueError(
                "SmoothSteps.times and heights must have the same length, got "
                f"{len(times)} and {len(heights)}"
            )
        if len(times) > MAX_STEPS:
            raise ValueError(f"SmoothSteps.times has {len(times)} steps, at most {MAX_STEPS} are allowed")
        rise = self._set_float("rise_time")
        if rise <= 0.0:
            raise ValueError(f"SmoothSteps.rise_time must be > 0 s, got {rise!r}")

    def _pack_shape(self, p: np.ndarray) -> None:
        n = len(self.times)
        p[3] = n
        p[4] = self.rise_time
        p[5 : 5 + 2 * n : 2] = self.times
        p[6 : 6 + 2 * n : 2] = self.heights


SIGNAL_KINDS: dict[str, type[Signal]] = {
    cls.kind: cls for cls in (Constant, AtanSine, MultiSine, Chirp, SmoothSteps)
}


def signal_from_dict(d: dict[str, Any]) -> Signal:
    """Inverse of :meth:`Signal.to_dict`."""
    if not isinstance(d, dict):
        raise TypeError(f"signal description must be a dict, got {type(d).__name__}")
    if "kind" not in d:
        raise ValueError(
            f"signal description is missing the 'kind' field; valid kinds: {sorted(SIGNAL_KINDS)}"
        )
    kind = d["kind"]
    cls = SIGNAL_KINDS.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise ValueError(f"unknown signal kind {kind!r}; valid kinds: {sorted(SIGNAL_KINDS)}")
    names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    required = {
        f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING  # type: ignore[arg-type]
    }
    given = set(d) - {"kind"}
    unknown = sorted(given - names)
    if unknown:
        raise ValueError(
            f"unknown field(s) {unknown} for signal kind {kind!r}; expected fields: {sorted(names)}"
        )
    missing = sorted(required - given)
    if missing:
        raise ValueError(f"missing field(s) {missing} for signal kind {kind!r}")
    return cls(**{k: d[k] for k in given})


def sine(
    amplitude: float, omega: float, phase: float = 0.0, offset: float = 0.0, ramp_tau: float = 0.0
) -> MultiSine:
    """One-component MultiSine ``amplitude * sin(omega t + phase)`` (signal unit, rad/s, rad)."""
    return MultiSine((amplitude,), (omega,), (phase,), offset=offset, ramp_tau=ramp_tau)


def uniform(rng: np.random.Generator, low: float, high: float, size: int | None = None) -> float | np.ndarray:
    """`rng.uniform(low, high, size)` (finite low <= high) bit for bit, as a float when size is None: numpy
    computes low + (high - low) * `rng.random()` in the same double operations, and its own call costs 4x this
    one's ~0.4 us (for a float), a sizeable share of drawing a scenario at every reset."""
    return low + (high - low) * rng.random(size)


_SIGNS = np.array([-1.0, 1.0])


def random_signs(rng: np.random.Generator, n: int) -> np.ndarray:
    """n signs -1.0 or +1.0 as `rng.choice([-1.0, 1.0], n)` draws them, bit for bit (it indexes by
    `rng.integers(0, 2, n)`), at a fifth of its ~11 us."""
    return _SIGNS[rng.integers(0, 2, n)]


def random_multisine(
    rng: np.random.Generator, n_components: int, cutoff_hz: float, peak: float, ramp_tau: float = 0.0
) -> MultiSine:
    """Band-limited random signal: ``n_components`` sines on the grid ``k * cutoff_hz / n_components`` Hz.

    Amplitudes are Rayleigh distributed and phases uniform (a random-phase approximation of band-limited
    white noise). Because the frequencies are commensurate the signal is periodic, so its true peak can be
    measured over one period; the amplitudes are scaled so that this peak is ``peak`` (signal unit).
    """
    if not 1 <= n_components <= MAX_SINE_COMPONENTS:
        raise ValueError(f"n_components must be in 1..{MAX_SINE_COMPONENTS}, got {n_components!r}")
    if not cutoff_hz > 0.0:
        raise ValueError(f"cutoff_hz must be > 0 Hz, got {cutoff_hz!r}")
    df = cutoff_hz / n_components
    omegas = 2.0 * np.pi * df * np.arange(1, n_components + 1)
    amps = rng.rayleigh(1.0, n_components)
    phases = uniform(rng, 0.0, 2.0 * np.pi, n_components)
    # 64 samples per period of the highest component bound the missed peak by 1 - cos(pi/64) ~ 0.1 %. The times
    # are np.linspace(0.0, 1.0 / df, 64 * n_components, endpoint=False) bit for bit (its arange times step, plus
    # 0.0), the phase angles np.outer(omegas, t) + phases[:, None], in place: numpy's own calls cost a sixth of
    # drawing this signal, the sines (glibc's, one per sample and component) most of the rest
    num = 64 * n_components
    angles = omegas[:, None] * (np.arange(num, dtype=np.float64) * ((1.0 / df) / num))
    angles += phases[:, None]
    shape = amps @ np.sin(angles, out=angles)
    amps *= peak / np.abs(shape).max()
    fields = tuple(amps.tolist()), tuple(omegas.tolist()), tuple(phases.tolist())
    if type(ramp_tau) is float and 0.0 <= ramp_tau < math.inf:
        return MultiSine.of_checked(*fields, 0.0, ramp_tau)
    return MultiSine(*fields, ramp_tau=ramp_tau)  # a caller's ramp_tau, which the checks convert or refuse
