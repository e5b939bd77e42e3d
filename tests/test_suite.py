"""The benchmark suites: rebuilt from their seeds they equal the committed files; their distributions are what
their descriptions say (robust inside the article's alpha bounds, held-out outside every training range)."""

import itertools
import json

import gymnasium as gym
import numpy as np
import pytest

import ehss_gym
from baselines.eso_arise import ALPHA_MAX, ALPHA_MIN
from ehss_gym import alpha
from ehss_gym.benchmark.suite import (
    SUITE_DIR,
    build_suite,
    list_suites,
    load_suite,
    matches_rebuild,
    scenario_rng,
    suite_from_dict,
)
from ehss_gym.distributions import REALISTIC_RANGES, ROBUST_RANGES, TRAINING_ENVS
from ehss_gym.params import PlantParams
from ehss_gym.scenario import DEFAULT_RANGES, Scenario
from ehss_gym.trajectories import PAPER_CASES, TRAJECTORY_RANGES


@pytest.mark.parametrize("name", list_suites())
def test_rebuild_gives_the_committed_file(name):
    committed = json.loads((SUITE_DIR / f"{name}.json").read_text())
    assert matches_rebuild(committed, build_suite(name))


def test_matches_rebuild_allows_the_last_bits_of_a_float_and_nothing_else():
    committed = json.loads((SUITE_DIR / "nominal.json").read_text())
    rebuilt = json.loads(json.dumps(committed))
    amps = rebuilt["scenarios"][1]["scenario"]["force"]["amplitudes"]
    amps[0] = float(np.nextafter(amps[0], np.inf))
    rebuilt["sha256"] = "0" * 64
    assert matches_rebuild(committed, rebuilt)

    def heavier(c):
        c["scenarios"][3]["scenario"]["params"]["m_p"] *= 1 + 1e-9

    def later_window(c):
        c["scenarios"][0]["window"][0] = 0.5

    def shorter(c):
        c["scenarios"].pop()

    def relabelled(c):
        c["scenarios"][0]["label"] = "x"

    def reseeded(c):
        c["seed"] = 1

    for edit in (heavier, later_window, shorter, relabelled, reseeded):
        changed = json.loads(json.dumps(committed))
        edit(changed)
        assert not matches_rebuild(committed, changed), edit.__name__


def test_an_edited_suite_is_refused():
    content = json.loads((SUITE_DIR / "nominal.json").read_text())
    content["scenarios"][3]["scenario"]["params"]["m_p"] *= 1.01
    with pytest.raises(ValueError, match="differs from its sha256"):
        suite_from_dict(content)


def test_resample_draws_a_fresh_set_of_the_same_size():
    suite = build_suite("wide")
    fresh = build_suite("wide", resample=1)
    assert len(fresh["scenarios"]) == len(suite["scenarios"])
    assert fresh["sha256"] != suite["sha256"]
    assert fresh["scenarios"][0]["scenario"] != suite["scenarios"][0]["scenario"]
    with pytest.raises(ValueError, match="deterministic"):
        build_suite("paper", resample=1)


def test_robust_box_lies_inside_the_article_alpha_bounds():
    lo, hi = np.array(ALPHA_MIN), np.array(ALPHA_MAX)
    theta_fields = [name for name in ROBUST_RANGES if name not in ("q_1", "q_2")]
    assert len(theta_fields) == 7
    for corner in itertools.product(*[ROBUST_RANGES[name][:2] for name in theta_fields]):
        a = alpha(PlantParams().replace(**dict(zip(theta_fields, corner, strict=True))))
        assert np.all((lo <= a) & (a <= hi)), (corner, a)
    for entry in load_suite("robust").entries:
        a = alpha(Scenario.from_dict(entry["scenario"]).params)
        assert np.all((lo <= a) & (a <= hi))


def test_suites_follow_their_training_distributions():
    for name, ranges in (("robust", ROBUST_RANGES), ("wide", DEFAULT_RANGES), ("realistic", REALISTIC_RANGES)):
        for entry in load_suite(name).entries:
            p = entry["scenario"]["params"]
            for field, (low, high, _) in ranges.items():
                assert low <= p[field] <= high, (name, field, p[field])
    realistic = [entry["scenario"]["params"] for entry in load_suite("realistic").entries]
    assert all(p["valve_order"] == 2 and p["delay_steps"] == 1 for p in realistic)
    nominal = [entry["scenario"]["params"] for entry in load_suite("nominal").entries]
    assert all(p == PlantParams().to_dict() for p in nominal)


def test_held_out_is_outside_every_training_range():
    for entry in load_suite("held-out").entries:
        p = entry["scenario"]["params"]
        for field in ("m_p", "k", "f_v", "k_t"):
            low, high, _ = DEFAULT_RANGES[field]
            assert not low <= p[field] <= high, (field, p[field])
        traj = entry["scenario"]["trajectory"]
        if traj["kind"] in ("multisine", "atan_sine"):  # a sine is a one-component multisine
            omegas = traj.get("omegas", [traj.get("omega")])
            assert min(omegas) > 2 * np.pi * TRAINING_MAX_HZ, traj


#: the highest frequency any training trajectory class can draw [Hz]
TRAINING_MAX_HZ = max([high for ranges in TRAJECTORY_RANGES.values() for key, (_, high) in ranges.items()
                       if key in ("frequency", "max_frequency", "f1", "cutoff")]
                      + [omega / (2 * np.pi) for omega in PAPER_CASES.values()])


def test_suite_seeds_are_not_reached_by_training_seeds():
    """A training env reset with the suite's own seed number still draws another scenario."""
    suite = load_suite("robust")
    env = gym.make(suite.training_env["id"])
    _, info = env.reset(seed=suite.seed)
    assert info["scenario"]["params"] != suite.entries[0]["scenario"]["params"]
    assert scenario_rng(suite.seed, 0).random() != np.random.default_rng(suite.seed).random()


def test_training_envs_are_registered():
    for env_id in TRAINING_ENVS:
        assert env_id in ehss_gym.ENV_IDS and env_id in gym.registry


def test_cli_suites_check_passes_on_the_committed_files(capsys):
    from ehss_gym.cli import main

    assert main(["suites", "check"]) == 0
    assert main(["suites"]) == 0
    assert "robust" in capsys.readouterr().out
