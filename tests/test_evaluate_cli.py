"""`ehss-gym evaluate` and `leaderboard` as a submitter uses them: an entry point in the working directory, broken
submissions, bad arguments and files, an interruption and a missing extra each end in one line naming the bad
value, with a non-zero exit, never a traceback."""

import json
import os
import re
import sys

import gymnasium as gym
import pytest
from test_benchmark import tiny_suite

import ehss_gym.benchmark.evaluate
from ehss_gym import cli
from ehss_gym.benchmark.submissions import load_policy
from ehss_gym.benchmark.suite import build_suite, load_suite, suite_text
from ehss_gym.cli import main

POLICIES = """\
from baselines import make_policy


def good(env):
    return make_policy("pi", env)


def broken_factory(env):
    raise KeyError("no gains for this env")


class BrokenPredict:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        raise IndexError("observation index 12 out of range")


def broken_predict(env):
    return BrokenPredict()
"""


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A working directory holding the submitter's module `qa_policies`, not on sys.path (as for the console
    script), with a two-scenario suite file."""
    (tmp_path / "qa_policies.py").write_text(POLICIES)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", ".", str(tmp_path))])
    monkeypatch.delitem(sys.modules, "qa_policies", raising=False)
    (tmp_path / "tiny.json").write_text(suite_text(tiny_suite(n=2, t1=0.3).to_dict()))
    return tmp_path


def _evaluate(capsys, *args: str) -> tuple[int, str]:
    capsys.readouterr()
    code = main(["evaluate", "--quiet", "--out", "out", *args])
    return code, capsys.readouterr().err.strip()


def test_an_entry_point_in_the_working_directory_is_found(workdir):
    policy = load_policy("qa_policies:good", gym.make("ehss_gym/EHSS-v0"))
    assert callable(policy.predict)


@pytest.mark.parametrize("name, message", [
    ("broken_factory", "entry point 'qa_policies:broken_factory' raised KeyError: 'no gains for this env'"),
    ("broken_predict", "policy 'qa_policies:broken_predict': predict raised IndexError: observation index 12 out "
                       "of range"),
])
def test_a_broken_submission_is_one_line(name, message, workdir, capsys):
    code, err = _evaluate(capsys, "--policy", f"qa_policies:{name}", "--suite", "tiny.json")
    assert (code, err) == (1, f"error: SubmissionError: {message}")


@pytest.mark.parametrize("args, message", [
    (["--resample", "-1"], "argument --resample: expected an integer seed >= 0, got '-1'"),
    (["--resample", "x"], "argument --resample: expected an integer seed >= 0, got 'x'"),
    (["--workers", "two"], "argument --workers: expected an integer >= 1 or \"auto\", got 'two'"),
    (["--workers", "0"], "argument --workers: expected an integer >= 1 or \"auto\", got '0'"),
])
def test_bad_numbers_name_the_value_and_what_was_expected(args, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["evaluate", "--policy", "pi", "--suite", "wide", *args])
    assert exit_.value.code == 2 and capsys.readouterr().err.strip().splitlines()[-1].endswith(message)


def test_resample_refuses_a_negative_seed():
    with pytest.raises(ValueError, match=r"^resample must be an integer seed >= 0, got -1$"):
        build_suite("wide", resample=-1)


def test_a_suite_file_that_is_not_json_is_named(workdir, capsys):
    (workdir / "cut.json").write_text((workdir / "tiny.json").read_text()[:200])
    code, err = _evaluate(capsys, "--policy", "pi", "--suite", "cut.json")
    assert code == 1 and err.startswith("error: ValueError: suite file 'cut.json' is not valid JSON (")
    with pytest.raises(ValueError, match="suite file 'cut.json' is not valid JSON"):
        load_suite("cut.json")


def test_leaderboard_names_a_missing_or_broken_submissions_file(workdir, capsys):
    (workdir / "subs.json").write_text("{'submissions': []}")
    for subs, message in (("missing.json", "error: submissions file 'missing.json' does not exist"),
                          ("subs.json", "error: subs.json: not valid JSON (Expecting property name enclosed in "
                                        "double quotes: line 1 column 2 (char 1))")):
        capsys.readouterr()
        code = main(["leaderboard", "--suite", "tiny.json", "--out", "lb", "--submissions", subs, "--quiet"])
        assert (code, capsys.readouterr().err.strip()) == (1, message)
    assert not (workdir / "lb").exists()


def test_an_interrupted_evaluation_says_how_to_resume(monkeypatch, capsys):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(ehss_gym.benchmark.evaluate, "evaluate", interrupted)
    code, err = _evaluate(capsys, "--policy", "pi", "--suite", "paper")
    assert (code, err) == (130, "interrupted (rerun the same command to resume from the episodes saved)")


def test_a_zip_without_the_rl_extra_names_the_extra(workdir, monkeypatch, capsys):
    (workdir / "model.zip").write_bytes(b"PK\x05\x06" + bytes(18))  # an empty zip: never opened without SB3
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    code, err = _evaluate(capsys, "--policy", "model.zip", "--suite", "tiny.json")
    assert (code, err) == (2, "error: loading an SB3 zip needs stable_baselines3, which is not installed: "
                              "pip install 'ehss-gym[rl]'")


def test_results_are_readable_as_any_file_the_user_writes(workdir, capsys):
    """write_atomic's temporary file is private (0600); the result gets the mode the umask gives a new file."""
    umask = os.umask(0o022)
    os.umask(umask)
    code, _ = _evaluate(capsys, "--policy", "pi", "--suite", "tiny.json")
    assert code == 0
    assert (workdir / "out" / "tiny" / "pi.json").stat().st_mode & 0o777 == 0o666 & ~umask
    assert json.loads((workdir / "out" / "tiny" / "pi.json").read_text())["complete"] is True


def test_suites_check_reports_a_file_edited_by_hand(tmp_path, monkeypatch, capsys):
    import shutil

    import ehss_gym.benchmark.suite

    folder = tmp_path / "suites"
    shutil.copytree(ehss_gym.benchmark.suite.SUITE_DIR, folder)
    content = json.loads((folder / "paper.json").read_text())
    content["scenarios"][0]["window"][0] = 1.0
    (folder / "paper.json").write_text(suite_text(content))
    monkeypatch.setattr(ehss_gym.benchmark.suite, "SUITE_DIR", folder)
    capsys.readouterr()
    assert main(["suites", "check"]) == 1
    out = capsys.readouterr().out.strip()
    assert len(out.splitlines()) == 1 and out.startswith("paper: suite 'paper': content hash ")
    assert main(["suites"]) == 1
    assert capsys.readouterr().err.strip().startswith("error: suite 'paper': content hash ")
    (folder / "paper.json").unlink()
    assert main(["suites", "check"]) == 1
    assert capsys.readouterr().out.strip() == f"paper: [Errno 2] No such file or directory: '{folder / 'paper.json'}'"


def test_a_model_file_without_zip_suffix_is_keyed_by_its_content(workdir):
    """`load_policy` reads any existing file as a zip, so its results must be keyed by content like a .zip's."""
    from ehss_gym.benchmark.evaluate import policy_key

    (workdir / "model").write_bytes(b"first")
    first = policy_key("model")
    (workdir / "model").write_bytes(b"second")
    assert first.startswith("model-") and policy_key("model").startswith("model-") and policy_key("model") != first
    (workdir / "pi").write_bytes(b"a file named like a baseline")
    assert policy_key("pi") == "pi"  # the name still means the baseline, as in load_policy


def test_provenance_names_the_network_packages_when_installed():
    from importlib import metadata

    from ehss_gym.benchmark.evaluate import provenance

    versions = provenance()["versions"]
    assert versions["torch"] == metadata.version("torch")
    assert versions["stable-baselines3"] == metadata.version("stable-baselines3")


@pytest.mark.parametrize("text", ['{"suite": ', "[1, 2]", '{"suite": {"sha256": "%s"}, "policy_key": "pi"}'])
def test_a_result_file_changed_by_hand_is_named(text, workdir, capsys):
    (workdir / "out" / "tiny").mkdir(parents=True)
    (workdir / "out" / "tiny" / "pi.json").write_text(text.replace("%s", tiny_suite(n=2, t1=0.3).sha256))
    code, err = _evaluate(capsys, "--policy", "pi", "--suite", "tiny.json")
    path = os.path.join("out", "tiny", "pi.json")
    assert code == 1 and err.startswith(f"error: ValueError: {path}: not a result file of ehss-gym evaluate (")
    assert err.endswith("); delete it to recompute") and len(err.splitlines()) == 1


def test_resample_of_a_suite_file_that_is_not_built_in_says_so(workdir, capsys):
    code, err = _evaluate(capsys, "--policy", "pi", "--suite", "tiny.json", "--resample", "3")
    assert (code, err) == (1, "error: ValueError: --resample draws from a built-in suite's distribution; suite "
                              "'tiny' is not one of ['paper', 'paper-oracle', 'nominal', 'robust', 'wide', "
                              "'realistic', 'held-out']")


def test_the_summary_never_prints_minus_zero(workdir, capsys):
    """BP-PID's score interval on nominal starts just below 0: the summary shows 0.0 there, not -0.0."""
    from ehss_gym.benchmark.evaluate import format_summary

    result = ehss_gym.benchmark.evaluate.evaluate(tiny_suite(n=2, t1=0.3), "pi", out="out", progress=False)
    result["summary"]["score"] = {"value": -0.04, "ci95": [-0.04, 0.1]}
    line = format_summary(result).splitlines()[3]
    assert line == "  score 0.0 [0.0, 0.1] (PI = 0, ESO-ARISE = 100)"


def test_a_tuned_rival_is_evaluated_by_the_name_the_leaderboard_shows(workdir, capsys):
    code, err = _evaluate(capsys, "--policy", "eso-arise-tuned", "--suite", "tiny.json")
    assert (code, err) == (0, "")
    assert json.loads((workdir / "out" / "tiny" / "eso-arise-tuned.json").read_text())["complete"]


def test_an_unknown_policy_lists_the_names_and_forms_accepted(workdir, capsys):
    code, err = _evaluate(capsys, "--policy", "eso-arise-tunde", "--suite", "tiny.json")
    assert code == 1 and "'eso-arise-tunde'" in err and "'eso-arise-tuned'" in err and "'bp-pid'" in err
    assert "module:factory" in err and ".zip" in err


def test_a_bad_reference_is_refused_before_any_policy_runs(workdir, capsys):
    code, err = _evaluate(capsys, "--policy", "pi", "--suite", "tiny.json", "--reference", "qa_policies:missing")
    assert (code, err) == (1, "error: SubmissionError: entry point 'qa_policies:missing': module 'qa_policies' "
                              "has no callable 'missing'")
    assert not (workdir / "out").exists()  # neither the policy nor the score's references ran


def test_evaluate_without_out_writes_to_the_user_cache_and_says_where(workdir, monkeypatch, capsys):
    monkeypatch.setenv("XDG_CACHE_HOME", str(workdir / "cache"))
    capsys.readouterr()
    assert main(["evaluate", "--quiet", "--policy", "pi", "--suite", "tiny.json"]) == 0
    path = workdir / "cache" / "ehss-gym" / "eval" / "tiny" / "pi.json"
    assert path.is_file() and not (workdir / "results").exists()
    assert capsys.readouterr().out.splitlines()[-1] == f"  wrote {path}"


def test_an_unreachable_ray_address_fails_at_once_with_the_address(workdir, capsys):
    import socket

    with socket.socket() as probe:  # a port nothing listens on once this socket is closed
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    code, err = _evaluate(capsys, "--policy", "pi", "--suite", "tiny.json", "--backend", "ray",
                          "--ray-address", f"127.0.0.1:{port}")
    assert code == 1 and err.startswith(f"error: RuntimeError: Ray cluster at '127.0.0.1:{port}' not reachable (")


def test_a_ray_head_that_never_answers_times_out(monkeypatch):
    import socket

    from ehss_gym.benchmark import backends

    def silent(address, timeout):
        assert timeout == 0.5
        raise TimeoutError("timed out")

    monkeypatch.setattr(socket, "create_connection", silent)
    with pytest.raises(RuntimeError, match=r"'ray://10\.1\.2\.3:10001' not reachable \(timed out within 0\.5 s\)"):
        backends.check_reachable("ray://10.1.2.3:10001", timeout=0.5)
    backends.check_reachable("auto", timeout=0.5)  # Ray's own forms are Ray's to resolve


def test_output_into_a_closed_pipe_ends_quietly(workdir):
    import subprocess

    proc = subprocess.Popen([sys.executable, "-m", "ehss_gym.cli", "evaluate", "--policy", "pi", "--suite",
                             "tiny.json", "--out", "out"], cwd=workdir, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # the reader is gone before the first line, as `| head` is after its lines
    err = proc.stderr.read()
    assert proc.wait() == 141 and "Traceback" not in err and "BrokenPipeError" not in err
    # stderr is no terminal: no bar; at most the library's compile notices, if the cache had to be rebuilt
    assert all(line.startswith(NOTICE) for line in err.splitlines()), err


#: how the library's line starts when numba compiles a driver of the plant kernel (`ehss_gym.kernel`)
NOTICE = "ehss_gym: compiling the plant kernel "


@pytest.mark.parametrize("quiet", [False, True])
def test_the_compile_notice_comes_only_when_numba_compiles_and_not_with_quiet(quiet, tmp_path):
    """`_load_kernel` on an empty NUMBA_CACHE_DIR: the library's line for the driver it compiles, unless quiet;
    on the cache that run filled: no line."""
    import subprocess

    script = f"from ehss_gym import cli; cli._load_kernel(quiet={quiet})"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    cold = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True, env=env)
    assert cold.stderr == ("" if quiet else f"{NOTICE}run (numba, about 10 s on first use; cached afterwards)...\n")
    warm = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True, env=env)
    assert warm.stderr == ""


@pytest.mark.parametrize("args, message", [
    (["evaluate", "--policy", "pi", "--suite", "robsut"],
     "error: ValueError: unknown suite 'robsut': neither a built-in name ['paper', 'paper-oracle', 'nominal', "
     "'robust', 'wide', 'realistic', 'held-out'] nor a file"),
    (["evaluate", "--policy", "pj", "--suite", "tiny.json"], "error: SubmissionError: unknown policy 'pj': "),
    (["leaderboard", "--suite", "robsut"],
     "error: unknown suite 'robsut': neither a built-in name ['paper', 'paper-oracle', 'nominal', 'robust', "
     "'wide', 'realistic', 'held-out'] nor a file"),
    (["leaderboard", "--site-only", "--suite", "robsut"],
     "error: --suite 'robsut': the page shows no such suite; expected all or one of ['nominal'] (the suites of "
     "out)"),
])
def test_bad_arguments_are_refused_first_in_one_line_writing_nothing(args, message, workdir, monkeypatch, capsys):
    """Before the kernel is loaded (which may compile and say so) and before any file is written."""
    import shutil
    from pathlib import Path

    (workdir / "out").mkdir()
    shutil.copy(Path(__file__).parents[1] / "results" / "leaderboard" / "nominal.json", workdir / "out")
    monkeypatch.setattr(cli, "_load_kernel", lambda *args: print(NOTICE + "run", file=sys.stderr))
    capsys.readouterr()
    assert main([*args, "--out", "out"]) == 1
    err = capsys.readouterr().err
    assert err.startswith(message) and len(err.splitlines()) == 1, err
    assert sorted(p.name for p in (workdir / "out").iterdir()) == ["nominal.json"]


def _tiny_suites(workdir, *names):
    for name in names:
        (workdir / f"{name}.json").write_text(suite_text(tiny_suite(n=2, t1=0.3, name=name).to_dict()))


def test_leaderboard_counts_each_policy_and_reports_each_suite_in_one_short_line(workdir, capsys):
    from ehss_gym.benchmark.leaderboard import leaderboard

    _tiny_suites(workdir, "first", "second")
    seen = []

    def on_board(board, seconds):
        seen.append((board["suite"], sorted(p.name for p in (workdir / "lb").glob("*.json")), seconds > 0))
        print(cli.suite_line(board, seconds, workdir / "lb"))

    leaderboard(["first.json", "second.json"], out=workdir / "lb", on_board=on_board)
    assert seen == [("first", ["first.json", "timings.json"], True),
                    ("second", ["first.json", "second.json", "timings.json"], True)]
    captured = capsys.readouterr()
    # stderr is no terminal here: no bars, one line per evaluation with the counters and, but for the last, an
    # estimate of the time left
    lines = captured.err.splitlines()
    assert "\r" not in captured.err and len(lines) == 8
    for k, (suite, policy) in enumerate([(s, p) for s in ("first", "second")
                                         for p in ("eso-arise", "arise", "pi", "bp-pid")]):
        prefix = f"[suite {k // 4 + 1}/2, policy {k % 4 + 1}/4] {suite}: {policy} "
        assert lines[k].startswith(prefix), (lines[k], prefix)
        assert re.fullmatch(r"\d+\.\d s(; (under a minute|about \d+ min) left)?", lines[k][len(prefix):]), lines[k]
    assert "left" in lines[0] and "left" not in lines[-1]
    out = captured.out.splitlines()
    assert len(out) == 2 and all(len(line) < 300 for line in out)
    assert out[0].startswith("first: best IQM ") and out[0].count(" um (score ") == 3
    assert f"; 4 policies in {workdir / 'lb' / 'first.md'} (" in out[0]


def test_the_estimate_counts_the_work_left_at_the_pace_so_far(workdir, capsys):
    """Work in env-steps with each batch step's overhead (`suite_cost`): 3 scenarios of 30 s cost more than 128
    of 5 s; an evaluation whose episodes out/runs holds costs nothing."""
    from ehss_gym.benchmark import leaderboard as lb
    from ehss_gym.benchmark.suite import load_suite

    paper, robust = load_suite("paper"), load_suite("robust")
    assert lb.suite_cost(paper) == 30000 * (lb.BATCH_STEP_COST + 3)
    assert lb.suite_cost(robust, workers=2) == 5000 * (lb.BATCH_STEP_COST + 64)
    assert 1.5 < lb.suite_cost(paper) / lb.suite_cost(robust) < 2.5  # the committed wall times: 906 s and 483 s
    progress = lb._Progress([paper, robust], {"a": "pi", "b": "eso-arise"}, workdir / "lb", workers=1)
    assert progress.estimate() is None
    progress.finished(1, 1, paper, "a", 120.0)
    left = 120.0 / lb.suite_cost(paper) * (lb.suite_cost(paper) + 2 * lb.suite_cost(robust))
    assert progress.estimate() == pytest.approx(left)
    assert capsys.readouterr().err == f"[suite 1/2, policy 1/2] paper: a 120.0 s; {lb.time_left(left)}\n"
    assert [lb.time_left(s) for s in (20, 7 * 60 + 10, 65 * 60)] == [
        "under a minute left", "about 7 min left", "about 1 h 05 min left"]
    # the episodes saved: no work left there
    lb.evaluate(tiny_suite(n=2, t1=0.3), "pi", out=workdir / "lb" / "runs", progress=False)
    tiny = tiny_suite(n=2, t1=0.3)
    progress = lb._Progress([tiny], {"pi": "pi", "arise": "arise"}, workdir / "lb", workers=1)
    assert progress.left == {(1, "pi"): 0.0, (1, "arise"): lb.suite_cost(tiny)}


def _leaderboard_process(workdir, out, stderr):
    import subprocess

    return subprocess.Popen([sys.executable, "-m", "ehss_gym.cli", "leaderboard", "--suite", "first.json", "--out",
                             out, "--submissions", "none.json"], cwd=workdir, stdout=subprocess.DEVNULL,
                            stderr=stderr)


def test_bars_are_drawn_on_a_terminal_only(workdir):
    """Redirected to a file, the log holds one line per evaluation; on a terminal (a pty) the bars are drawn."""
    import fcntl
    import pty
    import struct
    import termios

    _tiny_suites(workdir, "first")
    (workdir / "none.json").write_text('{"submissions": []}')
    with open(workdir / "log.txt", "w") as log:
        assert _leaderboard_process(workdir, "lb-file", log).wait(timeout=300) == 0
    text = (workdir / "log.txt").read_text()
    assert "\r" not in text and "|" not in text
    assert [line.split("] ")[0] for line in text.splitlines() if line.startswith("[")] == [
        f"[suite 1/1, policy {j}/4" for j in range(1, 5)]
    main_fd, terminal = pty.openpty()
    # a terminal of 100 columns (a new pty has none, and tqdm draws nothing in them)
    fcntl.ioctl(terminal, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))
    try:
        proc = _leaderboard_process(workdir, "lb-tty", terminal)
        os.close(terminal)
        seen = b""
        while True:  # read as it comes: a full pty buffer would block the writer
            try:
                chunk = os.read(main_fd, 65536)
            except OSError:  # the other end closed (EIO)
                break
            if not chunk:
                break
            seen += chunk
        assert proc.wait(timeout=300) == 0
    finally:
        os.close(main_fd)
    assert b"\r" in seen and b"[suite 1/1, policy 1/4] first: eso-arise:" in seen and b"step/s" in seen


def test_timings_live_apart_and_change_only_with_the_results(workdir):
    """The suite's .json, .csv, .md and the page hold results only; timings.json the times and stamps. A rerun
    that recomputes every episode reproduces every file byte for byte; a board written before timings.json
    existed keeps its times and commit there; a changed result records this run's."""
    import shutil

    from ehss_gym.benchmark import leaderboard as lb
    from ehss_gym.benchmark.site import POLICY_TIMINGS, SUITE_TIMINGS

    _tiny_suites(workdir, "first")
    out = workdir / "lb"
    lb.leaderboard(["first.json"], out=out, progress=False)
    board = json.loads((out / "first.json").read_text())
    assert not set(SUITE_TIMINGS) & set(board)
    assert all(not set(POLICY_TIMINGS) & set(row) for row in board["policies"].values())
    timings = json.loads((out / "timings.json").read_text())["suites"]["first"]
    assert set(timings) == {"git_commit", "git_dirty", "versions", "date", "wall_s", "policies"}
    assert list(timings["policies"]) == list(board["policies"])
    assert all(set(t) == {"wall_s", "predict_us"} for t in timings["policies"].values())
    assert (out / "first.csv").read_text().splitlines()[0].endswith(",ratio_lo,ratio_hi,u_tv_per_s,saturation")
    md = (out / "first.md").read_text()
    assert "| policy | IQM mean abs(e) [mm] | median [mm] | failures | limit cycles | score | error ratio vs " \
           "eso-arise |" in md and "[timings.json](timings.json)" in md
    assert timings["git_commit"] is None or timings["git_commit"] not in md

    files = ("first.json", "first.csv", "first.md", "timings.json", "site/index.html")
    before = {name: (out / name).read_bytes() for name in files}
    shutil.rmtree(out / "runs")  # every episode recomputed, with other wall and predict times
    lb.leaderboard(["first.json"], out=out, progress=False)
    assert {name: (out / name).read_bytes() for name in files} == before

    # a board of the former format: its times and commit move to timings.json, results unchanged
    legacy = {**board, "git_commit": "0123abc", "git_dirty": False, "versions": {"numpy": "1"}, "wall_s": 9.0,
              "wall_s_this_run": 1.0,
              "policies": {name: {**row, "wall_s": 2.0, "predict_us": 3.0} for name, row in board["policies"].items()}}
    (out / "first.json").write_text(json.dumps(legacy))
    (out / "timings.json").unlink()
    lb.leaderboard(["first.json"], out=out, progress=False)
    assert (out / "first.json").read_bytes() == before["first.json"]
    moved = json.loads((out / "timings.json").read_text())["suites"]["first"]
    assert (moved["git_commit"], moved["wall_s"], moved["date"]) == ("0123abc", 9.0, None)
    assert all(t == {"wall_s": 2.0, "predict_us": 3.0} for t in moved["policies"].values())

    # another result: this run's timings
    (workdir / "subs.json").write_text(json.dumps({"submissions": [{"name": "tuned", "policy": "eso-arise-tuned"}]}))
    lb.leaderboard(["first.json"], out=out, submissions=workdir / "subs.json", progress=False)
    fresh = json.loads((out / "timings.json").read_text())["suites"]["first"]
    assert fresh["git_commit"] != "0123abc" and "tuned" in fresh["policies"]


def test_a_finished_result_read_back_keeps_its_provenance(workdir, monkeypatch):
    """Evaluating a finished result again (as a sweep does for its references) leaves the file as it was, so
    that its provenance keeps naming the commit its episodes ran on; a call whose summary differs (another
    reference) rewrites it."""
    from ehss_gym.benchmark import evaluate as ev

    suite = tiny_suite(n=2, t1=0.3)
    first = ev.evaluate(suite, "pi", out="out", progress=False)
    path = workdir / "out" / "tiny" / "pi.json"
    text = path.read_text()
    real = ev.provenance
    monkeypatch.setattr(ev, "provenance", lambda: {**real(), "git_commit": "another-commit"})
    again = ev.evaluate(suite, "pi", out="out", progress=False)
    assert path.read_text() == text and again == first
    other = ev.evaluate(suite, "pi", out="out", progress=False, reference="pi")
    assert other["provenance"]["git_commit"] == "another-commit"
    assert json.loads(path.read_text())["summary"]["vs_reference"] == other["summary"]["vs_reference"]
    assert other["summary"]["vs_reference"] != first["summary"]["vs_reference"]


def test_the_profile_draws_a_learned_agents_seeds_as_one_line(tmp_path, monkeypatch):
    """60 policies were 60 lines in 10 colours: now each learned agent's seeds are one line (their median, the
    range shaded) beside each other policy's, and the legend names each line once."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ehss_gym.benchmark import leaderboard as lb

    rng = np.random.default_rng(0)
    specs = {"pi": "pi", "eso-arise": "eso-arise", "eso-arise-tuned": "baselines.tuned:eso_arise_tuned",
             **{f"residual-ppo-robust-s{i}": f"runs/r{i}/model.zip" for i in range(5)},
             **{f"gains-ppo-wide-s{i}": f"runs/g{i}/model.zip" for i in range(3)}, "solo-s0": "runs/x/model.zip"}
    assert lb.profile_groups({name: {"policy": spec} for name, spec in specs.items()}) == {
        "pi": ["pi"], "eso-arise": ["eso-arise"], "eso-arise-tuned": ["eso-arise-tuned"],
        "residual-ppo-robust": [f"residual-ppo-robust-s{i}" for i in range(5)],
        "gains-ppo-wide": [f"gains-ppo-wide-s{i}" for i in range(3)], "solo-s0": ["solo-s0"]}
    stat = {"value": 0.01, "ci95": [0.005, 0.02]}
    rows = {name: {"policy": spec, "mu_mm": {"iqm": stat}, "score": stat} for name, spec in specs.items()}
    episodes = {name: [{"index": i, "mu_mm": float(m), "failure": ""} for i, m in enumerate(rng.lognormal(-4, 1, 20))]
                for name in specs}
    figures, close = [], plt.close
    monkeypatch.setattr(plt, "close", figures.append)
    lb.figures({"suite": "s", "policies": rows}, episodes, tmp_path)
    profile = figures[-1]
    lines = [line for line in profile.axes[0].get_lines() if not line.get_label().startswith("_")]
    assert [line.get_label() for line in lines] == [
        "pi", "eso-arise", "eso-arise-tuned", "solo-s0", "residual-ppo-robust (5 seeds)", "gains-ppo-wide (3 seeds)"]
    assert [t.get_text() for t in profile.legends[0].get_texts()] == [line.get_label() for line in lines]
    assert {line.get_linestyle() for line in lines[:4]} == {"-"} and {line.get_linestyle() for line in lines[4:]} == {
        "--"}
    for fig in figures:
        close(fig)


def test_train_refuses_an_unknown_env_first_writing_nothing(workdir, capsys):
    """Before any warning about the run's budget, and before config.json."""
    pytest.importorskip("stable_baselines3")
    import ehss_gym as package

    capsys.readouterr()
    assert main(["train", "--env", "ehss_gym/EHSS-Nope-v0", "--out", "run", "--quiet"]) == 1
    captured = capsys.readouterr()
    assert captured.err == (f"error: --env 'ehss_gym/EHSS-Nope-v0' is not a plant task id; expected one of "
                            f"{package.ENV_IDS}\n")
    assert captured.out == "" and not (workdir / "run").exists()


def test_workers_auto_is_one_per_cpu_this_process_may_use():
    from ehss_gym.cli import build_parser

    for command in (["evaluate", "--policy", "pi", "--suite", "nominal"], ["leaderboard"]):
        assert build_parser().parse_args([*command, "--workers", "auto"]).workers == len(os.sched_getaffinity(0))
        assert build_parser().parse_args([*command, "--workers", "3"]).workers == 3
