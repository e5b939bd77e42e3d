"""The results report: groups runs by base, pairs each seed's episodes with the references' by scenario."""

import json

import pytest

from agents.report import TUNED, report
from ehss_gym.evaluate import policy_key


def _episodes(mu_mm, cycles=()):
    return [{"index": i, "mu_mm": mu, "failure": "", "limit_cycle": i in cycles} for i, mu in enumerate(mu_mm)]


def test_report_pairs_seeds_with_the_references(tmp_path):
    """The tuned reference is the distribution's strongest rival (TPE's where it beat the grid)."""
    rival, rival_spec = TUNED["ehss_gym/EHSS-Robust-v0"]
    runs, ev = tmp_path / "runs", tmp_path / "eval"
    n = 8
    for seed, factor in ((0, 0.5), (1, 0.25)):
        run = runs / f"eso-arise-s{seed}"
        run.mkdir(parents=True)
        (run / "model.zip").write_bytes(f"model {seed}".encode())  # only hashed, never opened
        (run / "config.json").write_text(json.dumps({"seed": seed, "env_id": "ehss_gym/EHSS-Robust-v0",
                                                         "residual": {"base": "eso-arise"}}))
        curve = {"base": {"iqm": 1e-5}, "timesteps": [10, 20],
                 "results": [{"iqm": 5e-6, "wall_s": 1.0}, {"iqm": 4e-6, "wall_s": 2.0}]}
        (run / "evaluations.json").write_text(json.dumps(curve))
        episodes = _episodes([0.01 * factor * (1 + i) for i in range(n)], cycles={0})
        (ev / "robust").mkdir(parents=True, exist_ok=True)
        (ev / "robust" / f"{policy_key(str(run / 'model.zip'))}.json").write_text(
            json.dumps({"complete": True, "episodes": episodes}))
    for spec, factor in (("eso-arise", 1.0), (rival_spec, 0.5)):
        (ev / "robust" / f"{policy_key(spec)}.json").write_text(
            json.dumps({"complete": True, "episodes": _episodes([0.01 * factor * (1 + i) for i in range(n)])}))
    summary = report(runs, ev, tmp_path)
    rows = {row["policy"]: row for row in summary["suites"]["robust"]}
    agent = rows["residual SAC on eso-arise"]
    assert agent["seeds"] == 2 and agent["limit_cycles"] == [1 / n, 1 / n]
    assert [r["ratio"] for r in agent["vs"]["eso-arise"]] == pytest.approx([0.5, 0.25])
    assert [r["ratio"] for r in agent["vs"][rival]] == pytest.approx([1.0, 0.5])
    assert agent["iqm_mm"][0] == pytest.approx(0.5 * rows["eso-arise"]["iqm_mm"][0])
    assert summary["suites"]["paper"] == []
    assert "| residual SAC on eso-arise | 2 |" in (tmp_path / "tables.md").read_text()
    assert (tmp_path / "learning_curves.png").stat().st_size > 0
    assert summary["references"][rival] == rival_spec


def test_report_refuses_runs_of_two_training_distributions(tmp_path):
    for name, env_id in (("a", "ehss_gym/EHSS-Robust-v0"), ("b", "ehss_gym/EHSS-Realistic-v0")):
        run = tmp_path / name
        run.mkdir()
        (run / "model.zip").write_bytes(name.encode())
        (run / "config.json").write_text(json.dumps({"seed": 0, "env_id": env_id, "residual": {"base": name}}))
        (run / "evaluations.json").write_text(json.dumps({"results": []}))
    with pytest.raises(ValueError, match=r"the runs must share one training distribution with a tuned rival"):
        report(tmp_path, tmp_path / "eval", tmp_path / "out")
