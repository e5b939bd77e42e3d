"""The `ehss-gym` command line: parse, call a library function, print."""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path


def _throughput(args: argparse.Namespace) -> int:
    from .io import write_atomic, write_json
    from .throughput import CUDA_SIZES, VECTOR_SIZES, format_markdown, run_bench, run_bench_cuda, run_forward_pass

    if args.device == "cuda":
        from .cuda import gpu_available

        reason = gpu_available()
        if reason is not None:
            print(f"ehss-gym {args.command} --device cuda: {reason}", file=sys.stderr)
            return 1
        result = run_bench_cuda(seconds=args.seconds, sizes=tuple(args.sizes or CUDA_SIZES),
                                progress=not args.quiet)
    else:
        from .benchmark.network import Network

        result = run_bench(seconds=args.seconds, sizes=tuple(args.sizes or VECTOR_SIZES), progress=not args.quiet)
        result["forward_pass_us_per_env_step"] = run_forward_pass(Network, seconds=args.seconds)
    print(format_markdown(result))
    if args.json:
        write_json(args.json, result)
    if args.markdown:
        write_atomic(args.markdown, format_markdown(result))
    return 0


def _coldstart(args: argparse.Namespace) -> int:
    from .coldstart import run

    return run(args)


def _reproduce(args: argparse.Namespace) -> int:
    from .benchmark.reproduce import reproduce

    tic = time.perf_counter()
    reproduce(out=args.out, duration_scale=args.duration_scale, jobs=args.jobs, progress=not args.quiet)
    if not args.quiet:
        # the wall time on the terminal, not in README.md: a rerun that reproduces every number changes no file
        print(f"wrote {args.out}/metrics.json, tables.md, README.md and the figures "
              f"({time.perf_counter() - tic:.1f} s)")
    return 0


def _suites(args: argparse.Namespace) -> int:
    from .benchmark.suite import SUITE_DIR, build_all, list_suites, load_suite, rebuild_matches

    if args.action == "build":
        for name, digest in build_all(args.out or SUITE_DIR).items():
            print(f"{name:13s} {digest}")
        return 0
    if args.action == "check":
        stale = 0
        for name in list_suites():
            try:
                same = rebuild_matches(name)
            except (ValueError, OSError) as exc:  # a file edited by hand fails its own hash; a deleted one
                print(f"{name}: {exc}")
                stale += 1
                continue
            if not same:
                print(f"{name}: the committed file differs from its rebuild (run `ehss-gym suites build`)")
                stale += 1
        return 1 if stale else 0
    for name in list_suites():
        try:
            suite = load_suite(name)
        except (ValueError, OSError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        print(f"{name:13s} {len(suite):4d} scenarios  train: {suite.training_env['id']:28s} {suite.sha256[:12]}")
    return 0


def _train(args: argparse.Namespace) -> int:
    from .extras import require

    for module in ("stable_baselines3", "torch", "yaml", "tqdm", "tensorboard"):
        require(module, "rl", "ehss-gym train")
    from agents.train import train

    try:
        path = train(args.algo, args.env, args.base, args.timesteps, args.seed, args.out, resume=args.resume,
                     progress=not args.quiet, hyperparams=args.hyperparams)
    except (ValueError, TypeError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if not args.quiet:
        print(f"wrote {path} (learning curve: {args.out}/evaluations.json, TensorBoard: {args.out}/tb)")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from .extras import require

    for module in ("stable_baselines3", "torch", "yaml", "tqdm", "tensorboard"):
        require(module, "rl", "ehss-gym sweep")
    from agents.sweep.aggregate import report
    from agents.sweep.stages import evaluate_all, load_sweep, train_all

    try:
        sweep = load_sweep(args.file)
        if args.stage in ("train", "all"):
            train_all(sweep, args.workers, args.backend, args.ray_address, progress=not args.quiet)
        if args.stage in ("evaluate", "all"):
            evaluate_all(sweep, args.eval_workers, progress=not args.quiet)
        if args.stage in ("report", "all"):
            report(sweep)
            print(f"wrote {sweep.out}/tables.md, summary.json and learning_curves.png")
    except (ValueError, TypeError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


def _tune(args: argparse.Namespace) -> int:
    from .extras import require

    require("tqdm", "tools", "ehss-gym tune")
    if args.method == "tpe":
        return _tune_tpe(args)
    from agents.rivals.grid import tune, write_tuned

    result = tune(args.env, n=args.scenarios or 64, progress=not args.quiet)
    path = write_tuned(args.env, result, args.out) if args.out else write_tuned(args.env, result)
    print(f"{args.env}: {result['gains']} mean log10 error {result['mean_log10']:.3f} (article gains "
          f"{result['article_mean_log10']:.3f}), IQM {result['iqm'] * 1e6:.3g} um; wrote {path}")
    return 0


def _tune_tpe(args: argparse.Namespace) -> int:
    from .extras import require

    require("optuna", "tune", "ehss-gym tune --method tpe")
    require("matplotlib", "plot", "ehss-gym tune --method tpe")
    from agents.rivals.tpe import TRIAL_SCENARIOS, default_out, report, run_study
    from baselines.tuned import TPE_GAINS_FILE

    try:  # the env first, before the kernel loads: TPE rivals are defined for three distributions only
        default = default_out(args.env)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    out = args.out or default
    _load_kernel(args.quiet)
    rows = run_study(args.env, out, trials=args.trials, scenarios=args.scenarios or TRIAL_SCENARIOS,
                     seed=args.seed, progress=not args.quiet)
    summary = report(args.env, out, rows, gains_file=args.gains_file or TPE_GAINS_FILE)
    held = summary["holdout"]
    print(f"{args.env}: TPE trial {summary['winner']['number']} of {len(rows)}; held-back IQM "
          f"{held['tpe']['iqm'] * 1e6:.3g} um, {100 * held['tpe']['limit_cycles']:.1f} % limit cycles (grid "
          f"winner {held['grid']['iqm'] * 1e6:.3g} um, {100 * held['grid']['limit_cycles']:.1f} %); "
          + (f"rival {summary['rival']}" if summary["tpe_better"] else "not better than the grid: no rival")
          + f"; wrote {out}/summary.md")
    return 0


def _study(args: argparse.Namespace) -> int:
    from agents.studies import run_study

    return run_study(args.name, args.args)


def _load_kernel(quiet: bool, threads: bool = False) -> None:
    """Load the plant kernel into this process before the first episode, once the arguments have been checked:
    from numba's cache (about a second), or compiled (about 10 s, a minute on a busy machine; cached afterwards)
    after the library's line saying so (`ehss_gym.kernel`, only when numba really compiles), since no bar moves
    meanwhile; `quiet` silences it. `threads`: batches of more than `kernel.BLOCK` envs will run (the threaded
    kernel too). Local workers then load the code this cached."""
    import numpy as np

    from . import kernel
    from .vector_env import EHSSVectorEnv

    kernel.COMPILE_NOTICE = not quiet
    try:
        for n in [1, kernel.BLOCK + 1] if threads else [1]:
            env = EHSSVectorEnv(num_envs=n)
            env.reset(seed=0)
            env.step(np.zeros(env.action_space.shape, dtype=env.action_space.dtype))
            env.close()
    finally:
        kernel.COMPILE_NOTICE = True


def _largest_batch(n: int, workers: int, chunk: int | None) -> int:
    """The most envs of one batch when `n` scenarios run on `workers` (`backends.split`)."""
    from .benchmark.backends import split

    return max((len(part) for part in split(list(range(n)), workers, chunk)), default=0)


def _evaluate(args: argparse.Namespace) -> int:
    from .benchmark.evaluate import (
        SCORE_REFERENCES,
        check_policies,
        evaluate,
        format_summary,
        resolve_suite,
        result_folder,
    )
    from .extras import require
    from .kernel import BLOCK

    require("scipy", "tools", "ehss-gym evaluate")

    try:
        # the arguments first (evaluate checks them again): a bad one is refused before the kernel loads
        suite = resolve_suite(args.suite, args.resample)
        check_policies(suite, [args.policy, *SCORE_REFERENCES, args.reference])
        _load_kernel(args.quiet, _largest_batch(len(suite), args.workers, args.chunk) > BLOCK)
        result = evaluate(args.suite, args.policy, out=args.out, workers=args.workers, backend=args.backend,
                          chunk=args.chunk, resample=args.resample, reference=args.reference,
                          progress=not args.quiet, address=args.ray_address)
    except (ValueError, TypeError, OSError, RuntimeError) as exc:
        # refused or broken submissions included (SubmissionError is a ValueError)
        print(f"error: {type(exc).__name__}: {exc}".splitlines()[0], file=sys.stderr)
        return 1
    print(format_summary(result))
    print(f"  wrote {result_folder(args.out, result['suite']['name']) / (result['policy_key'] + '.json')}")
    return 0


def _leaderboard(args: argparse.Namespace) -> int:
    from .benchmark.leaderboard import leaderboard
    from .benchmark.site import build_site, read_boards, site_page
    from .extras import require

    if args.site_only:
        try:
            shown = [board["suite"] for board in read_boards(args.out)]
            if shown and args.suite != "all" and args.suite not in shown:
                raise ValueError(f"--suite {args.suite!r}: the page shows no such suite; expected all or one of "
                                 f"{shown} (the suites of {args.out})")
            page = build_site(args.out)
        except (ValueError, OSError) as exc:
            print(f"error: {exc}".splitlines()[0], file=sys.stderr)
            return 1
        print(f"wrote {page}")
        return _screenshot(page, args.screenshot, args.suite)
    for module in ("scipy", "matplotlib"):
        require(module, "tools", "ehss-gym leaderboard")

    def start(suites: list) -> None:
        # once the suites, submissions and timings have been read
        from .kernel import BLOCK

        _load_kernel(args.quiet, any(_largest_batch(len(s), args.workers, None) > BLOCK for s in suites))

    def done(board: dict, seconds: float) -> None:
        # each suite's result as soon as it is written: a full run takes an hour or more
        print(suite_line(board, seconds, Path(args.out)), flush=True)

    try:
        leaderboard(None if args.suite == "all" else [args.suite], out=args.out, submissions=args.submissions,
                    workers=args.workers, backend=args.backend, progress=not args.quiet, address=args.ray_address,
                    on_start=start, on_board=done)
    except BrokenPipeError:
        raise  # an OSError, but no failure of the leaderboard: `main` ends quietly
    except (ValueError, TypeError, OSError, RuntimeError) as exc:
        print(f"error: {exc}".splitlines()[0], file=sys.stderr)
        return 1
    print(f"wrote {args.out}/<suite>.md, .csv, .json, timings.json, figures/ and site/index.html")
    return _screenshot(site_page(args.out), args.screenshot, args.suite)


def _screenshot(page: Path, png: str | None, suite: str) -> int:
    if png is not None:
        from .benchmark.site import take_screenshot

        try:
            take_screenshot(page, png, None if suite == "all" else suite)
        except OSError as exc:  # no browser, or the PNG cannot be written
            print(f"error: {exc}".splitlines()[0], file=sys.stderr)
            return 1
        print(f"wrote {png}")
    return 0


def suite_line(board: dict, seconds: float, out: Path, best: int = 3) -> str:
    """One line of a suite's result: its best `best` policies by IQM, and where the full table is."""
    from .benchmark.evaluate import format_number

    rows = list(board["policies"].items())
    top = ", ".join(f"{name} {row['mu_mm']['iqm']['value'] * 1e3:.3g} um (score "
                    f"{format_number(row['score']['value'], '.0f')})" for name, row in rows[:best])
    return (f"{board['suite']}: best IQM {top}; {len(rows)} policies in {out / (board['suite'] + '.md')} "
            f"({seconds:.1f} s)")


def _parsed(text: str, kind: type, ok: Callable[[float], bool], expected: str) -> float:
    """`text` as `kind` (int or float) if `ok` accepts it, else an argparse error naming the value and what was
    expected."""
    try:
        value = kind(text)
    except ValueError:
        value = None
    if value is None or not ok(value):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    return _parsed(text, float, lambda v: 0 < v < math.inf, "a finite number > 0")


def _fraction(text: str) -> float:
    return _parsed(text, float, lambda v: 0 < v <= 1, "a number in (0, 1]")


def _positive_int(text: str) -> int:
    return _parsed(text, int, lambda v: v >= 1, "an integer >= 1")


def _workers(text: str) -> int:
    """--workers: an integer >= 1, or "auto" for the CPUs this process may run on."""
    if text == "auto":
        return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return _parsed(text, int, lambda v: v >= 1, 'an integer >= 1 or "auto"')


def _seed(text: str) -> int:
    return _parsed(text, int, lambda v: v >= 0, "an integer seed >= 0")


def _add_run_options(parser: argparse.ArgumentParser, default_out: str | None, out_help: str) -> None:
    parser.add_argument("--out", default=default_out, help=f"output folder (default {out_help})")
    parser.add_argument("--workers", type=_workers, default=1,
                        help='processes or Ray tasks, or "auto" for one per CPU (default 1)')
    parser.add_argument("--backend", choices=["local", "ray"], default="local",
                        help="local processes, or Ray (extra 'ray')")
    parser.add_argument("--ray-address", default=None,
                        help="Ray cluster to use with --backend ray (default: RAY_ADDRESS, else a local instance)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ehss-gym", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    bench = sub.add_parser("throughput", aliases=["bench"],
                           help="the throughput benchmark: steps/s of the single and vector env against CartPole-v1 "
                                "and where a vector step's time goes, or on the GPU (alias: bench)")
    bench.add_argument("--seconds", type=_positive_float, default=3.0, help="time per measurement [s]")
    bench.add_argument("--sizes", type=_positive_int, nargs="+", default=None,
                       help="vector env sizes to measure (default: 1 64 1024 4096 16384 on the CPU, 1024 and 4096 "
                            "needed for the target ratios; 65536 262144 1048576 on CUDA)")
    bench.add_argument("--device", choices=("cpu", "cuda"), default="cpu",
                       help="cpu: the env and vector env on 1 thread and on all, against CartPole-v1; cuda: "
                            "ehss_gym.cuda.CudaVectorEnv on the GPU (says so in one line when there is none)")
    bench.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    bench.add_argument("--markdown", metavar="FILE", help="also write the Markdown table (results/throughput.md)")
    bench.add_argument("--quiet", action="store_true", help="no progress bar")
    bench.set_defaults(func=_throughput)
    from .coldstart import build_parser as coldstart_parser

    cold = sub.add_parser("coldstart", parents=[coldstart_parser(add_help=False)],
                          help="the first make + reset + step of a fresh process, with numba's cache empty (cold) "
                               "and filled (warm), for the single, vector and threaded vector env")
    cold.set_defaults(func=_coldstart)
    rep = sub.add_parser("reproduce", help="the article's four controllers on its three cases (results/paper)")
    rep.add_argument("--out", default="results/paper", help="output folder")
    rep.add_argument("--duration-scale", type=_fraction, default=1.0,
                     help="scale of the episode lengths, in (0, 1] (shortened horizons for tests)")
    rep.add_argument("--jobs", type=_positive_int, default=None, help="worker processes (default: CPUs, at most 4)")
    rep.add_argument("--quiet", action="store_true", help="no progress bar")
    rep.set_defaults(func=_reproduce)
    suites = sub.add_parser("suites", help="list, rebuild or check the benchmark suites (ehss_gym/benchmark/suites/)")
    suites.add_argument("action", choices=["list", "build", "check"], nargs="?", default="list",
                        help="list (default); build: redraw every suite from its seed and rewrite the files; "
                             "check: exit 1 if a committed file differs from its rebuild")
    suites.add_argument("--out", default=None, help="folder for `build` (default: the package's suites/)")
    suites.set_defaults(func=_suites)
    train = sub.add_parser("train", help="train a residual (or, with --base none, pure) RL agent or a gain "
                                            "scheduler (the task its --hyperparams file names) with SB3")
    train.add_argument("--algo", choices=["sac", "td3", "ppo"], default="sac", help="algorithm (default sac)")
    train.add_argument("--base", default="eso-arise",
                       help="base controller under the residual (a baseline name), or 'none' for pure RL; "
                            "the ESO-ARISE whose gains a gain scheduler sets")
    train.add_argument("--env", default="ehss_gym/EHSS-Robust-v0", help="plant task (training distribution) id")
    train.add_argument("--timesteps", type=_positive_int, default=None,
                       help="agent decisions over all envs (default: the yaml's n_timesteps)")
    train.add_argument("--seed", type=int, default=0, help="seed of the run (training envs get seed + i)")
    train.add_argument("--out", required=True, help="run folder (config, checkpoints, TensorBoard, model.zip)")
    train.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    train.add_argument("--hyperparams", metavar="FILE", default=None,
                       help="RL Zoo-style yaml (default: agents/hyperparams/<algo>.yml)")
    train.add_argument("--quiet", action="store_true", help="no progress bar")
    train.set_defaults(func=_train)
    sw = sub.add_parser("sweep", help="train seeds x configurations of a sweep file, evaluate them on the suites "
                                      "and aggregate across seeds (resumable)")
    sw.add_argument("file", help="sweep file (YAML, see agents/sweep/stages.py), e.g. agents/sweeps/main.yml")
    sw.add_argument("--stage", choices=["train", "evaluate", "report", "all"], default="all",
                    help="run one stage, or all three in order (default)")
    sw.add_argument("--workers", type=_positive_int, default=1, help="training runs at once (default 1)")
    sw.add_argument("--backend", choices=["local", "ray"], default="local",
                    help="local processes (default) or Ray tasks for the training runs")
    sw.add_argument("--ray-address", default=None, help="address of a running Ray cluster (default: start one)")
    sw.add_argument("--eval-workers", type=_positive_int, default=1,
                    help="processes per evaluation (default 1: in this process)")
    sw.add_argument("--quiet", action="store_true", help="no progress bars")
    sw.set_defaults(func=_sweep)
    tune = sub.add_parser("tune", help="tune ESO-ARISE on a training distribution: the 60-point grid over "
                                       "omega0, k3, kr (baselines/tuned_gains.json, the eso-arise-tuned rivals) "
                                       "or optuna's TPE over all its gains (the eso-arise-tpe rivals)")
    tune.add_argument("--env", default="ehss_gym/EHSS-Robust-v0", help="training distribution (plant task id)")
    tune.add_argument("--method", choices=["grid", "tpe"], default="grid",
                      help="grid (default) or tpe (needs the 'tune' extra; resumable)")
    tune.add_argument("--scenarios", type=_positive_int, default=None,
                      help="scenarios per gain set (default: grid 64, tpe 32)")
    tune.add_argument("--trials", type=_positive_int, default=300, help="TPE trials (default 300)")
    tune.add_argument("--seed", type=int, default=0, help="TPE sampler seed (trial t uses seed + t)")
    tune.add_argument("--out", default=None,
                      help="grid: the gains file (default: the package's baselines/tuned_gains.json); tpe: the run "
                           "folder (default: results/agents/rivals/<robust|wide|realistic>)")
    tune.add_argument("--gains-file", default=None,
                      help="tpe: where a winning TPE rival's gains go (default: baselines/tpe_gains.json)")
    tune.add_argument("--quiet", action="store_true", help="no progress bar")
    tune.set_defaults(func=_tune)
    from agents.studies import STUDIES

    st = sub.add_parser("study", help="a one-off study on training scenarios (agents.studies): "
                                      + ", ".join(STUDIES), add_help=False)
    st.add_argument("name", choices=sorted(STUDIES), help="the study (agents.studies.STUDIES)")
    st.add_argument("args", nargs=argparse.REMAINDER, help="the study's own arguments (NAME --help lists them)")
    st.set_defaults(func=_study)
    ev = sub.add_parser("evaluate", help="one policy on one suite: per-episode metrics and aggregates")
    ev.add_argument("--policy", required=True,
                    help="a baseline name (eso-arise, arise, pi, bp-pid), a tuned rival (eso-arise-tuned, "
                         "eso-arise-tuned-realistic, eso-arise-tuned-wide, eso-arise-tpe, ...), the compensated "
                         "reference eso-arise-compensated-realistic, module:factory, or an SB3 .zip")
    ev.add_argument("--suite", required=True, help="a suite name (ehss-gym suites) or a suite file")
    _add_run_options(ev, default_out=None, out_help="$XDG_CACHE_HOME or ~/.cache, under ehss-gym/eval")
    ev.add_argument("--chunk", type=_positive_int, default=None,
                    help="scenarios per batch (default: one batch per worker); smaller batches checkpoint more often")
    ev.add_argument("--resample", type=_seed, default=None, metavar="SEED",
                    help="a fresh draw of the same size from the suite's distribution, with this seed")
    ev.add_argument("--reference", default="eso-arise", help="policy of the paired comparison (default eso-arise)")
    ev.set_defaults(func=_evaluate)
    lb = sub.add_parser("leaderboard", help="baselines and submissions on the suites (results/leaderboard)")
    lb.add_argument("--suite", default="all", help="a suite name, or all (default); with --screenshot, the suite shown")
    _add_run_options(lb, default_out="results/leaderboard", out_help="results/leaderboard")
    lb.add_argument("--submissions", default=None,
                    help="JSON list of submissions (default: OUT/submissions.json; none if missing)")
    lb.add_argument("--site-only", action="store_true",
                    help="only rebuild OUT/site/index.html from the OUT/<suite>.json files (evaluates nothing)")
    lb.add_argument("--screenshot", metavar="PNG", default=None,
                    help="also save a screenshot of the page (headless Chromium; the 'test' extra)")
    lb.set_defaults(func=_leaderboard)
    return parser


def main(argv: list[str] | None = None) -> int:
    from .extras import MissingExtraError

    args = build_parser().parse_args(argv)
    try:
        status = args.func(args)
        sys.stdout.flush()  # inside the try: a reader gone (`| head`) shows here, not as a traceback at exit
        return status
    except BrokenPipeError:
        # the reader closed the pipe: stop quietly, with the status of a process ended by SIGPIPE (128 + 13);
        # stdout goes to devnull so that the interpreter's final flush does not raise again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except MissingExtraError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        resume = " (rerun the same command to resume from the episodes saved)" if args.command in (
            "evaluate", "leaderboard") else ""
        print(f"interrupted{resume}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
