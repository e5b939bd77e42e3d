"""`ehss-gym evaluate`: one policy on one suite, written to DIR/<suite>/<policy>.json, resumable.

The result file holds the per-episode metrics (`ehss_gym.benchmark.runner`), the aggregates
(`ehss_gym.benchmark.scoring`, against the references PI and ESO-ARISE run on the same scenarios into the same
folder) and the provenance (suite hash, git commit, package versions, seeds, wall time). It is rewritten
atomically after every finished chunk of scenarios, so an interrupted run resumes from the episodes already
done; episodes are only reused when the file's suite hash and policy key match and, for a model file, its
"network_forward" is the one this version computes actions with (`network.FORWARD`: a file of the float32 torch
forward pass that preceded it is recomputed, not mixed in). A finished result whose
episodes and summary a new call would give unchanged is left as it is, provenance included: it records the
commit and machine its episodes were computed on, not the last call that read them back.
"""

from __future__ import annotations

import hashlib
import os
import platform
import re
import subprocess
import time
from importlib import metadata
from pathlib import Path
from typing import Any

from .. import __version__
from ..extras import require
from ..io import write_json
from .backends import run_chunks, split
from .network import FORWARD
from .suite import Suite, build_suite, content_hash, list_suites, load_suite, suite_from_dict

#: the two policies that anchor the normalised score (`ehss_gym.benchmark.scoring`)
SCORE_REFERENCES = ("pi", "eso-arise")


def default_out() -> Path:
    """Where `evaluate` writes without `out`: the user's cache ($XDG_CACHE_HOME, else ~/.cache) under
    ehss-gym/eval, never the working directory, so that an evaluation run in a checkout leaves it clean."""
    cache = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(cache) / "ehss-gym" / "eval"


def result_folder(out: str | Path | None, suite_name: str) -> Path:
    """The folder of a suite's result files under `out` (None: `default_out()`)."""
    return Path(out if out is not None else default_out()) / suite_name


def check_policies(suite: Suite, policies: list[str]) -> None:
    """Load each policy for a one-env batch of `suite` (nothing runs): a bad spec raises its `SubmissionError`
    (or the rival's missing gains, `ValueError`) before any episode, not after the policies before it ran."""
    from ..vector_env import EHSSVectorEnv
    from .submissions import load_policy

    env = EHSSVectorEnv(num_envs=1, **suite.env_kwargs)
    for spec in dict.fromkeys(policies):
        load_policy(spec, env)
    env.close()


def policy_key(policy: str) -> str:
    """A file-name-safe key of a policy spec; a model file's key (a .zip, or any file `load_policy` reads as
    one) carries the start of its sha256, so that a changed file is never mistaken for results already
    computed."""
    if _is_model_file(policy):
        digest = hashlib.sha256(Path(policy).read_bytes()).hexdigest()[:12]
        key = f"{Path(policy).stem}-{digest}"
    else:
        key = policy.replace(":", ".")
    return re.sub(r"[^A-Za-z0-9_.-]", "_", key)


def resolve_suite(spec: str | Path | Suite, resample: int | None = None) -> Suite:
    """A suite by name or file, or (with `resample`) a fresh draw of the same size from a built-in suite's
    distribution with that seed."""
    if isinstance(spec, Suite):
        suite = spec
    else:
        suite = load_suite(spec)
    if resample is None:
        return suite
    if suite.name not in list_suites():
        raise ValueError(f"--resample draws from a built-in suite's distribution; suite {suite.name!r} is not one "
                         f"of {list_suites()}")
    content = build_suite(suite.name, resample=resample)
    content["name"] = f"{suite.name}-resample{resample}"
    content["sha256"] = content_hash(content)
    return suite_from_dict(content)


def provenance() -> dict[str, Any]:
    """Git commit (and whether the tree had changes outside results/), package and Python versions."""

    def git(*args: str) -> str | None:
        try:
            return subprocess.run(["git", *args], capture_output=True, text=True, check=True,
                                  cwd=Path(__file__).parent).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            return None

    versions = {"ehss-gym": __version__, "python": platform.python_version()}
    for package in ("numpy", "gymnasium", "numba", "scipy"):
        versions[package] = metadata.version(package)
    # a network submission's float32 arithmetic depends on these too; they are optional (extra 'rl')
    for package in ("torch", "stable-baselines3", "sb3-contrib"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            pass
    # changes under results/ are outputs (a leaderboard run rewrites them as it goes), not code
    status = git("status", "--porcelain", "--untracked-files=no", "--", ":(top)", ":(top,exclude)results")
    return {"git_commit": git("rev-parse", "HEAD"), "git_dirty": bool(status) if status is not None else None,
            "versions": versions}


def _is_model_file(policy: str) -> bool:
    """Whether `load_policy` reads `policy` as a model file (a path, not a registered name)."""
    from baselines import list_controllers

    return policy not in list_controllers() and Path(policy).is_file()


def _stamp(policy: str) -> dict[str, str]:
    """The result file's "network_forward" entry (`network.FORWARD`, how a model's actions are computed): a model
    file's only, so that other policies' files stay as they were."""
    return {"network_forward": FORWARD} if _is_model_file(policy) else {}


def _read_done(path: Path, suite: Suite, key: str, stamp: dict[str, str]) -> tuple[dict[int, dict[str, Any]], float]:
    """Episodes already in `path` for this suite hash, policy key and network forward pass (`_stamp`), and their
    wall time."""
    import json

    if not path.is_file():
        return {}, 0.0
    try:
        old = json.loads(path.read_text())
        if (old.get("suite", {}).get("sha256") != suite.sha256 or old.get("policy_key") != key
                or old.get("network_forward") != stamp.get("network_forward")):
            return {}, 0.0
        return {ep["index"]: ep for ep in old["episodes"]}, float(old["provenance"].get("wall_s", 0.0))
    except (UnicodeDecodeError, json.JSONDecodeError, AttributeError, KeyError, TypeError) as exc:
        # written atomically, a result file is never half-written: this one was changed by something else
        raise ValueError(f"{path}: not a result file of ehss-gym evaluate ({type(exc).__name__}: {exc}); "
                         "delete it to recompute") from exc


def run_policy(suite: Suite, policy: str, path: Path, workers: int = 1, backend: str = "local",
               chunk: int | None = None, progress: bool = True, address: str | None = None,
               label: str | None = None, leave: bool = True) -> tuple[list[dict[str, Any]], float]:
    """All episodes of `policy` on `suite`, resumed from `path` and checkpointed there after every chunk.
    Returns the episodes in index order and the total wall time spent on them [s]. The progress bar, named
    "<label (default: the suite's name)>: <policy>", is drawn on a terminal only (a redirected stderr gets
    none: a log file would fill with redrawn bars) and stays there when done if `leave`."""
    key, stamp = policy_key(policy), _stamp(policy)
    done, wall = _read_done(path, suite, key, stamp)
    todo = [i for i in range(len(suite)) if i not in done]
    if todo:
        chunks = split(todo, workers, chunk)
        bar = None
        in_process = workers == 1 and backend == "local"
        if progress:
            tqdm = require("tqdm", "tools", "progress bars").tqdm
            steps = int(round(suite.env_kwargs["duration"] * suite.env_kwargs["control_rate"]))
            bar = tqdm(total=steps * len(chunks) if in_process else len(todo), leave=leave, disable=None,
                       unit="step" if in_process else "episode", desc=f"{label or suite.name}: {policy}")
        base = {"suite": {"name": suite.name, "sha256": suite.sha256}, "policy": policy, "policy_key": key, **stamp}
        tic = time.perf_counter()
        on_steps = bar.update if bar is not None and in_process else None
        try:
            for episodes in run_chunks(suite, policy, chunks, workers, backend, address, on_steps):
                done.update({ep["index"]: ep for ep in episodes})
                if bar is not None and on_steps is None:
                    bar.update(len(episodes))
                elapsed = wall + time.perf_counter() - tic
                write_json(path, {**base, "complete": len(done) == len(suite),
                                  "episodes": [done[i] for i in sorted(done)], "provenance": {"wall_s": elapsed}})
        finally:
            if bar is not None:
                bar.close()
        wall += time.perf_counter() - tic
    return [done[i] for i in range(len(suite))], wall


def evaluate(suite: str | Path | Suite, policy: str, out: str | Path | None = None, workers: int = 1,
             backend: str = "local", chunk: int | None = None, resample: int | None = None,
             reference: str = "eso-arise", progress: bool = True, address: str | None = None,
             label: str | None = None, leave: bool = True) -> dict[str, Any]:
    """Evaluate `policy` on `suite`; write and return the result (see the module docstring).

    Args:
        suite: a built-in suite name, a suite file, or a `Suite`.
        policy: a baseline or tuned rival name, "module:factory", or a path to an SB3 .zip.
        out: results folder (default `default_out()`); the file is out/<suite>/<policy key>.json, next to the
            references' files.
        workers, backend, chunk, address: how the episodes run (`ehss_gym.benchmark.backends.run_chunks`).
        resample: draw a fresh set of scenarios of the suite's distribution with this seed.
        reference: the policy of the paired comparison (`vs_reference` in the summary).
        label: the start of the progress bars' names (default: the suite's name).
        leave: whether a finished bar stays on the terminal (bars are drawn on a terminal only).
    """
    from .scoring import BOOTSTRAP_SEED, summarize

    suite = resolve_suite(suite, resample)
    folder = result_folder(out, suite.name)
    runs: dict[str, list[dict[str, Any]]] = {}
    walls: dict[str, float] = {}
    keys = {name: policy_key(name) for name in [policy, *SCORE_REFERENCES, reference]}
    check_policies(suite, list(keys))
    for name, key in keys.items():
        runs[name], walls[name] = run_policy(suite, name, folder / f"{key}.json", workers, backend, chunk,
                                             progress, address, label, leave)
    summary = summarize(runs[policy], {name: runs[name] for name in {*SCORE_REFERENCES, reference}}, reference)
    result = {
        "suite": {"name": suite.name, "sha256": suite.sha256, "version": suite.version, "seed": suite.seed,
                  "n_scenarios": len(suite), "training_env": suite.training_env},
        "policy": policy,
        "policy_key": keys[policy],
        **_stamp(policy),
        "complete": True,
        "summary": summary,
        "episodes": runs[policy],
        "provenance": {**provenance(), "wall_s": walls[policy], "workers": workers, "backend": backend,
                       "resample": resample, "bootstrap_seed": BOOTSTRAP_SEED},
    }
    path = folder / f"{keys[policy]}.json"
    old = _finished_result(path)
    if old is not None and all(_same_json(old.get(k), result.get(k)) for k in ("suite", "policy_key", "network_forward",
                                                                                "summary", "episodes")):
        # read back, not recomputed: its provenance says where its episodes ran; a rewrite would claim this commit
        return old
    write_json(path, result)
    return result


def _finished_result(path: Path) -> dict[str, Any] | None:
    """The result file at `path` if it is a finished result of `evaluate` (with a summary), else None."""
    import json

    old = json.loads(path.read_text())  # `run_policy` has just read it: a valid result file
    return old if isinstance(old, dict) and "summary" in old else None


def _same_json(a: Any, b: Any) -> bool:
    """Whether `a` and `b` are the same once written as JSON (tuples as lists, NaN equal to NaN)."""
    import json

    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def format_number(value: float, fmt: str) -> str:
    text = f"{value:{fmt}}"
    # a tiny negative value rounds to "-0", which reads as a sign where there is none
    return text.lstrip("-") if float(text) == 0 else text


def format_ci(d: dict[str, Any], fmt: str) -> str:
    """A value with its interval, "v [lo, hi]", from a {"value", "ci95"} dict."""
    low, high = d["ci95"]
    return f"{format_number(d['value'], fmt)} [{format_number(low, fmt)}, {format_number(high, fmt)}]"


def format_summary(result: dict[str, Any]) -> str:
    """A few lines for the terminal."""
    s = result["summary"]
    mu, fr, lc, sc = s["mu_mm"], s["failure_rate"], s["limit_cycle_rate"], s["score"]
    vs = s["vs_reference"]
    return "\n".join([
        f"{result['policy']} on {result['suite']['name']} ({result['suite']['n_scenarios']} scenarios, "
        f"suite {result['suite']['sha256'][:12]}, {result['provenance']['wall_s']:.1f} s)",
        f"  mean |e| [mm]: IQM {format_ci(mu['iqm'], '.4g')}, median {format_ci(mu['median'], '.4g')}, "
        f"mean {format_ci(mu['mean'], '.4g')}",
        f"  failures {format_ci(fr, '.3f')}, limit cycles {format_ci(lc, '.3f')}",
        f"  score {format_ci(sc, '.1f')} (PI = 0, ESO-ARISE = 100)",
        f"  error ratio vs {vs['reference']}: {vs['ratio']:.3g} [{vs['ci95'][0]:.3g}, {vs['ci95'][1]:.3g}], "
        f"better on {vs['wins']:.0%} of scenarios",
    ])
