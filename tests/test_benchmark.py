"""The evaluator: per-episode metrics on known signals, identical results over any split of the batch (local
processes, Ray), resume from a checkpoint, failures, the CLI and the leaderboard files."""

import json
import os

import numpy as np
import pytest

import ehss_gym.benchmark.backends as backends
from ehss_gym.benchmark.evaluate import evaluate
from ehss_gym.benchmark.leaderboard import leaderboard
from ehss_gym.benchmark.runner import LIMIT_CYCLE_RMS, METRIC_KEYS, episode_metrics, run_episodes
from ehss_gym.benchmark.scoring import FAIL_MM
from ehss_gym.benchmark.suite import content_hash, load_suite, suite_from_dict, suite_text
from ehss_gym.cli import main

DT = 1e-3


def tiny_suite(n: int = 5, t1: float = 0.6, name: str = "tiny"):
    """The first n scenarios of `wide`, scored over [0.1, t1] s: the same physics in a fraction of the time."""
    content = load_suite("wide").to_dict()
    content["name"] = name
    content["scenarios"] = [dict(e, window=[0.1, t1]) for e in content["scenarios"][:n]]
    content["env_kwargs"] = dict(content["env_kwargs"], duration=t1)
    content["sha256"] = content_hash(content)
    return suite_from_dict(content)


def _deterministic(episodes):
    return [{k: ep[k] for k in ("index", *METRIC_KEYS)} for ep in episodes]


def full_open(env):
    """An entry point whose policy opens the valve fully: the load runs into the stroke end."""

    class FullOpen:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.ones((len(obs), 1), dtype=np.float32), state

    return FullOpen()


def test_metrics_of_known_signals():
    t = np.arange(0, 2001) * DT
    error = np.full(t.size, 1e-3)
    error[t > 1.0] = -2e-3
    slow = 0.9 * np.sin(2 * np.pi * 1.0 * t)
    m = episode_metrics(t, error, slow, "", (1.0, 2.0), DT)
    assert m["mu_mm"] == pytest.approx(2.0 - 1.0 / 1001, rel=1e-9)  # t = 1.0 itself holds +1 mm
    assert m["Me_mm"] == pytest.approx(2.0)
    assert m["rmse_mm"] == pytest.approx(np.sqrt((4.0 * 1000 + 1.0) / 1001))
    assert m["itae_mm_s2"] == pytest.approx(0.5 * 1.0 + 2.0 * 1.5, rel=2e-3)  # int t|e| dt: 1 mm on [0,1], 2 on [1,2]
    assert m["u_tv_per_s"] == pytest.approx(4 * 0.9, rel=1e-3)  # one period of a sine travels 4 amplitudes
    assert m["u_rms"] == pytest.approx(0.9 / np.sqrt(2), rel=1e-3)
    assert m["u_hf_rms"] < 0.1 * LIMIT_CYCLE_RMS and not m["limit_cycle"]  # measured 1.4e-3 (window edges)
    cycle = slow + 0.05 * np.sin(2 * np.pi * 40.0 * t)  # 40 Hz at 0.05: RMS 0.035 above the 0.02 threshold
    m = episode_metrics(t, error, cycle, "", (1.0, 2.0), DT)
    assert m["u_hf_rms"] == pytest.approx(0.05 / np.sqrt(2), rel=0.05) and m["limit_cycle"]
    small = slow + 0.01 * np.sin(2 * np.pi * 40.0 * t)
    assert episode_metrics(t, error, small, "", (1.0, 2.0), DT)["u_hf_rms"] < LIMIT_CYCLE_RMS
    sat = np.where(t > 1.5, 1.2, 0.0)
    assert episode_metrics(t, error, sat, "", (1.0, 2.0), DT)["saturation"] == pytest.approx(500 / 1001)


def test_any_split_gives_the_per_episode_results_of_one_batch():
    suite = tiny_suite()
    one = _deterministic(run_episodes(suite, "eso-arise", range(len(suite))))
    chunks = backends.split(list(range(len(suite))), 1, chunk=2)
    assert chunks == [[0, 1], [2, 3], [4]]
    in_process = [ep for part in backends.run_chunks(suite, "eso-arise", chunks) for ep in part]
    processes = [ep for part in backends.run_chunks(suite, "eso-arise", backends.split([4, 0, 2, 1, 3], 2, None),
                                                     workers=2) for ep in part]
    assert _deterministic(sorted(in_process, key=lambda ep: ep["index"])) == one
    assert _deterministic(sorted(processes, key=lambda ep: ep["index"])) == one


@pytest.mark.slow
def test_ray_backend_gives_the_local_results():
    pytest.importorskip("ray")
    suite = tiny_suite(n=3, t1=0.3)
    local = _deterministic(run_episodes(suite, "pi", range(3)))
    ray_eps = [ep for part in backends.run_chunks(suite, "pi", backends.split([0, 1, 2], 2, None), workers=2,
                                                  backend="ray") for ep in part]
    assert _deterministic(sorted(ray_eps, key=lambda ep: ep["index"])) == local


def test_run_tasks_yields_each_result_with_its_task_s_index_and_raises_a_worker_s_error():
    """The one way work runs (the evaluator, the sweeps' training runs, reproduce): in this process lazily and in
    order, in the local pool in the order the tasks finish, each result with the index of its task."""
    calls = []
    lazy = backends.run_tasks(lambda k: calls.append(k) or 2 ** k, [(0,), (1,), (2,)])
    assert next(lazy) == (0, 1) and calls == [0]  # the next task waits for the caller (the evaluator checkpoints)
    assert list(lazy) == [(1, 2), (2, 4)]
    pooled = list(backends.run_tasks(pow, [(k,) for k in range(6)], workers=2, shared=(2,)))
    assert sorted(pooled) == [(k, 2 ** k) for k in range(6)]
    for workers in (1, 2):
        with pytest.raises(ZeroDivisionError, match="cannot be raised to a negative power"):
            list(backends.run_tasks(pow, [(2, 1), (0.0, -1), (2, 2)], workers=workers))
    assert list(backends.run_tasks(pow, [], workers=2)) == []
    with pytest.raises(ValueError, match=r"workers must be an integer >= 1, got 0"):
        list(backends.run_tasks(pow, [(2, 1)], workers=0))
    with pytest.raises(ValueError, match=r"backend must be one of \('local', 'ray'\), got 'dask'"):
        list(backends.run_tasks(pow, [(2, 1)], backend="dask"))


def test_a_persistent_pool_keeps_its_workers_for_the_next_call_and_its_semantics():
    # the evaluator's pool: a worker that imported torch for one zip keeps it for the next call
    # (a pool starts its processes as it needs them: the same two, or fewer, over three calls, where pools of
    # their own would have started at least one process each)
    pids = set()
    for _ in range(3):
        pids |= {pid for _, pid in backends.run_tasks(os.getpid, [()] * 4, workers=2, persistent=True)}
    assert os.getpid() not in pids and len(pids) <= 2
    assert sorted(backends.run_tasks(pow, [(k,) for k in range(5)], workers=2, shared=(3,), persistent=True)) == [
        (k, 3 ** k) for k in range(5)]
    with pytest.raises(ZeroDivisionError, match="cannot be raised to a negative power"):
        list(backends.run_tasks(pow, [(2, 1), (0.0, -1), (2, 2)], workers=2, persistent=True))
    # after an error the pool still serves
    assert sorted(backends.run_tasks(pow, [(2, 3)], workers=2, persistent=True)) == [(0, 8)]


def test_an_interrupted_run_resumes_from_the_episodes_done(tmp_path, monkeypatch):
    suite = tiny_suite()
    full = evaluate(suite, "pi", out=tmp_path / "a", chunk=2, progress=False)
    # an interruption after the first chunk leaves a checkpoint holding episodes 0 and 1
    path = tmp_path / "b" / suite.name / "pi.json"
    path.parent.mkdir(parents=True)
    partial = {k: full[k] for k in ("suite", "policy", "policy_key")}
    path.write_text(json.dumps({**partial, "complete": False, "episodes": full["episodes"][:2],
                                "provenance": {"wall_s": 1.0}}))
    ran = []

    def counting(suite_, policy, indices, progress=None):
        ran.append((policy, list(indices)))
        return run_episodes(suite_, policy, indices, progress)

    monkeypatch.setattr(backends, "run_episodes", counting)
    resumed = evaluate(suite, "pi", out=tmp_path / "b", chunk=2, progress=False)
    assert ("pi", [0, 1]) not in ran and [i for p, idx in ran if p == "pi" for i in idx] == [2, 3, 4]
    assert _deterministic(resumed["episodes"]) == _deterministic(full["episodes"])
    # the same files with another suite hash are not reused
    ran.clear()
    evaluate(tiny_suite(t1=0.5), "pi", out=tmp_path / "b", chunk=5, progress=False)
    assert [i for p, idx in ran if p == "pi" for i in idx] == [0, 1, 2, 3, 4]


def test_a_failing_policy_is_scored_as_failures(tmp_path):
    suite = tiny_suite(n=2, t1=1.0)
    result = evaluate(suite, f"{__name__}:full_open", out=tmp_path, progress=False)
    assert all(ep["failure"] == "stroke_end" and 0 < ep["t_fail"] < 1.0 for ep in result["episodes"])
    assert result["summary"]["failure_rate"]["value"] == 1.0
    assert result["summary"]["mu_mm"]["median"]["value"] == FAIL_MM
    assert np.isfinite(result["summary"]["score"]["value"]) and result["summary"]["score"]["value"] < 0


def test_cli_evaluate_writes_the_result_and_refuses_bad_input(tmp_path, capsys):
    suite_file = tmp_path / "tiny.json"
    suite_file.write_text(suite_text(tiny_suite(n=2, t1=0.3).to_dict()))
    assert main(["evaluate", "--policy", "pi", "--suite", str(suite_file), "--out", str(tmp_path), "--quiet"]) == 0
    result = json.loads((tmp_path / "tiny" / "pi.json").read_text())
    assert result["suite"]["sha256"] == tiny_suite(n=2, t1=0.3).sha256 and len(result["episodes"]) == 2
    capsys.readouterr()
    assert main(["evaluate", "--policy", "no-such-policy", "--suite", str(suite_file), "--out", str(tmp_path),
                 "--quiet"]) == 1
    err = capsys.readouterr().err.strip()
    assert "no-such-policy" in err and len(err.splitlines()) == 1
    assert main(["evaluate", "--policy", "pi", "--suite", "no-such-suite", "--out", str(tmp_path)]) == 1


def test_leaderboard_writes_tables_json_and_figures(tmp_path):
    suite_file = tmp_path / "tiny.json"
    suite_file.write_text(suite_text(tiny_suite(n=3, t1=0.3).to_dict()))
    subs = tmp_path / "subs.json"
    subs.write_text(json.dumps({"submissions": [{"name": "opener", "policy": f"{__name__}:full_open",
                                                 "group": "openers"}]}))
    leaderboard([str(suite_file)], out=tmp_path / "lb", submissions=subs, progress=False)
    board = json.loads((tmp_path / "lb" / "tiny.json").read_text())
    # a group of one seed: its IQM is the seed's, every episode failed
    group = board["groups"]["openers"]
    assert group["seeds"] == ["opener"] and group["failure_rate"]["value"] == 1.0
    assert group["iqm_mm"]["value"] == board["policies"]["opener"]["mu_mm"]["iqm"]["value"] == FAIL_MM
    assert "## Learned groups" in (tmp_path / "lb" / "tiny.md").read_text()
    assert set(board["policies"]) == {"eso-arise", "arise", "pi", "bp-pid", "opener"}
    for row in board["policies"].values():
        for stat in ("mean", "median", "iqm"):
            assert len(row["mu_mm"][stat]["ci95"]) == 2
        assert {"failure_rate", "limit_cycle_rate", "score"} <= set(row) and len(row["score"]["ci95"]) == 2
    assert board["suite_hash"] == tiny_suite(n=3, t1=0.3).sha256
    assert "seeds" in board and not {"git_commit", "versions", "wall_s"} & set(board)  # timings.json holds those
    assert {"git_commit", "versions", "wall_s"} <= set(json.loads((tmp_path / "lb" / "timings.json").read_text())
                                                      ["suites"]["tiny"])
    assert board["policies"]["opener"]["failure_rate"]["value"] == 1.0
    csv_lines = (tmp_path / "lb" / "tiny.csv").read_text().splitlines()
    assert len(csv_lines) == 6 and csv_lines[0].startswith("policy,iqm_mm")
    assert "| opener |" in (tmp_path / "lb" / "tiny.md").read_text()
    for kind in ("bars", "errors", "profile"):
        assert (tmp_path / "lb" / "figures" / f"tiny-{kind}.png").stat().st_size > 1000


def test_a_small_suite_runs_whole_policies_side_by_side_with_the_same_board(tmp_path):
    # 3 scenarios on 2 workers: the policies run side by side (a split would give batches of 2 and 1, each paying
    # a whole batch step's Python), the references of the scores first; the board is the in-process one
    from ehss_gym.benchmark.leaderboard import side_by_side

    suite_file = tmp_path / "tiny.json"
    suite_file.write_text(suite_text(tiny_suite(n=3, t1=0.3).to_dict()))
    assert side_by_side(tiny_suite(n=3, t1=0.3), 2) and not side_by_side(tiny_suite(n=3, t1=0.3), 1)
    assert not side_by_side(load_suite("robust"), 2)
    subs = tmp_path / "subs.json"
    subs.write_text(json.dumps({"submissions": [{"name": "opener", "policy": f"{__name__}:full_open"}]}))
    boards = []
    for workers in (1, 2):
        leaderboard([str(suite_file)], out=tmp_path / f"lb{workers}", submissions=subs, workers=workers,
                    progress=False)
        boards.append((tmp_path / f"lb{workers}" / "tiny.json").read_text())
    assert boards[0] == boards[1]
    assert list(json.loads(boards[1])["policies"])[-1] == "opener"


def test_the_committed_submissions_name_ten_learned_groups_of_five_seeds_and_a_bad_group_is_named(tmp_path):
    from pathlib import Path

    from ehss_gym.benchmark.leaderboard import _policies, learned_groups, read_submissions

    subs = read_submissions(Path(__file__).parents[1] / "results" / "leaderboard" / "submissions.json")
    groups = learned_groups(subs, _policies(subs))
    assert len(groups) == 10 and all(seeds == [f"{name}-s{k}" for k in range(5)] for name, seeds in groups.items())
    # every SB3 agent is in a group, and a group's seeds are its runs
    by_name = {sub["name"]: sub for sub in subs}
    assert sorted(s for seeds in groups.values() for s in seeds) == sorted(
        sub["name"] for sub in subs if sub["policy"].endswith(".zip"))
    assert all(by_name[s]["policy"] == f"results/agents/runs/{name}/s{s[-1]}/model.zip"
               for name, seeds in groups.items() for s in seeds)
    bad = tmp_path / "subs.json"
    bad.write_text(json.dumps({"submissions": [{"name": "x-s0", "policy": "pi", "group": 3}]}))
    with pytest.raises(ValueError, match=r"submission 'x-s0' has group 3: a group is the non-empty name"):
        read_submissions(bad)
    with pytest.raises(ValueError, match="group name 'pi' is already a policy's name"):
        learned_groups([{"name": "x-s0", "policy": "pi", "group": "pi"}], {"pi": "pi", "x-s0": "pi"})


def test_an_sb3_zip_is_evaluated_in_one_batch_as_its_single_env_predictions(tmp_path):
    """The zip's policy acts on the whole batch; env i gets what SB3's own model predicts for its observations."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    from ehss_gym.benchmark.submissions import export_sb3_model

    suite = tiny_suite(n=3, t1=0.2)
    model = PPO("MlpPolicy", gym.make("ehss_gym/EHSS-v0"), policy_kwargs={"net_arch": [16]}, seed=0, device="cpu")
    path = export_sb3_model(model, tmp_path / "ppo.zip")
    result = evaluate(suite, str(path), out=tmp_path / "out", progress=False)
    assert result["policy_key"].startswith("ppo-") and len(result["episodes"]) == 3
    env = gym.make("ehss_gym/EHSS-v0", sensors=suite.env_kwargs["sensors"], duration=0.2)
    obs, _ = env.reset(options={"scenario": suite.entries[1]["scenario"]})
    actions = []
    for _ in range(200):
        action, _ = model.predict(obs, deterministic=True)
        actions.append(float(np.clip(action[0], -1, 1)))
        obs, *_ = env.step(action)
    # the same episode through the single env under SB3's own predict gives the same command statistics
    assert result["episodes"][1]["u_rms"] == pytest.approx(float(np.sqrt(np.mean(np.square(actions[99:])))),
                                                            rel=1e-5)


def test_a_model_file_s_episodes_of_another_forward_pass_are_recomputed(tmp_path, monkeypatch):
    """Result files of a zip record how its actions were computed; those of the float32 torch forward pass that
    came before (no "network_forward") are not reused, while classical policies' files carry no such entry."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    from ehss_gym.benchmark.network import FORWARD
    from ehss_gym.benchmark.submissions import export_sb3_model

    suite = tiny_suite(n=3, t1=0.2)
    model = PPO("MlpPolicy", gym.make("ehss_gym/EHSS-v0"), policy_kwargs={"net_arch": [16]}, seed=0, device="cpu")
    path = str(export_sb3_model(model, tmp_path / "ppo.zip"))
    first = evaluate(suite, path, out=tmp_path / "out", progress=False)
    assert first["network_forward"] == FORWARD
    ran = []

    def counting(suite_, policy, indices, progress=None):
        ran.append((policy, list(indices)))
        return run_episodes(suite_, policy, indices, progress)

    monkeypatch.setattr(backends, "run_episodes", counting)
    evaluate(suite, path, out=tmp_path / "out", progress=False)
    assert ran == []
    file = tmp_path / "out" / suite.name / f"{first['policy_key']}.json"
    earlier = json.loads(file.read_text())
    del earlier["network_forward"]
    earlier["episodes"][0]["mu_mm"] = 123.0
    file.write_text(json.dumps(earlier))
    again = evaluate(suite, path, out=tmp_path / "out", progress=False)
    assert ran == [(path, [0, 1, 2])]
    assert _deterministic(again["episodes"]) == _deterministic(first["episodes"])
    assert "network_forward" not in json.loads((tmp_path / "out" / suite.name / "pi.json").read_text())


_WORKERS_AFTER_TORCH = """
import json, sys
import torch
from ehss_gym.benchmark import backends
from ehss_gym.benchmark.suite import load_suite
torch.set_num_threads(2)
torch.ones(256, 256) @ torch.ones(256, 256)  # torch's thread pool runs, as after the evaluator loaded the zip
suite, path = load_suite(sys.argv[1]), sys.argv[2]
parts = backends.run_chunks(suite, path, backends.split([0, 1, 2], 2, None), workers=2)
print(json.dumps({ep["index"]: ep["mu_mm"] for part in parts for ep in part}))
"""


def test_local_workers_run_an_sb3_policy_after_the_parent_used_torch(tmp_path):
    """Workers forked from the evaluating process hung forever on an SB3 zip once the process had used torch
    (`evaluate` loads every policy before running it); they now start from a fork server. Run in a subprocess
    with a timeout, so that a hang fails the test instead of stalling the suite."""
    import os
    import signal
    import subprocess
    import sys

    import gymnasium as gym
    from stable_baselines3 import PPO

    from ehss_gym.benchmark.submissions import export_sb3_model

    suite = tiny_suite(n=3, t1=0.2)
    suite_path = tmp_path / "tiny.json"
    suite_path.write_text(suite_text(suite.to_dict()))
    model = PPO("MlpPolicy", gym.make("ehss_gym/EHSS-v0"), policy_kwargs={"net_arch": [16]}, seed=0, device="cpu")
    path = str(export_sb3_model(model, tmp_path / "ppo.zip"))
    # a session of its own, so that a hang's workers go with it
    run = subprocess.Popen([sys.executable, "-c", _WORKERS_AFTER_TORCH, str(suite_path), path], text=True,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        out, err = run.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(run.pid, signal.SIGKILL)
        run.communicate()
        pytest.fail("2 local workers did not finish an SB3 zip's 3 short episodes within 120 s")
    assert run.returncode == 0, err[-2000:]
    split = {int(i): mu for i, mu in json.loads(out.strip().splitlines()[-1]).items()}
    one = run_episodes(suite, path, range(3))
    assert sorted(split) == [0, 1, 2]
    for ep in one:
        assert split[ep["index"]] == ep["mu_mm"]  # to the bit: the network's action does not depend on the batch


def test_a_network_policy_split_gives_the_per_episode_results_of_one_batch(tmp_path):
    """torch's float32 products rounded differently for different batch sizes (mean |e| of a split run moved by
    up to 2e-6 relative over 32 scenarios of `wide`); a loaded zip's float64 forward pass sums in one order
    whatever the batch, so a split run is bit-identical to one batch, as for the baselines."""
    import gymnasium as gym
    from stable_baselines3 import SAC

    from ehss_gym.benchmark.submissions import export_sb3_model

    suite = tiny_suite(n=6, t1=0.5)
    model = SAC("MlpPolicy", gym.make("ehss_gym/EHSS-v0"), policy_kwargs={"net_arch": [64, 64]}, seed=0,
                device="cpu")
    path = str(export_sb3_model(model, tmp_path / "sac.zip"))
    one = run_episodes(suite, path, range(6))
    split = [ep for part in backends.run_chunks(suite, path, backends.split(list(range(6)), 1, 4)) for ep in part]
    assert _deterministic(sorted(split, key=lambda ep: ep["index"])) == _deterministic(one)


def test_network_policies_are_scored_on_one_torch_thread_and_the_count_restored():
    torch = pytest.importorskip("torch")
    from ehss_gym.benchmark.runner import one_torch_thread

    torch.set_num_threads(2)
    with one_torch_thread():
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == 2


def test_drive_records_each_episode_up_to_its_end_and_nothing_after():
    """Envs that end at different steps (one failing first, two at their end times): each records its samples up to its
    last and NaN after it, while the others go on being recorded."""
    from ehss_gym.benchmark.runner import drive
    from ehss_gym.vector_env import EHSSVectorEnv

    class OneFullOpen:  # env 0 runs into the stroke end, the others get a zero command
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.array([[1.0], [0.0], [0.0]], dtype=np.float32), state

    suite = tiny_suite(n=3, t1=1.0)
    env = EHSSVectorEnv(num_envs=3, **suite.env_kwargs)
    t_end = np.array([1.0, 0.2, 0.4])
    tr = drive(env, OneFullOpen(), t_end, "one-full-open",
               options={"scenario": [e["scenario"] for e in suite.entries]})
    assert tr.failure.tolist() == ["stroke_end", "", ""] and 0 < tr.length[0] < 200
    assert tr.length[1:].tolist() == [200, 400] and tr.steps_run == 400
    assert np.isnan(tr.action[0]).all() and np.isfinite(tr.error[0]).all()
    for j, command in enumerate((1.0, 0.0, 0.0)):
        last = tr.length[j]
        assert np.isfinite(tr.error[:last + 1, j]).all() and np.isnan(tr.error[last + 1:, j]).all()
        assert (tr.action[1:last + 1, j] == command).all() and np.isnan(tr.action[last + 1:, j]).all()
