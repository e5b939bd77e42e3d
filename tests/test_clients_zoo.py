"""ehss-gym with the tools a user brings: the hyperparameter files resolve for `ehss-gym train` exactly as before
they moved to the layout rl_zoo3 reads (a snapshot, and every committed run's config.json and zip), rl_zoo3
builds every file and trains on the residual and gain-scheduling tasks, a script that never imports ehss_gym
(CleanRL's PPO) makes the ids in their `ehss_gym:` form, and the README's section "Using ehss-gym with other
libraries" shows the commands run here (modulo the step count).

rl_zoo3 runs in subprocesses only: importing it patches Gymnasium's TimeLimit for the whole process."""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest
import yaml

from agents.train import ALGOS, HYPERPARAMS_DIR, load_hyperparams, resolve_config

ROOT = Path(__file__).resolve().parents[1]
SNAPSHOT = Path(__file__).parent / "data" / "hyperparams_resolved.json"
FILES = sorted(HYPERPARAMS_DIR.glob("*.yml"))

#: the README's rl_zoo3 command, as it is shown there; run from a folder that has `agents/hyperparams`, with -n
README_ZOO = """python -m rl_zoo3.train --algo ppo --env ehss_gym/EHSS-Residual-v0 --gym-packages ehss_gym \\
  --conf-file agents/hyperparams/ppo.yml --device cpu --eval-freq -1 --seed 0"""
#: the README's lines for a script that does not import ehss_gym, and its SB3 line ({steps}: 100_000 there)
README_COLON = """env = gym.make("ehss_gym:ehss_gym/EHSS-v0")
vec = gym.make_vec("ehss_gym:ehss_gym/EHSS-v0", num_envs=2, vectorization_mode="sync")"""
README_SB3 = """import ehss_gym  # registers the ids
from stable_baselines3 import PPO
from agents.sb3.vecenv import make_sb3_vec_env
PPO("MlpPolicy", make_sb3_vec_env("ehss_gym/EHSS-v0", 8, seed=0), n_steps=256, device="cpu").learn({steps})"""


def _algo(path: Path) -> str:
    return next(a for a in ALGOS if a in path.stem.split("-"))


def _task_id(path: Path) -> str:
    return load_hyperparams(_algo(path), path)["task_id"]


def _readme_section() -> str:
    """The page the README's section "Using ehss-gym with other libraries" points to (docs/libraries.md)."""
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Using ehss-gym with other libraries", 1)[1].split("\n## ", 1)[0]
    assert "(docs/libraries.md)" in section and "ehss_gym:ehss_gym/EHSS-v0" in section
    return _flat((ROOT / "docs" / "libraries.md").read_text())


def _flat(text: str) -> str:
    """`text` without its lines' indentation (the README's code blocks sit in list items)."""
    return "\n".join(line.strip() for line in text.splitlines())


# --- ehss-gym train resolves the files as before ---------------------------------------------------------------------

def test_every_hyperparameter_file_resolves_as_before_it_moved():
    """`resolve_config` of every file on every (env, base) of the snapshot taken before the move: the same
    config, or the same kind of error (base none has no gain scheduler). A file missing from the snapshot is new
    and has no before; a changed default or rival's gains also show here (then the committed runs no longer
    reproduce, test_the_committed_runs_resolve_to_their_config)."""
    snapshot = json.loads(SNAPSHOT.read_text())
    assert set(snapshot["files"]) <= {p.name for p in FILES}, "a snapshotted file is gone"
    for name, cases in snapshot["files"].items():
        for case in cases:
            try:
                config = resolve_config(case["algo"], case["env_id"], case["base"], 0, None, HYPERPARAMS_DIR / name)
            except ValueError as e:
                config = {"error": f"{type(e).__name__}: {e}"}
            if "error" in case["config"]:
                assert config.get("error", "").split(":")[0] == case["config"]["error"].split(":")[0], (name, case)
            else:
                assert json.loads(json.dumps(config)) == case["config"], (name, case["env_id"], case["base"])


#: settings added to config.json after some committed runs were trained, at the values those runs had
_ADDED_SINCE = {"normalize": None, "select": "last", "caps": None}


def test_the_committed_runs_resolve_to_their_config():
    """Every committed run of agents/sweeps/main.yml: its group's file resolves to its config.json (the settings
    added since at the values the run had), which its zip's ehss_gym.json records too."""
    sweep = yaml.safe_load((ROOT / "agents" / "sweeps" / "main.yml").read_text())
    runs = 0
    for group, spec in sweep["groups"].items():
        for folder in sorted((ROOT / sweep["out"] / "runs" / group).glob("s*")):
            seed = int(folder.name[1:])
            config = resolve_config(spec["algo"], spec["env"], spec["base"], seed, spec.get("timesteps"),
                                    ROOT / spec["hyperparams"])
            committed = json.loads((folder / "config.json").read_text())
            added = {k: v for k, v in _ADDED_SINCE.items() if k not in committed}
            assert json.loads(json.dumps(config)) == {**committed, **added}, folder
            with zipfile.ZipFile(folder / "model.zip") as z:
                assert json.loads(z.read("ehss_gym.json"))["info"]["config"] == committed, folder
            runs += 1
    assert runs == 50


def test_the_files_carry_no_key_rl_zoo3_would_hand_the_algorithm(tmp_path):
    """No `ehss_gym` key inside an env entry (rl_zoo3 passed it to the algorithm); the project's settings sit in
    the top-level block, the task's config in env_kwargs. A setting given twice is refused."""
    for path in FILES:
        table = yaml.safe_load(path.read_text())
        task_id = _task_id(path)
        assert "ehss_gym" not in table[task_id], path.name
        assert set(table) <= {task_id, "ehss_gym"}, path.name
        key = {"ehss_gym/EHSS-Residual-v0": "residual", "ehss_gym/EHSS-GainSchedule-v0": "gains"}[task_id]
        assert key in table[task_id]["env_kwargs"], path.name
    table = yaml.safe_load((HYPERPARAMS_DIR / "residual-ppo.yml").read_text())
    twice = {**table, "ehss_gym": {**table["ehss_gym"], "residual": {"scale": 0.2}}}
    bad = tmp_path / "twice.yml"
    bad.write_text(yaml.safe_dump(twice))
    with pytest.raises(ValueError, match="'residual' is given twice"):
        load_hyperparams("ppo", bad)
    table["ehss_gym/EHSS-Residual-v0"]["env_kwargs"]["task"] = "ehss_gym/EHSS-Realistic-v0"
    bad.write_text(yaml.safe_dump(table))
    with pytest.raises(ValueError, match="--env"):
        load_hyperparams("ppo", bad)


def test_the_zoo_keys_mean_what_they_mean_to_rl_zoo3(tmp_path):
    """`normalize: true` at the entry normalises observations and rewards (the zoo's VecNormalize defaults), a
    mapping is VecNormalize kwargs; `noise_type: normal` with `noise_std` is TD3's Gaussian noise. The former
    layout's nested `ehss_gym` block still reads (its normalize: true, observations only) and overrides."""
    table = yaml.safe_load((HYPERPARAMS_DIR / "gains-ppo-50hz-norm.yml").read_text())
    entry = table["ehss_gym/EHSS-GainSchedule-v0"]
    path = tmp_path / "norm.yml"
    for value, expected in [(True, {"norm_obs": True, "norm_reward": True}), (False, None),
                            ({"norm_obs": True, "norm_reward": False, "clip_obs": 5.0},
                             {"norm_obs": True, "norm_reward": False, "clip_obs": 5.0})]:
        entry["normalize"] = value
        path.write_text(yaml.safe_dump(table))
        assert resolve_config("ppo", "ehss_gym/EHSS-v0", "eso-arise", 0, None, path)["normalize"] == expected
    entry["normalize"] = "dict(norm_obs=True)"
    path.write_text(yaml.safe_dump(table))
    with pytest.raises(ValueError, match="never a string"):
        load_hyperparams("ppo", path)
    del entry["normalize"]
    entry["ehss_gym"] = {"normalize": True, "gains": {"tracking": "log_mean"}, "eval_envs": 4}
    path.write_text(yaml.safe_dump(table))
    config = resolve_config("ppo", "ehss_gym/EHSS-v0", "eso-arise", 0, None, path)
    assert config["normalize"] == {"norm_obs": True, "norm_reward": False} and config["eval_envs"] == 4
    assert config["gains"]["tracking"] == "log_mean" and config["gains"]["decision_rate"] == 50  # field by field
    td3 = yaml.safe_load((HYPERPARAMS_DIR / "td3.yml").read_text())
    td3["ehss_gym/EHSS-Residual-v0"]["noise_type"] = "ornstein-uhlenbeck"
    path.write_text(yaml.safe_dump(td3))
    with pytest.raises(ValueError, match="noise_type 'normal'"):
        load_hyperparams("td3", path)


# --- rl_zoo3 ---------------------------------------------------------------------------------------------------------

def _zoo_folder(tmp_path: Path) -> Path:
    """A working folder for rl_zoo3 where `agents/hyperparams/...` names the committed files (its logs land
    here, not in the checkout)."""
    (tmp_path / "agents").mkdir()
    (tmp_path / "agents" / "hyperparams").symlink_to(HYPERPARAMS_DIR)
    return tmp_path


def _run(argv: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    result = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result


def _zoo_argv(command: str) -> list[str]:
    argv = shlex.split(command.replace("\\\n", " "))
    assert argv[0] == "python"
    return [sys.executable, *argv[1:]]


def _saved_model(folder: Path, env_id: str) -> Path:
    name = env_id.replace("/", "-")
    (model,) = (folder / "logs" / "ppo").glob(f"{name}_*/{name}.zip")
    return model


def test_the_readme_shows_the_rl_zoo3_command_run_here():
    assert _flat(README_ZOO) in _readme_section()


def test_rl_zoo3_trains_the_residual_task_by_the_readme_command(tmp_path):
    """The README's command as it is (ppo.yml: 8 envs, one rollout of 8 x 256 decisions), with -n."""
    folder = _zoo_folder(tmp_path)
    out = _run(_zoo_argv(README_ZOO) + ["-n", "256"], folder).stdout
    assert "env_kwargs={'residual': {'scale': 0.1, 'decision_rate': 1000}}" in out
    assert _saved_model(folder, "ehss_gym/EHSS-Residual-v0").stat().st_size > 0


def test_rl_zoo3_trains_the_gain_scheduling_task(tmp_path):
    """gains-ppo.yml (the committed gain schedulers' file) on fewer envs and a shorter rollout."""
    folder = _zoo_folder(tmp_path)
    command = README_ZOO.replace("EHSS-Residual-v0", "EHSS-GainSchedule-v0").replace("/ppo.yml", "/gains-ppo.yml")
    out = _run(_zoo_argv(command) + ["-n", "256", "--hyperparams", "n_envs:2", "n_steps:64", "batch_size:64"],
               folder).stdout
    assert "env_kwargs={'gains': {'decision_rate': 200}}" in out
    assert _saved_model(folder, "ehss_gym/EHSS-GainSchedule-v0").stat().st_size > 0


_BUILD_ALL = textwrap.dedent("""
    import argparse, json, sys
    from rl_zoo3.exp_manager import ExperimentManager
    import ehss_gym  # what --gym-packages ehss_gym does

    out = {}
    for path, algo, env_id in json.loads(sys.argv[1]):
        small = {"n_envs": 1} if algo == "ppo" else {"n_envs": 1, "buffer_size": 1000}
        manager = ExperimentManager(argparse.Namespace(), algo, env_id, sys.argv[2], hyperparams=small, config=path,
                                    device="cpu", verbose=0, seed=0)
        model, _ = manager.setup_experiment()
        env = model.get_env()
        key = next(iter(manager.env_kwargs))  # residual or gains: the task env's config, as it holds it
        task = getattr((env.envs if hasattr(env, "envs") else env.venv.envs)[0].unwrapped.vector, key)
        noise = getattr(model, "action_noise", None)
        out[path] = {"algo": type(model).__name__, "env_kwargs": manager.env_kwargs,
                     "task": {k: getattr(task, k) for k in manager.env_kwargs[key]},
                     "normalize": manager.normalize_kwargs if manager.normalize else None,
                     "noise_std": None if noise is None else float(noise._sigma[0]),
                     "attributes": {k: getattr(model, k) for k in sys.argv[3].split(",") if hasattr(model, k)
                                    and isinstance(getattr(model, k), (int, float, str))}}
    print(json.dumps(out))
""")
#: algorithm arguments compared between ehss-gym train's config and the model rl_zoo3 builds
_ATTRIBUTES = ("n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "ent_coef", "learning_starts", "tau",
               "gradient_steps", "policy_delay", "target_policy_noise", "target_noise_clip", "target_entropy")


def test_rl_zoo3_builds_every_hyperparameter_file(tmp_path):
    """rl_zoo3 reads every committed file and builds its model on the task's env (one env): the task's config
    reaches the env, and the algorithm's arguments, normalisation and action noise are those `ehss-gym train`
    resolves from the same file."""
    cases = [[str(p), _algo(p), _task_id(p)] for p in FILES]
    result = _run([sys.executable, "-c", _BUILD_ALL, json.dumps(cases), str(tmp_path / "logs"), ",".join(_ATTRIBUTES)],
                  tmp_path)
    built = json.loads(result.stdout.strip().splitlines()[-1])
    for path in FILES:
        got = built[str(path)]
        config = resolve_config(_algo(path), "ehss_gym/EHSS-v0", "eso-arise", 0, None, path)
        key = "gains" if "gains" in config else "residual"
        file_task = load_hyperparams(_algo(path), path)["ehss_gym"][key]
        assert got["algo"] == _algo(path).upper(), path.name
        assert got["env_kwargs"] == {key: file_task} and got["task"] == file_task, path.name
        assert got["normalize"] == (None if config["normalize"] is None
                                    else {**config["normalize"], "gamma": config["algo_kwargs"]["gamma"]}), path.name
        assert got["noise_std"] == config["action_noise"], path.name
        compared = {k: v for k, v in config["algo_kwargs"].items() if k in _ATTRIBUTES}
        assert compared and {k: got["attributes"][k] for k in compared} == compared, path.name


# --- scripts that never import ehss_gym (CleanRL) --------------------------------------------------------------------

_COLON = textwrap.dedent("""
    import sys
    import gymnasium as gym
    import numpy as np

    assert "ehss_gym" not in sys.modules
    try:
        gym.make("ehss_gym/EHSS-v0")
    except gym.error.NamespaceNotFound:
        print("plain id: NamespaceNotFound")
    assert "ehss_gym" not in sys.modules
    README
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    obs, _ = vec.reset(seed=0)
    obs, reward, *_ = vec.step(vec.action_space.sample())
    assert obs.shape == (2, 10) and np.isfinite(reward).all()

    def make_env(gamma, **kwargs):  # the env chain of CleanRL's ppo_continuous_action.py (Gymnasium 1.x)
        def thunk():
            env = gym.make("ehss_gym:ehss_gym/EHSS-v0", **kwargs)
            env = gym.wrappers.FlattenObservation(env)
            env = gym.wrappers.RecordEpisodeStatistics(env)
            env = gym.wrappers.ClipAction(env)
            env = gym.wrappers.NormalizeObservation(env)
            env = gym.wrappers.TransformObservation(env, lambda obs: np.clip(obs, -10, 10), env.observation_space)
            env = gym.wrappers.NormalizeReward(env, gamma=gamma)
            env = gym.wrappers.TransformReward(env, lambda reward: np.clip(reward, -10, 10))
            return env
        return thunk

    for kwargs in ({}, {"duration": 0.15}):  # the task as CleanRL makes it, then episodes of 150 steps
        envs = gym.vector.SyncVectorEnv([make_env(0.99, **kwargs) for _ in range(2)],
                                        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
        obs, _ = envs.reset(seed=1)
        envs.action_space.seed(1)
        lengths = []
        for _ in range(300):
            obs, reward, terminated, truncated, infos = envs.step(2.0 * envs.action_space.sample())
            assert np.isfinite(obs).all() and np.abs(obs).max() <= 10 and np.abs(reward).max() <= 10
            if "final_info" in infos:
                over = np.nonzero(infos["final_info"]["_episode"])[0]
                lengths += infos["final_info"]["episode"]["l"][over].tolist()
        print(kwargs, "episodes", len(lengths), "longest", max(lengths, default=0))
        envs.close()
""")


def test_the_colon_id_works_where_ehss_gym_is_not_imported(tmp_path):
    """In a fresh interpreter outside the checkout that never imports ehss_gym: the plain id fails with
    NamespaceNotFound, the README's `ehss_gym:` lines work, and so does CleanRL's env chain over a
    SyncVectorEnv, its episode statistics included."""
    section = _readme_section()
    assert _flat(README_COLON) in section and "NamespaceNotFound" in section
    out = _run([sys.executable, "-c", _COLON.replace("README", README_COLON)],
               tmp_path, timeout=120).stdout
    assert "plain id: NamespaceNotFound" in out
    # random commands (scaled beyond the action space, for ClipAction) may end a 5 s episode early: any count
    assert "{} episodes " in out
    (count, longest), = re.findall(r"'duration': 0.15\} episodes (\d+) longest (\d+)", out)
    assert int(count) >= 4 and 0 < int(longest) <= 150  # 2 envs x 300 steps of episodes of at most 150


# --- SB3 -------------------------------------------------------------------------------------------------------------

def test_the_readme_sb3_lines_train(tmp_path):
    """The README's SB3 lines in a fresh interpreter, for one rollout (8 envs x 256 decisions)."""
    assert _flat(README_SB3.format(steps="100_000")) in _readme_section()
    *imports, line = README_SB3.format(steps=256).splitlines()
    script = "\n".join([*imports, f"model = {line}", "print(model.num_timesteps, model.get_env().num_envs)"])
    assert _run([sys.executable, "-c", script], tmp_path, timeout=120).stdout.split() == ["2048", "8"]
