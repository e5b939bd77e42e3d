"""The GPU path (`ehss_gym.cuda`) against the CPU kernel, over whole episodes with autoresets. Without a GPU these
run on numba's CUDA simulator (tests/conftest.py), which executes the same device functions on the CPU; so they
are kept to a few envs and steps."""

from __future__ import annotations

import numpy as np
import pytest

import ehss_gym
from ehss_gym import EHSSVectorEnv, layout
from ehss_gym.cli import main
from ehss_gym.cuda import CudaVectorEnv, gpu_available

CASES = {
    "paper-full": {"trajectory": "normal", "force": "paper", "randomize": False, "sensors": "full"},
    "randomised-noisy": {"params": ehss_gym.DEFAULT_SENSOR_NOISE},
    "plant-options": {"sensors": "position", "params": {"valve_order": 2, "F_c": 20.0, "F_s": 30.0, "delay_steps": 2,
                                                        "u_dead": 0.05, "valve_sign": "atan", "u_sat": 8.0,
                                                        "noise_x": 2e-7, "quant_x": 1e-7}},
}


def _assert_close(gpu, cpu, what):
    np.testing.assert_allclose(gpu, cpu, rtol=1e-12, atol=0.0, err_msg=what)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # the simulator's uint64 noise hash
@pytest.mark.parametrize("case", list(CASES))
def test_cuda_matches_the_cpu_kernel_over_whole_episodes(case):
    n, steps = 3, 23
    kwargs = {"duration": 0.01, **CASES[case]}  # 10 steps: two autoresets per env within the run
    actions = np.random.default_rng(6).uniform(-1.2, 1.2, (steps, n, 1))
    cpu, gpu = EHSSVectorEnv(num_envs=n, **kwargs), CudaVectorEnv(n, **kwargs)
    obs, _ = cpu.reset(seed=8)
    np.testing.assert_allclose(gpu.reset(seed=8).copy_to_host(), obs, rtol=1e-6)
    for k in range(steps):
        # a host array on even steps, a device array on odd ones
        act = actions[k] if k % 2 == 0 else gpu.cuda.to_device(actions[k, :, 0].copy())
        g_obs, g_reward, g_term, g_trunc = gpu.step(act)
        obs, reward, term, trunc, info = cpu.step(actions[k])
        np.testing.assert_allclose(g_obs.copy_to_host(), obs, rtol=1e-6, err_msg=f"obs, step {k}")
        _assert_close(g_reward.copy_to_host(), reward, f"reward, step {k}")
        assert (g_term.copy_to_host() != 0).tolist() == term.tolist()
        assert (g_trunc.copy_to_host() != 0).tolist() == trunc.tolist()
        g_info = gpu.info()
        for key in layout.INFO_KEYS:
            _assert_close(g_info[key].copy_to_host(), info[key], f"{key}, step {k}")
    if gpu_available() is None:  # on a GPU: the arrays are what torch takes without a copy
        assert all(hasattr(a, "__cuda_array_interface__") for a in (g_obs, g_reward, g_term, g_trunc))


def test_cuda_env_rejects_bad_input():
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1, got 0"):
        CudaVectorEnv(0)
    gpu = CudaVectorEnv(2, duration=0.01)
    gpu.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(2,\) or \(2, 1\), got \(3,\)"):
        gpu.step(np.zeros(3))


def test_cuda_bench_says_in_one_line_that_there_is_no_gpu(capsys):
    reason = gpu_available()
    if reason is None:
        assert main(["bench", "--device", "cuda", "--seconds", "0.1", "--sizes", "1024", "--quiet"]) == 0
        assert "GPU" in capsys.readouterr().out
    else:
        assert main(["bench", "--device", "cuda"]) == 1
        err = capsys.readouterr().err.strip()
        assert err == f"ehss-gym bench --device cuda: {reason}" and "\n" not in err


def test_cuda_without_numba_cuda_names_the_extra(monkeypatch):
    import importlib.util

    from ehss_gym.extras import MissingExtraError

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "numba_cuda" else
                        find_spec(name, *a))
    message = "the GPU path (ehss_gym.cuda) needs numba-cuda, which is not installed: pip install 'ehss-gym[cuda]'"
    assert gpu_available() == message
    with pytest.raises(MissingExtraError, match=r"pip install 'ehss-gym\[cuda\]'"):
        CudaVectorEnv(2)
