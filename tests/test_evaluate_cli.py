"""`ehss-gym evaluate` and `leaderboard` as a submitter uses them: an entry point in the working directory, broken
submissions, bad arguments and files, an interruption and a missing extra each end in one line naming the bad
value, with a non-zero exit, never a traceback."""

import json
import os
import sys

import gymnasium as gym
import pytest
from test_benchmark import tiny_suite

import ehss_gym.evaluate
from ehss_gym.cli import main
from ehss_gym.submissions import load_policy
from ehss_gym.suite import build_suite, load_suite, suite_text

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

    monkeypatch.setattr(ehss_gym.evaluate, "evaluate", interrupted)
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
