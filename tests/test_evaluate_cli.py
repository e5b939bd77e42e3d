"""`ehss-gym evaluate` and `leaderboard` as a submitter uses them: an entry point in the working directory, broken
submissions, bad arguments and files, an interruption and a missing extra each end in one line naming the bad
value, with a non-zero exit, never a traceback."""

import json
import os
import sys

import gymnasium as gym
import pytest
from test_benchmark import tiny_suite

import ehss_gym.benchmark.evaluate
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
    (["--workers", "two"], "argument --workers: expected an integer >= 1, got 'two'"),
    (["--workers", "0"], "argument --workers: expected an integer >= 1, got '0'"),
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


def test_output_into_a_closed_pipe_ends_quietly_after_the_compile_notice(workdir):
    import subprocess

    proc = subprocess.Popen([sys.executable, "-m", "ehss_gym.cli", "evaluate", "--policy", "pi", "--suite",
                             "tiny.json", "--out", "out"], cwd=workdir, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # the reader is gone before the first line, as `| head` is after its lines
    err = proc.stderr.read()
    assert proc.wait() == 141 and "Traceback" not in err and "BrokenPipeError" not in err
    # numba's wait is announced before the first bar
    assert err.startswith("compiling the plant kernel (numba: about 15 s on first use, cached afterwards)...\n")


def test_leaderboard_reports_each_suite_as_it_finishes_and_keeps_the_bars(workdir, capsys):
    from ehss_gym.benchmark.leaderboard import leaderboard

    for name in ("first", "second"):
        (workdir / f"{name}.json").write_text(suite_text(tiny_suite(n=2, t1=0.3, name=name).to_dict()))
    seen = []

    def on_board(board):
        seen.append((board["suite"], sorted(p.name for p in (workdir / "lb").glob("*.json"))))

    leaderboard(["first.json", "second.json"], out=workdir / "lb", on_board=on_board)
    assert seen == [("first", ["first.json"]), ("second", ["first.json", "second.json"])]
    # every finished bar stays as a line of its own, named with the suite counter
    done = [line.rsplit("\r", 1)[-1] for line in capsys.readouterr().err.split("\n")]
    for counter, suite in (("1/2", "first"), ("2/2", "second")):
        for policy in ("eso-arise", "arise", "pi", "bp-pid"):
            assert any(line.startswith(f"[suite {counter}] {suite}: {policy}: 100%") for line in done), policy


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
