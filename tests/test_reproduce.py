"""`ehss-gym reproduce` on shortened horizons writes complete, valid files."""

from __future__ import annotations

import json
import sys

import pytest

from ehss_gym import cli
from ehss_gym.reproduce import CASES, INDICES, POLICIES, SENSOR_SETTINGS, reproduce


def test_reproduce_writes_valid_files(tmp_path):
    metrics = reproduce(out=tmp_path, duration_scale=0.03, jobs=1, progress=False)
    on_disk = json.loads((tmp_path / "metrics.json").read_text())
    assert on_disk == metrics
    assert list(on_disk) == list(SENSOR_SETTINGS)
    for sensors in SENSOR_SETTINGS:
        assert list(on_disk[sensors]) == list(CASES)
        for case in CASES:
            assert list(on_disk[sensors][case]) == list(POLICIES)
            for policy in POLICIES:
                m = on_disk[sensors][case][policy]
                assert list(m) == list(INDICES)
                assert all(0 <= m[k] < 10 for k in INDICES)
                assert m["mu_mm"] <= m["Me_mm"]
    tables = (tmp_path / "tables.md").read_text()
    for n in (2, 3, 4):
        assert tables.count(f"## Table {n} ") == 2
    readme = (tmp_path / "README.md").read_text()
    assert "What reproduces" in readme and "What does not reproduce" in readme
    pngs = sorted(tmp_path.glob("*.png"))
    assert len(pngs) == 20
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    assert not list(tmp_path.glob(".*.tmp"))


def test_cli_reproduce(tmp_path, capsys):
    assert cli.main(["reproduce", "--out", str(tmp_path), "--duration-scale", "0.02", "--jobs", "1", "--quiet"]) == 0
    assert (tmp_path / "metrics.json").exists()


@pytest.mark.parametrize("argv, word", [(["--duration-scale", "0"], "duration-scale"),
                                        (["--duration-scale", "x"], "duration-scale"),
                                        (["--jobs", "0"], "jobs")])
def test_cli_rejects_bad_arguments(tmp_path, capsys, argv, word):
    with pytest.raises(SystemExit):
        cli.main(["reproduce", "--out", str(tmp_path)] + argv)
    assert word in capsys.readouterr().err


def test_reproduce_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="duration_scale"):
        reproduce(out=tmp_path, duration_scale=2.0)
    with pytest.raises(ValueError, match="jobs"):
        reproduce(out=tmp_path, duration_scale=0.02, jobs=0)


def test_reproduce_without_its_extra_names_the_extra(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "tqdm", None)  # import tqdm now raises ImportError
    assert cli.main(["reproduce", "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == ("error: ehss-gym reproduce needs tqdm, which is not installed: "
                           "pip install 'ehss-gym[tools]'")
    assert not any(tmp_path.iterdir())
