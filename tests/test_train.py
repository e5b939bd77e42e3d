"""Training: the residual starts at zero, a tiny run exports a zip the safe loader accepts, checkpoints round
trip exactly, and a killed run resumes to its total with its history."""

import json

import gymnasium as gym
import numpy as np
import pytest
import torch as th
import yaml

import ehss_gym
from agents import train as T
from ehss_gym.benchmark.submissions import load_policy

TASK = "ehss_gym/EHSS-Robust-v0"


@pytest.fixture
def hyperparams(tmp_path):
    """The committed yaml of each algorithm, shrunk: 1.2 s episodes, tiny buffers and frequent checkpoints."""
    def make(algo):
        hp = T.load_hyperparams(algo)
        hp.update(n_envs=2, env_kwargs={"duration": 1.2})
        hp["ehss_gym"].update(eval_envs=2, checkpoint_freq=64)
        hp["ehss_gym"]["residual"]["decision_rate"] = 100
        if algo == "ppo":
            hp.update(n_steps=32, batch_size=32, n_epochs=1)
        else:
            hp["ehss_gym"].update(warm_start=64, critic_burn_in=4)
            hp.update(buffer_size=2000, batch_size=32)
        path = tmp_path / f"{algo}.yml"
        path.write_text(yaml.safe_dump({ehss_gym.RESIDUAL_ENV_ID: hp}))
        return path
    return make


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo"])
def test_residual_starts_at_exactly_zero(algo, hyperparams):
    config = T.resolve_config(algo, TASK, "eso-arise", 0, 64, hyperparams(algo))
    model = T.make_model(config, T.make_env(config, 0), None)
    obs = np.random.default_rng(0).uniform(-1, 1, (16, model.observation_space.shape[0])).astype(np.float32)
    action, _ = model.policy.predict(obs, deterministic=True)
    assert np.array_equal(action, np.zeros_like(action))


def test_tiny_run_exports_a_zip_the_safe_loader_accepts(hyperparams, tmp_path):
    out = tmp_path / "run"
    path = T.train("sac", TASK, "eso-arise", 128, 1, out, progress=False, hyperparams=hyperparams("sac"))
    curve = json.loads((out / "evaluations.json").read_text())
    assert curve["timesteps"] == [64, 128]
    assert len(curve["results"][-1]["mean_abs_error"]) == 2
    env = gym.make_vec(TASK, num_envs=2, vectorization_mode="vector_entry_point", duration=1.2)
    policy = load_policy(str(path), env)
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs, episode_start=np.ones(2, dtype=bool))
    assert action.shape == (2, 1) and np.isfinite(action).all()
    # the loaded policy is the trained one: the same numbers as the run's last evaluation
    config = json.loads((out / "config.json").read_text())
    again = T.evaluate(policy.actor, config)
    assert again["mean_abs_error"] == curve["results"][-1]["mean_abs_error"]


def test_checkpoint_round_trips_weights_optimizers_buffer_and_counters(hyperparams, tmp_path):
    config = T.resolve_config("sac", TASK, "eso-arise", 0, 64, hyperparams("sac"))
    env = T.make_env(config, 0)
    model = T.make_model(config, env, None)
    T.warm_start(model, env, 64)
    model.learn(64)
    run = T.Run(tmp_path, config, model)
    run.evaluations["timesteps"], run.evaluations["results"] = [64], [{}]
    (tmp_path / "evaluations.json").write_text(json.dumps(run.evaluations))
    run.save_checkpoint()
    fresh = T.make_model(config, T.make_env(config, 5), None)
    T.Run(tmp_path, config, fresh).load_checkpoint()
    for name, state in model.get_parameters().items():
        flat_a, flat_b = _tensors(state), _tensors(fresh.get_parameters()[name])
        assert len(flat_a) == len(flat_b) > 0
        assert all(th.equal(a, b) for a, b in zip(flat_a, flat_b, strict=True)), name
    assert th.equal(model.log_ent_coef, fresh.log_ent_coef)
    rb, rb2 = model.replay_buffer, fresh.replay_buffer
    assert rb2.pos == rb.pos == 64 and np.array_equal(rb.observations, rb2.observations)
    assert np.array_equal(rb.rewards, rb2.rewards) and np.array_equal(rb.timeouts, rb2.timeouts)
    assert (fresh.num_timesteps, fresh._n_updates) == (model.num_timesteps, model._n_updates)


def _tensors(state):
    if isinstance(state, th.Tensor):
        return [state]
    if isinstance(state, dict):
        return [t for key in sorted(state, key=str) for t in _tensors(state[key])]
    if isinstance(state, (list, tuple)):
        return [t for item in state for t in _tensors(item)]
    return [th.tensor(state)] if isinstance(state, (int, float)) else []


def _killed(monkeypatch, algo, out, hp, at=100):
    """Train 192 steps of `algo` in `out`, killed once past `at` steps (checkpoints every 64); returns with the
    periodic callback restored."""
    step = T._Periodic._on_step

    def killed(self):
        if self.model.num_timesteps >= at:
            raise KeyboardInterrupt
        return step(self)

    monkeypatch.setattr(T._Periodic, "_on_step", killed)
    with pytest.raises(KeyboardInterrupt):
        T.train(algo, TASK, "eso-arise", 192, 2, out, progress=False, hyperparams=hp)
    monkeypatch.setattr(T._Periodic, "_on_step", step)


def test_killed_run_resumes_to_its_total(hyperparams, tmp_path, monkeypatch):
    out, hp = tmp_path / "run", hyperparams("sac")
    _killed(monkeypatch, "sac", out, hp)
    assert json.loads((out / "checkpoint" / "state.json").read_text())["num_timesteps"] == 64
    assert not (out / "model.zip").exists()
    with pytest.raises(FileExistsError):
        T.train("sac", TASK, "eso-arise", 192, 2, out, progress=False, hyperparams=hp)
    T.train("sac", TASK, "eso-arise", None, 2, out, resume=True, progress=False)
    state = json.loads((out / "checkpoint" / "state.json").read_text())
    curve = json.loads((out / "evaluations.json").read_text())
    assert state["num_timesteps"] == 192 and curve["timesteps"] == [64, 128, 192]
    assert curve["base"] is not None and (out / "model.zip").is_file()
    assert len(list((out / "tb").iterdir())) == 1  # one TensorBoard run, continued


def test_cli_train_smoke(hyperparams, tmp_path):
    from ehss_gym.cli import main

    out = tmp_path / "cli"
    assert main(["train", "--algo", "td3", "--env", TASK, "--timesteps", "64", "--seed", "3", "--out", str(out),
                 "--hyperparams", str(hyperparams("td3")), "--quiet"]) == 0
    assert (out / "model.zip").is_file()
    with pytest.raises(SystemExit):
        main(["train", "--algo", "dqn", "--out", str(out)])
    assert main(["train", "--base", "lqr", "--out", str(tmp_path / "bad"), "--quiet"]) == 1
    assert not (tmp_path / "bad").exists()
    assert main(["train", "--out", str(tmp_path / "nothing"), "--resume", "--quiet"]) == 1


@pytest.mark.parametrize("normalize", [False, True])
def test_gain_schedule_run_from_its_hyperparams_file(tmp_path, normalize):
    """A hyperparams file with the gain-schedule entry trains a gain scheduler (PPO, the base's gains at the
    start) and exports a zip with wrapper "gains" (and the observation statistics) that scores as the run's last
    evaluation."""
    hp = T.load_hyperparams("ppo", T.HYPERPARAMS_DIR / "gains-ppo-50hz.yml")
    hp.pop("task_id")
    hp.update(n_envs=2, n_steps=16, batch_size=32, n_epochs=1, env_kwargs={"duration": 1.2})
    hp["ehss_gym"].update(eval_envs=2, checkpoint_freq=32, normalize=normalize)
    path = tmp_path / "gains.yml"
    path.write_text(yaml.safe_dump({ehss_gym.GAIN_SCHEDULE_ENV_ID: hp}))
    out = tmp_path / "run"
    config = T.resolve_config("ppo", TASK, "eso-arise-tuned", 0, 64, path)
    assert config["task_id"] == ehss_gym.GAIN_SCHEDULE_ENV_ID and config["gains"]["base"] == "eso-arise-tuned"
    zipped = T.train("ppo", TASK, "eso-arise-tuned", 64, 0, out, progress=False, hyperparams=path)
    curve = json.loads((out / "evaluations.json").read_text())
    env = gym.make_vec(TASK, num_envs=2, vectorization_mode="vector_entry_point", duration=1.2)
    policy = load_policy(str(zipped), env)
    assert type(policy).__name__ == "GainSchedulePolicy"
    assert ("obs_normalization" in policy.actor.metadata) == normalize
    assert T.evaluate(policy.actor, config)["mean_abs_error"] == curve["results"][-1]["mean_abs_error"]
    with pytest.raises(ValueError, match="exactly one of"):
        both = tmp_path / "both.yml"
        both.write_text(yaml.safe_dump({ehss_gym.GAIN_SCHEDULE_ENV_ID: hp, ehss_gym.RESIDUAL_ENV_ID: hp}))
        T.load_hyperparams("ppo", both)


def test_caps_key_trains_caps_sac_and_exports_as_sac(hyperparams, tmp_path):
    from agents.sb3.caps import CapsSAC

    path = hyperparams("sac")
    hp = yaml.safe_load(path.read_text())
    hp[ehss_gym.RESIDUAL_ENV_ID]["ehss_gym"]["caps"] = {"lambda_t": 0.5, "lambda_s": 0.2, "sigma": 0.05}
    path.write_text(yaml.safe_dump(hp))
    config = T.resolve_config("sac", TASK, "eso-arise", 0, 64, path)
    model = T.make_model(config, T.make_env(config, 0), None)
    assert isinstance(model, CapsSAC) and (model.lambda_t, model.lambda_s, model.caps_sigma) == (0.5, 0.2, 0.05)
    out = T.train("sac", TASK, "eso-arise", 64, 0, tmp_path / "run", progress=False, hyperparams=path)
    env = gym.make_vec(TASK, num_envs=2, vectorization_mode="vector_entry_point", duration=1.2)
    assert load_policy(str(out), env).actor.algo == "SAC"
    with pytest.raises(ValueError, match="caps"):
        T.resolve_config("ppo", TASK, "eso-arise", 0, 64, path)


def test_a_budget_below_the_warm_start_or_the_burn_in_is_warned_about(hyperparams, tmp_path, capsys):
    assert T.budget_warnings(T.resolve_config("sac", TASK, "eso-arise", 0, None)) == []
    short = T.budget_warnings(T.resolve_config("td3", TASK, "eso-arise", 0, 1500))
    assert short == ["the warm start (10000 base-only transitions) exceeds the 1500 training steps: the agent "
                     "learns mostly from the base controller's data",
                     "the critic burn-in (2000 critic-only gradient steps) exceeds the 1500 training steps"]
    assert T.budget_warnings(T.resolve_config("ppo", TASK, "eso-arise", 0, 1500)) == []  # neither applies
    T.train("sac", TASK, "eso-arise", 32, 0, tmp_path / "run", progress=False, hyperparams=hyperparams("sac"))
    assert capsys.readouterr().err == ("warning: the warm start (64 base-only transitions) exceeds the 32 training "
                                       "steps: the agent learns mostly from the base controller's data; raise "
                                       "--timesteps or lower it in the hyperparameter file\n")


def test_lin_schedule_strings_decay_the_learning_rate_to_zero(hyperparams, tmp_path):
    path = hyperparams("ppo")
    table = yaml.safe_load(path.read_text())
    table[ehss_gym.RESIDUAL_ENV_ID].update(learning_rate="lin_3e-4", clip_range="lin_0.2")
    path.write_text(yaml.safe_dump(table))
    config = T.resolve_config("ppo", TASK, "eso-arise", 0, 64, path)
    assert config["algo_kwargs"]["learning_rate"] == "lin_3e-4"  # config.json keeps the string
    model = T.make_model(config, T.make_env(config, 0), None)
    assert [model.lr_schedule(p) for p in (1.0, 0.5, 0.0)] == pytest.approx([3e-4, 1.5e-4, 0.0])
    assert model.clip_range(0.25) == pytest.approx(0.05)


@pytest.mark.parametrize("bad", ["lin3e-4", "exp_3e-4", "lin_fast", "lin_0", "lin_-1e-3"])
def test_a_bad_schedule_string_is_refused_before_anything_runs(hyperparams, bad):
    path = hyperparams("ppo")
    table = yaml.safe_load(path.read_text())
    table[ehss_gym.RESIDUAL_ENV_ID]["learning_rate"] = bad
    path.write_text(yaml.safe_dump(table))
    with pytest.raises(ValueError, match="learning_rate"):
        T.resolve_config("ppo", TASK, "eso-arise", 0, 64, path)


def _evaluation(rate, log10):
    return {"limit_cycle_rate": rate, "mean_log10": log10}


def test_select_evaluation_puts_chatter_beyond_the_base_before_error():
    evaluations = {"base": _evaluation(0.125, -3.6),
                   "results": [_evaluation(0.25, -4.0), _evaluation(0.125, -3.5), _evaluation(0.0, -3.4),
                               _evaluation(0.125, -3.5)]}
    # index 0 has the lowest error but more limit cycles than the base; 1, 2 and 3 have none beyond it
    assert T.select_evaluation(evaluations) == 1
    evaluations["results"][2]["mean_log10"] = -3.55
    assert T.select_evaluation(evaluations) == 2
    with pytest.raises(ValueError, match="no evaluation"):
        T.select_evaluation({"base": _evaluation(0.0, -3.0), "results": []})


@pytest.mark.parametrize("normalize", [False, True])
def test_select_best_exports_the_selected_evaluations_policy(hyperparams, tmp_path, monkeypatch, normalize):
    path = hyperparams("ppo")
    table = yaml.safe_load(path.read_text())
    table[ehss_gym.RESIDUAL_ENV_ID]["ehss_gym"].update(select="best", normalize=normalize)
    path.write_text(yaml.safe_dump(table))
    # the second evaluation, not the last: the first comes before PPO's first update, when the residual is
    # exactly zero whatever the weights and the normaliser's statistics
    monkeypatch.setattr(T, "select_evaluation", lambda evaluations: min(1, len(evaluations["results"]) - 1))
    out = tmp_path / "run"
    model = T.train("ppo", TASK, "eso-arise", 256, 1, out, progress=False, hyperparams=path)
    curve = json.loads((out / "evaluations.json").read_text())
    assert curve["selected"] == 1 and len(curve["results"]) == 4
    env = gym.make_vec(TASK, num_envs=2, vectorization_mode="vector_entry_point", duration=1.2)
    again = T.evaluate(load_policy(str(model), env).actor, json.loads((out / "config.json").read_text()))
    assert again["mean_abs_error"] == curve["results"][1]["mean_abs_error"]
    assert again["mean_abs_error"] != curve["results"][-1]["mean_abs_error"]


def test_a_bad_select_is_refused(hyperparams):
    path = hyperparams("ppo")
    table = yaml.safe_load(path.read_text())
    table[ehss_gym.RESIDUAL_ENV_ID]["ehss_gym"]["select"] = "best-ever"
    path.write_text(yaml.safe_dump(table))
    with pytest.raises(ValueError, match=r"select must be one of \['last', 'best'\], got 'best-ever'"):
        T.resolve_config("ppo", TASK, "eso-arise", 0, 64, path)


def _with_lagrange(path, residual_kw, lagrange):
    table = yaml.safe_load(path.read_text())
    hp = table[ehss_gym.RESIDUAL_ENV_ID]
    hp["ehss_gym"]["residual"].update(residual_kw)
    if lagrange is not None:
        hp["ehss_gym"]["lagrange"] = lagrange
    path.write_text(yaml.safe_dump(table))
    return path


def test_lagrange_moves_c_hf_after_each_rollout_by_the_rollouts_hinge(hyperparams, tmp_path, monkeypatch):
    path = _with_lagrange(hyperparams("ppo"), {"c_hf": 0.2, "hf0": 0.01, "hf_cap": 1.0},
                          {"budget": 0.05, "lr": 3.0})
    seen = []
    end = T._Lagrange._on_rollout_end

    def recorded(self):
        before = self.run.state["c_hf"]
        assert self.model.get_env().get_attr("c_hf")[0] == before  # the env prices with the weight in force
        observed = self.model.rollout_buffer.observations[..., self.column]
        hinge = np.minimum(np.maximum(0.0, 10.0 ** observed.astype(np.float64) - 2.0) ** 2, 1.0).mean()
        end(self)
        seen.append((before, hinge, self.run.state["c_hf"]))

    monkeypatch.setattr(T._Lagrange, "_on_rollout_end", recorded)
    out = tmp_path / "run"
    T.train("ppo", TASK, "eso-arise", 192, 1, out, progress=False, hyperparams=path)
    assert len(seen) == 3 and seen[0][0] == 0.2
    for before, hinge, after in seen:
        assert after == pytest.approx(max(0.0, before + 3.0 * (hinge - 0.05)))
    assert [b for b, _, _ in seen[1:]] == [a for _, _, a in seen[:-1]]
    curve = json.loads((out / "evaluations.json").read_text())
    assert all("c_hf" in result for result in curve["results"])
    assert json.loads((out / "checkpoint" / "state.json").read_text())["c_hf"] == seen[-1][2]
    assert json.loads((out / "config.json").read_text())["lagrange"] == {"budget": 0.05, "lr": 3.0}


def test_a_resumed_lagrange_run_goes_on_from_its_checkpoints_weight(hyperparams, tmp_path, monkeypatch):
    path = _with_lagrange(hyperparams("ppo"), {"c_hf": 0.2}, {"budget": 1e-4, "lr": 50.0})
    out = tmp_path / "run"
    _killed(monkeypatch, "ppo", out, path, at=150)
    saved = json.loads((out / "checkpoint" / "state.json").read_text())["c_hf"]
    assert saved != 0.2  # the checkpoint at 128 steps comes after the first rollout's update
    starts = []
    start = T._Lagrange._on_training_start

    def recorded(self):
        start(self)
        starts.append(self.model.get_env().get_attr("c_hf")[0])

    monkeypatch.setattr(T._Lagrange, "_on_training_start", recorded)
    T.train("ppo", TASK, "eso-arise", None, 2, out, resume=True, progress=False)
    assert starts == [saved]


@pytest.mark.parametrize("algo, residual_kw, lagrange, match", [
    ("sac", {"c_hf": 0.2}, {"budget": 0.05, "lr": 1.0}, "for PPO"),
    ("ppo", {"c_hf": 0.0}, {"budget": 0.05, "lr": 1.0}, "c_hf > 0"),
    ("ppo", {"c_hf": 0.2}, {"budget": 0.05}, "budget > 0 and lr > 0"),
    ("ppo", {"c_hf": 0.2}, {"budget": -1.0, "lr": 1.0}, "budget > 0 and lr > 0"),
])
def test_a_bad_lagrange_is_refused_before_anything_runs(hyperparams, algo, residual_kw, lagrange, match):
    path = _with_lagrange(hyperparams(algo), residual_kw, lagrange)
    with pytest.raises(ValueError, match=match):
        T.resolve_config(algo, TASK, "eso-arise", 0, 64, path)


def test_lagrange_refuses_normalised_observations(hyperparams):
    path = _with_lagrange(hyperparams("ppo"), {"c_hf": 0.2}, {"budget": 0.05, "lr": 1.0})
    table = yaml.safe_load(path.read_text())
    table[ehss_gym.RESIDUAL_ENV_ID]["ehss_gym"]["normalize"] = True
    path.write_text(yaml.safe_dump(table))
    with pytest.raises(ValueError, match="normalize"):
        T.resolve_config("ppo", TASK, "eso-arise", 0, 64, path)
