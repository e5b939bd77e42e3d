"""Aggregates: IQM, Wilson intervals, the normalised score's anchors and finiteness, paired ratios."""

import numpy as np
import pytest
from scipy.stats import trim_mean

from ehss_gym.benchmark.scoring import (
    BOOTSTRAP_SEED,
    FAIL_MM,
    FLOOR_MM,
    M_PER_MM,
    N_RESAMPLES,
    bootstrap_ci,
    clip_scored,
    episode_rates,
    error_summary,
    iqm,
    paired_ratio_by_scenario,
    score,
    scored_error,
    stratified_iqm,
    summarize,
    wilson,
    with_ci,
)


def _episodes(mu, failure=None):
    failure = failure or [""] * len(mu)
    return [{"index": i, "mu_mm": m, "failure": f, "limit_cycle": False, "predict_us": 1.0}
            for i, (m, f) in enumerate(zip(mu, failure, strict=True))]


def test_scored_error_counts_failures_at_the_stroke_and_clips():
    e = scored_error(_episodes([0.5, 1e-9, 3.0], ["", "", "stroke_end"]))
    assert e.tolist() == [0.5, FLOOR_MM, FAIL_MM]


def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm(np.arange(1.0, 9.0)) == pytest.approx(4.5)
    assert iqm(np.array([1.0, 2.0, 3.0, 1e6])) == pytest.approx(2.5)
    x = 10.0 ** np.random.default_rng(0).uniform(-6, -1, (5, 37))
    assert iqm(x[0]) == pytest.approx(trim_mean(x[0], 0.25), rel=1e-15)


def test_iqm_gives_the_same_bits_along_any_axis():
    # the bootstrap calls it on resamples (2-D, either layout), the agents on one 1-D vector: same values, same bits
    x = 10.0 ** np.random.default_rng(1).uniform(-6, -1, (7, 64))
    rows = [iqm(row) for row in x]
    assert iqm(x, axis=-1).tolist() == rows and iqm(x.T, axis=0).tolist() == rows
    assert iqm(np.asfortranarray(x), axis=1).tolist() == rows


def test_wilson_interval_matches_the_closed_form():
    r = wilson(0, 10)
    # Wilson upper bound for 0/10 at 95 %: z^2 / (n + z^2) with z = 1.959964
    z2 = 1.959964**2
    assert r["value"] == 0 and r["ci95"][0] == pytest.approx(0.0, abs=1e-12)
    assert r["ci95"][1] == pytest.approx(z2 / (10 + z2), rel=1e-6)


def test_score_anchors_pi_at_0_and_eso_arise_at_100():
    rng = np.random.default_rng(1)
    pi = 10 ** rng.uniform(-1, 1, 40)
    eso = pi / 100.0
    assert score(pi, pi, eso)["value"] == pytest.approx(0.0, abs=1e-9)
    assert score(eso, pi, eso)["value"] == pytest.approx(100.0)
    mid = score(pi / 10.0, pi, eso)
    assert mid["value"] == pytest.approx(50.0)
    assert mid["ci95"][0] <= 50.0 + 1e-9 and mid["ci95"][1] >= 50.0 - 1e-9


def test_score_stays_finite_and_ordered_when_references_fail_or_tie_or_swap():
    good = np.full(20, 0.01)
    failed = np.full(20, FAIL_MM)
    assert np.isfinite(score(good, failed, good)["value"])
    tie = score(good / 10, good, good)
    assert np.isfinite(tie["value"]) and tie["value"] > 0
    swapped = 0.1 * np.ones(20), 1.0 * np.ones(20)  # PI better than ESO-ARISE
    assert score(swapped[1], *swapped)["value"] == pytest.approx(-100.0)
    assert score(swapped[0] / 10, *swapped)["value"] == pytest.approx(100.0)


def test_paired_ratio_of_a_uniformly_twice_worse_policy():
    ref = 10 ** np.random.default_rng(2).uniform(-3, 0, 30)
    r = paired_ratio_by_scenario(2 * ref, ref)
    assert r["ratio"] == pytest.approx(2.0)
    assert r["ci95"] == pytest.approx([2.0, 2.0])
    assert r["wins"] == 0.0


def test_the_pieces_of_summarize_give_its_bits():
    """`with_ci`, `episode_rates` (what the best-gains bound reports) and `error_summary` (what the agents' tuners
    report) are the leaderboard's own numbers; the metre clip is the millimetre one times M_PER_MM."""
    rng = np.random.default_rng(4)
    eps = _episodes(list(10 ** rng.uniform(-4, 0, 24)), ["stroke_end"] + [""] * 23)
    for i, ep in enumerate(eps):
        ep.update({"limit_cycle": i % 5 == 0, "Me_mm": 1.0, "sigma_mm": 1.0, "rmse_mm": 1.0, "itae_mm_s2": 1.0,
                   "u_rms": 0.1, "u_tv_per_s": 1.0, "u_hf_rms": 0.01, "saturation": 0.0})
    s = summarize(eps, {"pi": eps, "eso-arise": eps})
    e = scored_error(eps)
    assert {key: with_ci(e, key) for key in s["mu_mm"]} == s["mu_mm"]
    assert episode_rates(eps) == {key: s[key] for key in ("failure_rate", "limit_cycle_rate")}
    summary = error_summary(e)
    assert summary == {"iqm": s["mu_mm"]["iqm"]["value"], "median": s["mu_mm"]["median"]["value"],
                       "mean_log10": float(np.mean(np.log10(e)))}
    metres = np.array([FAIL_MM * 2, 0.5, FLOOR_MM / 2]) * M_PER_MM
    assert clip_scored(metres, M_PER_MM).tolist() == [FAIL_MM * M_PER_MM, 0.5 * M_PER_MM, FLOOR_MM * M_PER_MM]


def test_bootstrap_ci_is_deterministic_and_covers_the_statistic():
    x = np.random.default_rng(3).lognormal(size=50)
    a, b = bootstrap_ci([x], np.median), bootstrap_ci([x], np.median)
    assert a == b
    assert a[0] < np.median(x) < a[1]


def _seed_episodes(mu, failure, limit_cycle, u_hf_rms, u_tv_per_s):
    return [{"index": i, "mu_mm": m, "failure": f, "limit_cycle": c, "u_hf_rms": h, "u_tv_per_s": v}
            for i, (m, f, c, h, v) in enumerate(zip(mu, failure, limit_cycle, u_hf_rms, u_tv_per_s, strict=True))]


def test_a_boards_groups_aggregate_their_seeds_over_seeds_x_scenarios_with_a_stratified_interval():
    from ehss_gym.benchmark.leaderboard import group_records

    rng = np.random.default_rng(3)
    scale = np.array([1e-3, 1e-2, 1e-1, 1.0, 3.0])  # scenarios of very different difficulty
    mu = rng.lognormal(sigma=0.5, size=(3, 5)) * scale
    ok = [""] * 5
    episodes = {
        "a-s0": _seed_episodes(mu[0], ["stroke"] + ok[1:], [True, False, False, False, False], [0.1] * 5, [1.0] * 5),
        "a-s1": _seed_episodes(mu[1], ok, [False] * 5, [0.2] * 5, [2.0] * 5),
        "a-s2": _seed_episodes(mu[2], ok, [True, True, False, False, False], [0.3] * 5, [3.0, 3.0, 3.0, 3.0, 9.0]),
        # three seeds alike on every scenario, the scenarios far apart
        **{f"b-s{k}": _seed_episodes(scale, ok, [False] * 5, [0.0] * 5, [0.0] * 5) for k in range(3)},
        "eso-arise": _seed_episodes(2 * scale, ok, [False] * 5, [0.0] * 5, [0.0] * 5),
    }
    rows = {name: {"vs_reference": {"reference": "eso-arise"}} for name in episodes}
    groups = group_records({"b": ["b-s0", "b-s1", "b-s2"], "a": ["a-s0", "a-s1", "a-s2"]}, rows, episodes)
    x = np.stack([scored_error(episodes[f"a-s{k}"]) for k in range(3)])
    assert x[0, 0] == FAIL_MM
    a = groups["a"]
    assert a["seeds"] == ["a-s0", "a-s1", "a-s2"] and a["n_seeds"] == 3
    assert a["iqm_mm"] == stratified_iqm(x)
    assert a["iqm_mm"]["value"] == iqm(x.reshape(-1))
    assert a["iqm_mm_per_seed"] == [iqm(row) for row in x]
    # the interval of resamples that draw 3 seeds with replacement within each scenario
    idx = np.random.default_rng(BOOTSTRAP_SEED).integers(0, 3, size=(N_RESAMPLES, 3, 5))
    boot = iqm(x[idx, np.arange(5)].reshape(N_RESAMPLES, -1))
    assert a["iqm_mm"]["ci95"] == pytest.approx(np.percentile(boot, [2.5, 97.5]), rel=1e-12)
    # seeds alike: nothing to resample, the interval is the value (one pooled over the 15 values would resample
    # the scenarios and be wide)
    b = groups["b"]
    assert b["iqm_mm"]["ci95"] == [b["iqm_mm"]["value"]] * 2 and b["iqm_mm"]["value"] == pytest.approx(iqm(scale))
    # best IQM first
    assert list(groups) == ["b", "a"] and b["iqm_mm"]["value"] < a["iqm_mm"]["value"]
    # rates, medians and means over all 15 episodes
    assert {k: a["failure_rate"][k] for k in ("k", "n")} == {"k": 1, "n": 15}
    assert {k: a["limit_cycle_rate"][k] for k in ("k", "n")} == {"k": 3, "n": 15}
    assert a["limit_cycle_rate"]["ci95"] == wilson(3, 15)["ci95"]
    assert a["median_u_hf_rms"] == 0.2 and a["median_u_tv_per_s"] == 2.0
    assert a["metric_means"] == pytest.approx({"u_hf_rms": 0.2, "u_tv_per_s": 36 / 15})
    assert a["vs_reference"]["reference"] == "eso-arise"
    assert a["vs_reference"]["ratio"] == pytest.approx(10 ** np.mean(np.log10(x / (2 * scale))))
    assert b["vs_reference"]["ratio"] == pytest.approx(0.5) and b["vs_reference"]["wins"] == 1.0
    with pytest.raises(ValueError, match="same scenarios"):
        group_records({"a": ["a-s0"]}, rows, {**episodes, "a-s0": episodes["a-s0"][::-1]})
