"""Policies named by a string: registered baselines, `module:factory` entry points, and SB3 `.zip` files loaded
without unpickling anything.

`load_policy(spec, env)` returns an object with SB3's `predict(obs, state=None, episode_start=None,
deterministic=True)` for a single env or a native vector env (observations (n_obs,) or (N, n_obs), actions (1,)
or (N, 1)). `spec` is one of:

- a registered baseline name (`baselines.list_policies()`), a tuned rival's (`baselines.list_rivals()`) or a
  compensated reference's (`baselines.list_references()`), built with `baselines.make_policy(name, env)`;
- `"package.module:factory"`: the module is imported and `factory(env)` is called. This runs the submitter's
  code with the evaluator's rights, by design: use it only for code you trust;
- a path to an SB3 `.zip` (see below). Nothing in the zip is executed or unpickled.

## What an SB3 zip may contain

SB3's `model.save` writes `data` (JSON; objects it cannot express in JSON are cloudpickled into entries with
a ":serialized:" key), `policy.pth` (the policy's state dict), optimizer state dicts (`*optimizer.pth`),
`pytorch_variables.pth`, `_stable_baselines3_version` and `system_info.txt`. This loader reads only:

- `data`, as JSON. Entries with ":serialized:" are never decoded; only the plain JSON fields SB3 writes next to
  them are used: `policy_class.__module__` names the algorithm, `observation_space`/`action_space` give the
  Box `_shape`, `dtype`, `low`, `high`, and `policy_kwargs` the activation and the actor options.
- `policy.pth`, with `torch.load(weights_only=True)`: tensors only, no arbitrary objects.
- `ehss_gym.json`, the optional metadata member below.

The optimizer states and `pytorch_variables.pth` are training state: they are never opened. Any other member,
a duplicated member name, an algorithm outside `ALGORITHMS` (SAC, TD3, PPO; TQC when sb3-contrib is
installed), a policy option outside `_POLICY_KWARGS`, a non-Box space, spaces that differ from the env's, or
weights whose keys or shapes do not fit the rebuilt policy raise `SubmissionError` with a one-line message.
The network architecture comes from the weight shapes in `policy.pth`, not from the declared `net_arch`.

## `ehss_gym.json` (optional, JSON object)

| key               | type            | meaning                                                                   |
|-------------------|-----------------|---------------------------------------------------------------------------|
| format            | int, required   | 1                                                                         |
| algo              | str             | "SAC", "TD3", "PPO" or "TQC"; must agree with `policy_class.__module__`   |
| obs_normalization | object          | `mean`, `var` (lists of n_obs numbers), `clip_obs`, `epsilon` (numbers):  |
|                   |                 | the network sees clip((obs - mean) / sqrt(var + epsilon), +-clip_obs) as  |
|                   |                 | float32, what SB3's `VecNormalize.normalize_obs` computes                 |
| wrapper           | str             | a key of `WRAPPERS`: the network acts on that wrapper's observations      |
| wrapper_kwargs    | object          | JSON options for the wrapper                                              |
| env_id            | str             | the training env id (informational)                                       |
| description       | str             | free text (informational)                                                 |
| info              | object          | free JSON provenance, e.g. the training command (informational)           |

With `wrapper`, the network's spaces are those declared in `data` and the env's spaces are not compared with
them: `WRAPPERS[wrapper]` (imported lazily) is called as `factory(net, env, metadata)` with the rebuilt
network `net` (a `SubmittedPolicy`), the evaluator's env and the parsed metadata, and returns the policy that
acts on the env; it checks `net.observation_space` and `net.action_space` against its own observations.

`export_sb3_model(model, path, metadata)` writes SB3's own zip plus `ehss_gym.json` (validated first), so a
committed agent is in a format this loader accepts; `normalization_metadata(vec_normalize)` gives the
`obs_normalization` entry of a `VecNormalize`.
"""

from __future__ import annotations

import importlib
import io
import json
import math
import os
import re
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..extras import require
from ..io import write_atomic
from .network import Network, NetworkError

#: policy_class.__module__ written by SB3 -> algorithm name (A2C and PPO share ActorCriticPolicy)
_MODULES = {"stable_baselines3.sac.policies": "SAC", "stable_baselines3.td3.policies": "TD3",
            "stable_baselines3.common.policies": "PPO", "sb3_contrib.tqc.policies": "TQC"}

#: algorithm -> (module, policy class) rebuilt for inference
ALGORITHMS = {"SAC": ("stable_baselines3.sac.policies", "SACPolicy"),
              "TD3": ("stable_baselines3.td3.policies", "TD3Policy"),
              "PPO": ("stable_baselines3.common.policies", "ActorCriticPolicy"),
              "TQC": ("sb3_contrib.tqc.policies", "TQCPolicy")}

#: wrapper name -> "module:factory" of an ehss-gym policy wrapper (see the module docstring)
WRAPPERS = {"residual": "agents.tasks.residual:policy_from_submission",
            "gains": "agents.tasks.gain_schedule:policy_from_submission"}

#: policy_kwargs accepted from `data`: passed to the policy class (plain JSON scalars only) ...
_POLICY_KWARGS = {"use_sde", "log_std_init", "use_expln", "clip_mean", "squash_output", "full_std",
                  "share_features_extractor", "ortho_init", "normalize_images"}
#: ... or read elsewhere (activation, architecture from the weights) or training-only (optimizer)
_IGNORED_KWARGS = {"net_arch", "n_critics", "n_quantiles", "activation_fn", "optimizer_class", "optimizer_kwargs",
                   "features_extractor_class", "features_extractor_kwargs"}
_FLATTEN = "<class 'stable_baselines3.common.torch_layers.FlattenExtractor'>"
_ACTIVATIONS = ("ReLU", "Tanh", "ELU", "LeakyReLU", "GELU", "SiLU", "Sigmoid", "Softplus", "Mish")
_DEFAULT_ACTIVATION = {"SAC": "ReLU", "TD3": "ReLU", "PPO": "Tanh", "TQC": "ReLU"}

#: members read, and SB3 members that are never opened
_READ = {"data", "policy.pth", "ehss_gym.json"}
_SKIPPED = re.compile(r"^(pytorch_variables\.pth|_stable_baselines3_version|system_info\.txt"
                      r"|[A-Za-z_.]*optimizer\.pth)$")
_MAX_BYTES = {"data": 16 << 20, "policy.pth": 256 << 20, "ehss_gym.json": 1 << 20}

METADATA_MEMBER = "ehss_gym.json"
METADATA_FORMAT = 1
_METADATA_KEYS = {"format", "algo", "obs_normalization", "wrapper", "wrapper_kwargs", "env_id", "description",
                  "info"}
_NORM_KEYS = {"mean", "var", "clip_obs", "epsilon"}


class SubmissionError(ValueError):
    """A policy spec that cannot be loaded safely: unknown name, bad entry point, or a refused zip."""


class SubmittedPolicy:
    """An SB3 policy rebuilt from a zip's weights, behind the observation normalisation its metadata declares.

    With `network` (what `load_sb3_zip` passes), `predict` computes the deterministic action with it: float64 in
    one fixed order (`ehss_gym.benchmark.network`), the same on every CPU and for every batch size. Without it,
    `predict` is the SB3 policy's own (torch, float32): what a model still training is scored with.

    Attributes: `algo` (str), `policy` (the SB3 policy module, eval mode, CPU), `network` (a
    `network.Network` or None), `observation_space`, `action_space` (the network's), `metadata` (parsed
    `ehss_gym.json`, {} if absent).
    """

    def __init__(self, algo: str, policy: Any, metadata: dict[str, Any], network: Network | None = None) -> None:
        self.algo = algo
        self.policy = policy
        self.network = network
        self.metadata = metadata
        self.observation_space = policy.observation_space
        self.action_space = policy.action_space
        norm = metadata.get("obs_normalization")
        # sqrt(var + epsilon) once: the same numbers VecNormalize computes on every call
        self._norm = None if norm is None else (
            np.array(norm["mean"], dtype=np.float64),
            np.sqrt(np.array(norm["var"], dtype=np.float64) + float(norm["epsilon"])), float(norm["clip_obs"]))

    def normalize(self, observation: np.ndarray) -> np.ndarray:
        """The network input for `observation`: as VecNormalize (float32), or unchanged without statistics."""
        if self._norm is None:
            return observation
        mean, std, clip = self._norm
        return np.clip((observation - mean) / std, -clip, clip).astype(np.float32)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """As SB3's `predict`: actions of shape (1,) for one observation, (N, 1) for a batch of N, of the action
        space's dtype. With `network`, only deterministic actions exist: `deterministic=False` is refused."""
        x = self.normalize(np.asarray(observation))
        if self.network is None:
            return self.policy.predict(x, state, episode_start, deterministic)
        if not deterministic:
            raise ValueError("a loaded network policy acts deterministically only; got deterministic=False")
        single = x.ndim == 1
        actions = self.network(x.reshape(1, -1) if single else x).astype(self.action_space.dtype)
        return (actions[0] if single else actions), None


def load_policy(spec: str, env: Any, algo: str | None = None) -> Any:
    """The policy named by `spec` for `env` (a single env, a native vector env, or a wrapper of either).

    Args:
        spec: a baseline or tuned rival name, `"module:factory"` (runs that code: trusted submissions only), or a
            `.zip` path.
        env: the env the policy will act on; its single observation and action spaces are checked.
        algo: for a zip whose `data` lacks `policy_class.__module__`, the algorithm ("SAC", "TD3", "PPO", "TQC").

    Raises:
        SubmissionError: unknown name, entry point that cannot be imported or gives no `predict`, or a zip
            refused (see the module docstring).
    """
    from baselines import list_controllers, list_policies, list_references, list_rivals, make_policy

    if not isinstance(spec, str) or not spec:
        raise SubmissionError(f"policy spec must be a non-empty string, got {spec!r}")
    if spec in list_controllers():
        return make_policy(spec, env)
    if spec.endswith(".zip") or os.path.isfile(spec):
        return load_sb3_zip(spec, env, algo=algo)
    if re.fullmatch(r"[A-Za-z_][\w.]*:[A-Za-z_]\w*", spec):
        return _load_entry_point(spec, env)
    raise SubmissionError(f"unknown policy {spec!r}: expected a baseline name {list_policies()}, a tuned rival "
                          f"{list_rivals()}, a compensated reference {list_references()}, a 'module:factory' entry "
                          "point, or a path to an SB3 .zip")


def _load_entry_point(spec: str, env: Any) -> Any:
    # `ehss-gym` as a console script has its own folder, not the working directory, on sys.path; a submitter's
    # module usually sits in the working directory (appended: it never shadows an installed package)
    if os.getcwd() not in sys.path:
        sys.path.append(os.getcwd())
    factory = _import_callable(spec, f"entry point {spec!r}")
    try:
        policy = factory(env)
    except Exception as exc:  # the submitter's code: any failure is a broken submission, reported on one line
        raise SubmissionError(f"entry point {spec!r} raised {type(exc).__name__}: {exc}") from exc
    if not callable(getattr(policy, "predict", None)):
        raise SubmissionError(f"entry point {spec!r} returned {type(policy).__name__}, which has no predict()")
    return policy


def _import_callable(target: str, label: str) -> Any:
    """The callable named by "module:name"; import errors become a `SubmissionError` starting with `label`."""
    module_name, name = target.split(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise SubmissionError(f"{label}: cannot import module {module_name!r} ({exc})") from exc
    factory = getattr(module, name, None)
    if not callable(factory):
        raise SubmissionError(f"{label}: module {module_name!r} has no callable {name!r}")
    return factory


def load_sb3_zip(path: str | os.PathLike, env: Any, algo: str | None = None) -> Any:
    """The policy saved by SB3 (or `export_sb3_model`) at `path`, rebuilt without unpickling; see `load_policy`."""
    require("stable_baselines3", "rl", "loading an SB3 zip")
    path = Path(path)
    members = _read_members(path)
    where = f"{path}:"
    data = _parse_json(members["data"], f"{where} data")
    metadata = parse_metadata(_parse_json(members[METADATA_MEMBER], f"{where} {METADATA_MEMBER}")
                              if METADATA_MEMBER in members else {}, where)
    algo = _algorithm(data, metadata, algo, where)
    obs_space = _declared_box(data, "observation_space", where)
    act_space = _declared_box(data, "action_space", where)
    wrapper = metadata.get("wrapper")
    if wrapper is None:
        _check_space(obs_space, _single_space(env, "observation_space"), "observation", where)
        _check_space(act_space, _single_space(env, "action_space"), "action", where)
    norm = metadata.get("obs_normalization")
    if norm is not None and len(norm["mean"]) != obs_space.shape[0]:
        raise SubmissionError(f"{where} obs_normalization has {len(norm['mean'])} entries, the network's "
                              f"observation has {obs_space.shape[0]}")
    state = _load_state_dict(members["policy.pth"], where)
    policy = _build_policy(algo, data, state, obs_space, act_space, where)
    try:
        network = Network.from_sb3(algo, policy)
    except NetworkError as exc:
        raise SubmissionError(f"{where} {exc}") from exc
    net = SubmittedPolicy(algo, policy, metadata, network=network)
    if wrapper is None:
        return net
    factory = _import_callable(WRAPPERS[wrapper], f"{where} wrapper {wrapper!r} ({WRAPPERS[wrapper]})")
    return factory(net, env, metadata)


def _read_members(path: Path) -> dict[str, bytes]:
    if not path.is_file():
        raise SubmissionError(f"{path}: no such file")
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
            names = [i.filename for i in infos]
            if len(set(names)) != len(names):
                raise SubmissionError(f"{path}: duplicated member names in the zip")
            unknown = [n for n in names if n not in _READ and not _SKIPPED.match(n)]
            if unknown:
                raise SubmissionError(f"{path}: unexpected zip member(s) {unknown}; an SB3 zip holds data, "
                                      f"policy.pth, optimizer states, pytorch_variables.pth, {METADATA_MEMBER}")
            for needed in ("data", "policy.pth"):
                if needed not in names:
                    raise SubmissionError(f"{path}: the zip has no {needed!r} member (not an SB3 model zip)")
            members = {}
            for info in infos:
                if info.filename in _READ:
                    if info.file_size > _MAX_BYTES[info.filename]:
                        raise SubmissionError(f"{path}: member {info.filename} is {info.file_size} bytes, more "
                                              f"than the {_MAX_BYTES[info.filename]} accepted")
                    members[info.filename] = archive.read(info)
            return members
    except zipfile.BadZipFile as exc:
        raise SubmissionError(f"{path}: not a zip file ({exc})") from exc


def _parse_json(raw: bytes, label: str) -> dict[str, Any]:
    try:
        obj = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SubmissionError(f"{label} is not valid JSON: {exc}") from exc
    if not isinstance(obj, dict):
        raise SubmissionError(f"{label} must be a JSON object, got {type(obj).__name__}")
    return obj


def parse_metadata(meta: dict[str, Any], where: str = "metadata:") -> dict[str, Any]:
    """`meta` checked against the `ehss_gym.json` format (module docstring); raises `SubmissionError`."""
    if not meta:
        return {}
    unknown = set(meta) - _METADATA_KEYS
    if unknown:
        raise SubmissionError(f"{where} unknown {METADATA_MEMBER} key(s) {sorted(unknown)}; "
                              f"valid: {sorted(_METADATA_KEYS)}")
    if meta.get("format") != METADATA_FORMAT:
        raise SubmissionError(f"{where} {METADATA_MEMBER} 'format' must be {METADATA_FORMAT}, "
                              f"got {meta.get('format')!r}")
    if "algo" in meta and meta["algo"] not in ALGORITHMS:
        raise SubmissionError(f"{where} algo must be one of {list(ALGORITHMS)}, got {meta['algo']!r}")
    if "wrapper" in meta and meta["wrapper"] not in WRAPPERS:
        raise SubmissionError(f"{where} wrapper must be one of {list(WRAPPERS)}, got {meta['wrapper']!r}")
    for key in ("wrapper_kwargs", "info"):
        if key in meta and not isinstance(meta[key], dict):
            raise SubmissionError(f"{where} {key} must be a JSON object, got {meta[key]!r}")
    for key in ("env_id", "description"):
        if key in meta and not isinstance(meta[key], str):
            raise SubmissionError(f"{where} {key} must be a string, got {meta[key]!r}")
    if "obs_normalization" in meta:
        _check_normalization(meta["obs_normalization"], where)
    return meta


def _check_normalization(norm: Any, where: str) -> None:
    if not isinstance(norm, dict) or set(norm) != _NORM_KEYS:
        keys = sorted(norm) if isinstance(norm, dict) else norm
        raise SubmissionError(f"{where} obs_normalization must have exactly the keys {sorted(_NORM_KEYS)}, "
                              f"got {keys!r}")
    for key in ("mean", "var"):
        values = norm[key]
        if not (isinstance(values, list) and values and all(_is_number(v) for v in values)):
            raise SubmissionError(f"{where} obs_normalization.{key} must be a list of finite numbers")
    if len(norm["mean"]) != len(norm["var"]):
        raise SubmissionError(f"{where} obs_normalization mean and var differ in length "
                              f"({len(norm['mean'])} vs {len(norm['var'])})")
    if min(norm["var"]) < 0:
        raise SubmissionError(f"{where} obs_normalization.var must be >= 0")
    for key in ("clip_obs", "epsilon"):
        if not (_is_number(norm[key]) and norm[key] > 0):
            raise SubmissionError(f"{where} obs_normalization.{key} must be a finite number > 0, got {norm[key]!r}")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _algorithm(data: dict[str, Any], metadata: dict[str, Any], algo: str | None, where: str) -> str:
    entry = data.get("policy_class")
    module = entry.get("__module__") if isinstance(entry, dict) else None
    declared = _MODULES.get(module) if isinstance(module, str) else None
    if isinstance(module, str) and declared is None:
        raise SubmissionError(f"{where} policy class from module {module!r} is not allowed; "
                              f"allowed: {sorted(_MODULES)}")
    for source, name in (("metadata algo", metadata.get("algo")), ("algo argument", algo)):
        if name is None:
            continue
        if name not in ALGORITHMS:
            raise SubmissionError(f"{where} {source} must be one of {list(ALGORITHMS)}, got {name!r}")
        if declared is not None and name != declared:
            raise SubmissionError(f"{where} {source} {name!r} contradicts policy_class module {module!r}")
        declared = name
    if declared is None:
        raise SubmissionError(f"{where} the algorithm is not declared (no policy_class.__module__ in data, "
                              "no algo in the metadata or the call)")
    module_name, _ = ALGORITHMS[declared]
    try:
        importlib.import_module(module_name.split(".")[0])
    except ImportError as exc:
        raise SubmissionError(f"{where} {declared} needs the package {module_name.split('.')[0]} "
                              "(pip install sb3-contrib)") from exc
    return declared


def _declared_box(data: dict[str, Any], key: str, where: str) -> Any:
    """The Box described by the plain JSON fields SB3 writes next to the pickled space."""
    from gymnasium import spaces

    entry = data.get(key)
    if not isinstance(entry, dict) or entry.get(":type:") != "<class 'gymnasium.spaces.box.Box'>":
        kind = entry.get(":type:") if isinstance(entry, dict) else entry
        raise SubmissionError(f"{where} {key} must be a gymnasium Box described in data, got {kind!r}")
    shape, dtype = entry.get("_shape"), entry.get("dtype")
    if not (isinstance(shape, list) and len(shape) == 1 and isinstance(shape[0], int) and shape[0] > 0):
        raise SubmissionError(f"{where} {key} must declare a flat _shape [n], got {shape!r}")
    if dtype not in ("float32", "float64"):
        raise SubmissionError(f"{where} {key} dtype must be float32 or float64, got {dtype!r}")
    bounds = [_parse_array(entry.get(b), shape[0], f"{where} {key}.{b}").astype(dtype) for b in ("low", "high")]
    return spaces.Box(bounds[0], bounds[1], shape=tuple(shape), dtype=np.dtype(dtype))


def _parse_array(text: Any, n: int, label: str) -> np.ndarray:
    """A numpy repr of a flat array ("[-1. 0.5 inf]") as floats; anything else raises `SubmissionError`."""
    if not isinstance(text, str) or not re.fullmatch(r"\s*\[[-+0-9.eEinf\s]*\]\s*", text):
        raise SubmissionError(f"{label} must be a numeric array, got {text!r}")
    try:
        values = np.array([float(v) for v in text.strip()[1:-1].split()], dtype=np.float64)
    except ValueError as exc:
        raise SubmissionError(f"{label} must be a numeric array, got {text!r}") from exc
    if values.shape != (n,):
        raise SubmissionError(f"{label} has {values.size} entries, expected {n}")
    return values


def _single_space(env: Any, name: str) -> Any:
    single = getattr(env, f"single_{name}", None)
    return single if single is not None else getattr(env, name)


def _check_space(declared: Any, actual: Any, label: str, where: str) -> None:
    kind = (getattr(actual, "shape", None), getattr(actual, "dtype", None))
    if kind != (declared.shape, declared.dtype):
        raise SubmissionError(f"{where} the model's {label} space has shape {declared.shape} {declared.dtype}, "
                              f"the env's {kind[0]} {kind[1]}")
    low, high = (np.asarray(b, dtype=declared.dtype) for b in (actual.low, actual.high))
    if not (np.array_equal(low, declared.low) and np.array_equal(high, declared.high)):
        raise SubmissionError(f"{where} the model's {label} space bounds {declared.low.tolist()}, "
                              f"{declared.high.tolist()} differ from the env's {low.tolist()}, {high.tolist()}")


def _check_unpacked_size(raw: bytes, where: str) -> None:
    """torch's format is itself a zip whose records may be deflated (a 40 MB tensor packs into 40 kB): bound what
    torch.load would unpack, as the outer members are bounded."""
    try:
        with zipfile.ZipFile(io.BytesIO(raw)) as inner:
            total = sum(info.file_size for info in inner.infolist())
    except zipfile.BadZipFile:
        return  # not a zip (torch's legacy format, or garbage): torch.load reads it as it is or refuses it
    if total > _MAX_BYTES["policy.pth"]:
        raise SubmissionError(f"{where} policy.pth unpacks to {total} bytes, more than the "
                              f"{_MAX_BYTES['policy.pth']} accepted")


def _load_state_dict(raw: bytes, where: str) -> dict[str, Any]:
    import torch

    _check_unpacked_size(raw, where)
    try:
        state = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # weights_only refusals come as UnpicklingError, corrupt files as RuntimeError
        lines = [line for line in str(exc).splitlines() if line.strip()] or [type(exc).__name__]
        # torch's refusal opens with advice to retry unsafely; the line naming the refused global says why
        reason = next((line for line in lines if "unsupported" in line.lower()), lines[0])
        raise SubmissionError(f"{where} policy.pth refused by torch.load(weights_only=True): {reason}") from exc
    if not (isinstance(state, dict) and all(isinstance(k, str) and isinstance(v, torch.Tensor)
                                            for k, v in state.items())):
        raise SubmissionError(f"{where} policy.pth must hold a state dict of named tensors")
    return state


def _widths(state: dict[str, Any], prefix: str) -> list[int]:
    """Output widths of the Linear layers `prefix.<i>.weight` in layer order ([] when there are none)."""
    pattern = re.compile(rf"^{re.escape(prefix)}\.(\d+)\.weight$")
    layers = sorted((int(m.group(1)), state[k]) for k in state if (m := pattern.match(k)))
    return [int(w.shape[0]) for _, w in layers]


def _count(state: dict[str, Any], prefix: str) -> int:
    return len({m.group(1) for k in state if (m := re.match(rf"^{re.escape(prefix)}(\d+)\.", k))})


def _architecture(algo: str, state: dict[str, Any]) -> dict[str, Any]:
    """net_arch (and critic counts) implied by the weight shapes; a misfit surfaces in the strict load.
    SAC and TQC share the actor `actor.latent_pi.*` and critics `critic.qf<i>.*`."""
    if algo == "PPO":
        return {"net_arch": {"pi": _widths(state, "mlp_extractor.policy_net"),
                             "vf": _widths(state, "mlp_extractor.value_net")}}
    if algo == "TD3":
        return {"net_arch": {"pi": _widths(state, "actor.mu")[:-1], "qf": _widths(state, "critic.qf0")[:-1]},
                "n_critics": _count(state, "critic.qf")}
    critic = _widths(state, "critic.qf0")
    arch = {"net_arch": {"pi": _widths(state, "actor.latent_pi"), "qf": critic[:-1]},
            "n_critics": _count(state, "critic.qf")}
    if algo == "TQC" and critic:
        arch["n_quantiles"] = critic[-1]  # TQC's critics output one value per quantile
    return arch


def _policy_kwargs(algo: str, data: dict[str, Any], where: str) -> dict[str, Any]:
    import torch

    raw = data.get("policy_kwargs") or {}
    if not isinstance(raw, dict):
        raise SubmissionError(f"{where} policy_kwargs must be a JSON object, got {raw!r}")
    raw = {k: v for k, v in raw.items() if k not in (":type:", ":serialized:")}
    unknown = set(raw) - _POLICY_KWARGS - _IGNORED_KWARGS
    if unknown:
        raise SubmissionError(f"{where} policy_kwargs {sorted(unknown)} are not supported; "
                              f"supported: {sorted(_POLICY_KWARGS | _IGNORED_KWARGS)}")
    extractor = raw.get("features_extractor_class", _FLATTEN)
    if extractor != _FLATTEN or raw.get("features_extractor_kwargs"):
        raise SubmissionError(f"{where} only the default FlattenExtractor is supported, got "
                              f"{raw.get('features_extractor_class')!r}")
    kwargs = {}
    for key in _POLICY_KWARGS & set(raw):
        if not isinstance(raw[key], (bool, int, float)):
            raise SubmissionError(f"{where} policy_kwargs.{key} must be a JSON number or bool, got {raw[key]!r}")
        kwargs[key] = raw[key]
    if algo == "PPO" and "use_sde" not in kwargs:
        kwargs["use_sde"] = bool(data.get("use_sde", False))
    names = {f"<class 'torch.nn.modules.activation.{a}'>": a for a in _ACTIVATIONS}
    activation = raw.get("activation_fn")
    if activation is not None and activation not in names:
        raise SubmissionError(f"{where} activation_fn {activation!r} is not one of {list(_ACTIVATIONS)}")
    kwargs["activation_fn"] = getattr(torch.nn, names[activation] if activation else _DEFAULT_ACTIVATION[algo])
    return kwargs


def _build_policy(algo: str, data: dict[str, Any], state: dict[str, Any], obs_space: Any, act_space: Any,
                  where: str) -> Any:
    module_name, class_name = ALGORITHMS[algo]
    policy_class = getattr(importlib.import_module(module_name), class_name)
    kwargs = _policy_kwargs(algo, data, where) | _architecture(algo, state)
    try:
        policy = policy_class(obs_space, act_space, lambda _: 0.0, **kwargs)
        policy.load_state_dict(state, strict=True)
    except (RuntimeError, ValueError, TypeError, KeyError) as exc:
        first = str(exc).strip().splitlines()[0]
        raise SubmissionError(f"{where} the weights do not fit a {algo} policy: {first}") from exc
    policy.set_training_mode(False)
    return policy


def normalization_metadata(vec_normalize: Any) -> dict[str, Any]:
    """The `obs_normalization` entry of `ehss_gym.json` for an SB3 `VecNormalize` (its observation statistics)."""
    if not getattr(vec_normalize, "norm_obs", False):
        raise ValueError("this VecNormalize does not normalise observations (norm_obs=False)")
    rms = vec_normalize.obs_rms
    return {"mean": [float(v) for v in np.asarray(rms.mean).reshape(-1)],
            "var": [float(v) for v in np.asarray(rms.var).reshape(-1)],
            "clip_obs": float(vec_normalize.clip_obs), "epsilon": float(vec_normalize.epsilon)}


def model_algorithm(model: Any) -> str:
    """The `ALGORITHMS` name of an SB3 model; a subclass (e.g. agents.sb3.caps.CapsSAC, whose policy is SAC's) is the
    algorithm it extends. Raises ValueError for any other model."""
    algo = next((c.__name__ for c in type(model).__mro__ if c.__name__ in ALGORITHMS), type(model).__name__)
    if algo not in ALGORITHMS:
        raise ValueError(f"model must be one of {list(ALGORITHMS)}, got {algo}")
    return algo


def export_sb3_model(model: Any, path: str | os.PathLike, metadata: dict[str, Any] | None = None) -> Path:
    """Write `model` (an SB3 SAC, TD3, PPO or TQC model) as SB3's zip plus an `ehss_gym.json` member.

    `metadata` follows the `ehss_gym.json` format; "format" and "algo" are filled in when absent. The file is
    written atomically; the zip stays loadable by SB3's own `load` (for trusted resumption of training).
    """
    algo = model_algorithm(model)
    meta = parse_metadata({"format": METADATA_FORMAT, "algo": algo, **(metadata or {})}, "metadata:")
    if meta["algo"] != algo:
        raise ValueError(f"metadata algo {meta['algo']!r} differs from the model's {algo!r}")
    saved = io.BytesIO()
    model.save(saved)
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(saved.getvalue())) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            if info.filename != METADATA_MEMBER:
                dst.writestr(info.filename, src.read(info))
        dst.writestr(METADATA_MEMBER, json.dumps(meta, indent=2) + "\n")
    return write_atomic(path, out.getvalue())
