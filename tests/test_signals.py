"""Tests of the packed signal format, its numba evaluators, serialisation, validation and the samplers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehss_gym.disturbances import FORCE_CLASSES, make_force, paper_force
from ehss_gym.signals import (
    KIND_ATAN_SINE,
    KIND_CHIRP,
    KIND_CONSTANT,
    KIND_MULTISINE,
    KIND_SMOOTH_STEPS,
    SIG_LEN,
    AtanSine,
    Chirp,
    Constant,
    MultiSine,
    Signal,
    SmoothSteps,
    random_signs,
    signal_derivs,
    signal_from_dict,
    signal_value,
    sine,
    uniform,
)
from ehss_gym.trajectories import PAPER_CASES, TRAJECTORY_CLASSES, make_trajectory, paper_trajectory

HAND_MADE: list[Signal] = [
    Constant(2.5),
    Constant(-3.0, offset=1.0, ramp_tau=0.4),
    AtanSine(0.01, math.pi),
    AtanSine(2.0, 4 * math.pi, phase=0.3, offset=-0.5, ramp_tau=0.0),
    MultiSine((1.0, -0.4, 0.2), (1.0, 7.0, 15.0), (0.0, 1.0, -2.0), offset=0.3, ramp_tau=0.6),
    sine(0.8, 5.0, phase=0.5),
    MultiSine((), (), (), offset=0.2),
    Chirp(1.0, 0.1, 2.0, 5.0, ramp_tau=0.5),
    Chirp(0.3, 3.0, 0.5, 2.0, offset=0.1),
    SmoothSteps((0.5, 1.5, 3.0), (1.0, -2.0, 0.5), 0.1, ramp_tau=0.7),
    SmoothSteps((0.2, 0.25), (1.0, 1.0), 0.05, offset=-1.0),
    SmoothSteps((), (), 0.1),
]

SAMPLED: list[Signal] = [
    make(name, np.random.default_rng(seed))
    for make, classes in ((make_trajectory, TRAJECTORY_CLASSES), (make_force, FORCE_CLASSES))
    for name in classes
    for seed in range(3)
]

ALL_SIGNALS = HAND_MADE + SAMPLED
T_TEST = np.array([0.0, 0.013, 0.21, 0.55, 1.3, 2.9, 4.4, 7.7])


def _rate(sig: Signal) -> float:
    """Fastest angular rate (1/s) in the signal over T_TEST, which sets the finite-difference step."""
    rates = [1.0]
    if sig.ramp_tau > 0.0:
        rates.append(1.0 / sig.ramp_tau)
    if isinstance(sig, AtanSine):
        rates.append(sig.omega)
    elif isinstance(sig, MultiSine):
        rates.extend(sig.omegas)
    elif isinstance(sig, Chirp):
        f_end = sig.f0 + (sig.f1 - sig.f0) * T_TEST[-1] / sig.duration
        rates.append(2 * math.pi * max(sig.f0, sig.f1, abs(f_end)))
    elif isinstance(sig, SmoothSteps):
        rates.append(1.0 / sig.rise_time)
    return max(rates)


def _ids(signals: list[Signal]) -> list[str]:
    return [f"{i}-{s.kind}" for i, s in enumerate(signals)]


@pytest.mark.parametrize("sig", ALL_SIGNALS, ids=_ids(ALL_SIGNALS))
def test_derivatives_match_finite_differences(sig: Signal) -> None:
    t = T_TEST
    if isinstance(sig, SmoothSteps):
        t = np.concatenate((t, sig.times))  # where the tanh derivatives are largest
    rate = _rate(sig)
    # With h * rate = 1e-3 the 4th-order stencil's truncation error is ~(h rate)^4 / 30 ~ 3e-14 of the
    # derivative scale (times the growth of higher derivatives, < 1e3 here) and its rounding error
    # ~1.5 eps / (h rate) ~ 3e-13, so 1e-7 of the scale is a wide margin that a wrong coefficient, which
    # gives an O(1) relative error, still cannot pass. The formulas are analytic for t < 0, so t = 0 works.
    h = 1e-3 / rate
    d = sig.derivatives(t)
    shifted = {j: sig.derivatives(t + j * h) for j in (-2, -1, 1, 2)}
    grid = np.linspace(0.0, T_TEST[-1], 4001)
    dg = np.abs(sig.derivatives(np.concatenate((grid, t))))
    for k in range(1, 6):
        lo2, lo1, hi1, hi2 = (shifted[j][k - 1] for j in (-2, -1, 1, 2))
        fd = (lo2 - 8 * lo1 + 8 * hi1 - hi2) / (12 * h)
        scale = dg[k].max() + rate**k * dg[0].max()
        np.testing.assert_allclose(d[k], fd, rtol=0.0, atol=1e-7 * scale, err_msg=f"order {k} of {sig!r}")


@pytest.mark.parametrize("sig", ALL_SIGNALS, ids=_ids(ALL_SIGNALS))
def test_value_matches_order_zero_and_prefix(sig: Signal) -> None:
    t = np.linspace(0.0, 12.0, 97)
    d = sig.derivatives(t)
    np.testing.assert_allclose(sig.value(t), d[0], rtol=1e-12, atol=1e-300)
    assert isinstance(sig.value(0.4), float)
    # Shorter output buffers must give a prefix of the full jet, as the kernel may ask for fewer orders.
    p = sig.pack()
    full = np.empty(6)
    signal_derivs(p, 1.7, full)
    for m in range(1, 6):
        part = np.empty(m)
        signal_derivs(p, 1.7, part)
        np.testing.assert_array_equal(part, full[:m])
    assert math.isclose(signal_value(p, 1.7), full[0], rel_tol=1e-12, abs_tol=1e-300)


@pytest.mark.parametrize("sig", ALL_SIGNALS, ids=_ids(ALL_SIGNALS))
def test_round_trip(sig: Signal) -> None:
    d = sig.to_dict()
    again = signal_from_dict(json.loads(json.dumps(d)))
    assert again == sig
    assert again.to_dict() == d
    np.testing.assert_array_equal(again.pack(), sig.pack())
    p = sig.pack()
    assert p.shape == (SIG_LEN,) and p.dtype == np.float64


def test_pack_layout() -> None:
    p = Constant(2.0, offset=1.0, ramp_tau=0.5).pack()
    np.testing.assert_array_equal(p[:5], [KIND_CONSTANT, 1, 0.5, 2, 0])
    p = AtanSine(3.0, 4.0, 0.5, 1.0, 2.0).pack()
    np.testing.assert_array_equal(p[:7], [KIND_ATAN_SINE, 1, 2, 3, 4, 0.5, 0])
    p = MultiSine((1.0, 2.0), (3.0, 4.0), (5.0, 6.0), 0.1, 0.2).pack()
    np.testing.assert_array_equal(p[:11], [KIND_MULTISINE, 0.1, 0.2, 2, 1, 3, 5, 2, 4, 6, 0])
    p = Chirp(1.0, 2.0, 3.0, 4.0, 5.0, 6.0).pack()
    np.testing.assert_array_equal(p[:8], [KIND_CHIRP, 5, 6, 1, 2, 3, 4, 0])
    p = SmoothSteps((1.0, 2.0), (3.0, 4.0), 0.5, 0.1, 0.2).pack()
    np.testing.assert_array_equal(p[:10], [KIND_SMOOTH_STEPS, 0.1, 0.2, 2, 0.5, 1, 3, 2, 4, 0])
    assert not p[10:].any()


def test_formulas_at_a_point() -> None:
    t = 0.37
    env = 1 - math.exp(-t / 0.5)
    cases = [
        (Constant(2.0, offset=1.0, ramp_tau=0.5), 1.0 + 2.0 * env),
        (AtanSine(3.0, 4.0, 0.5, 1.0, 0.5), 1.0 + env * 3.0 * math.atan(math.sin(4 * t + 0.5)) / 0.7854),
        (sine(2.0, 3.0, 0.1, ramp_tau=0.5), env * 2.0 * math.sin(3 * t + 0.1)),
        (Chirp(1.5, 0.2, 2.0, 4.0), 1.5 * math.sin(2 * math.pi * (0.2 * t + 1.8 * t**2 / 8.0))),
        (SmoothSteps((0.3, 1.0), (2.0, -1.0), 0.1), sum(h * 0.5 * (1 + math.tanh((t - ti) / 0.1))
                                                     for ti, h in ((0.3, 2.0), (1.0, -1.0)))),
    ]
    for sig, expected in cases:
        assert math.isclose(sig.value(t), expected, rel_tol=1e-13), sig


@settings(max_examples=40, deadline=None)
@given(
    comps=st.lists(st.tuples(st.floats(-5, 5), st.floats(0, 50), st.floats(-7, 7)), max_size=19),
    offset=st.floats(-1, 1),
    ramp_tau=st.one_of(st.just(0.0), st.floats(0.01, 3)),
    t=st.floats(0, 20),
)
def test_multisine_property(comps: list, offset: float, ramp_tau: float, t: float) -> None:
    amps, omegas, phases = (tuple(c[i] for c in comps) for i in range(3))
    sig = MultiSine(amps, omegas, phases, offset=offset, ramp_tau=ramp_tau)
    assert signal_from_dict(sig.to_dict()) == sig
    expected = offset + (1 - math.exp(-t / ramp_tau) if ramp_tau else 1.0) * sum(
        a * math.sin(w * t + ph) for a, w, ph in comps
    )
    scale = abs(offset) + sum(abs(a) for a in amps)
    assert abs(sig.value(t) - expected) <= 1e-12 * scale + 1e-300
    assert math.isclose(sig.value(t), sig.derivatives(t)[0, 0], rel_tol=1e-12, abs_tol=1e-300)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Constant(math.nan), r"Constant\.amplitude must be finite"),
        (lambda: Constant("x"), r"Constant\.amplitude must be a real number"),
        (lambda: Constant(1.0, offset=math.inf), r"Constant\.offset must be finite"),
        (lambda: Constant(1.0, ramp_tau=-0.1), r"Constant\.ramp_tau must be >= 0"),
        (lambda: AtanSine(1.0, -2.0), r"AtanSine\.omega must be >= 0 rad/s, got -2\.0"),
        (lambda: AtanSine(1.0, 2.0, phase=math.nan), r"AtanSine\.phase must be finite"),
        (lambda: MultiSine((1.0,), (1.0, 2.0), (0.0,)), r"MultiSine\.amplitudes, omegas and .* length"),
        (lambda: MultiSine((1.0,), (-1.0,), (0.0,)), r"MultiSine\.omegas\[0\] must be >= 0"),
        (lambda: MultiSine((math.nan,), (1.0,), (0.0,)), r"MultiSine\.amplitudes\[0\] must be finite"),
        (lambda: MultiSine(1.0, (1.0,), (0.0,)), r"MultiSine\.amplitudes must be a sequence"),
        (lambda: MultiSine((1.0,) * 20, (1.0,) * 20, (0.0,) * 20), r"MultiSine\.amplitudes has 20 comp"),
        (lambda: Chirp(1.0, -0.1, 1.0, 1.0), r"Chirp\.f0 must be >= 0 Hz"),
        (lambda: Chirp(1.0, 0.1, -1.0, 1.0), r"Chirp\.f1 must be >= 0 Hz"),
        (lambda: Chirp(1.0, 0.1, 1.0, 0.0), r"Chirp\.duration must be > 0 s"),
        (lambda: SmoothSteps((1.0,), (1.0,), 0.0), r"SmoothSteps\.rise_time must be > 0 s"),
        (lambda: SmoothSteps((1.0, 2.0), (1.0,), 0.1), r"SmoothSteps\.times and heights .* same length"),
        (lambda: SmoothSteps((1.0,) * 30, (1.0,) * 30, 0.1), r"SmoothSteps\.times has 30 steps"),
        (lambda: SmoothSteps((math.inf,), (1.0,), 0.1), r"SmoothSteps\.times\[0\] must be finite"),
    ],
)
def test_validation_errors(make, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make()


def test_signal_from_dict_errors() -> None:
    with pytest.raises(TypeError, match="must be a dict, got list"):
        signal_from_dict([1, 2])
    with pytest.raises(ValueError, match=r"unknown signal kind 'square'.*atan_sine"):
        signal_from_dict({"kind": "square"})
    with pytest.raises(ValueError, match="missing the 'kind' field"):
        signal_from_dict({"amplitude": 1.0})
    with pytest.raises(ValueError, match=r"missing field\(s\) \['omega'\]"):
        signal_from_dict({"kind": "atan_sine", "amplitude": 1.0})
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['freq'\]"):
        signal_from_dict({"kind": "constant", "amplitude": 1.0, "freq": 2.0})


def test_derivatives_argument_errors() -> None:
    with pytest.raises(ValueError, match="order must be an integer in 0..5, got 6"):
        Constant(1.0).derivatives(0.0, order=6)
    with pytest.raises(ValueError, match="t must be a scalar or 1-D array"):
        Constant(1.0).derivatives(np.zeros((2, 2)))
    assert Constant(1.0).derivatives([0.0, 1.0, 2.0], order=2).shape == (3, 3)


def test_paper_presets_match_article() -> None:
    t = np.array([0.0, 0.25, 0.8, 1.9, 3.3, 7.5])
    for case, w in PAPER_CASES.items():
        expected_mm = 10 * np.arctan(np.sin(w * t)) * (1 - np.exp(-t)) / 0.7854
        np.testing.assert_allclose(paper_trajectory(case).value(t) * 1e3, expected_mm, rtol=1e-12, atol=1e-15)
        assert make_trajectory(case, None) == paper_trajectory(case)
    expected_n = 20 * np.arctan(np.sin(0.8 * np.pi * t)) * (1 - np.exp(-t)) / 0.7854
    np.testing.assert_allclose(paper_force().value(t), expected_n, rtol=1e-12, atol=1e-13)
    assert make_force("paper") == paper_force()
    with pytest.raises(ValueError, match="unknown paper case 'medium'"):
        paper_trajectory("medium")


def test_make_functions_dispatch_and_errors() -> None:
    rng = np.random.default_rng(0)
    sig = Chirp(1.0, 0.1, 2.0, 5.0)
    for make in (make_trajectory, make_force):
        assert make(sig, rng) is sig
        assert make(sig.to_dict(), rng) == sig
        with pytest.raises(TypeError, match="got int"):
            make(3, rng)
    with pytest.raises(ValueError, match=r"unknown trajectory class 'zigzag'.*'mixed'"):
        make_trajectory("zigzag", rng)
    with pytest.raises(ValueError, match=r"unknown force class 'gust'.*'mixed'"):
        make_force("gust", rng)


@pytest.mark.parametrize("name", sorted(TRAJECTORY_CLASSES))
def test_trajectory_samplers_stay_in_range(name: str) -> None:
    t = np.linspace(0.0, 30.0, 3001)
    for seed in range(20):
        sig = make_trajectory(name, np.random.default_rng(seed))
        assert sig == make_trajectory(name, np.random.default_rng(seed))  # reproducible
        d = sig.derivatives(t, order=1)
        assert np.abs(d[0]).max() <= 0.0121, sig
        assert abs(d[0, 0]) < 1e-5 and abs(d[1, 0]) < 0.03, sig  # smooth start: < 10 um, < 30 mm/s
        if isinstance(sig, MultiSine):
            assert max(sig.omegas) <= 2 * math.pi * 3.0 + 1e-9, sig
        if isinstance(sig, SmoothSteps):
            assert min(sig.times) >= 0.5 and 0.05 <= sig.rise_time <= 0.3, sig


@pytest.mark.parametrize("name", sorted(FORCE_CLASSES))
def test_force_samplers_stay_in_range(name: str) -> None:
    t = np.linspace(0.0, 30.0, 3001)
    for seed in range(20):
        sig = make_force(name, np.random.default_rng(seed))
        assert sig == make_force(name, np.random.default_rng(seed))
        f = sig.value(t)
        assert np.abs(f).max() <= 40.1, sig
        assert abs(f[0]) < 0.1, sig
        if isinstance(sig, MultiSine):
            assert max(sig.omegas, default=0.0) <= 2 * math.pi * 5.0 + 1e-9, sig


def test_uniform_draws_what_generator_uniform_draws():
    """Bit for bit, scalars and arrays, so that the scenarios drawn with it are those drawn with numpy's."""
    for low, high in [(0.65, 0.88), (-40.0, 40.0), (0.0, 2.0 * np.pi), (1e-300, 1e300), (0.1, 0.1), (0.0, 5e-12)]:
        ours, numpys = np.random.default_rng(9), np.random.default_rng(9)
        for _ in range(200):
            a, b = uniform(ours, low, high), numpys.uniform(low, high)
            assert type(a) is float and a == b
        assert np.array_equal(uniform(ours, low, high, 50), numpys.uniform(low, high, 50))


def test_random_signs_draw_what_generator_choice_draws():
    ours, numpys = np.random.default_rng(4), np.random.default_rng(4)
    for n in (1, 2, 3, 7, 40):
        assert np.array_equal(random_signs(ours, n), numpys.choice([-1.0, 1.0], n))
    assert ours.random() == numpys.random()  # and leave the generator where it leaves it
