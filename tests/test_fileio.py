"""Atomic output: complete files or none, ordinary permissions, deterministic bytes."""

import os
import time

import numpy as np
import pytest

from sculptcam import fileio


def test_write_is_atomic_and_leaves_no_temp_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "sub" / "prog.ngc"
    fileio.write_text(target, "G0 X0\n")
    assert target.read_text() == "G0 X0\n"

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError):
        fileio.write_text(target, "G0 X1\n")
    assert target.read_text() == "G0 X0\n"  # the old file is untouched
    assert sorted(p.name for p in target.parent.iterdir()) == ["prog.ngc"]  # no temp left


def test_permissions_follow_umask(tmp_path):
    old = os.umask(0o022)
    try:
        path = fileio.write_text(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644


def test_json_and_npz_are_deterministic(tmp_path, monkeypatch):
    a = fileio.write_json(tmp_path / "a.json", {"b": 1, "a": [1.5, 2]}).read_bytes()
    b = fileio.write_json(tmp_path / "b.json", {"a": [1.5, 2], "b": 1}).read_bytes()
    assert a == b and a.endswith(b"\n")
    arr = np.arange(12.0).reshape(3, 4)
    x = fileio.write_npz(tmp_path / "x.npz", arr=arr, meta=np.asarray("{}")).read_bytes()
    later = time.time() + 3600.0
    monkeypatch.setattr(time, "time", lambda: later)  # an hour later: same bytes
    y = fileio.write_npz(tmp_path / "y.npz", arr=arr.copy(), meta=np.asarray("{}")).read_bytes()
    assert x == y
    with np.load(tmp_path / "y.npz") as data:
        assert np.array_equal(data["arr"], arr) and str(data["meta"]) == "{}"
