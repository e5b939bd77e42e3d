"""Scenario draws at autoreset are the draws of the code that recorded the committed results: every seeded
episode of the vector env keeps its bits (observations, rewards, flags, infos, scenarios), whatever the threads."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from ehss_gym import TRAINING_ENVS, EHSSVectorEnv, task

#: sha256 of `_run_digest(env_id, mode)`, recorded at 4b74415 (before the draws were reworked) from a pristine
#: checkout; 30-step episodes under random actions, so that each run draws about a hundred scenarios at autoreset
REFERENCE = {
    "ehss_gym/EHSS-v0 next_step": "8df799a341943ac4105fbebd0037e529f0aff5f3334e6f45d24abba9f6b6f095",
    "ehss_gym/EHSS-v0 same_step": "0d0d014a7ac1939d69b147223ee49f21b96305794553e03ef3b0641580ad7794",
    "ehss_gym/EHSS-Nominal-v0 next_step": "85327273e1c9fced5fc48400d1a514552964289d07876517479ba37c29e452a0",
    "ehss_gym/EHSS-Nominal-v0 same_step": "6c1858e4bd4286b50d5bb1531b5b0a30edf84f2357e2081e942ccca9629b87d5",
    "ehss_gym/EHSS-Robust-v0 next_step": "83714259b8c4eb947384a379a474a2af4ef0cde0d433a8741e2801518de72a03",
    "ehss_gym/EHSS-Robust-v0 same_step": "2b5299af9d956255bbb36523c114d1dc024f31d7f8f1912301a3cb05a9111771",
    "ehss_gym/EHSS-Realistic-v0 next_step": "dfc205d2004b56eb7aba55fca8f0fb70fbe27ef9db106bc86a34cd9b9a1c4f76",
    "ehss_gym/EHSS-Realistic-v0 same_step": "096da03697f201e8e6faefda5997d7762ddbe6e87554b7d0dee1c60f260b3e90",
}


def _run_digest(env_id: str, mode: str, threads: int = 1, n: int = 16, steps: int = 200) -> str:
    """sha256 of every array a seeded vector env of `env_id` returns over `steps` steps of random actions, and of
    its scenarios at the end."""
    vec = EHSSVectorEnv(num_envs=n, autoreset_mode=mode, num_threads=threads, duration=0.03,
                        **TRAINING_ENVS[env_id])
    h = hashlib.sha256()

    def add(*arrays: np.ndarray) -> None:
        for a in arrays:
            h.update(np.ascontiguousarray(a).tobytes())

    obs, info = vec.reset(seed=7)
    add(obs, *(info[k] for k in sorted(info)))
    rng = np.random.default_rng(1)
    for _ in range(steps):
        obs, reward, terminated, truncated, info = vec.step(rng.uniform(-1, 1, (n, 1)))
        add(obs, reward, terminated, truncated)
        for key in sorted(info):
            value = info[key]
            if key == "final_info":
                add(*(value[k] for k in sorted(value)))
            elif key == "final_obs":
                add(*(o for o in value if o is not None))
            else:
                add(value)
    h.update(json.dumps([sc.to_dict() for sc in vec.scenarios], sort_keys=True).encode())
    return h.hexdigest()


@pytest.mark.parametrize("key", list(REFERENCE))
def test_autoreset_draws_keep_their_bits(key):
    env_id, mode = key.split()
    assert _run_digest(env_id, mode) == REFERENCE[key]


def test_threaded_runs_keep_the_bits_of_one_thread():
    """Enough envs for several blocks per thread; the reference of one thread, bit for bit."""
    env_id, mode = "ehss_gym/EHSS-v0", "next_step"
    n = 300
    assert _run_digest(env_id, mode, threads=task.max_threads(), n=n, steps=80) == \
        _run_digest(env_id, mode, threads=1, n=n, steps=80)


def test_drawn_signals_and_plants_are_what_their_checks_make_them():
    """The samplers build their signals and plants without the checks (`Signal.of_checked`,
    `PlantParams.with_checked_reals`): each equals, field for field and type for type, the one the checks build."""
    from ehss_gym.disturbances import make_force
    from ehss_gym.signals import signal_from_dict
    from ehss_gym.trajectories import make_trajectory

    rng = np.random.default_rng(11)
    samplers = [EHSSVectorEnv(num_envs=1, **TRAINING_ENVS[env_id]).config.sampler for env_id in TRAINING_ENVS]
    for _ in range(300):
        for signal in (make_trajectory("mixed", rng), make_force("mixed", rng)):
            checked = signal_from_dict(signal.to_dict())
            assert checked == signal and [type(v) for v in vars(checked).values()] == \
                [type(v) for v in vars(signal).values()]
            assert json.dumps(checked.to_dict()) == json.dumps(signal.to_dict())
        for sampler in samplers:
            params = sampler.sample(rng).params
            assert params == type(params).from_dict(params.to_dict())
            assert json.dumps(params.to_dict()) == json.dumps(type(params).from_dict(params.to_dict()).to_dict())
