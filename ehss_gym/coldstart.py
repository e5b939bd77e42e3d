"""Cold and warm start: the first make + reset + step of a fresh process, with numba's cache empty, then filled.

Each case runs in fresh subprocesses (`_CHILD`) whose NUMBA_CACHE_DIR is a
temporary directory of that case alone: the first run finds it empty and compiles every kernel it uses (cold),
the next ones load them (warm). Wall times are of the steps inside the child; CPU time is the child's whole
(user + system), the fairer figure on a shared machine. Usage: `python -m ehss_gym.coldstart [--markdown PATH]`.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: case -> what its first use builds (`_make`): the single env, the vector env on the calling thread, and the
#: vector env on 2 threads (more envs than one block of the threaded kernel, `kernel.BLOCK`)
CASES = {
    "single": "gym.make('ehss_gym/EHSS-v0')",
    "vector": "ehss_gym.EHSSVectorEnv(num_envs=4)",
    "threads": "ehss_gym.EHSSVectorEnv(num_envs=65, num_threads=2)",
}


def _make(case: str) -> Any:
    import gymnasium as gym

    import ehss_gym

    if case == "single":
        return gym.make("ehss_gym/EHSS-v0")
    if case == "vector":
        return ehss_gym.EHSSVectorEnv(num_envs=4)
    return ehss_gym.EHSSVectorEnv(num_envs=65, num_threads=2)


#: a measured process: the imports a user's first line makes, timed before anything of ehss_gym is loaded, then
#: `_child`
_CHILD = """import time
t0 = time.perf_counter()
import gymnasium, numpy, ehss_gym
t1 = time.perf_counter()
from ehss_gym.coldstart import _child
_child({case!r}, t1 - t0)
"""


def _child(case: str, import_seconds: float) -> None:
    """Print, as JSON, the times of the first make, reset and step of `case` in this fresh process."""
    import numpy as np

    t1 = time.perf_counter()
    env = _make(case)
    t2 = time.perf_counter()
    env.reset(seed=0)
    t3 = time.perf_counter()
    env.step(np.zeros(env.action_space.shape, dtype=env.action_space.dtype))
    t4 = time.perf_counter()
    usage = resource.getrusage(resource.RUSAGE_SELF)
    print(json.dumps({"import": import_seconds, "make": t2 - t1, "reset": t3 - t2, "step": t4 - t3,
                      "total": import_seconds + t4 - t1, "cpu": usage.ru_utime + usage.ru_stime,
                      "rss_mb": usage.ru_maxrss / 1024}))


def run_case(case: str, cache_dir: str | None) -> dict[str, float]:
    """`case`'s first make + reset + step in a fresh Python process with NUMBA_CACHE_DIR = `cache_dir` (None: the
    caller's environment as it is). The child's own stderr (numba's compile notice) passes through."""
    env = dict(os.environ)
    # the child imports this very ehss_gym, wherever the caller's working directory is
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(Path(__file__).parents[1]), env.get("PYTHONPATH")]))
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    done = subprocess.run([sys.executable, "-c", _CHILD.format(case=case)], env=env, stdout=subprocess.PIPE,
                          text=True, check=True)
    return json.loads(done.stdout.splitlines()[-1])


def measure(cases: Sequence[str], warm_runs: int = 2, cold: bool = True) -> dict[str, dict[str, list[dict]]]:
    """case -> {"cold": [run], "warm": [runs]}: one cold run in an empty cache of its own, then `warm_runs` in it
    filled; with `cold` False, only warm runs, on the caller's cache (which must hold the kernels)."""
    results = {}
    for case in cases:
        if not cold:
            results[case] = {"cold": [], "warm": [run_case(case, None) for _ in range(warm_runs)]}
            continue
        with tempfile.TemporaryDirectory(prefix="ehss-coldstart-") as cache_dir:
            first = run_case(case, cache_dir)
            results[case] = {"cold": [first], "warm": [run_case(case, cache_dir) for _ in range(warm_runs)]}
    return results


def _span(values: Sequence[float], digits: int) -> str:
    """`values` as one number or their range."""
    low, high = min(values), max(values)
    return f"{low:.{digits}f}" if f"{low:.{digits}f}" == f"{high:.{digits}f}" else \
        f"{low:.{digits}f}-{high:.{digits}f}"


def format_markdown(results: dict[str, dict[str, list[dict]]]) -> str:
    """A markdown table: per case and start, the first make + reset + step [s] (make / reset / step apart), the
    imports before them, the child's CPU time and peak memory, ranges over the runs."""
    lines = ["| case | start | runs | make + reset + step [s] | make [s] | reset [s] | step [s] | import [s] | "
             "CPU [s] | RSS [MB] |", "|---|---|---|---|---|---|---|---|---|---|"]
    for case, starts in results.items():
        for start, runs in starts.items():
            if not runs:
                continue
            col = {key: [run[key] for run in runs] for key in runs[0]}
            first = [r["make"] + r["reset"] + r["step"] for r in runs]
            lines.append(f"| {case}: `{CASES[case]}` | {start} | {len(runs)} | {_span(first, 2)} | "
                         f"{_span(col['make'], 2)} | {_span(col['reset'], 2)} | {_span(col['step'], 4)} | "
                         f"{_span(col['import'], 2)} | {_span(col['cpu'], 1)} | {_span(col['rss_mb'], 0)} |")
    return "\n".join(lines) + "\n"


def build_parser(add_help: bool = True) -> argparse.ArgumentParser:
    """The arguments; without `add_help`, to be a parent parser (`ehss-gym coldstart`)."""
    parser = argparse.ArgumentParser(prog="python -m ehss_gym.coldstart", description=__doc__.splitlines()[0],
                                     add_help=add_help)
    parser.add_argument("--cases", nargs="+", choices=sorted(CASES), default=list(CASES),
                        help="what to start (default: all)")
    parser.add_argument("--warm-runs", type=int, default=2, help="warm runs per case after the cold one")
    parser.add_argument("--warm-only", action="store_true",
                        help="no cold run: warm runs on the current numba cache (which must hold the kernels)")
    parser.add_argument("--markdown", metavar="PATH", help="also write the table there")
    return parser


def page(table: str) -> str:
    """The file `--markdown` writes: what it is, how it was made and on what, then `table`."""
    import platform

    import numba

    return (f"# Cold and warm start\n\nWritten by `ehss-gym coldstart --markdown results/coldstart.md`: the first "
            "make + reset + step of a fresh process, with numba's compile cache empty (cold) and filled (warm); "
            "the goals: within 15 s cold, within 1 s warm (imports apart). Python "
            f"{platform.python_version()}, numba {numba.__version__}, {os.cpu_count()} CPUs.\n\n{table}")


def run(args: argparse.Namespace) -> int:
    """Measure and print the table (`ehss-gym coldstart` too)."""
    if args.warm_runs < (1 if args.warm_only else 0):
        raise SystemExit(f"--warm-runs must be at least {1 if args.warm_only else 0}, got {args.warm_runs}")
    table = format_markdown(measure(args.cases, args.warm_runs, cold=not args.warm_only))
    print(table, end="")
    if args.markdown:
        from .io import write_atomic

        write_atomic(args.markdown, page(table))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return run(build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
