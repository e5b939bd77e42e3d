"""`ehss_gym.io`: writes replace a file whole or not at all."""

from __future__ import annotations

import json

import pytest

from ehss_gym.io import write_atomic, write_json


def test_write_atomic_replaces_the_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "sub" / "out.txt"
    assert write_atomic(path, "first") == path
    write_atomic(path, b"second")
    assert path.read_bytes() == b"second"
    assert sorted(p.name for p in path.parent.iterdir()) == ["out.txt"]


def test_a_failed_write_keeps_the_old_file_and_removes_its_temporary(tmp_path):
    """The data is written to a temporary file beside the target and renamed over it only when complete: an
    error in mid-write (here: an object that is neither str nor bytes) leaves the old content in place."""
    path = tmp_path / "out.json"
    write_json(path, {"a": 1})
    with pytest.raises(TypeError):
        write_atomic(path, 12345)  # type: ignore[arg-type]
    assert json.loads(path.read_text()) == {"a": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


def test_write_json_round_trips_in_key_order(tmp_path):
    obj = {"z": [1.5, float("inf")], "a": {"nested": None}}
    text = write_json(tmp_path / "m.json", obj).read_text()
    assert text.endswith("\n") and text.index('"z"') < text.index('"a"')
    assert json.loads(text) == obj
