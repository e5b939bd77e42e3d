"""Train a residual (or pure) RL agent on the residual task, or a gain scheduler on the gain-scheduling task, with
Stable-Baselines3, read top to bottom:

1. hyperparameters from `agents/hyperparams/<algo>.yml` (the RL Zoo's format, below), or from the run
   folder's `config.json` when resuming;
2. the task of the file (`agents.tasks.residual`, or `agents.tasks.gain_schedule`) over the plant task `env_id`, batched
   (`agents.sb3.vecenv`);
3. the model, with the action starting at exactly zero (the actor's last layer zeroed: no residual, or the base
   controller's own gains) and small exploration (`initial_log_std`, or TD3's action noise);
4. off-policy algorithms: the replay buffer warm-started with base-only transitions (a = 0), then an
   optional critic-only burn-in on them (the actor frozen), so that the first actor updates follow a critic
   that already knows the base controller;
5. `model.learn` with a progress bar, TensorBoard logs, and every `checkpoint_freq` steps an evaluation and
   a checkpoint;
6. the final model exported with `ehss_gym.benchmark.submissions.export_sb3_model` (wrapper "residual" or
   "gains"), which the benchmark's safe loader accepts.

## Hyperparameter files
rl-baselines3-zoo's format, which `python -m rl_zoo3.train --conf-file FILE` reads as it is (README, "Using
ehss-gym with other libraries"): an `<env id>: {...}` entry, looked up by the task's env id, the residual task
(`ehss_gym.RESIDUAL_ENV_ID`) or the gain-scheduling task (`ehss_gym.GAIN_SCHEDULE_ENV_ID`); a file holds
exactly one of them, which says what is trained. Its keys are the zoo's: `n_timesteps`, `n_envs`, `policy`,
`policy_kwargs` (a YAML mapping, never a string to evaluate), `env_kwargs` (the task env's kwargs: the task's
config under `residual` (`ResidualConfig` fields; `--base` sets base) or `gains` (`GainScheduleConfig` fields),
plant kwargs beside it, e.g. `duration`; the plant task is `--env`), `normalize` (the zoo's meaning: true
normalises observations and rewards, a mapping is `VecNormalize` kwargs; the statistics go into the zip's
`obs_normalization` and the checkpoints, npz), `noise_type: normal` with `noise_std` (TD3's Gaussian
exploration noise, action units), and the algorithm's keyword arguments, where `learning_rate` and
`clip_range` may be the Zoo's `lin_<initial value>`: a linear decay to 0. What only `ehss-gym train` reads is a
top-level `ehss_gym:` block beside the entry, which rl_zoo3 never looks at. A nested `ehss_gym:` block inside
the entry (the former layout, which rl_zoo3 cannot read, and where `agents.studies.ablation`'s dotted `set`
keys write) is still read, on top of the rest; it may also hold `residual` or `gains` (merged field by field),
`normalize` (true there: observations only) and `action_noise` (the noise's std). A setting given twice
otherwise is refused. The `ehss_gym` keys:

| key             | meaning                                                                            |
|-----------------|------------------------------------------------------------------------------------|
| initial_log_std | SAC: bias of the log-std layer at the start (its weights are zeroed)               |
| caps            | SAC: {lambda_t, lambda_s, sigma}: CAPS smoothness terms (`agents.sb3.caps.CapsSAC`)    |
| warm_start      | base-only transitions put in the replay buffer before learning (all envs together) |
| critic_burn_in  | gradient steps on the critic alone after the warm start                            |
| eval_envs       | scenarios of each periodic evaluation                                              |
| checkpoint_freq | steps between evaluations and checkpoints                                          |
| select          | which policy `model.zip` holds: "last" (default) or "best", the evaluated one with |
|                 | the fewest limit cycles beyond the base's, then the lowest mean log error          |
|                 | (`select_evaluation`; evaluation scenarios only, never a suite)                    |
| lagrange        | PPO on the residual task with c_hf > 0: {budget, lr}, the hinge's weight c_hf as a |
|                 | Lagrange multiplier (`_Lagrange`): after each rollout c_hf <- max(0, c_hf + lr (J -|
|                 | budget)), J the rollout's mean of the reward's hinge (from its "hf_rms" entries,   |
|                 | capped at hf_cap); in force in `checkpoint/state.json`, each evaluation's "c_hf"   |

## Run folder
`config.json` (the resolved settings), `evaluations.json` (the learning curve: per evaluation the steps, the
wall time since the run began and the scores of `agents.episodes`, and those of the base controller alone;
with `select: best`, "selected": the index of the evaluation whose policy `model.zip` holds),
`tb/` (TensorBoard), `checkpoint/` (`params-<k>.pt`: the torch state dicts of the networks and optimizers,
`replay-<k>.npz`: the replay buffer, `state.json`: counters, `best.pt`: the selected policy with `select: best`;
nothing pickled), `model.zip`.
`--resume` rebuilds the model from `config.json` and the latest checkpoint (tensors only, `torch.load` with
`weights_only=True`) and continues to the total number of steps: the weights, optimizer states, replay
buffer, counters, learning curve and TensorBoard run continue; the envs start new episodes (reseeded from the
seed and the step count), so the steps since the last checkpoint are redone.

## Evaluation scenarios
`EVAL_SEED` (`agents.seeds`) seeds the evaluation envs (env i gets `EVAL_SEED + i`); training envs get `seed + i`
(`agents.seeds.TRAIN`). The benchmark suites are drawn from `SeedSequence(s, spawn_key=(i,))`
(`ehss_gym.benchmark.suite`), which no `reset(seed=n)` reproduces, so evaluation scenarios are disjoint from every
suite (tests/test_seeds.py).
"""

from __future__ import annotations

import io
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
import yaml
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize
from tqdm import tqdm

import ehss_gym
from agents.episodes import run_scenarios
from agents.sb3.caps import CapsSAC
from agents.sb3.vecenv import make_sb3_vec_env
from agents.seeds import EVAL_SEED
from agents.tasks import gain_schedule as gains
from agents.tasks import residual
from ehss_gym.benchmark.network import Network
from ehss_gym.benchmark.submissions import SubmittedPolicy, export_sb3_model, model_algorithm, normalization_metadata
from ehss_gym.io import write_atomic, write_json

ALGOS = {"sac": SAC, "td3": TD3, "ppo": PPO}
HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
_OURS = "ehss_gym"
#: task env id -> its key in the config (the task's settings) and its wrapper name in the exported zip
TASKS = {ehss_gym.RESIDUAL_ENV_ID: "residual", ehss_gym.GAIN_SCHEDULE_ENV_ID: "gains"}


def _task(config: dict[str, Any]) -> tuple[str, Any, Any, Any]:
    """(config key, Config class, Policy class, make_base) of the run's task (runs before gain scheduling
    existed have no "task_id": the residual task)."""
    key = TASKS[config.get("task_id", ehss_gym.RESIDUAL_ENV_ID)]
    if key == "gains":
        return key, gains.GainScheduleConfig, gains.GainSchedulePolicy, gains.make_base
    return key, residual.ResidualConfig, residual.ResidualPolicy, residual.make_base


def load_hyperparams(algo: str, path: str | Path | None = None) -> dict[str, Any]:
    """The settings of `algo` for its task from a hyperparameter file (default `agents/hyperparams/<algo>.yml`;
    its format in the module docstring), with "task_id": the task's env id (a key of `TASKS`, exactly one of
    which the file holds). Returned as the env entry's algorithm keys with every setting of this package under
    "ehss_gym": the top-level block's, the task's config taken out of `env_kwargs`, the zoo's `normalize` and
    `noise_type`/`noise_std` translated, and a nested block's on top (what `resolve_config` reads)."""
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)}, got {algo!r}")
    path = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    table = yaml.safe_load(path.read_text())
    found = [task for task in TASKS if isinstance(table, dict) and task in table]
    if len(found) != 1:
        raise ValueError(f"{path} must have an entry for exactly one of {list(TASKS)}, has {found}")
    task_id, key = found[0], TASKS[found[0]]
    entry = dict(_mapping(table[task_id], f"{path}: the entry {task_id}"))
    nested = _mapping(entry.pop(_OURS, None) or {}, f"{path}: {task_id}.{_OURS}")
    ours = dict(_mapping(table.get(_OURS) or {}, f"{path}: the top-level {_OURS} block"))

    def take(name: str, value: Any, where: str) -> None:
        if name in ours:
            raise ValueError(f"{path}: {name!r} is given twice, in {where} and in the top-level {_OURS} block")
        ours[name] = value

    env_kwargs = dict(_mapping(entry.get("env_kwargs") or {}, f"{path}: {task_id}.env_kwargs"))
    if "task" in env_kwargs:
        raise ValueError(f"{path}: env_kwargs.task: ehss-gym train takes the plant task from --env")
    if key in env_kwargs:
        take(key, dict(_mapping(env_kwargs.pop(key), f"{path}: env_kwargs.{key}")), f"env_kwargs.{key}")
        entry["env_kwargs"] = env_kwargs
    if "normalize" in entry:
        take("normalize", _zoo_normalize(entry.pop("normalize"), path), "the entry's normalize")
    if "noise_type" in entry or "noise_std" in entry:
        take("action_noise", _zoo_noise(entry.pop("noise_type", None), entry.pop("noise_std", None), path),
             "noise_type/noise_std")
    for name, value in nested.items():  # the former layout, and agents.studies.ablation's `set` overrides
        both = name in TASKS.values() and isinstance(ours.get(name), dict) and isinstance(value, dict)
        ours[name] = {**ours[name], **value} if both else value
    if ours:
        entry[_OURS] = ours
    return {**entry, "task_id": task_id}


def _mapping(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ValueError(f"{where} must be a mapping, got {value!r}")
    return value


def _zoo_normalize(value: Any, path: Path) -> Any:
    """The entry's `normalize` (rl_zoo3's key and meaning: true normalises observations and rewards, a mapping
    is `VecNormalize` kwargs over its defaults) as the `ehss_gym.normalize` setting (observations only unless
    it says otherwise)."""
    if value is False or value is None:
        return False
    if value is True:
        value = {}
    if not isinstance(value, dict):
        raise ValueError(f"{path}: normalize must be true, false or a mapping of VecNormalize kwargs (never a "
                         f"string to evaluate), got {value!r}")
    return {"norm_obs": True, "norm_reward": True, **value}


def _zoo_noise(noise_type: Any, noise_std: Any, path: Path) -> float:
    """rl_zoo3's `noise_type: normal` and `noise_std: s` (Gaussian action noise) as the `action_noise` setting."""
    if noise_type != "normal" or isinstance(noise_std, bool) or not isinstance(noise_std, (int, float)) \
            or not noise_std > 0:
        raise ValueError(f"{path}: ehss-gym train reads noise_type 'normal' with a number noise_std > 0, got "
                         f"noise_type {noise_type!r}, noise_std {noise_std!r}")
    return float(noise_std)


def resolve_config(algo: str, env_id: str, base: str, seed: int, timesteps: int | None,
                   hyperparams: str | Path | None = None) -> dict[str, Any]:
    """Everything a run is made of, as JSON-able data (what `config.json` holds)."""
    from baselines import list_controllers

    if base != "none" and base not in list_controllers():
        raise ValueError(f"base must be 'none' or a baseline name {list_controllers()}, got {base!r}")
    hp = load_hyperparams(algo, hyperparams)
    task_id = hp.pop("task_id")
    ours = dict(hp.pop(_OURS, {}))
    if task_id == ehss_gym.GAIN_SCHEDULE_ENV_ID:
        task = {"task_id": task_id,
                "gains": gains.GainScheduleConfig.from_dict(dict(ours.pop("gains", {}), base=base)
                                                            ).resolved(env_id).to_dict()}
    else:
        residual_kw = dict(ours.pop("residual", {}), base=base)
        if base == "none":
            residual_kw["scale"] = 1.0  # pure RL: the agent's action is the whole command
        residual.ResidualConfig.from_dict(residual_kw)
        task = {"residual": residual_kw}
    for key in _SCHEDULED:
        if isinstance(hp.get(key), str):
            linear_schedule(hp[key], key)  # refused here, before anything runs
    n_timesteps = int(hp.pop("n_timesteps")) if timesteps is None else int(timesteps)
    hp.pop("n_timesteps", None)
    normalize = _normalize_kwargs(ours.pop("normalize", False))
    return {"algo": algo, "env_id": env_id, "seed": int(seed), "n_timesteps": n_timesteps,
            "n_envs": int(hp.pop("n_envs", 1)), "policy": hp.pop("policy", "MlpPolicy"),
            "policy_kwargs": dict(hp.pop("policy_kwargs", {})), "env_kwargs": dict(hp.pop("env_kwargs", {})),
            "algo_kwargs": hp, **task,
            "initial_log_std": ours.pop("initial_log_std", None), "action_noise": ours.pop("action_noise", None),
            "caps": _caps(algo, ours.pop("caps", None)),
            "warm_start": int(ours.pop("warm_start", 0)), "critic_burn_in": int(ours.pop("critic_burn_in", 0)),
            "eval_envs": int(ours.pop("eval_envs", 8)), "checkpoint_freq": int(ours.pop("checkpoint_freq", 10000)),
            "normalize": normalize, "select": _select(ours.pop("select", "last")),
            **_lagrange(ours.pop("lagrange", None), algo, task, normalize),
            **_no_leftovers(ours)}


def _normalize_kwargs(value: Any) -> dict[str, Any] | None:
    """`VecNormalize` kwargs of the `normalize` key (observations only unless it says otherwise), None for off."""
    if value is False or value is None:
        return None
    if value is True:
        value = {}
    if not isinstance(value, dict):
        raise ValueError(f"{_OURS}.normalize must be true, false or a mapping of VecNormalize kwargs, got {value!r}")
    return {"norm_obs": True, "norm_reward": False, **value}


def _steps_text(selected: int, total: int) -> str:
    return f"{total} steps" if selected == total else f"the policy of step {selected} of {total}"


def _select(value: Any) -> str:
    if value not in SELECT:
        raise ValueError(f"{_OURS}.select must be one of {list(SELECT)}, got {value!r}")
    return value


def select_evaluation(evaluations: dict[str, Any]) -> int:
    """Index of the evaluation whose policy a run with `select: best` exports: the fewest limit cycles beyond
    the base controller's alone on the same scenarios (chatter disqualifies before error counts), then the
    lowest mean log10 error (the evaluator's L); ties go to the earlier one."""
    base_rate = evaluations["base"]["limit_cycle_rate"]
    results = evaluations["results"]
    if not results:
        raise ValueError("no evaluation to select from")
    return min(range(len(results)),
               key=lambda i: (max(0.0, results[i]["limit_cycle_rate"] - base_rate), results[i]["mean_log10"]))


def _lagrange(value: Any, algo: str, task: dict[str, Any], normalize: dict[str, Any] | None) -> dict[str, Any]:
    """{"lagrange": {budget, lr}} of the `lagrange` key, checked (PPO on the residual task with c_hf > 0, whose
    raw observation has the "hf_rms" entry the multiplier's update counts); {} without the key."""
    if value is None:
        return {}
    if normalize is not None:
        raise ValueError(f"the {_OURS} key 'lagrange' counts raw observations; it cannot be used with normalize")
    if algo != "ppo":
        raise ValueError(f"the {_OURS} key 'lagrange' is for PPO (it counts the hinge over each rollout), not {algo!r}")
    if "residual" not in task or not residual.ResidualConfig.from_dict(task["residual"]).c_hf > 0:
        raise ValueError(f"the {_OURS} key 'lagrange' needs the residual task with c_hf > 0 (its initial weight)")
    ok = isinstance(value, dict) and set(value) == {"budget", "lr"} and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v > 0 for v in value.values())
    if not ok:
        raise ValueError(f"{_OURS}.lagrange must be a mapping with budget > 0 and lr > 0, got {value!r}")
    return {"lagrange": {k: float(v) for k, v in value.items()}}


def _caps(algo: str, caps: dict[str, Any] | None) -> dict[str, float] | None:
    """The CAPS weights of the `caps` key ({lambda_t, lambda_s, sigma}), checked; SAC only."""
    if caps is None:
        return None
    if algo != "sac":
        raise ValueError(f"the {_OURS} key 'caps' is for SAC (agents.sb3.caps.CapsSAC), not {algo!r}")
    if not isinstance(caps, dict) or set(caps) != {"lambda_t", "lambda_s", "sigma"}:
        raise ValueError(f"{_OURS}.caps must be a mapping with lambda_t, lambda_s and sigma, got {caps!r}")
    return {k: float(v) for k, v in caps.items()}


def budget_warnings(config: dict[str, Any]) -> list[str]:
    """What of an off-policy run's preparation its budget of `n_timesteps` cannot hold: a warm start larger than
    the run (the replay buffer then holds more base-only transitions than the agent ever adds) or a critic
    burn-in of more gradient steps than the run has steps."""
    if not issubclass(ALGOS[config["algo"]], OffPolicyAlgorithm):
        return []
    n, out = config["n_timesteps"], []
    if config["warm_start"] > n:
        out.append(f"the warm start ({config['warm_start']} base-only transitions) exceeds the {n} training steps: "
                   "the agent learns mostly from the base controller's data")
    if config["critic_burn_in"] > n:
        out.append(f"the critic burn-in ({config['critic_burn_in']} critic-only gradient steps) exceeds the {n} "
                   "training steps")
    return out


def _no_leftovers(ours: dict[str, Any]) -> dict[str, Any]:
    if ours:
        raise ValueError(f"unknown {_OURS} hyperparameter(s) {sorted(ours)}")
    return {}


def make_env(config: dict[str, Any], seed: int) -> VecEnv:
    """The training env: the run's task over `config["env_id"]`, `n_envs` envs seeded seed, seed + 1, ..."""
    key = _task(config)[0]
    venv = make_sb3_vec_env(config.get("task_id", ehss_gym.RESIDUAL_ENV_ID), config["n_envs"], seed=seed,
                            task=config["env_id"], **{key: config[key]}, **config["env_kwargs"])
    monitored = VecMonitor(venv)
    normalize = config.get("normalize")
    if normalize is None:
        return monitored
    return VecNormalize(monitored, gamma=config["algo_kwargs"].get("gamma", 0.99), **normalize)


def actor(model: Any) -> SubmittedPolicy:
    """The model's policy as the benchmark scores its zip: a snapshot of its network, computed in float64
    (`ehss_gym.benchmark.network`), behind its env's observation normalisation, if any."""
    algo = model_algorithm(model)
    venv = model.get_env()
    metadata = {"obs_normalization": normalization_metadata(venv)} if isinstance(venv, VecNormalize) else {}
    return SubmittedPolicy(algo, model.policy, metadata, network=Network.from_sb3(algo, model.policy))


def make_model(config: dict[str, Any], env: VecEnv, tensorboard_log: str | None) -> Any:
    """The SB3 model of `config`, with the residual at exactly zero and small exploration."""
    algo = config["algo"]
    kwargs = {k: linear_schedule(v, k) if isinstance(v, str) and k in _SCHEDULED else v
              for k, v in config["algo_kwargs"].items()}
    if config["action_noise"] is not None:
        dim = env.action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(np.zeros(dim), np.full(dim, float(config["action_noise"])))
    cls = ALGOS[algo]
    caps = config.get("caps")  # absent from configs written before CAPS
    if caps is not None:
        cls = CapsSAC
        kwargs.update(lambda_t=caps["lambda_t"], lambda_s=caps["lambda_s"], caps_sigma=caps["sigma"])
    model = cls(config["policy"], env, seed=config["seed"], device="cpu", verbose=0,
                tensorboard_log=tensorboard_log, policy_kwargs=dict(config["policy_kwargs"]), **kwargs)
    zero_residual(model, config["initial_log_std"])
    return model


#: what `model.zip` holds (the `select` key)
SELECT = ("last", "best")

#: algorithm arguments that may be given as the RL Zoo's "lin_<initial value>" schedule strings
_SCHEDULED = ("learning_rate", "clip_range")


def linear_schedule(spec: str, key: str = "learning_rate") -> LinearSchedule:
    """The RL Zoo's "lin_<initial value>" (e.g. "lin_3e-4"): the value decays linearly to 0 over the run.

    Kept as the string in `config.json`, so that a resumed run rebuilds the same schedule; SB3 evaluates it at
    the fraction of the run's steps remaining."""
    try:
        if not spec.startswith("lin_"):
            raise ValueError
        initial = float(spec[len("lin_"):])
    except ValueError:
        raise ValueError(f"{key} must be a number or 'lin_<initial value>' (e.g. 'lin_3e-4'), got {spec!r}") from None
    if not initial > 0:
        raise ValueError(f"{key}: the initial value of {spec!r} must be > 0")
    return LinearSchedule(initial, 0.0, 1.0)


def zero_residual(model: Any, initial_log_std: float | None = None) -> None:
    """Zero the actor's output layer, so that the first deterministic action is exactly a = 0; for SAC also
    the log-std layer's weights, with bias `initial_log_std` (the initial exploration)."""
    with th.no_grad():
        if isinstance(model, SAC):
            actor = model.actor
            layers = [actor.mu]
            if initial_log_std is not None and not actor.use_sde:
                actor.log_std.weight.zero_()
                actor.log_std.bias.fill_(float(initial_log_std))
        elif isinstance(model, TD3):
            layers = [[m for m in model.actor.mu if isinstance(m, th.nn.Linear)][-1]]
        else:
            layers = [model.policy.action_net]
        for layer in layers:
            layer.weight.zero_()
            layer.bias.zero_()
        if isinstance(model, TD3):
            model.actor_target.load_state_dict(model.actor.state_dict())


def warm_start(model: OffPolicyAlgorithm, env: VecEnv, steps: int) -> int:
    """Fill the replay buffer with `steps` (rounded up to whole vector steps) base-only transitions (a = 0);
    returns the number of transitions added."""
    obs = env.reset()
    action = np.zeros((env.num_envs, 1), dtype=np.float32)
    added = 0
    while added < steps:
        new_obs, reward, done, infos = env.step(action)
        next_obs = new_obs.copy()
        for i in np.flatnonzero(done):
            next_obs[i] = infos[i]["terminal_observation"]
        model.replay_buffer.add(obs, next_obs, action, reward, done, infos)
        obs = new_obs
        added += env.num_envs
    return added


def critic_burn_in(model: OffPolicyAlgorithm, steps: int) -> None:
    """`steps` gradient steps with the actor frozen: the critic (and SAC's temperature) learn the value of the
    warm-start data; the actor's weights stay as they are."""
    actor = model.actor
    actor.requires_grad_(False)
    try:
        model.train(gradient_steps=steps, batch_size=model.batch_size)
    finally:
        actor.requires_grad_(True)


def evaluate(actor: Any, config: dict[str, Any]) -> dict[str, Any]:
    """`actor` (SB3 `predict` over the task's observation; None: the base controller alone) on the run's
    `eval_envs` evaluation scenarios, through the task's policy wrapper (`ResidualPolicy`,
    `GainSchedulePolicy`): the code the benchmark scores submissions with."""
    key, config_class, policy_class, make_base = _task(config)
    task = config_class.from_dict(config[key])

    def policy(plant: Any) -> Any:
        return make_base(task, plant) if actor is None else policy_class(actor, task, plant)

    return run_scenarios(policy, config["env_id"], config["eval_envs"], EVAL_SEED, config["env_kwargs"])


class _Periodic(BaseCallback):
    """Progress bar, and every `checkpoint_freq` steps an evaluation (logged) and a checkpoint."""

    def __init__(self, run: Run, progress: bool) -> None:
        super().__init__()
        self.run, self.progress, self.bar = run, progress, None
        self.next_at = run.next_checkpoint()

    def _on_training_start(self) -> None:
        if self.progress:
            self.bar = tqdm(total=self.run.config["n_timesteps"], initial=self.model.num_timesteps, unit="step",
                            desc=f"train {self.run.config['algo']}")

    def _on_step(self) -> bool:
        if self.bar is not None:
            self.bar.update(self.model.num_timesteps - self.bar.n)
        # the last checkpoint is written after `learn`, once the last gradient steps are done
        if self.next_at <= self.model.num_timesteps < self.run.config["n_timesteps"]:
            result = self.run.evaluate_and_checkpoint()
            self.logger.record("eval/iqm_mean_abs_error_um", result["iqm"] * 1e6)
            self.logger.record("eval/median_mean_abs_error_um", result["median"] * 1e6)
            self.logger.record("eval/mean_log10_error_m", result["mean_log10"])
            self.logger.record("eval/failures", result["failures"])
            self.logger.dump(self.model.num_timesteps)
            self.next_at = self.run.next_checkpoint()
        return True

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()


class _Lagrange(BaseCallback):
    """The hinge's weight c_hf of the residual env as a Lagrange multiplier (the `lagrange` key): after each
    rollout, c_hf <- max(0, c_hf + lr (J - budget)), J the mean over the rollout's observations of the reward's
    hinge (capped at hf_cap; `residual.observed_hf_cost` of their "hf_rms" entries): a budget on the loop's
    high-frequency excess, where a fixed price either stopped the learning or let the loop chatter as training
    went on (round 8). J counts the stochastic policy's rollouts: at 1 kHz the exploration noise alone kept the
    capped hinge at its cap (results/agents/ablations/README.md, round 9), so there the budget constrains
    exploring. The value in force lives in `run.state` ("c_hf"), so a resumed run goes on from its checkpoint's."""

    def __init__(self, run: Run) -> None:
        super().__init__()
        self.run = run
        self.budget, self.lr = run.config["lagrange"]["budget"], run.config["lagrange"]["lr"]
        self.cap = residual.ResidualConfig.from_dict(run.config["residual"]).hf_cap

    def _on_training_start(self) -> None:
        env = self.model.get_env()
        self.column = env.get_attr("observer")[0].names.index("hf_rms")
        self.run.state.setdefault("c_hf", float(self.run.config["residual"]["c_hf"]))
        env.set_attr("c_hf", self.run.state["c_hf"])

    def _on_rollout_end(self) -> None:
        observed = self.model.rollout_buffer.observations[..., self.column]
        hinge = float(np.mean(residual.observed_hf_cost(observed, self.cap)))
        c_hf = max(0.0, self.run.state["c_hf"] + self.lr * (hinge - self.budget))
        self.run.state["c_hf"] = c_hf
        self.model.get_env().set_attr("c_hf", c_hf)
        self.logger.record("lagrange/hinge", hinge)
        self.logger.record("lagrange/c_hf", c_hf)

    def _on_step(self) -> bool:
        return True


class _BurnIn(BaseCallback):
    """The critic-only burn-in, once the model's logger exists (at the start of `learn`)."""

    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps = steps

    def _on_training_start(self) -> None:
        if self.steps > 0:
            critic_burn_in(self.model, self.steps)

    def _on_step(self) -> bool:
        return True


class Run:
    """A training run in its folder (see the module docstring): model, evaluations and checkpoints."""

    def __init__(self, out: str | Path, config: dict[str, Any], model: Any) -> None:
        self.out, self.config, self.model = Path(out), config, model
        self.checkpoints = self.out / "checkpoint"
        self.evaluations: dict[str, Any] = {"base": None, "timesteps": [], "results": []}
        self.state: dict[str, Any] = {"checkpoint": 0, "warm_start": 0}
        self.started = time.perf_counter()

    def next_checkpoint(self) -> int:
        freq = self.config["checkpoint_freq"]
        return (self.model.num_timesteps // freq + 1) * freq

    def elapsed(self) -> float:
        """Wall time of the run so far [s], over all its sessions (up to the last checkpoint before this one)."""
        return self.state.get("wall_s", 0.0) + time.perf_counter() - self.started

    def evaluate_and_checkpoint(self) -> dict[str, Any]:
        result = evaluate(actor(self.model), self.config)
        result["wall_s"] = self.elapsed()
        if "c_hf" in self.state:
            result["c_hf"] = self.state["c_hf"]
        self.evaluations["timesteps"].append(int(self.model.num_timesteps))
        self.evaluations["results"].append(result)
        if self.config.get("select", "last") == "best" and \
                select_evaluation(self.evaluations) == len(self.evaluations["results"]) - 1:
            self.save_best()
        write_json(self.out / "evaluations.json", self.evaluations)
        self.save_checkpoint()
        return result

    def save_best(self) -> None:
        """The policy just evaluated, as the best so far (`checkpoint/best.pt`: tensors only)."""
        saved = {"timesteps": th.tensor(int(self.model.num_timesteps)), "policy": self.model.policy.state_dict()}
        venv = self.model.get_env()
        if isinstance(venv, VecNormalize):
            saved["obs_rms"] = {name: th.as_tensor(value) for name, value in _obs_rms(venv).items()}
        buf = io.BytesIO()
        th.save(saved, buf)
        write_atomic(self.checkpoints / "best.pt", buf.getvalue())

    def restore_best(self) -> int:
        """Load the selected evaluation's policy (`save_best`) into the model; returns its index."""
        index = select_evaluation(self.evaluations)
        saved = th.load(self.checkpoints / "best.pt", weights_only=True)
        if int(saved["timesteps"]) != self.evaluations["timesteps"][index]:
            raise RuntimeError(f"{self.checkpoints / 'best.pt'} holds the policy of step {int(saved['timesteps'])}, "
                               f"but the evaluation selected is that of step {self.evaluations['timesteps'][index]}")
        self.model.policy.load_state_dict(saved["policy"])
        venv = self.model.get_env()
        if isinstance(venv, VecNormalize):
            _set_obs_rms(venv, {name: value.numpy() for name, value in saved["obs_rms"].items()})
        return index

    def save_checkpoint(self) -> None:
        """Write checkpoint k + 1 (tensors and arrays only), then `state.json` pointing at it; older files go."""
        k = self.state["checkpoint"] + 1
        model = self.model
        params = {"params": model.get_parameters(),
                  "variables": {name: getattr(model, name).detach().clone()
                                for name in model._get_torch_save_params()[1]}}
        buf = io.BytesIO()
        th.save(params, buf)
        write_atomic(self.checkpoints / f"params-{k}.pt", buf.getvalue())
        if isinstance(model, OffPolicyAlgorithm):
            write_atomic(self.checkpoints / f"replay-{k}.npz", _replay_npz(model))
        venv = model.get_env()
        if isinstance(venv, VecNormalize):
            buf = io.BytesIO()
            np.savez(buf, **_obs_rms(venv))
            write_atomic(self.checkpoints / f"normalize-{k}.npz", buf.getvalue())
        self.state.update(checkpoint=k, num_timesteps=int(model.num_timesteps), n_updates=int(model._n_updates),
                          episode_num=int(model._episode_num), wall_s=self.elapsed())
        self.started = time.perf_counter()
        write_json(self.checkpoints / "state.json", self.state)
        for old in self.checkpoints.glob("*-*.*"):
            if old.stem.rsplit("-", 1)[-1] != str(k):
                old.unlink()

    def load_checkpoint(self) -> None:
        self.state = json.loads((self.checkpoints / "state.json").read_text())
        self.started = time.perf_counter()
        self.evaluations = json.loads((self.out / "evaluations.json").read_text())
        k, model = self.state["checkpoint"], self.model
        saved = th.load(self.checkpoints / f"params-{k}.pt", weights_only=True)
        model.set_parameters(saved["params"], exact_match=True)
        with th.no_grad():
            for name, value in saved["variables"].items():
                getattr(model, name).copy_(value)
        if isinstance(model, OffPolicyAlgorithm):
            _load_replay(model, self.checkpoints / f"replay-{k}.npz")
        venv = model.get_env()
        if isinstance(venv, VecNormalize):
            with np.load(self.checkpoints / f"normalize-{k}.npz", allow_pickle=False) as data:
                _set_obs_rms(venv, data)
        model.num_timesteps = self.state["num_timesteps"]
        model._n_updates = self.state["n_updates"]
        model._episode_num = self.state["episode_num"]
        # evaluations newer than the checkpoint belong to steps that will be redone
        keep = [i for i, t in enumerate(self.evaluations["timesteps"]) if t <= model.num_timesteps]
        self.evaluations["timesteps"] = [self.evaluations["timesteps"][i] for i in keep]
        self.evaluations["results"] = [self.evaluations["results"][i] for i in keep]


def _obs_rms(venv: VecNormalize) -> dict[str, np.ndarray]:
    """The observation normaliser's statistics as arrays (what the checkpoints and `best.pt` keep)."""
    rms = venv.obs_rms
    return {"mean": rms.mean, "var": rms.var, "count": np.array(rms.count)}


def _set_obs_rms(venv: VecNormalize, saved: Any) -> None:
    """Restore the statistics `_obs_rms` saved (a mapping of its three arrays), as copies."""
    venv.obs_rms.mean, venv.obs_rms.var = np.array(saved["mean"]), np.array(saved["var"])
    venv.obs_rms.count = float(saved["count"])


_REPLAY_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def _replay_npz(model: OffPolicyAlgorithm) -> bytes:
    rb = model.replay_buffer
    size = rb.buffer_size if rb.full else rb.pos
    arrays = {name: getattr(rb, name)[:size] for name in _REPLAY_FIELDS}
    buf = io.BytesIO()
    np.savez(buf, pos=np.array(rb.pos), full=np.array(rb.full), **arrays)
    return buf.getvalue()


def _load_replay(model: OffPolicyAlgorithm, path: Path) -> None:
    rb = model.replay_buffer
    with np.load(path, allow_pickle=False) as data:
        for name in _REPLAY_FIELDS:
            saved = data[name]
            target = getattr(rb, name)
            if saved.shape[1:] != target.shape[1:] or saved.shape[0] > target.shape[0]:
                raise ValueError(f"{path}: replay buffer field {name} of shape {saved.shape} does not fit "
                                 f"the buffer's {target.shape}")
            target[:saved.shape[0]] = saved
        rb.pos, rb.full = int(data["pos"]), bool(data["full"])


def train(algo: str, env_id: str, base: str, timesteps: int | None, seed: int, out: str | Path,
          resume: bool = False, progress: bool = True, hyperparams: str | Path | None = None) -> Path:
    """Train (or, with `resume`, continue) a run in `out` (see the module docstring); returns `out/model.zip`."""
    th.set_num_threads(1)
    out = Path(out)
    if resume:
        if not (out / "checkpoint" / "state.json").is_file():
            raise FileNotFoundError(f"--resume: {out} holds no checkpoint (checkpoint/state.json)")
        config = json.loads((out / "config.json").read_text())
        if timesteps is not None:
            config["n_timesteps"] = int(timesteps)
    else:
        if (out / "config.json").exists():
            raise FileExistsError(f"{out} already holds a run; use --resume to continue it or another --out")
        from agents.tasks.base import plant_kwargs

        try:  # the arguments first: a bad one is refused in one line, before any warning, writing nothing
            plant_kwargs(env_id)
        except ValueError:
            raise ValueError(f"--env {env_id!r} is not a plant task id; expected one of {ehss_gym.ENV_IDS}") from None
        config = resolve_config(algo, env_id, base, seed, timesteps, hyperparams)
    env = make_env(config, config["seed"])
    model = make_model(config, env, str(out / "tb"))
    if not resume:  # config.json once the run's env and model are built from it
        for message in budget_warnings(config):
            print(f"warning: {message}; raise --timesteps or lower it in the hyperparameter file", file=sys.stderr)
        write_json(out / "config.json", config)
    run = Run(out, config, model)
    if resume:
        run.load_checkpoint()
        env.seed(config["seed"] + model.num_timesteps)
        th.manual_seed(config["seed"] + model.num_timesteps)
    else:
        run.evaluations["base"] = evaluate(None, config)
        if isinstance(model, OffPolicyAlgorithm) and config["warm_start"] > 0:
            run.state["warm_start"] = warm_start(model, env, config["warm_start"])
            env.seed(config["seed"])
    callbacks = [_Periodic(run, progress)]
    if config.get("lagrange") is not None:
        callbacks.insert(0, _Lagrange(run))
    if not resume and isinstance(model, OffPolicyAlgorithm):
        callbacks.insert(0, _BurnIn(config["critic_burn_in"]))
    remaining = config["n_timesteps"] - model.num_timesteps
    if remaining > 0:
        model.learn(remaining, callback=CallbackList(callbacks), reset_num_timesteps=not resume,
                    tb_log_name=config["algo"])
    if remaining > 0 or run.state.get("num_timesteps") != model.num_timesteps:
        run.evaluate_and_checkpoint()
    key = _task(config)[0]
    kind = "residual" if key == "residual" else "gain scheduler"
    steps, info = model.num_timesteps, {"config": config}
    if config.get("select", "last") == "best":
        index = run.restore_best()
        steps = run.evaluations["timesteps"][index]
        info["selected"] = {"evaluation": index, "timesteps": steps}
        run.evaluations["selected"] = index
        write_json(out / "evaluations.json", run.evaluations)
    meta = {"wrapper": key, "wrapper_kwargs": config[key], "env_id": config["env_id"],
            "description": f"{config['algo'].upper()} {kind} on {config[key]['base']} "
                           f"({_steps_text(steps, model.num_timesteps)}, seed {config['seed']})",
            "info": info}
    venv = model.get_env()
    if isinstance(venv, VecNormalize):
        meta["obs_normalization"] = normalization_metadata(venv)
    return export_sb3_model(model, out / "model.zip", meta)
