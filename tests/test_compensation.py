"""ESO-ARISE's dead-zone feedforward and dynamic pressure feedback, and the compensation study
(`agents.studies.compensation`): each is the law's command plus the stated term (the high-pass against scipy's lfilter),
restarted per episode; off, the law to the bit; bad settings and a plant without pressure sensors refused."""

import json

import numpy as np
import pytest
from scipy.signal import lfilter
from test_dither import _observations as _dither_observations

from agents.studies import compensation
from agents.tasks.base import plant_kwargs
from baselines import list_controllers, list_references, make_policy, tuned
from ehss_gym import EHSSVectorEnv
from ehss_gym.benchmark.submissions import SubmissionError, load_policy
from ehss_gym.highpass import CommandHighPass

REALISTIC = "ehss_gym/EHSS-Realistic-v0"
BASE = "eso-arise-tuned-realistic"


def _observations(steps=300):
    """The observations of two EHSS-Realistic-v0 envs under the realistic rival, the second restarted at step 203."""
    observations, starts, plant = _dither_observations(steps, seed=5)
    return np.array(observations), np.array(starts), plant


def _replay(policy, observations, starts):
    return np.array([policy.predict(obs, episode_start=start)[0][:, 0] for obs, start in zip(observations, starts,
                                                                                            strict=True)])


def test_deadzone_feedforward_adds_the_stated_term():
    observations, starts, plant = _observations()
    plain = _replay(make_policy(BASE, plant), observations, starts)
    fed = _replay(make_policy(BASE, plant, deadzone_ff=0.08, deadzone_ff_velocity=0.002), observations, starts)
    v_ref = observations[:, :, plant.obs_index["dx_ref"]].astype(np.float64) * 1e-3
    expected = np.clip(plain + 0.08 / plant.config.u_max * np.tanh(v_ref / 0.002), -1, 1)
    np.testing.assert_allclose(fed, expected, atol=1e-6)
    assert np.abs(fed - plain).max() > 0.005


def test_pressure_feedback_is_a_high_pass_of_the_load_pressure_restarted_per_episode():
    observations, starts, plant = _observations()
    plain = _replay(make_policy(BASE, plant), observations, starts)
    fed = _replay(make_policy(BASE, plant, pressure_feedback=3e-7, pressure_feedback_tau=0.01), observations, starts)
    i1, i2 = plant.obs_index["P1"], plant.obs_index["P2"]
    p_l = (observations[:, :, i1].astype(np.float64) * 1e6 - observations[:, :, i2].astype(np.float64) * 1e6)
    a = 0.01 / (0.01 + plant.config.dt)
    hp = np.zeros_like(p_l)
    for j, first in ((0, 0), (1, 0), (1, 203)):
        last = 203 if (j, first) == (1, 0) else len(p_l)
        # the filter starts at rest on an episode's first observation; constant offsets drop out of the difference
        hp[first:last, j] = lfilter([a, -a], [1.0, -a], p_l[first:last, j] - p_l[first, j])
    expected = np.clip(plain - 3e-7 / plant.config.u_max * hp, -1, 1)
    np.testing.assert_allclose(fed, expected, atol=1e-6)
    assert fed[203, 1] == plain[203, 1] and np.abs(fed - plain).max() > 0.001


def test_the_dither_governor_backs_off_while_the_command_is_loud_and_restarts_per_episode():
    observations, starts, plant = _observations()
    kwargs = {"dither": 0.3, "dither_frequency": 150.0}
    plain = _replay(make_policy(BASE, plant), observations, starts)
    full = _replay(make_policy(BASE, plant, **kwargs), observations, starts)
    governed = _replay(make_policy(BASE, plant, **kwargs, dither_limit=0.02, dither_backoff=0.01,
                                   dither_recovery=0.2), observations, starts)
    dt, amplitude = plant.config.dt, 0.3 / plant.config.u_max
    hp, g, k = CommandHighPass(dt, 2, 0.05), np.ones(2), np.zeros(2)
    expected = np.empty_like(plain)
    for step, start in enumerate(starts):
        hp.restart(start)
        g[start], k[start] = 1.0, 0.0
        g = np.clip(g + np.where(np.sqrt(hp.mean_square) > 0.02, -dt / 0.01, dt / 0.2), 0.0, 1.0)
        expected[step] = np.clip(plain[step] + g * amplitude * np.sin(2 * np.pi * 150.0 * dt * k), -1, 1)
        hp.step(expected[step])
        k += 1
    np.testing.assert_allclose(governed, expected, atol=1e-6)
    assert np.abs(governed - full).max() > 0.01 and governed[203, 1] == full[203, 1]


def test_a_governor_that_never_fires_leaves_the_dither_to_the_bit():
    observations, starts, plant = _observations(100)
    kwargs = {"dither": 0.15, "deadzone_ff": 0.05}
    full = _replay(make_policy(BASE, plant, **kwargs), observations, starts)
    quiet = _replay(make_policy(BASE, plant, **kwargs, dither_limit=10.0), observations, starts)
    assert quiet.tobytes() == full.tobytes()


def test_off_they_are_the_law_to_the_bit():
    observations, starts, plant = _observations(50)
    plain = _replay(make_policy("eso-arise", plant), observations, starts)
    off = _replay(make_policy("eso-arise", plant, deadzone_ff=0.0, deadzone_ff_velocity=0.01, pressure_feedback=0.0,
                              pressure_feedback_tau=0.1), observations, starts)
    assert off.tobytes() == plain.tobytes()


@pytest.mark.parametrize("kwargs, match", [({"deadzone_ff": -0.1}, "deadzone_ff must be a finite number >= 0"),
                                           ({"deadzone_ff_velocity": 0.0}, "deadzone_ff_velocity must be .* > 0"),
                                           ({"pressure_feedback": float("nan")}, "pressure_feedback must be"),
                                           ({"pressure_feedback_tau": -1.0}, "pressure_feedback_tau must be"),
                                           ({"dither_limit": -0.01}, "dither_limit must be a finite number >= 0"),
                                           ({"dither_backoff": 0.0}, "dither_backoff must be .* > 0"),
                                           ({"dither_recovery": float("inf")}, "dither_recovery must be")])
def test_bad_settings_are_refused(kwargs, match):
    plant = EHSSVectorEnv(1, **plant_kwargs(REALISTIC))
    with pytest.raises(ValueError, match=match):
        make_policy("eso-arise", plant, **kwargs)


def test_pressure_feedback_needs_pressure_sensors():
    plant = EHSSVectorEnv(1, sensors="position")
    with pytest.raises(ValueError, match=r"pressure_feedback=1e-07 needs the chamber pressures .* sensors='position'"):
        make_policy("eso-arise", plant, pressure_feedback=1e-7)


def test_study_ranks_by_the_objective_and_checks_the_winner_on_held_back_scenarios():
    result = compensation.study(REALISTIC, BASE, {"dither": [0.0, 1.0], "deadzone_ff": [0.0]}, n=2, holdout=2,
                                progress=False)
    alone, zero, large = result["base_alone"], *result["rows"]
    assert zero["mean_abs_error"] == alone["mean_abs_error"] and zero["vs_base"]["ratio"] == 1.0
    # a 1 V dither at 250 Hz trips the limit-cycle flag, which the objective prices at 2 decades
    assert large["limit_cycle_rate"] == 1.0
    assert large["objective"] == pytest.approx(large["mean_log10"] + 2.0)
    assert result["winner"] == 0 and result["holdout"]["winner"]["vs_base"]["ratio"] == 1.0
    assert result["holdout"]["seed"] == 4_000_037
    text = compensation.table(result)
    assert "| + dither 0, deadzone_ff 0 |" in text and text.index("| 0 | 0 |") < text.index("| 1 | 0 |")


def test_install_writes_the_winner_beside_other_distributions_and_needs_the_references_base(tmp_path):
    result = compensation.study(REALISTIC, BASE, {"deadzone_ff": [0.0, 0.05]}, n=2, holdout=1, progress=False)
    path = tmp_path / "compensated.json"
    path.write_text(json.dumps({"other": {"setting": {"dither": 1.0}}}))
    compensation.install(result, "stem", path)
    table = json.loads(path.read_text())
    assert table["other"] == {"setting": {"dither": 1.0}}
    entry = table[REALISTIC]
    assert entry["setting"] == result["rows"][result["winner"]]["setting"] and entry["base"] == BASE
    assert entry["holdout"]["winner"]["iqm"] == result["holdout"]["winner"]["iqm"] and entry["study"] == "stem"
    with pytest.raises(ValueError, match="--install needs the base of a compensated reference"):
        compensation.install({**result, "base": "eso-arise"}, "stem", path)


def test_the_compensated_reference_is_the_rival_with_the_installed_compensations():
    plant = EHSSVectorEnv(1, **plant_kwargs(REALISTIC))
    rival = make_policy(BASE, plant)
    reference = make_policy("eso-arise-compensated-realistic", plant)
    setting = tuned.compensation(REALISTIC)
    assert setting == json.loads(tuned.COMPENSATED_FILE.read_text())[REALISTIC]["setting"]
    assert {key: getattr(reference, key) for key in setting} == setting
    assert (reference.k3, reference.kr, reference.eso.omega0) == (rival.k3, rival.kr, rival.eso.omega0)
    assert make_policy("eso-arise-compensated-realistic", plant, dither=0.0).dither == 0.0
    assert list_references() == ["eso-arise-compensated-realistic"] and list_references()[0] in list_controllers()
    assert isinstance(load_policy("eso-arise-compensated-realistic", plant), tuned.EsoAriseCompensatedRealistic)
    with pytest.raises(SubmissionError, match=r"a compensated reference \['eso-arise-compensated-realistic'\]"):
        load_policy("eso-arise-compensated", plant)
    with pytest.raises(ValueError, match=r"no compensations for 'x' in .*; run `ehss-gym study compensation"):
        tuned.compensation("x")


def test_command_line_writes_both_files_and_refuses_bad_grids(tmp_path, capsys):
    out = tmp_path / "c"
    assert compensation.main(["--grid", "deadzone_ff=0.05", "--scenarios", "1", "--holdout", "1", "--out", str(out),
                              "--quiet"]) == 0
    result = json.loads(out.with_suffix(".json").read_text())
    assert [r["setting"] for r in result["rows"]] == [{"deadzone_ff": 0.05}]
    assert out.with_suffix(".md").read_text() == compensation.table(result)
    for argv, message in [(["--grid", "gain=1"], "OPTION one of"),
                          (["--grid", "dither=0.1,x"], "expected comma-separated numbers after dither="),
                          (["--grid", "dither=0.1", "--grid", "dither=0.2", "--scenarios", "1"], "more than once"),
                          (["--grid", "dither=0.1", "--base", "pi", "--scenarios", "1"], "the base 'pi' takes none"),
                          (["--grid", "dither=-1", "--scenarios", "1"], "dither must be a finite number >= 0"),
                          # refused before the study: it would have refused 0 scenarios first
                          (["--grid", "dither=0.1", "--base", "eso-arise", "--install", "--scenarios", "0"],
                           "--install needs the base"),
                          (["--grid", "pressure_feedback=1e-7,-1", "--scenarios", "1"],
                           "pressure_feedback must be a finite number >= 0")]:
        with pytest.raises(SystemExit):
            compensation.main([*argv, "--out", str(out), "--quiet"])
        assert message in capsys.readouterr().err
