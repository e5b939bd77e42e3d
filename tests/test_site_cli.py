"""`ehss-gym leaderboard --site-only` and `--screenshot` (a module of their own: the browser fixture of
test_site.py keeps a playwright running, and a second one cannot start on the same thread)."""

import json
import re
import shutil
import struct
from pathlib import Path

import pytest

from ehss_gym.cli import main

pytest.importorskip("playwright.sync_api", reason="the screenshot needs the 'test' extra")

COMMITTED = Path(__file__).parents[1] / "results" / "leaderboard"


def test_site_only_rebuilds_the_page_and_says_when_there_is_nothing_to_build(tmp_path, capsys):
    shutil.copy(COMMITTED / "nominal.json", tmp_path)
    assert main(["leaderboard", "--site-only", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "site" / "index.html").read_text()
    data = json.loads(re.search(r'<script type="application/json" id="data">(.*?)</script>', text, re.S).group(1))
    assert [s["suite"] for s in data["suites"]] == ["nominal"]
    assert main(["leaderboard", "--site-only", "--out", str(tmp_path), "--screenshot", str(tmp_path / "shot.png")]) == 0
    png = (tmp_path / "shot.png").read_bytes()
    assert png.startswith(b"\x89PNG") and struct.unpack(">II", png[16:24]) == (1600, 1200)  # IHDR width, height
    capsys.readouterr()
    assert main(["leaderboard", "--site-only", "--out", str(tmp_path / "empty")]) == 1
    assert "no leaderboard files" in capsys.readouterr().err
