"""Safe loading of submitted policies: SB3 zips round-trip without unpickling, pickle payloads never run,
misfits are refused with `SubmissionError`, names and entry points resolve or fail clearly."""

from __future__ import annotations

import base64
import io
import json
import os
import pickle
import shlex
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import ehss_gym  # noqa: F401  (registers the env ids)
from ehss_gym.benchmark import submissions
from ehss_gym.benchmark.submissions import SubmissionError, export_sb3_model, load_policy, normalization_metadata

ENV_ID = "ehss_gym/EHSS-Paper-Normal-v0"
OFF_POLICY = {"learning_starts": 16, "batch_size": 16, "buffer_size": 1000}
SETTINGS = {"SAC": OFF_POLICY, "TD3": OFF_POLICY, "PPO": {"n_steps": 32, "batch_size": 16, "n_epochs": 1},
            "TQC": {**OFF_POLICY, "policy_kwargs": {"net_arch": [16, 8], "n_quantiles": 5, "n_critics": 3}}}


def _train(algo: str, env: gym.Env | DummyVecEnv) -> object:
    if algo == "TQC":
        cls = pytest.importorskip("sb3_contrib").TQC
    else:
        cls = {"SAC": SAC, "TD3": TD3, "PPO": PPO}[algo]
    settings = {"policy_kwargs": {"net_arch": [16, 8]}, **SETTINGS[algo]}
    return cls("MlpPolicy", env, seed=0, device="cpu", **settings).learn(64)


@pytest.fixture(scope="module")
def env() -> gym.Env:
    return gym.make(ENV_ID)


@pytest.fixture(scope="module")
def models(env: gym.Env) -> dict[str, object]:
    return {algo: _train(algo, env) for algo in ("SAC", "TD3", "PPO")}


@pytest.fixture(scope="module")
def sac_zip(models: dict[str, object], tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("sac") / "sac.zip"
    models["SAC"].save(path)
    return path


def _observations(env: gym.Env, n: int = 16) -> np.ndarray:
    """Observations on the scale the networks' inputs vary over, so that the actions are not all saturated."""
    rng = np.random.default_rng(1)
    return rng.normal(size=(n,) + env.observation_space.shape).astype(np.float32)


def _agree(actions: np.ndarray, sb3_actions: np.ndarray) -> None:
    """A loaded zip's actions (float64 forward pass) against SB3's own (float32): equal to float32 rounding."""
    assert actions.shape == sb3_actions.shape and actions.dtype == sb3_actions.dtype
    np.testing.assert_allclose(actions, sb3_actions, rtol=0, atol=1e-6)
    assert not np.allclose(actions, 0.0)


def _rewrite(src: Path, dst: Path, replace: dict[str, bytes | None] = (), add: dict[str, bytes] = ()) -> Path:
    """A copy of the zip `src` with members replaced (None: removed) and members added."""
    replace, add = dict(replace), dict(add)
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if info.filename not in replace:
                zout.writestr(info.filename, zin.read(info))
            elif replace[info.filename] is not None:
                zout.writestr(info.filename, replace[info.filename])
        for name, raw in add.items():
            zout.writestr(name, raw)
    return dst


def _data(path: Path) -> dict:
    with zipfile.ZipFile(path) as z:
        return json.loads(z.read("data"))


class _WritesMarker:
    """Unpickling this runs a shell command that creates `marker`: the classic pickle exploit."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple:
        return os.system, (f"touch {shlex.quote(str(self.marker))}",)


@pytest.mark.parametrize("algo", ["SAC", "TD3", "PPO", "TQC"])
def test_exported_model_predicts_as_sb3(algo: str, env: gym.Env, models: dict, tmp_path: Path) -> None:
    model = models[algo] if algo in models else _train(algo, env)  # TQC only with sb3-contrib
    path = export_sb3_model(model, tmp_path / f"{algo}.zip", {"env_id": ENV_ID})
    policy = load_policy(str(path), env)
    obs = _observations(env)
    expected, _ = model.predict(obs, deterministic=True)
    actions, _ = policy.predict(obs)
    assert policy.algo == algo
    assert actions.shape == (len(obs), 1)
    _agree(actions, expected)
    assert np.ptp(actions) > 0  # the comparison covers unsaturated, distinct actions
    single, _ = policy.predict(obs[0])
    assert single.shape == (1,) and np.array_equal(single, actions[0])
    # the plain SB3 zip (no metadata) loads too, and a native vector env is accepted
    model.save(tmp_path / "plain.zip")
    venv = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="vector_entry_point")
    assert np.array_equal(load_policy(str(tmp_path / "plain.zip"), venv).predict(obs[:4])[0], actions[:4])


def test_declared_activation_and_gsde_rebuilt(env: gym.Env, tmp_path: Path) -> None:
    # a class in policy_kwargs makes SB3 pickle the whole dict; its plain JSON copy beside the pickle is read
    model = SAC("MlpPolicy", env, use_sde=True, seed=0, device="cpu", **OFF_POLICY,
                policy_kwargs={"net_arch": [16], "activation_fn": torch.nn.Tanh, "log_std_init": -2.0}).learn(64)
    path = export_sb3_model(model, tmp_path / "gsde.zip")
    assert ":serialized:" in _data(path)["policy_kwargs"]
    obs = _observations(env)
    _agree(load_policy(str(path), env).predict(obs)[0], model.predict(obs, deterministic=True)[0])
    data = _data(path)
    data["policy_kwargs"]["activation_fn"] = "<class 'evil.Activation'>"
    bad = _rewrite(path, tmp_path / "bad.zip", {"data": json.dumps(data).encode()})
    with pytest.raises(SubmissionError, match="activation_fn .* is not one of"):
        load_policy(str(bad), env)


def test_normalization_statistics_applied_as_vecnormalize(tmp_path: Path) -> None:
    venv = VecNormalize(DummyVecEnv([lambda: gym.make(ENV_ID)]), clip_obs=5.0)
    model = _train("SAC", venv)
    path = export_sb3_model(model, tmp_path / "norm.zip", {"obs_normalization": normalization_metadata(venv)})
    policy = load_policy(str(path), gym.make(ENV_ID))
    raw = np.stack([venv.get_original_obs()[0] * s for s in (0.5, 1.0, 2.0, 50.0)]).astype(np.float32)
    expected, _ = model.predict(venv.normalize_obs(raw), deterministic=True)
    _agree(policy.predict(raw)[0], expected)
    assert not np.array_equal(model.predict(raw, deterministic=True)[0], expected)  # statistics matter here


def test_pickle_in_data_never_runs(sac_zip: Path, env: gym.Env, models: dict, tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    payload = base64.b64encode(pickle.dumps(_WritesMarker(marker))).decode()
    data = _data(sac_zip)
    data["policy_class"][":serialized:"] = payload  # plain fields kept: loads, payload ignored
    kept = _rewrite(sac_zip, tmp_path / "kept.zip", {"data": json.dumps(data).encode()})
    obs = _observations(env)
    expected, _ = models["SAC"].predict(obs, deterministic=True)
    _agree(load_policy(str(kept), env).predict(obs)[0], expected)
    data["observation_space"] = {":type:": "<class 'gymnasium.spaces.box.Box'>", ":serialized:": payload}
    opaque = _rewrite(sac_zip, tmp_path / "opaque.zip", {"data": json.dumps(data).encode()})
    with pytest.raises(SubmissionError, match="observation_space must declare a flat _shape"):
        load_policy(str(opaque), env)
    assert not marker.exists()
    with pytest.raises(Exception):  # noqa: B017  (SB3's own loader fails after running the payload)
        SAC.load(kept, device="cpu")
    assert marker.exists(), "the payload is live: SB3's load runs it"


def test_pickle_in_policy_pth_refused(sac_zip: Path, env: gym.Env, tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    buf = io.BytesIO()
    torch.save({"actor.mu.weight": _WritesMarker(marker)}, buf)
    bad = _rewrite(sac_zip, tmp_path / "bad.zip", {"policy.pth": buf.getvalue()})
    # the message names the refused global (torch's first line only advises retrying without weights_only)
    with pytest.raises(SubmissionError, match=r"policy\.pth refused by torch\.load\(weights_only=True\): Trying to "
                                              r"load unsupported GLOBAL posix\.system whose module posix is blocked"):
        load_policy(str(bad), env)
    assert not marker.exists()
    torch.load(io.BytesIO(buf.getvalue()), weights_only=False)
    assert marker.exists(), "the payload is live: an unrestricted torch.load runs it"


def test_training_state_members_never_opened(sac_zip: Path, env: gym.Env, tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    buf = io.BytesIO()
    torch.save({"log_ent_coef": _WritesMarker(marker)}, buf)
    poisoned = _rewrite(sac_zip, tmp_path / "vars.zip", {"pytorch_variables.pth": buf.getvalue(),
                                                          "actor.optimizer.pth": buf.getvalue()})
    load_policy(str(poisoned), env)
    assert not marker.exists()


def test_a_deflated_policy_pth_bomb_refused(sac_zip: Path, env: gym.Env, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """torch's file is a zip that torch.load unpacks whatever its records' compression: 4 MB of zeros deflate to
    4 kB, under the outer member limit, so the unpacked size is bounded too (the limit lowered to 1 MB here)."""
    with zipfile.ZipFile(sac_zip) as z:
        pth = z.read("policy.pth")
    packed = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(pth)) as zin, zipfile.ZipFile(packed, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            zout.writestr(info.filename, zin.read(info))
        zout.writestr(f"{zin.namelist()[0].split('/')[0]}/data/padding", bytes(4 << 20))
    assert len(packed.getvalue()) < len(pth) + (64 << 10)
    bomb = _rewrite(sac_zip, tmp_path / "bomb.zip", {"policy.pth": packed.getvalue()})
    monkeypatch.setitem(submissions._MAX_BYTES, "policy.pth", 1 << 20)
    unpacked = sum(i.file_size for i in zipfile.ZipFile(io.BytesIO(packed.getvalue())).infolist())
    with pytest.raises(SubmissionError, match=rf"policy\.pth unpacks to {unpacked} bytes, more than the 1048576"):
        load_policy(str(bomb), env)
    monkeypatch.setitem(submissions._MAX_BYTES, "policy.pth", 256 << 20)
    load_policy(str(bomb), env)  # torch.load itself unpacks the padding without complaint


@pytest.mark.parametrize("change, message", [
    ({"add": {"evil.pkl": b"x"}}, r"unexpected zip member\(s\) \['evil.pkl'\]"),
    ({"add": {"data": b"{}"}}, "duplicated member names"),
    ({"replace": {"policy.pth": None}}, "has no 'policy.pth' member"),
    ({"replace": {"data": b"\x80not json"}}, "data is not valid JSON"),
])
@pytest.mark.filterwarnings("ignore:Duplicate name")
def test_malformed_zip_refused(change: dict, message: str, sac_zip: Path, env: gym.Env, tmp_path: Path) -> None:
    bad = _rewrite(sac_zip, tmp_path / "bad.zip", **change)
    with pytest.raises(SubmissionError, match=message):
        load_policy(str(bad), env)


def test_other_spaces_refused(sac_zip: Path, tmp_path: Path) -> None:
    shapes = r"observation space has shape \(10,\) float32, the env's \(12,\) float32"
    with pytest.raises(SubmissionError, match=shapes):
        load_policy(str(sac_zip), gym.make(ENV_ID, sensors="full"))
    data = _data(sac_zip)
    data["action_space"]["high"] = "[2.]"
    wide = _rewrite(sac_zip, tmp_path / "wide.zip", {"data": json.dumps(data).encode()})
    bounds = r"action space bounds \[-1.0\], \[2.0\] differ from the env's \[-1.0\], \[1.0\]"
    with pytest.raises(SubmissionError, match=bounds):
        load_policy(str(wide), gym.make(ENV_ID))


def test_weights_that_do_not_fit_refused(sac_zip: Path, env: gym.Env, tmp_path: Path) -> None:
    with zipfile.ZipFile(sac_zip) as z:
        state = torch.load(io.BytesIO(z.read("policy.pth")), weights_only=True)
    for tampered in ({**state, "actor.extra": torch.zeros(1)}, {**state, "actor.mu.weight": torch.zeros(2, 8)}):
        buf = io.BytesIO()
        torch.save(tampered, buf)
        bad = _rewrite(sac_zip, tmp_path / "bad.zip", {"policy.pth": buf.getvalue()})
        with pytest.raises(SubmissionError, match="the weights do not fit a SAC policy"):
            load_policy(str(bad), env)


def test_undeclared_or_disallowed_algorithm_refused(sac_zip: Path, env: gym.Env, tmp_path: Path) -> None:
    data = _data(sac_zip)
    data["policy_class"]["__module__"] = "evil.policies"
    bad = _rewrite(sac_zip, tmp_path / "bad.zip", {"data": json.dumps(data).encode()})
    with pytest.raises(SubmissionError, match="module 'evil.policies' is not allowed"):
        load_policy(str(bad), env)
    del data["policy_class"]["__module__"]
    bare = _rewrite(sac_zip, tmp_path / "bare.zip", {"data": json.dumps(data).encode()})
    with pytest.raises(SubmissionError, match="the algorithm is not declared"):
        load_policy(str(bare), env)
    assert load_policy(str(bare), env, algo="SAC").algo == "SAC"
    with pytest.raises(SubmissionError, match="algo argument 'TD3' contradicts"):
        load_policy(str(sac_zip), env, algo="TD3")
    data = _data(sac_zip)
    data["policy_kwargs"]["features_extractor_class"] = "<class 'evil.Extractor'>"
    custom = _rewrite(sac_zip, tmp_path / "custom.zip", {"data": json.dumps(data).encode()})
    with pytest.raises(SubmissionError, match="only the default FlattenExtractor"):
        load_policy(str(custom), env)


@pytest.mark.parametrize("meta, message", [
    ({"format": 2}, "'format' must be 1"),
    ({"format": 1, "normalise": {}}, r"unknown ehss_gym.json key\(s\) \['normalise'\]"),
    ({"format": 1, "wrapper": "unknown"}, "wrapper must be one of"),
    ({"format": 1, "obs_normalization": {"mean": [0.0] * 10, "var": [1.0] * 10, "clip_obs": 10.0}},
     "must have exactly the keys"),
    ({"format": 1, "obs_normalization": {"mean": [0.0] * 9, "var": [1.0] * 9, "clip_obs": 10.0,
                                         "epsilon": 1e-8}}, "obs_normalization has 9 entries"),
    ({"format": 1, "obs_normalization": {"mean": [0.0] * 10, "var": [-1.0] * 10, "clip_obs": 10.0,
                                         "epsilon": 1e-8}}, "var must be >= 0"),
])
def test_bad_metadata_refused(meta: dict, message: str, sac_zip: Path, env: gym.Env, tmp_path: Path) -> None:
    bad = _rewrite(sac_zip, tmp_path / "bad.zip", add={"ehss_gym.json": json.dumps(meta).encode()})
    with pytest.raises(SubmissionError, match=message):
        load_policy(str(bad), env)


def test_export_refuses_bad_metadata(models: dict, tmp_path: Path) -> None:
    with pytest.raises(SubmissionError, match="unknown ehss_gym.json key"):
        export_sb3_model(models["SAC"], tmp_path / "x.zip", {"normalise": True})
    with pytest.raises(ValueError, match="differs from the model's 'SAC'"):
        export_sb3_model(models["SAC"], tmp_path / "x.zip", {"algo": "TD3"})
    assert not (tmp_path / "x.zip").exists()


def test_wrapper_called_with_net_env_and_metadata(sac_zip: Path, env: gym.Env, tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    meta = {"format": 1, "wrapper": "residual", "wrapper_kwargs": {"base": "eso-arise"}}
    wrapped = _rewrite(sac_zip, tmp_path / "w.zip", add={"ehss_gym.json": json.dumps(meta).encode()})
    monkeypatch.setitem(submissions.WRAPPERS, "residual", "ehss_gym_no_such_module:policy_from_submission")
    with pytest.raises(SubmissionError, match=r"wrapper 'residual' \(ehss_gym_no_such_module:[a-z_]+\): cannot import"):
        load_policy(str(wrapped), env)
    (tmp_path / "my_wrapper.py").write_text("def make(net, env, metadata):\n    return (net, env, metadata)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(submissions.WRAPPERS, "residual", "my_wrapper:make")
    net, got_env, got_meta = load_policy(str(wrapped), gym.make(ENV_ID, sensors="full"))  # spaces: the wrapper's
    assert isinstance(net, submissions.SubmittedPolicy) and net.observation_space.shape == (10,)
    assert got_env.observation_space.shape == (12,) and got_meta == meta


def test_names_and_entry_points(env: gym.Env, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from baselines import EsoArise

    assert isinstance(load_policy("eso-arise", env), EsoArise)
    with pytest.raises(SubmissionError, match=r"unknown policy 'eso_arise': expected a baseline name \["):
        load_policy("eso_arise", env)
    with pytest.raises(SubmissionError, match="no such file"):
        load_policy(str(tmp_path / "missing.zip"), env)
    with pytest.raises(SubmissionError, match="entry point 'no_such_pkg_xyz:make': cannot import module"):
        load_policy("no_such_pkg_xyz:make", env)
    (tmp_path / "my_agent.py").write_text("from baselines import make_policy\n\n"
                                          "def make(env):\n    return make_policy('pi', env)\n\n"
                                          "def broken(env):\n    return 42\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert type(load_policy("my_agent:make", env)).__name__ == "PI"
    with pytest.raises(SubmissionError, match="'my_agent:missing': module 'my_agent' has no callable 'missing'"):
        load_policy("my_agent:missing", env)
    with pytest.raises(SubmissionError, match="returned int, which has no predict"):
        load_policy("my_agent:broken", env)


def test_a_network_the_forward_pass_cannot_compute_is_refused_on_one_line(sac_zip: Path, env: gym.Env,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    from ehss_gym.benchmark.network import NetworkError

    def refuse(algo: str, policy: object) -> None:
        raise NetworkError("module Conv1d is not one of the layers the forward pass computes")

    monkeypatch.setattr(submissions.Network, "from_sb3", staticmethod(refuse))
    with pytest.raises(SubmissionError, match=r"sac\.zip: module Conv1d is not one of"):
        load_policy(str(sac_zip), env)


def test_only_sb3_algorithms_are_exported(tmp_path: Path) -> None:
    from agents.sb3.caps import CapsSAC

    assert submissions.model_algorithm(CapsSAC("MlpPolicy", gym.make(ENV_ID), device="cpu")) == "SAC"
    with pytest.raises(ValueError, match=r"model must be one of \['SAC', 'TD3', 'PPO', 'TQC'\], got object"):
        export_sb3_model(object(), tmp_path / "x.zip")
    assert not (tmp_path / "x.zip").exists()
