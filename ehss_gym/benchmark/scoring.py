"""Aggregates of a policy's episodes on a suite: error statistics with bootstrap CIs, failure and limit-cycle
rates with Wilson intervals, the performance profile, the normalised score and paired comparisons.

The scored error of an episode is its mean |e| over the window [mm], with a failed episode (stroke end or
non-finite state) counted as FAIL_MM = the half stroke (50 mm, the largest error the stroke allows), and every
value clipped to [FLOOR_MM, FAIL_MM] so that logarithms stay finite (FLOOR_MM = 1 nm is the integrator's
accuracy, a thousand times below the best controllers' errors).

Normalised score, on a log-error scale: with L(P) = mean over scenarios of log10(scored error of P),
score(P) = 100 (L(PI) - L(P)) / max(|L(PI) - L(ESO-ARISE)|, MIN_SPAN). PI scores 0; ESO-ARISE scores 100 where
it beats PI and -100 where PI beats it (then the scale still grows with quality, it never flips); a policy
ten times better than ESO-ARISE on every scenario gains 100 / span-in-decades more. It is finite whatever
fails: failures are capped at FAIL_MM, and MIN_SPAN = 0.1 decade keeps the denominator away from zero when
the two references tie.

Confidence intervals: 95 %, percentile bootstrap over scenarios (scipy.stats.bootstrap, 2000 resamples, a
fixed generator so that the same episodes give the same intervals); paired statistics resample scenarios
jointly. Rates: Wilson score intervals (scipy.stats.binomtest).

Groups of seeds (a learned agent trained with R seeds, on a suite of T scenarios), the way rliable aggregates runs
over tasks (Agarwal et al. 2021) with the scenarios as the tasks: X[r, t] is seed r's scored error on scenario t.
- IQM of all R x T values, with a 95 % stratified bootstrap interval: each resample draws, for every scenario
  independently, R seeds with replacement (rliable's `StratifiedBootstrap`), so the interval is the uncertainty
  over training seeds on this suite's scenarios (`stratified_iqm`).
- Probability of improvement over a reference Y: mean over seeds and scenarios of [X[r,t] < Y[t]] + 0.5
  [X[r,t] = Y[t]], same stratified bootstrap (`probability_of_improvement`).
- Paired ratio against a reference: the geometric mean over seeds and scenarios of X[r,t] / Y[t], with a bootstrap
  that resamples scenarios (paired with the reference) and, within each, seeds: the scenarios are a sample of a
  distribution as well, so both levels count (`paired_ratio_by_seed_and_scenario`).
Resamples: N_RESAMPLES from BOOTSTRAP_SEED, as above.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

FAIL_MM = 50.0
FLOOR_MM = 1e-6
#: metres per millimetre: the one factor by which a study whose committed outputs carry scored errors in metres
#: (the agents' tuners, rivals and ablations) converts this module's millimetres, at its edge
M_PER_MM = 1e-3
MIN_SPAN = 0.1
N_RESAMPLES = 2000
BOOTSTRAP_SEED = 0
#: thresholds of the performance profile [mm]: 10 per decade from 0.1 um to 100 mm
PROFILE_TAU_MM = np.logspace(-4, 2, 61)


def clip_scored(mu: Any, per_mm: float = 1.0) -> np.ndarray:
    """Per-episode mean errors clipped to [FLOOR_MM, FAIL_MM]: in mm, or in the unit of which one mm is `per_mm`
    (`M_PER_MM`: metres, the bounds FLOOR_MM * M_PER_MM and FAIL_MM * M_PER_MM)."""
    return np.clip(mu, FLOOR_MM * per_mm, FAIL_MM * per_mm)


def scored_error(episodes: Sequence[dict[str, Any]]) -> np.ndarray:
    """Mean |e| [mm] per episode, failures counted as FAIL_MM, clipped to [FLOOR_MM, FAIL_MM]."""
    mu = np.array([FAIL_MM if ep["failure"] else ep["mu_mm"] for ep in episodes], dtype=np.float64)
    return clip_scored(mu)


def iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Interquartile mean along `axis`: the mean of the sorted values left after cutting n // 4 at each end (the
    cut of scipy.stats.trim_mean(x, 0.25); summed in sorted order, so that every caller, the evaluator's and the
    agents', gets the same bits for the same values)."""
    x = np.sort(np.moveaxis(np.asarray(x, dtype=np.float64), axis, -1), axis=-1)
    k = x.shape[-1] // 4
    # each mean over contiguous memory: numpy's pairwise sum then adds in the same order whatever the shape
    return np.ascontiguousarray(x[..., k:x.shape[-1] - k]).mean(axis=-1)


def error_summary(e: np.ndarray) -> dict[str, float]:
    """"iqm", "median" and "mean_log10" (the mean of log10, on which the normalised score is built) of scored
    errors `e`, in their unit (the mean log10 depends on it)."""
    return {"iqm": float(iqm(e)), "median": float(np.median(e)), "mean_log10": float(np.mean(np.log10(e)))}


def bootstrap_ci(samples: Sequence[np.ndarray], statistic: Callable[..., np.ndarray]) -> list[float]:
    """95 % percentile-bootstrap interval of `statistic(*samples, axis=-1)`, the samples paired by scenario."""
    from scipy.stats import bootstrap

    if len(samples[0]) < 2:
        value = float(statistic(*samples, axis=-1))
        return [value, value]
    res = bootstrap(tuple(samples), statistic, paired=True, vectorized=True, n_resamples=N_RESAMPLES,
                    confidence_level=0.95, method="percentile", rng=np.random.default_rng(BOOTSTRAP_SEED))
    return [float(res.confidence_interval.low), float(res.confidence_interval.high)]


def wilson(k: int, n: int) -> dict[str, Any]:
    """Rate k/n with its 95 % Wilson score interval."""
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=0.95, method="wilson")
    return {"value": k / n, "ci95": [float(ci.low), float(ci.high)], "k": int(k), "n": int(n)}


#: the statistics of the scored error `summarize` reports, each with its bootstrap interval (`with_ci`)
STATISTICS: dict[str, Callable[..., np.ndarray]] = {"mean": np.mean, "median": np.median, "iqm": iqm}


def with_ci(e: np.ndarray, statistic: str) -> dict[str, Any]:
    """{"value", "ci95"}: the statistic `statistic` (a key of `STATISTICS`) of the scored errors `e` and its
    95 % percentile-bootstrap interval."""
    fn = STATISTICS[statistic]
    return {"value": float(fn(e)), "ci95": bootstrap_ci([e], fn)}


def episode_rates(episodes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """"failure_rate" and "limit_cycle_rate" of the episodes, each with its Wilson interval (`wilson`)."""
    n = len(episodes)
    return {"failure_rate": wilson(sum(1 for ep in episodes if ep["failure"]), n),
            "limit_cycle_rate": wilson(sum(1 for ep in episodes if ep["limit_cycle"]), n)}


def _log_mean(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.mean(np.log10(x), axis=axis)


def score(errors: np.ndarray, pi: np.ndarray, eso: np.ndarray) -> dict[str, Any]:
    """The normalised score (module docstring) of the scored errors `errors` against the references' on the
    same scenarios, with its paired-bootstrap 95 % interval."""

    def stat(p: np.ndarray, r0: np.ndarray, r100: np.ndarray, axis: int = -1) -> np.ndarray:
        l_pi = _log_mean(r0, axis)
        span = np.maximum(np.abs(l_pi - _log_mean(r100, axis)), MIN_SPAN)
        return 100.0 * (l_pi - _log_mean(p, axis)) / span

    return {"value": float(stat(errors, pi, eso)), "ci95": bootstrap_ci([errors, pi, eso], stat)}


def paired_ratio_by_scenario(errors: np.ndarray, reference: np.ndarray) -> dict[str, Any]:
    """Geometric mean over scenarios of errors / reference, one error each per scenario (< 1: better than the
    reference), its paired bootstrap 95 % interval over scenarios, and the share of scenarios where the policy's
    error is the smaller. (A group of training seeds against a reference: `paired_ratio_by_seed_and_scenario`.)"""

    def stat(p: np.ndarray, r: np.ndarray, axis: int = -1) -> np.ndarray:
        return 10.0 ** np.mean(np.log10(p) - np.log10(r), axis=axis)

    return {"ratio": float(stat(errors, reference)), "ci95": bootstrap_ci([errors, reference], stat),
            "wins": float(np.mean(errors < reference))}


def _ci(samples: np.ndarray) -> list[float]:
    return [float(np.percentile(samples, 2.5)), float(np.percentile(samples, 97.5))]


def _stratified(x: np.ndarray, statistic: Callable[[np.ndarray], np.ndarray]) -> dict[str, Any]:
    """`statistic` of the (R, T) values `x` and its stratified-bootstrap 95 % interval: each of the N_RESAMPLES
    resamples draws R seeds with replacement for every scenario; `statistic` maps (..., R, T) to (...)."""
    r, t = x.shape
    value = float(statistic(x))
    if r == 1:
        return {"value": value, "ci95": [value, value]}
    idx = np.random.default_rng(BOOTSTRAP_SEED).integers(0, r, size=(N_RESAMPLES, r, t))
    return {"value": value, "ci95": _ci(statistic(x[idx, np.arange(t)]))}


def _iqm_all(x: np.ndarray) -> np.ndarray:
    """IQM over the last two axes together (seeds x scenarios)."""
    return iqm(x.reshape(*x.shape[:-2], -1), axis=-1)


def stratified_iqm(x: np.ndarray) -> dict[str, Any]:
    """IQM of the (R, T) scores with its stratified-bootstrap 95 % interval (module docstring: groups of seeds)."""
    return _stratified(np.atleast_2d(np.asarray(x, dtype=np.float64)), _iqm_all)


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> dict[str, Any]:
    """P(X < Y) of the group's (R, T) errors over a reference's (T,) (module docstring: groups of seeds), with
    its interval."""
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    y = np.asarray(y, dtype=np.float64).reshape(1, -1)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"the group has {x.shape[1]} scenarios, the reference {y.shape[1]}")
    wins = (x < y) + 0.5 * (x == y)
    return _stratified(wins, lambda w: w.mean(axis=(-2, -1)))


def paired_ratio_by_seed_and_scenario(x: np.ndarray, y: np.ndarray) -> dict[str, Any]:
    """Geometric mean over seeds and scenarios of X / Y, the group's (R, T) errors over a reference's (T,), with a
    two-level bootstrap (scenarios, then seeds). (One error per scenario against a reference:
    `paired_ratio_by_scenario`.)"""
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    y = np.asarray(y, dtype=np.float64).reshape(1, -1)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"the group has {x.shape[1]} scenarios, the reference {y.shape[1]}")
    log_ratio = np.log10(x) - np.log10(y)
    r, t = x.shape
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    scen = rng.integers(0, t, size=(N_RESAMPLES, 1, t))
    seeds = rng.integers(0, r, size=(N_RESAMPLES, r, t))
    boot = log_ratio[seeds, scen].mean(axis=(1, 2))
    return {"ratio": float(10.0 ** log_ratio.mean()), "ci95": [float(10.0 ** v) for v in _ci(boot)],
            "wins": float(np.mean(x < y))}


def summarize(episodes: Sequence[dict[str, Any]], references: dict[str, Sequence[dict[str, Any]]],
              reference: str = "eso-arise") -> dict[str, Any]:
    """Every aggregate of one policy's episodes on a suite. `references` maps "pi" and "eso-arise" (and
    `reference`, if another) to their episodes on the same scenarios, in the same order."""
    for name, eps in references.items():
        if [ep["index"] for ep in eps] != [ep["index"] for ep in episodes]:
            raise ValueError(f"reference {name!r} was not run on the same scenarios")
    e = scored_error(episodes)
    means = {key: float(np.mean([ep[key] for ep in episodes]))
             for key in ("Me_mm", "sigma_mm", "rmse_mm", "itae_mm_s2", "u_rms", "u_tv_per_s", "u_hf_rms", "saturation")}
    return {
        "n": len(e),
        "mu_mm": {key: with_ci(e, key) for key in STATISTICS},
        **episode_rates(episodes),
        "score": score(e, scored_error(references["pi"]), scored_error(references["eso-arise"])),
        "vs_reference": {"reference": reference, **paired_ratio_by_scenario(e, scored_error(references[reference]))},
        "profile": {"tau_mm": PROFILE_TAU_MM.tolist(), "share": [float(np.mean(e < tau)) for tau in PROFILE_TAU_MM]},
        "metric_means": means,
        "predict_us": float(np.median([ep["predict_us"] for ep in episodes])),
    }


def summarize_group(per_seed: Sequence[Sequence[dict[str, Any]]], reference_episodes: Sequence[dict[str, Any]],
                    reference: str = "eso-arise") -> dict[str, Any]:
    """Every aggregate of a learned group's seeds on a suite (one episode list per seed, all on the scenarios of
    `reference_episodes`, the episodes of the policy `reference`, in the same order): the IQM over seeds x
    scenarios with its stratified interval and each seed's IQM, the failure and limit-cycle rates over all its
    episodes (Wilson intervals, the episodes counted as independent), the median and the mean over all its
    episodes of u_hf_rms and u_tv_per_s, and the two-level paired ratio against the reference."""
    indices = [ep["index"] for ep in reference_episodes]
    if any([ep["index"] for ep in eps] != indices for eps in per_seed):
        raise ValueError(f"the group's seeds and {reference!r} were not run on the same scenarios")
    x = np.stack([scored_error(eps) for eps in per_seed])
    flat = [ep for eps in per_seed for ep in eps]
    smoothness = ("u_hf_rms", "u_tv_per_s")
    return {
        "n_seeds": len(per_seed),
        "iqm_mm": stratified_iqm(x),
        "iqm_mm_per_seed": [float(iqm(row)) for row in x],
        **episode_rates(flat),
        **{f"median_{key}": float(np.median([ep[key] for ep in flat])) for key in smoothness},
        "metric_means": {key: float(np.mean([ep[key] for ep in flat])) for key in smoothness},
        "vs_reference": {"reference": reference,
                         **paired_ratio_by_seed_and_scenario(x, scored_error(reference_episodes))},
    }
