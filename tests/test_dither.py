"""ESO-ARISE's dither and the dither study (`agents.studies.dither`): the dithered command is the law's plus the stated
sine, restarted per episode; a zero dither is the law to the bit; rank correlations; the command line's errors."""

import json

import numpy as np
import pytest

from agents.studies import dither
from agents.tasks.base import plant_kwargs
from baselines import make_policy
from ehss_gym import EHSSVectorEnv

REALISTIC = "ehss_gym/EHSS-Realistic-v0"


def _observations(steps=300, seed=4):
    """The observations of two EHSS-Realistic-v0 envs under the realistic rival, the second restarted at step 203."""
    plant = EHSSVectorEnv(2, **plant_kwargs(REALISTIC))
    policy = make_policy("eso-arise-tuned-realistic", plant)
    obs, _ = plant.reset(seed=seed)
    out, starts = [], []
    for k in range(steps):
        start = np.array([k == 0, k in (0, 203)])
        out.append(obs)
        starts.append(start)
        action, _ = policy.predict(obs, episode_start=start)
        obs, *_ = plant.step(action)
    return out, starts, plant


def test_dither_adds_the_sine_from_each_episodes_start():
    observations, starts, plant = _observations()
    plain = make_policy("eso-arise-tuned-realistic", plant)
    dithered = make_policy("eso-arise-tuned-realistic", plant, dither=0.3, dither_frequency=150.0)
    k = np.zeros(2)
    for obs, start in zip(observations, starts, strict=True):
        k[start] = 0
        u, _ = plain.predict(obs, episode_start=start)
        u_d, _ = dithered.predict(obs, episode_start=start)
        expected = np.clip(u[:, 0] + 0.3 / plant.config.u_max * np.sin(2 * np.pi * 150.0 * k * plant.config.dt), -1, 1)
        np.testing.assert_allclose(u_d[:, 0], expected, atol=1e-6)
        k += 1
    assert k.tolist() == [300, 97]  # 203 steps are not a whole number of 150 Hz periods


def test_a_zero_dither_is_the_law_to_the_bit():
    observations, starts, plant = _observations(50)
    plain = make_policy("eso-arise", plant)
    zero = make_policy("eso-arise", plant, dither=0.0, dither_frequency=100.0)
    for obs, start in zip(observations, starts, strict=True):
        expected = plain.predict(obs, episode_start=start)[0]
        assert zero.predict(obs, episode_start=start)[0].tobytes() == expected.tobytes()


@pytest.mark.parametrize("kwargs, match", [({"dither": -0.1}, "dither must be a finite number >= 0"),
                                           ({"dither_frequency": float("nan")}, "dither_frequency must be"),
                                           ({"dither_frequency": 500.0}, "below the Nyquist frequency"),
                                           ({"dither_frequency": 0.0}, r"dither_frequency must lie in \(0, 500\)")])
def test_dither_refuses_bad_settings(kwargs, match):
    plant = EHSSVectorEnv(1, **plant_kwargs(REALISTIC))
    with pytest.raises(ValueError, match=match):
        make_policy("eso-arise", plant, **{"dither": 0.1, **kwargs})


def test_rank_correlations_skip_constant_parameters():
    params = [{"u_dead": d, "F_c": 10.0, "F_s": s} for d, s in [(0.0, 30.0), (0.05, 20.0), (0.1, 25.0)]]
    rho = dither.rank_correlations(np.array([0.0, -0.1, -0.3]), params)
    assert rho["u_dead"] == pytest.approx(-1.0)
    assert rho["F_s"] == pytest.approx(0.5)
    assert "F_c" not in rho and "beta_e" not in rho
    assert dither.rank_correlations(np.zeros(3), params) == {}


def test_a_zero_dither_is_the_base_alone_and_a_large_one_is_flagged():
    result = dither.study(REALISTIC, "eso-arise-tuned-realistic", [0.0, 0.1], [100.0], n=2, progress=False)
    alone, zero, large = result["base_alone"], *result["rows"]
    assert zero["mean_abs_error"] == alone["mean_abs_error"]
    assert zero["vs_base"]["ratio"] == 1.0 and zero["rank_correlations"] == {}
    assert alone["limit_cycle_rate"] == 0.0
    # a 100 Hz sine of amplitude 0.1 has an RMS of 0.07 above 10 Hz, over the flag's 0.02
    assert large["limit_cycle_rate"] == 1.0 and large["median_u_hf_rms"] > 0.05
    text = dither.table(result)
    assert text.count("\n| ") == 4 and "| 0.1 | 100 |" in text


def test_command_line_writes_both_files_and_refuses_bad_numbers(tmp_path, capsys):
    out = tmp_path / "d"
    assert dither.main(["--amplitudes", "0.05", "--frequencies", "150", "--scenarios", "1", "--out", str(out),
                        "--quiet"]) == 0
    result = json.loads(out.with_suffix(".json").read_text())
    assert [(r["amplitude"], r["frequency_hz"]) for r in result["rows"]] == [(0.05, 150.0)]
    assert out.with_suffix(".md").read_text() == dither.table(result)
    with pytest.raises(SystemExit):
        dither.main(["--amplitudes", "0.1,x", "--out", str(out)])
    assert "expected comma-separated numbers, got '0.1,x'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        dither.main(["--base", "nope", "--scenarios", "1", "--out", str(out), "--quiet"])
    assert "unknown policy 'nope'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        dither.main(["--base", "pi", "--scenarios", "1", "--out", str(out), "--quiet"])
    assert "the base 'pi' takes no dither" in capsys.readouterr().err
